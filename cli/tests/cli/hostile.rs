//! The service and the runner under hostile and careless use (issue 10): each test is one
//! finding, through the public interface (a real socket; the real binary where the process
//! matters). Memory is read from /proc VmRSS with generous margins; hostile load is
//! bounded and on loopback only.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use harrier_runtime::client::Client;
use harrier_runtime::config::ServiceConfig;
use harrier_runtime::protocol::{self, code, Message};
use harrier_runtime::service::{self, Listeners, ServiceReport};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::UnixStream;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

use crate::harrier;

const CAMERA: &str = "[[camera]]\nsource = \"synthetic:squares:64x48:0\"\nfps = 50\n";

fn config(socket: &Path, service: &str, rest: &str) -> ServiceConfig {
    ServiceConfig::parse(&format!(
        "[service]\nsocket = \"{}\"\n{service}\n[pipeline]\nbackend = \"sim\"\ncores = 1\n{rest}",
        socket.display()
    ))
    .unwrap()
}

async fn start(cfg: ServiceConfig) -> (oneshot::Sender<()>, JoinHandle<ServiceReport>) {
    let l = Listeners::bind(&cfg).await.unwrap();
    let (tx, rx) = oneshot::channel::<()>();
    let h = tokio::spawn(async move {
        service::run(cfg, l, async {
            let _ = rx.await;
        })
        .await
        .unwrap()
    });
    (tx, h)
}

/// This process's resident memory, bytes.
pub fn rss(pid: &str) -> u64 {
    try_rss(pid).expect("VmRSS of a live process")
}

/// The same, `None` once the process has gone (an unreaped zombie has no VmRSS).
pub fn try_rss(pid: &str) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb: u64 = s
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())?;
    Some(kb * 1024)
}

const MB: u64 = 1 << 20;

/// The next message within 20 s (a test never waits forever).
async fn recv<R: tokio::io::AsyncRead + Unpin>(s: &mut R) -> Option<Message> {
    tokio::time::timeout(Duration::from_secs(20), protocol::read_message(s))
        .await
        .expect("a message in time")
        .ok()
        .flatten()
}

/// Reads to the end within 20 s: the server closed the connection.
async fn closed(s: &mut UnixStream) {
    let mut sink = Vec::new();
    let r = tokio::time::timeout(Duration::from_secs(20), s.read_to_end(&mut sink)).await;
    assert!(r.is_ok(), "the server closes the connection");
}

async fn hello(sock: &Path, name: &str) -> UnixStream {
    let mut s = UnixStream::connect(sock).await.unwrap();
    s.write_all(&protocol::encode(&Message::Hello {
        version: protocol::VERSION,
        client: name.into(),
    }))
    .await
    .unwrap();
    assert!(matches!(recv(&mut s).await, Some(Message::Welcome { .. })));
    s
}

fn expect_error(m: Option<Message>, want: u16) -> String {
    match m {
        Some(Message::Error { code, message }) if code == want => message,
        other => panic!("expected error {want}, got {other:?}"),
    }
}

// ---- High 1: limits, deadlines, buffers, accept errors ----

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_connection_that_never_says_hello_is_closed_at_its_deadline() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("h.sock");
    let (stop, server) = start(config(&sock, "hello_timeout_s = 0.5", CAMERA)).await;
    let mut s = UnixStream::connect(&sock).await.unwrap();
    let msg = expect_error(recv(&mut s).await, code::TIMEOUT);
    assert!(msg.contains("no Hello"), "{msg}");
    closed(&mut s).await;
    // A slow-loris Hello (one byte at a time) is cut at the same deadline.
    let mut s = UnixStream::connect(&sock).await.unwrap();
    let hello = protocol::encode(&Message::Hello {
        version: protocol::VERSION,
        client: "loris".into(),
    });
    let t = Instant::now();
    for b in &hello[..hello.len() - 1] {
        if s.write_all(&[*b]).await.is_err() || t.elapsed() > Duration::from_secs(5) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    expect_error(recv(&mut s).await, code::TIMEOUT);
    stop.send(()).unwrap();
    server.await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_message_begun_must_be_finished_in_time() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("m.sock");
    let (stop, server) = start(config(&sock, "message_timeout_s = 0.5", CAMERA)).await;
    let mut s = hello(&sock, "half").await;
    // A StatsRequest's header and no body.
    s.write_all(&1u32.to_le_bytes()).await.unwrap();
    loop {
        match recv(&mut s).await {
            Some(Message::Error { code: c, message }) => {
                assert_eq!(c, code::TIMEOUT, "{message}");
                break;
            }
            Some(_) => {}
            None => panic!("closed without an error"),
        }
    }
    closed(&mut s).await;
    stop.send(()).unwrap();
    server.await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_beyond_max_clients_are_told_busy() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("b.sock");
    let (stop, server) = start(config(&sock, "max_clients = 3", CAMERA)).await;
    let mut held = Vec::new();
    for i in 0..3 {
        held.push(hello(&sock, &format!("c{i}")).await);
    }
    let mut s = UnixStream::connect(&sock).await.unwrap();
    let msg = expect_error(recv(&mut s).await, code::BUSY);
    assert!(msg.contains('3'), "{msg}");
    closed(&mut s).await;
    // One leaves: there is room again.
    drop(held.pop());
    let mut ok = false;
    for _ in 0..100 {
        let mut s = UnixStream::connect(&sock).await.unwrap();
        let hello = protocol::encode(&Message::Hello {
            version: protocol::VERSION,
            client: "again".into(),
        });
        // Until the server has seen the leaver go, it refuses (and closes): try again.
        if s.write_all(&hello).await.is_err() {
            tokio::time::sleep(Duration::from_millis(50)).await;
            continue;
        }
        if let Some(Message::Welcome { .. }) = recv(&mut s).await {
            ok = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(ok, "a freed slot is reused");
    stop.send(()).unwrap();
    server.await.unwrap();
}

fn client_rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

/// Stops a `serve` child: SIGTERM, then it must exit cleanly with the socket gone.
fn stop_serve(mut child: Served, sock: &Path) {
    sigterm(&child);
    let exit = wait_exit(&mut child, Duration::from_secs(20));
    assert!(exit.is_some_and(|(st, _)| st.success()), "{exit:?}");
    assert!(!sock.exists());
}

#[test]
fn half_sent_messages_are_bounded_by_the_client_limit_and_the_deadline() {
    let dir = tempfile::tempdir().unwrap();
    let conf = format!("max_clients = 16\nmessage_timeout_s = 2\n{CAMERA}");
    let (child, sock, _log) = serve(dir.path(), &conf, "");
    let pid = child.id().to_string();
    let before = rss(&pid);
    let (grown, cut) = client_rt().block_on(async {
        // 60 clients each send a message of MAX_MESSAGE bytes but its last byte.
        let body = vec![0u8; protocol::MAX_MESSAGE - 1];
        let mut held = Vec::new();
        for _ in 0..60 {
            let mut s = UnixStream::connect(&sock).await.unwrap();
            let mut b = (protocol::MAX_MESSAGE as u32).to_le_bytes().to_vec();
            b.extend_from_slice(&body);
            let _ = tokio::time::timeout(Duration::from_secs(2), s.write_all(&b)).await;
            held.push(s);
        }
        let grown = rss(&pid).saturating_sub(before);
        // Past the deadline every one of them has been cut off.
        tokio::time::sleep(Duration::from_secs(3)).await;
        // Closed: the end of the stream, or a reset (the server closed with our unread
        // bytes in its buffer); not a timeout.
        let ends = held.into_iter().map(|mut s| async move {
            let mut sink = Vec::new();
            tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut sink))
                .await
                .is_ok()
        });
        let cut = futures::future::join_all(ends)
            .await
            .into_iter()
            .filter(|&c| c)
            .count();
        (grown, cut)
    });
    // Holding all 60 would be 60 MiB; the limit admits 16.
    assert!(
        grown < 40 * MB,
        "the server's RSS grew by {} MiB",
        grown / MB
    );
    assert_eq!(cut, 60, "every half-sent message is cut off");
    stop_serve(child, &sock);
}

/// A `harrier serve` child, killed if a test fails before it stops it.
pub struct Served(pub Child);

impl std::ops::Deref for Served {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for Served {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `harrier serve` with a config, stderr to a file.
fn serve(dir: &Path, conf: &str, shell_prefix: &str) -> (Served, PathBuf, PathBuf) {
    serve_with_pipeline(dir, conf, shell_prefix, "")
}

/// [`serve`] with `[pipeline]` keys besides `cores = 1`.
fn serve_with_pipeline(
    dir: &Path,
    conf: &str,
    shell_prefix: &str,
    pipeline: &str,
) -> (Served, PathBuf, PathBuf) {
    let sock = dir.join("s.sock");
    let cfg = dir.join("harrier.toml");
    std::fs::write(
        &cfg,
        format!(
            "[service]\nsocket = \"{}\"\n{conf}\n[pipeline]\ncores = 1\n{pipeline}",
            sock.display()
        ),
    )
    .unwrap();
    let log = dir.join("stderr.log");
    let child = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!(
            "{shell_prefix} exec \"$0\" serve --config \"$1\" 2>\"$2\""
        ))
        .arg(env!("CARGO_BIN_EXE_harrier"))
        .arg(&cfg)
        .arg(&log)
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let child = Served(child);
    for _ in 0..400 {
        if sock.exists() {
            break;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    assert!(sock.exists(), "harrier serve started");
    (child, sock, log)
}

fn sigterm(child: &Child) {
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
}

/// Waits for the child to exit, at most `limit`; kills it if it has not.
fn wait_exit(child: &mut Child, limit: Duration) -> Option<(std::process::ExitStatus, Duration)> {
    let t = Instant::now();
    while t.elapsed() < limit {
        if let Some(st) = child.try_wait().unwrap() {
            return Some((st, t.elapsed()));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}

#[test]
fn out_of_file_descriptors_the_accept_loop_backs_off_and_logs_once() {
    let dir = tempfile::tempdir().unwrap();
    // Every connection from this uid is taken (the per-uid limit would refuse, and close,
    // most of them before the descriptors ran out).
    let conf = format!("max_clients_per_uid = 64\n{CAMERA}");
    let (mut child, sock, log) = serve(dir.path(), &conf, "ulimit -n 32;");
    // More connections than descriptors: accept fails with EMFILE.
    let mut held = Vec::new();
    for _ in 0..60 {
        if let Ok(s) = std::os::unix::net::UnixStream::connect(&sock) {
            held.push(s);
        }
    }
    std::thread::sleep(Duration::from_secs(2));
    let size = std::fs::metadata(&log).unwrap().len();
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    let lines = text.lines().filter(|l| l.contains("accept")).count();
    drop(held);
    sigterm(&child);
    let exit = wait_exit(&mut child, Duration::from_secs(20));
    assert!(size < 64 * 1024, "the log grew to {size} bytes in 2 s");
    assert!(
        (1..=4).contains(&lines),
        "{lines} accept lines:\n{}",
        &text[..text.len().min(2000)]
    );
    assert!(exit.is_some_and(|(st, _)| st.success()));
    assert!(!sock.exists());
}

// ---- High 2: the control channel ----

#[test]
fn a_client_that_asks_and_never_reads_is_bounded_and_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let (child, sock, _log) = serve(dir.path(), &format!("write_timeout_s = 1\n{CAMERA}"), "");
    let pid = child.id().to_string();
    let before = rss(&pid);
    let grown = client_rt().block_on(async {
        let mut s = hello(&sock, "asker").await;
        // Up to 400 000 StatsRequests (2 MB), never reading a reply (~100 bytes each).
        let req = protocol::encode(&Message::StatsRequest);
        let batch: Vec<u8> = req
            .iter()
            .copied()
            .cycle()
            .take(req.len() * 10_000)
            .collect();
        let t = Instant::now();
        for _ in 0..40 {
            match tokio::time::timeout(Duration::from_secs(5), s.write_all(&batch)).await {
                Ok(Ok(())) => {}
                _ => break, // the server stopped reading us, or dropped us: both bounded
            }
            if t.elapsed() > Duration::from_secs(30) {
                break;
            }
        }
        // Not reading for longer than the write deadline: it is dropped (after what was
        // written, the end).
        tokio::time::sleep(Duration::from_millis(2500)).await;
        let grown = rss(&pid).saturating_sub(before);
        closed(&mut s).await;
        grown
    });
    assert!(
        grown < 30 * MB,
        "the server's RSS grew by {} MiB",
        grown / MB
    );
    stop_serve(child, &sock);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscribe_naming_too_many_cameras_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("u.sock");
    let (stop, server) = start(config(&sock, "", CAMERA)).await;
    let mut s = hello(&sock, "many").await;
    s.write_all(&protocol::encode(&Message::Subscribe {
        cameras: (100..100 + 2 * protocol::MAX_SUBSCRIBE as u32).collect(),
    }))
    .await
    .unwrap();
    expect_error(recv(&mut s).await, code::TOO_LARGE);
    closed(&mut s).await;
    // Within the cap, unknown ids are named in a short message, not all of them.
    let mut s = hello(&sock, "some").await;
    s.write_all(&protocol::encode(&Message::Subscribe {
        cameras: (100..1000).collect(),
    }))
    .await
    .unwrap();
    let msg = expect_error(recv(&mut s).await, code::UNKNOWN_CAMERA);
    assert!(msg.len() < 200, "{msg}");
    stop.send(()).unwrap();
    server.await.unwrap();
}

// ---- High 3: connections are reaped ----

#[test]
fn connect_close_cycles_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let (child, sock, _log) = serve(dir.path(), CAMERA, "");
    let pid = child.id().to_string();
    let rt = client_rt();
    let cycle = |n: usize| {
        rt.block_on(async {
            for _ in 0..n {
                let mut s = UnixStream::connect(&sock).await.unwrap();
                s.shutdown().await.unwrap();
                let mut b = Vec::new();
                let _ = tokio::time::timeout(Duration::from_secs(20), s.read_to_end(&mut b)).await;
            }
        })
    };
    cycle(3000);
    let before = rss(&pid);
    cycle(20_000);
    std::thread::sleep(Duration::from_millis(300));
    let grown = rss(&pid).saturating_sub(before);
    // Finished tasks kept until shutdown cost ~740 B each: 14 MiB here.
    assert!(
        grown < 6 * MB,
        "the server's RSS grew by {} KiB",
        grown / 1024
    );
    stop_serve(child, &sock);
}

// ---- High 4: shutdown has a bound ----

fn fifo(dir: &Path) -> PathBuf {
    let p = dir.join("camera.fifo");
    nix::unistd::mkfifo(&p, nix::sys::stat::Mode::from_bits_truncate(0o600)).unwrap();
    p
}

#[test]
fn sigterm_ends_serve_within_the_grace_while_a_camera_is_silent() {
    let dir = tempfile::tempdir().unwrap();
    let f = fifo(dir.path());
    // A writer that opens the FIFO and sends nothing (the camera is silent).
    let _w = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!("exec 3>'{}'; exec sleep 60", f.display()))
        .spawn()
        .unwrap();
    let conf = format!(
        "shutdown_grace_s = 1\n[[camera]]\nsource = \"{}\"\nraw = \"64x48\"\n",
        f.display()
    );
    let (mut child, sock, _log) = serve(dir.path(), &conf, "");
    std::thread::sleep(Duration::from_millis(300));
    sigterm(&child);
    let exit = wait_exit(&mut child, Duration::from_secs(15));
    let mut w = _w;
    let _ = w.kill();
    let _ = w.wait();
    let (st, took) = exit.expect("serve exits after SIGTERM");
    // Grace 1 s; 8 s of margin for a loaded machine, still under systemd's 10 s.
    assert!(took < Duration::from_secs(9), "took {took:?}");
    assert!(!st.success(), "the abandoned camera is reported as a fault");
    assert!(!sock.exists(), "the socket is removed");
}

#[test]
fn a_second_sigterm_ends_serve_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let f = fifo(dir.path());
    let mut w = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!("exec 3>'{}'; exec sleep 60", f.display()))
        .spawn()
        .unwrap();
    // A long grace: only the second signal can end it soon.
    let conf = format!(
        "shutdown_grace_s = 50\n[[camera]]\nsource = \"{}\"\nraw = \"64x48\"\n",
        f.display()
    );
    let (mut child, sock, _log) = serve(dir.path(), &conf, "");
    std::thread::sleep(Duration::from_millis(300));
    sigterm(&child);
    std::thread::sleep(Duration::from_millis(500));
    assert!(child.try_wait().unwrap().is_none(), "still in its grace");
    sigterm(&child);
    let exit = wait_exit(&mut child, Duration::from_secs(10));
    let _ = w.kill();
    let _ = w.wait();
    assert!(exit.is_some(), "the second SIGTERM ends it");
    assert!(!sock.exists(), "the socket is removed");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_camera_does_not_hold_up_the_shutdown() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("w.sock");
    let cam = "[[camera]]\nsource = \"synthetic:squares:64x48:0\"\nfps = 0.05\n";
    let (stop, server) = start(config(&sock, "shutdown_grace_s = 1", cam)).await;
    let mut c = Client::connect_unix(&sock, "slow-cam").await.unwrap();
    c.subscribe(&[]).await.unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let t = Instant::now();
    stop.send(()).unwrap();
    let r = tokio::time::timeout(Duration::from_secs(15), server)
        .await
        .expect("the service stops")
        .unwrap();
    // A 0.05 fps camera sleeps 20 s between frames; the stop must not wait for it.
    assert!(t.elapsed() < Duration::from_secs(8), "{:?}", t.elapsed());
    assert_eq!(r.stats.accounted(), r.stats.submitted);
    assert!(!sock.exists());
}

// ---- Medium 5: the socket path ----

#[test]
fn serve_refuses_to_replace_a_file_or_a_symlink_at_the_socket_path() {
    let dir = tempfile::tempdir().unwrap();
    let precious = dir.path().join("precious.txt");
    std::fs::write(&precious, "keep me").unwrap();
    let link = dir.path().join("link.sock");
    std::os::unix::fs::symlink(&precious, &link).unwrap();
    let cfg = dir.path().join("harrier.toml");
    std::fs::write(&cfg, format!("[service]\nsocket = \"\"\n{CAMERA}")).unwrap();
    for p in [&precious, &link] {
        let log = dir.path().join("err.log");
        let mut child = Served(
            harrier()
                .args(["serve", "--config"])
                .arg(&cfg)
                .arg("--socket")
                .arg(p)
                .stderr(std::fs::File::create(&log).unwrap())
                .spawn()
                .unwrap(),
        );
        let exit = wait_exit(&mut child, Duration::from_secs(20));
        let err = std::fs::read_to_string(&log).unwrap();
        assert_eq!(exit.and_then(|(st, _)| st.code()), Some(1), "{err}");
        assert!(err.contains("not a socket"), "{err}");
    }
    assert_eq!(std::fs::read_to_string(&precious).unwrap(), "keep me");
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_tcp_bind_leaves_no_socket_file() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("t.sock");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let cfg = config(
        &sock,
        &format!(
            "tcp = \"{}\"\ntcp_token_file = \"{}\"",
            taken.local_addr().unwrap(),
            token_file(dir.path()).display()
        ),
        CAMERA,
    );
    assert!(Listeners::bind(&cfg).await.is_err());
    assert!(!sock.exists(), "no stale socket");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_socket_has_its_mode_and_a_stale_socket_is_replaced() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("p.sock");
    drop(std::os::unix::net::UnixListener::bind(&sock).unwrap()); // stale: nobody listens
    let (stop, server) = start(config(&sock, "socket_mode = \"0600\"", CAMERA)).await;
    assert_eq!(
        std::fs::metadata(&sock).unwrap().permissions().mode() & 0o777,
        0o600
    );
    stop.send(()).unwrap();
    server.await.unwrap();
}

// ---- Medium 6: a configuration error is not a core failure ----

#[test]
fn run_refuses_a_configuration_the_cores_cannot_take_at_the_start() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.jsonl");
    let r = harrier()
        .args([
            "run",
            "--backend",
            "fpga",
            "--device-model",
            "--max-corners",
            "100000",
            "--input",
            "synthetic:squares:64x48:4",
            "--no-progress",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot run this configuration"), "{err}");
    assert!(!err.contains("taken out of the pool"), "{err}");
}

// ---- Medium 7: no message larger than the limit ----

#[test]
fn messages_stay_within_the_limit() {
    // The service refuses a cap its messages cannot carry.
    let e = ServiceConfig::parse(&format!(
        "[pipeline]\nthreshold = 0\nmax_corners = 4294967295\n{CAMERA}"
    ))
    .unwrap_err();
    assert!(e.to_string().contains("max_corners"), "{e}");
    // So does a corner file.
    let dir = tempfile::tempdir().unwrap();
    let r = harrier()
        .args([
            "run",
            "--format",
            "bin",
            "--threshold",
            "0",
            "--max-corners",
            "4294967295",
            "--input",
            "synthetic:noise:64x48:1",
            "--no-progress",
            "--out",
        ])
        .arg(dir.path().join("o.bin"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("at most"), "{err}");
    // The largest Frame message fits.
    let f = protocol::FrameMsg {
        camera: 0,
        seq: 0,
        capture_ns: 0,
        clock: harrier_runtime::capture::Clock::None,
        width: 2048,
        height: 2048,
        threshold: 0,
        status: 0,
        outcome: protocol::WireOutcome::Corners,
        core: 0,
        detected: 0,
        queued_us: 0,
        core_us: 0,
        total_us: 0,
        corners: vec![(1.0, 2.0, 3.0); protocol::MAX_FRAME_CORNERS],
        note: "n".repeat(protocol::MAX_NOTE),
    };
    let b = protocol::encode(&Message::Frame(f));
    assert!(b.len() - 4 <= protocol::MAX_MESSAGE);
    assert!(protocol::decode_framed(&b).unwrap().is_some());
}

// ---- Medium 8: image size before decoding; bounded reads ----

fn crc32(b: &[u8]) -> u32 {
    let mut c = !0u32;
    for &x in b {
        c ^= x as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A PNG that declares `w`x`h` and holds no pixels.
fn png_header_only(w: u32, h: u32) -> Vec<u8> {
    let mut v = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut chunk = |kind: &[u8], data: &[u8]| {
        v.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut c = kind.to_vec();
        c.extend_from_slice(data);
        v.extend_from_slice(&c);
        v.extend_from_slice(&crc32(&c).to_be_bytes());
    };
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
    chunk(b"IHDR", &ihdr);
    chunk(b"IDAT", &[0x78, 0x9c, 0x03, 0x00]); // an empty zlib stream: no pixels at all
    chunk(b"IEND", &[]);
    v
}

#[test]
fn a_huge_declared_image_is_refused_from_its_header() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("huge.png");
    std::fs::write(&p, png_header_only(20000, 20000)).unwrap();
    let out = harrier().arg("detect").arg(&p).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("20000x20000"), "{err}");
}

#[test]
fn detect_of_an_endless_device_is_a_clear_error() {
    // Bounded even if it were to read: 2 GB of address space.
    let out = std::process::Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 2000000; exec \"$0\" detect /dev/zero")
        .arg(env!("CARGO_BIN_EXE_harrier"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("not a regular file"), "{err}");
}

// ---- Low ----

#[test]
fn config_values_that_would_panic_are_refused_when_read() {
    for (service, camera, key) in [
        ("client_queue = 9223372036854775807", "", "client_queue"),
        ("shutdown_grace_s = inf", "", "shutdown_grace_s"),
        ("shutdown_grace_s = nan", "", "shutdown_grace_s"),
        ("max_clients = 0", "", "max_clients"),
        ("hello_timeout_s = -1", "", "hello_timeout_s"),
        ("", "fps = 1e-300", "fps"),
        ("", "fps = inf", "fps"),
    ] {
        let text =
            format!("[service]\n{service}\n[[camera]]\nsource = \"synthetic:noise\"\n{camera}\n");
        let e = ServiceConfig::parse(&text).expect_err(&text).to_string();
        assert!(e.contains(key), "{text}: {e}");
    }
}

#[test]
fn a_feeder_that_cannot_pace_reports_it_instead_of_dying_silently() {
    use harrier_runtime::backend::SoftwareBackend;
    use harrier_runtime::pipeline::{self, Feed};
    use harrier_runtime::result::Outcome;
    use harrier_runtime::scheduler::SchedulerConfig;
    let feed = Feed {
        camera: 0,
        source: harrier_runtime::source::open("synthetic:squares:64x48:3", None).unwrap(),
        limit: None,
        fps: Some(1e-300),
    };
    let run = pipeline::start(
        pipeline::Plan::new(&SoftwareBackend::sim(), SchedulerConfig::with_cores(1)).feed(feed),
    )
    .unwrap();
    let (results, finish) = run.split();
    let out: Vec<_> = results.collect();
    let stats = finish.join();
    assert_eq!(out.len(), 1, "{out:?}");
    assert!(matches!(&out[0].outcome, Outcome::Error(e) if e.contains("fps")));
    assert_eq!(stats.errors, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_hello_is_named_as_such() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("2.sock");
    let (stop, server) = start(config(&sock, "", CAMERA)).await;
    let mut s = hello(&sock, "twice").await;
    s.write_all(&protocol::encode(&Message::Hello {
        version: protocol::VERSION,
        client: "twice".into(),
    }))
    .await
    .unwrap();
    let msg = expect_error(recv(&mut s).await, code::UNEXPECTED);
    assert!(msg.contains("second Hello"), "{msg}");
    stop.send(()).unwrap();
    server.await.unwrap();
}

#[test]
fn a_long_hostile_client_name_is_cut_and_escaped_in_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let (mut child, sock, log) = serve(dir.path(), CAMERA, "");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let name = format!("\x1b[31mred{}", "n".repeat(60_000));
    rt.block_on(async {
        let c = Client::connect_unix(&sock, &name).await.unwrap();
        c.bye().await.unwrap();
    });
    std::thread::sleep(Duration::from_millis(300));
    sigterm(&child);
    assert!(wait_exit(&mut child, Duration::from_secs(20)).is_some());
    let text = std::fs::read_to_string(&log).unwrap();
    let line = text
        .lines()
        .find(|l| l.contains("connected"))
        .expect("the connect line");
    assert!(line.len() < 300, "{} bytes", line.len());
    assert!(!line.contains('\x1b'), "control characters are escaped");
    assert!(line.contains("\\u{1b}[31mred"), "{line}");
}

#[test]
fn cli_input_errors_say_what_is_wrong() {
    // A negative k is a value, not a flag.
    let img = crate::data().join("images/scipy_ascent.png");
    let out = harrier()
        .arg("detect")
        .arg(&img)
        .args(["--k", "-0.1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("invalid k -0.1"), "{err}");
    // A device is not "no such file".
    let dir = tempfile::tempdir().unwrap();
    let out = harrier()
        .args(["run", "--input", "/dev/zero", "--no-progress", "--out"])
        .arg(dir.path().join("o.jsonl"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("not a regular file, folder or glob"), "{err}");
}

#[test]
fn dangling_symlinks_in_a_folder_are_named_in_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    std::fs::create_dir(&seq).unwrap();
    std::fs::copy(
        crate::data().join("images/scipy_ascent.png"),
        seq.join("000.png"),
    )
    .unwrap();
    std::os::unix::fs::symlink(dir.path().join("gone.png"), seq.join("001.png")).unwrap();
    let out = harrier()
        .args(["run", "--no-progress", "--input"])
        .arg(&seq)
        .arg("--out")
        .arg(dir.path().join("o.jsonl"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("1 dangling symlink") && err.contains("001.png"),
        "{err}"
    );
    let _ = std::io::stderr().flush();
}

// ---- issue 19: trust no one not told to ----

/// The TCP token the tests use.
pub const TOKEN: &str = "a-token-of-sixteen-bytes-or-more";

/// A token file in `dir`.
pub fn token_file(dir: &Path) -> PathBuf {
    let p = dir.join("token");
    std::fs::write(&p, format!("{TOKEN}\n")).unwrap();
    p
}

/// The uid and gid of `nobody`:`nogroup`, the other user of these tests.
pub const NOBODY: u32 = 65534;

/// Lets `nobody` into a test's folder (the socket's own mode and group still apply).
pub fn open_to_all(dir: &Path) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o777)).unwrap();
}

/// Another user's connections: this test binary run again as `nobody` (std's
/// `Command::uid`), its ignored `attacker` test connecting `n` times to `sock` (with a Hello
/// if `hello`; again and again, while `repeat`), each outcome a line `ATTACK ...` on stdout.
/// The connections are held until the [`Attacker`] is dropped.
pub struct Attacker {
    _child: Served,
    out: std::io::BufReader<std::process::ChildStdout>,
}

impl Attacker {
    pub fn start(sock: &Path, n: usize, hello: bool, repeat: bool) -> Attacker {
        use std::os::unix::process::CommandExt;
        let mut child = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["--ignored", "--exact", "hostile::attacker", "--nocapture"])
            .env("HARRIER_ATTACK_SOCK", sock)
            .env("HARRIER_ATTACK_N", n.to_string())
            .env("HARRIER_ATTACK_HELLO", if hello { "1" } else { "0" })
            .env("HARRIER_ATTACK_REPEAT", if repeat { "1" } else { "0" })
            .uid(NOBODY)
            .gid(NOBODY)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let out = std::io::BufReader::new(child.stdout.take().unwrap());
        Attacker {
            _child: Served(child),
            out,
        }
    }

    /// The outcomes of the first round (`welcome`, `error CODE`, `connected`,
    /// `connect-error KIND`), once it has made all its connections.
    pub fn outcomes(&mut self) -> Vec<String> {
        use std::io::BufRead;
        let mut v = Vec::new();
        let mut line = String::new();
        loop {
            line.clear();
            if self.out.read_line(&mut line).unwrap() == 0 {
                panic!("the attacker ended early: {v:?}");
            }
            match line.trim().strip_prefix("ATTACK ") {
                Some("done") => return v,
                Some(o) => v.push(o.to_string()),
                None => {}
            }
        }
    }
}

#[test]
#[ignore = "run by the other tests as another user"]
fn attacker() {
    use std::io::Read;
    let Ok(sock) = std::env::var("HARRIER_ATTACK_SOCK") else {
        return;
    };
    let n: usize = std::env::var("HARRIER_ATTACK_N").unwrap().parse().unwrap();
    let hello = std::env::var("HARRIER_ATTACK_HELLO").unwrap() == "1";
    let repeat = std::env::var("HARRIER_ATTACK_REPEAT").unwrap() == "1";
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let _ = std::io::stdin().read_to_end(&mut Vec::new());
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
        });
    }
    let mut first = true;
    let mut held = Vec::new();
    for _round in 0..10_000 {
        for _ in 0..n {
            let outcome = match std::os::unix::net::UnixStream::connect(&sock) {
                Err(e) => format!("connect-error {:?}", e.kind()),
                Ok(mut s) if hello => {
                    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
                    let _ = s.write_all(&protocol::encode(&Message::Hello {
                        version: protocol::VERSION,
                        client: "attacker".into(),
                    }));
                    let mut len = [0u8; 4];
                    let o = match std::io::Read::read_exact(&mut s, &mut len) {
                        Err(e) => format!("closed {:?}", e.kind()),
                        Ok(()) => {
                            let mut body = vec![0u8; u32::from_le_bytes(len) as usize];
                            match std::io::Read::read_exact(&mut s, &mut body)
                                .ok()
                                .and_then(|_| protocol::decode_body(&body).ok())
                            {
                                Some(Message::Welcome { .. }) => "welcome".to_string(),
                                Some(Message::Error { code, message }) => {
                                    format!("error {code} {message}")
                                }
                                other => format!("other {other:?}"),
                            }
                        }
                    };
                    held.push(s);
                    o
                }
                Ok(s) => {
                    held.push(s);
                    "connected".to_string()
                }
            };
            if first {
                println!("ATTACK {outcome}");
            }
        }
        if first {
            println!("ATTACK done");
            first = false;
        }
        if !repeat {
            break;
        }
        // Again, as soon as the server has cut the last round.
        std::thread::sleep(Duration::from_millis(200));
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            break;
        }
        held.clear();
    }
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Polls `log` for a line containing `what`, at most 20 s.
fn log_line(log: &Path, what: &str) -> String {
    for _ in 0..400 {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        if let Some(l) = text.lines().find(|l| l.contains(what)) {
            return l.to_string();
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!(
        "no line with {what:?} in the log:\n{}",
        std::fs::read_to_string(log).unwrap_or_default()
    );
}

// High 1: TCP has access control.
#[test]
fn tcp_needs_the_token_and_every_peer_is_logged() {
    let dir = tempfile::tempdir().unwrap();
    // Without a token file, TCP is not opened at all.
    let cfg = dir.path().join("bare.toml");
    std::fs::write(
        &cfg,
        format!("[service]\nsocket = \"\"\ntcp = \"127.0.0.1:0\"\n{CAMERA}"),
    )
    .unwrap();
    let out = harrier()
        .args(["serve", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("tcp_token_file"), "{err}");

    let conf = format!(
        "tcp = \"127.0.0.1:0\"\ntcp_token_file = \"{}\"\nhello_timeout_s = 1\n{CAMERA}",
        token_file(dir.path()).display()
    );
    let (child, sock, log) = serve(dir.path(), &conf, "");
    let line = log_line(&log, "listening on tcp ");
    let addr: std::net::SocketAddr = line.rsplit(' ').next().unwrap().parse().unwrap();
    client_rt().block_on(async {
        // No token: refused (at the Hello deadline) before any camera is named.
        let e = Client::connect_tcp(addr, "no-token").await.unwrap_err();
        assert!(
            matches!(&e, harrier_runtime::client::ClientError::Refused { code: c, .. } if *c == code::UNAUTHORIZED),
            "{e}"
        );
        let e = Client::connect_tcp_token(addr, "wrong", "a-token-of-sixteen-bytes-or-moRe")
            .await
            .unwrap_err();
        assert!(
            matches!(&e, harrier_runtime::client::ClientError::Refused { code: c, .. } if *c == code::UNAUTHORIZED),
            "{e}"
        );
        // A raw client that subscribes without Auth gets no frame either.
        let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
        let mut b = protocol::encode(&Message::Hello {
            version: protocol::VERSION,
            client: "raw".into(),
        });
        b.extend(protocol::encode(&Message::Subscribe { cameras: vec![] }));
        s.write_all(&b).await.unwrap();
        let m = tokio::time::timeout(Duration::from_secs(20), protocol::read_message(&mut s))
            .await
            .unwrap()
            .unwrap();
        assert!(
            matches!(m, Some(Message::Error { code: c, .. }) if c == code::UNAUTHORIZED),
            "{m:?}"
        );
        // The token: served.
        let mut c = Client::connect_tcp_token(addr, "tcp-ok", TOKEN).await.unwrap();
        assert_eq!(c.cameras.len(), 1);
        c.subscribe(&[]).await.unwrap();
        let f = tokio::time::timeout(Duration::from_secs(20), c.next()).await;
        assert!(matches!(f, Ok(Ok(Some(Message::Frame(_))))), "{f:?}");
        c.bye().await.unwrap();
        let u = Client::connect_unix(&sock, "unix-ok").await.unwrap();
        u.bye().await.unwrap();
    });
    // Each peer's identity is in the log: the uid on Unix, the address on TCP.
    let tcp = log_line(&log, "(tcp-ok, tcp 127.0.0.1:");
    assert!(tcp.contains("connected"), "{tcp}");
    let unix = log_line(&log, "(unix-ok, uid 0 gid 0 pid ");
    assert!(unix.contains("connected"), "{unix}");
    log_line(&log, "no token");
    log_line(&log, "a wrong token");
    stop_serve(child, &sock);
}

// High 2: slots.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_never_subscribes_is_closed_at_its_deadline() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("s.sock");
    let (stop, server) = start(config(&sock, "subscribe_timeout_s = 0.5", CAMERA)).await;
    let mut s = hello(&sock, "hello-only").await;
    let msg = expect_error(recv(&mut s).await, code::TIMEOUT);
    assert!(msg.contains("no Subscribe"), "{msg}");
    closed(&mut s).await;
    // One that subscribes in time is served past the deadline.
    let mut c = Client::connect_unix(&sock, "subscriber").await.unwrap();
    c.subscribe(&[]).await.unwrap();
    tokio::time::sleep(Duration::from_secs(1)).await;
    let m = tokio::time::timeout(Duration::from_secs(20), c.next()).await;
    assert!(matches!(m, Ok(Ok(Some(Message::Frame(_))))), "{m:?}");
    stop.send(()).unwrap();
    server.await.unwrap();
}

#[test]
fn one_uid_cannot_take_every_slot() {
    let dir = tempfile::tempdir().unwrap();
    open_to_all(dir.path());
    let conf = format!(
        "socket_mode = \"0666\"\nmax_clients = 8\nmax_clients_per_uid = 3\nsubscribe_timeout_s = 600\n{CAMERA}"
    );
    let (child, sock, _log) = serve(dir.path(), &conf, "");
    let mut a = Attacker::start(&sock, 6, true, false);
    let o = a.outcomes();
    assert_eq!(o.iter().filter(|x| *x == "welcome").count(), 3, "{o:?}");
    let busy: Vec<_> = o.iter().filter(|x| x.starts_with("error 7")).collect();
    assert_eq!(busy.len(), 3, "{o:?}");
    assert!(busy[0].contains("uid 65534"), "{o:?}");
    // The attacker holds its 3; another uid (the robot's) still gets in, 5 times.
    client_rt().block_on(async {
        let mut held = Vec::new();
        for i in 0..3 {
            held.push(
                Client::connect_unix(&sock, &format!("vo-{i}"))
                    .await
                    .unwrap(),
            );
        }
    });
    drop(a);
    stop_serve(child, &sock);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcp_cannot_take_the_slots_kept_for_the_unix_socket() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("r.sock");
    let cfg = config(
        &sock,
        &format!(
            "tcp = \"127.0.0.1:0\"\ntcp_token_file = \"{}\"\nmax_clients = 4\nunix_reserved_clients = 2\nmax_clients_per_address = 4",
            token_file(dir.path()).display()
        ),
        CAMERA,
    );
    let l = Listeners::bind(&cfg).await.unwrap();
    let addr = l.tcp_addr().unwrap();
    let (tx, rx) = oneshot::channel::<()>();
    let server = tokio::spawn(async move {
        service::run(cfg, l, async {
            let _ = rx.await;
        })
        .await
        .unwrap()
    });
    let mut held = Vec::new();
    for i in 0..2 {
        held.push(
            Client::connect_tcp_token(addr, &format!("t{i}"), TOKEN)
                .await
                .unwrap(),
        );
    }
    let e = Client::connect_tcp_token(addr, "t2", TOKEN)
        .await
        .unwrap_err();
    assert!(e.to_string().contains("kept for the Unix socket"), "{e}");
    for i in 0..2 {
        held.push(Client::connect_unix(&sock, &format!("u{i}")).await.unwrap());
    }
    tx.send(()).unwrap();
    server.await.unwrap();
}

// High 3: outgoing memory.
#[test]
fn outgoing_memory_is_bounded_by_the_byte_budgets() {
    let dir = tempfile::tempdir().unwrap();
    // ~98 KB frames (8192 corners of noise at threshold 0), 24 readers at ~40 KB/s: their
    // 64-frame queues would hold 24 x 64 x 98 KB = 150 MB; the budget is 8 MiB in all.
    let conf = "max_clients = 32\nmax_clients_per_uid = 32\nwrite_timeout_s = 60\n\
                client_queue_bytes = 2097152\nqueue_bytes = 8388608\n\
                [[camera]]\nsource = \"synthetic:noise:640x480:0\"\nfps = 30\n";
    let (child, sock, _log) =
        serve_with_pipeline(dir.path(), conf, "", "threshold = 0\nmax_corners = 8192\n");
    let pid = child.id().to_string();
    let before = rss(&pid);
    let peak = client_rt().block_on(async {
        let mut readers = Vec::new();
        for i in 0..24 {
            let sock = sock.clone();
            readers.push(tokio::spawn(async move {
                let mut s = hello(&sock, &format!("slow-{i}")).await;
                s.write_all(&protocol::encode(&Message::Subscribe { cameras: vec![] }))
                    .await
                    .unwrap();
                let mut b = [0u8; 4096];
                for _ in 0..100 {
                    if !matches!(s.read(&mut b).await, Ok(n) if n > 0) {
                        break;
                    }
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }));
        }
        let mut peak = 0;
        for _ in 0..80 {
            tokio::time::sleep(Duration::from_millis(100)).await;
            peak = peak.max(rss(&pid).saturating_sub(before));
        }
        for r in readers {
            r.abort();
        }
        peak
    });
    // The budget (8 MiB) and room for the rest (the frames being encoded, the buffers).
    assert!(
        peak < 8 * MB + 24 * MB,
        "the server's RSS grew by {} MiB",
        peak / MB
    );
    stop_serve(child, &sock);
}

// High 4: the socket's group; a world-writable mode is warned of; the unit.
#[test]
fn the_socket_gets_its_group_and_a_world_writable_mode_is_warned() {
    use std::os::unix::fs::MetadataExt;
    let dir = tempfile::tempdir().unwrap();
    open_to_all(dir.path());
    let (child, sock, log) = serve(
        dir.path(),
        &format!("socket_group = \"nogroup\"\nsocket_mode = \"0660\"\n{CAMERA}"),
        "",
    );
    let m = std::fs::metadata(&sock).unwrap();
    assert_eq!((m.gid(), m.mode() & 0o777), (NOBODY, 0o660));
    // A member of the group (nobody:nogroup) gets in.
    let mut a = Attacker::start(&sock, 1, true, false);
    assert_eq!(a.outcomes(), vec!["welcome".to_string()]);
    drop(a);
    stop_serve(child, &sock);
    assert!(!std::fs::read_to_string(&log)
        .unwrap()
        .contains("world-writable"));
    let dir = tempfile::tempdir().unwrap();
    let (child, sock, log) = serve(dir.path(), &format!("socket_mode = \"0666\"\n{CAMERA}"), "");
    log_line(&log, "world-writable");
    stop_serve(child, &sock);
}

#[test]
fn the_shipped_unit_runs_serve_unprivileged() {
    let unit = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../runtime/harrier.service"),
    )
    .unwrap();
    let key = |k: &str| {
        unit.lines()
            .filter_map(|l| l.strip_prefix(k))
            .map(str::to_string)
            .collect::<Vec<_>>()
    };
    assert_eq!(key("User="), vec!["harrier".to_string()]);
    // Every step that needs root says so (`+`); the service itself does not.
    assert!(key("ExecStartPre=").iter().all(|l| l.starts_with('+')));
    assert!(key("ExecStart=").iter().all(|l| !l.starts_with('+')));
    // The shipped configuration, run as an unprivileged user, serves a client.
    let dir = tempfile::tempdir().unwrap();
    open_to_all(dir.path());
    let run = dir.path().join("run");
    std::fs::create_dir(&run).unwrap();
    std::os::unix::fs::chown(&run, Some(NOBODY), Some(NOBODY)).unwrap();
    let sock = run.join("harrier.sock");
    let mut child = {
        use std::os::unix::process::CommandExt;
        Served(
            harrier()
                .args(["serve", "--config"])
                .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("../runtime/harrier.toml"))
                .arg("--socket")
                .arg(&sock)
                .uid(NOBODY)
                .gid(NOBODY)
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        )
    };
    for _ in 0..400 {
        if sock.exists() {
            break;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    let mut a = Attacker::start(&sock, 1, true, false);
    assert_eq!(a.outcomes(), vec!["welcome".to_string()]);
    drop(a);
    sigterm(&child);
    let exit = wait_exit(&mut child, Duration::from_secs(20));
    assert!(exit.is_some_and(|(st, _)| st.success()), "{exit:?}");
}

// Medium 5: every terminating signal is a graceful stop.
#[test]
fn sighup_and_sigusr1_stop_serve_gracefully() {
    for sig in [
        nix::sys::signal::Signal::SIGHUP,
        nix::sys::signal::Signal::SIGUSR1,
    ] {
        let dir = tempfile::tempdir().unwrap();
        let (mut child, sock, _log) = serve(dir.path(), CAMERA, "");
        let pid = nix::unistd::Pid::from_raw(child.id() as i32);
        let got = client_rt().block_on(async {
            let mut c = Client::connect_unix(&sock, "sig").await.unwrap();
            c.subscribe(&[]).await.unwrap();
            let f = tokio::time::timeout(Duration::from_secs(20), c.next()).await;
            assert!(matches!(f, Ok(Ok(Some(Message::Frame(_))))), "{f:?}");
            nix::sys::signal::kill(pid, sig).unwrap();
            loop {
                match tokio::time::timeout(Duration::from_secs(20), c.next()).await {
                    Ok(Ok(Some(Message::Shutdown { .. }))) => return true,
                    Ok(Ok(Some(_))) => {}
                    _ => return false,
                }
            }
        });
        assert!(got, "{sig}: a Shutdown to the client");
        let exit = wait_exit(&mut child, Duration::from_secs(20));
        assert!(exit.is_some_and(|(st, _)| st.success()), "{sig}: {exit:?}");
        assert!(!sock.exists(), "{sig}: the socket is removed");
    }
}

// Medium 6: another instance's socket is never taken over.
#[test]
fn a_live_socket_of_another_user_is_not_taken_over() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    open_to_all(dir.path());
    let sock = dir.path().join("live.sock");
    // Root's live socket, mode 0600: nobody's connect gets EACCES.
    let live = std::os::unix::net::UnixListener::bind(&sock).unwrap();
    std::fs::set_permissions(&sock, std::fs::Permissions::from_mode(0o600)).unwrap();
    let cfg = dir.path().join("harrier.toml");
    std::fs::write(
        &cfg,
        format!("[service]\nsocket = \"{}\"\n{CAMERA}", sock.display()),
    )
    .unwrap();
    let mut child = {
        use std::os::unix::process::CommandExt;
        Served(
            harrier()
                .args(["serve", "--config"])
                .arg(&cfg)
                .uid(NOBODY)
                .gid(NOBODY)
                .stderr(Stdio::piped())
                .spawn()
                .unwrap(),
        )
    };
    let exit = wait_exit(&mut child, Duration::from_secs(20));
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(exit.and_then(|(st, _)| st.code()), Some(1), "{err}");
    assert!(err.contains("refusing to replace it"), "{err}");
    // Root's server still has its socket.
    let _c = std::os::unix::net::UnixStream::connect(&sock).unwrap();
    assert!(live.accept().is_ok());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_server_on_the_same_socket_is_refused_by_its_lock() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("l.sock");
    let cfg = config(&sock, "", CAMERA);
    let first = Listeners::bind(&cfg).await.unwrap();
    // Its socket file gone (removed by hand, say): the lock still says it is served.
    std::fs::remove_file(&sock).unwrap();
    let e = Listeners::bind(&cfg).await.unwrap_err();
    assert!(
        format!("{e:?}").contains("another harrier serve holds"),
        "{e:?}"
    );
    drop(first);
    assert!(
        Listeners::bind(&cfg).await.is_ok(),
        "free once the first is gone"
    );
}

// Medium 7: client messages are capped at 64 KiB.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_message_over_64_kib_is_refused_at_its_length() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("c.sock");
    let (stop, server) = start(config(&sock, "message_timeout_s = 600", CAMERA)).await;
    let mut s = hello(&sock, "big").await;
    // Only the length prefix: refused at once, not after the message deadline.
    s.write_all(&((protocol::MAX_CLIENT_MESSAGE + 1) as u32).to_le_bytes())
        .await
        .unwrap();
    let msg = expect_error(recv(&mut s).await, code::TOO_LARGE);
    assert!(msg.contains("65536"), "{msg}");
    closed(&mut s).await;
    // A Hello of exactly 64 KiB is taken.
    let mut s = UnixStream::connect(&sock).await.unwrap();
    let name = "n".repeat(protocol::MAX_CLIENT_MESSAGE - 1 - 4 - 2 - 2);
    let b = protocol::encode(&Message::Hello {
        version: protocol::VERSION,
        client: name,
    });
    assert_eq!(b.len(), 4 + protocol::MAX_CLIENT_MESSAGE);
    s.write_all(&b).await.unwrap();
    assert!(matches!(recv(&mut s).await, Some(Message::Welcome { .. })));
    stop.send(()).unwrap();
    server.await.unwrap();
}

// Medium 8: an output that is an input.
#[test]
fn run_refuses_an_output_that_is_one_of_its_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("video.raw");
    let pixels: Vec<u8> = (0..64 * 48 * 3).map(|i| (i % 251) as u8).collect();
    std::fs::write(&raw, &pixels).unwrap();
    let link = dir.path().join("other-name.raw");
    std::fs::hard_link(&raw, &link).unwrap();
    for out in [&raw, &link] {
        let r = harrier()
            .args(["run", "--raw", "64x48", "--no-progress", "--input"])
            .arg(&raw)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{err}");
        assert!(err.contains("is also an input"), "{err}");
        assert_eq!(std::fs::read(&raw).unwrap(), pixels, "the input is intact");
    }
    // A folder's image as the output: refused too.
    let seq = dir.path().join("seq");
    std::fs::create_dir(&seq).unwrap();
    let img = seq.join("000.png");
    std::fs::copy(crate::data().join("images/scipy_ascent.png"), &img).unwrap();
    let before = std::fs::read(&img).unwrap();
    let r = harrier()
        .args(["run", "--no-progress", "--input"])
        .arg(&seq)
        .arg("--out")
        .arg(&img)
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(1));
    assert_eq!(std::fs::read(&img).unwrap(), before);
    // A good run leaves no temporary file beside its output.
    let out = dir.path().join("o.jsonl");
    let r = harrier()
        .args(["run", "--raw", "64x48", "--no-progress", "--input"])
        .arg(&raw)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(std::fs::read_to_string(&out).unwrap().lines().count(), 3);
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");
}

// Medium 9: every file read is capped and type-checked.
#[test]
fn files_that_are_not_small_regular_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let f = fifo(dir.path());
    let big = dir.path().join("big.toml");
    std::fs::write(&big, vec![b'#'; 2 << 20]).unwrap();
    let cases: Vec<Vec<std::ffi::OsString>> = vec![
        vec!["serve".into(), "--config".into(), "/dev/zero".into()],
        vec!["serve".into(), "--config".into(), f.clone().into()],
        vec!["serve".into(), "--config".into(), big.clone().into()],
        vec!["probe".into(), "--manifest".into(), "/dev/zero".into()],
        vec!["kernel".into(), f.clone().into()],
    ];
    for args in cases {
        let mut child = Served(
            std::process::Command::new("sh")
                .arg("-c")
                .arg("ulimit -v 2000000; exec \"$0\" \"$@\" 2>\"$HARRIER_ERR\"")
                .arg(env!("CARGO_BIN_EXE_harrier"))
                .args(&args)
                .env("HARRIER_ERR", dir.path().join("err"))
                .spawn()
                .unwrap(),
        );
        let exit = wait_exit(&mut child, Duration::from_secs(20));
        let err = std::fs::read_to_string(dir.path().join("err")).unwrap();
        assert_eq!(
            exit.and_then(|(st, _)| st.code()),
            Some(1),
            "{args:?}: {err}"
        );
        assert!(
            err.contains("not a regular file") || err.contains("more than"),
            "{args:?}: {err}"
        );
    }
    // The token file too.
    let e = ServiceConfig::parse(&format!(
        "[service]\ntcp = \"127.0.0.1:0\"\ntcp_token_file = \"/dev/zero\"\n{CAMERA}"
    ))
    .unwrap()
    .tcp_token()
    .unwrap_err();
    assert!(format!("{e:#}").contains("/dev/zero"), "{e}");
}

// Medium 10: thread counts are bounded.
#[test]
fn thread_counts_beyond_the_bound_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o").display().to_string();
    for args in [
        vec![
            "run",
            "--threads",
            "100000",
            "--input",
            "synthetic:squares:64x48:2",
            "--no-progress",
            "--out",
            out.as_str(),
        ],
        // the runtime-cost mode writes no file (--json is the harness's: refused here)
        vec![
            "bench",
            "--runtime-cost",
            "--cores",
            "100000",
            "--frames",
            "1",
        ],
    ] {
        let r = harrier().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("100000") && err.contains("256"),
            "{args:?}: {err}"
        );
    }
}

// Medium 10: a thread the OS refuses (here: a stack larger than the address space, through
// the standard library's RUST_MIN_STACK) is an error and exit 1, not a panic.
#[test]
fn a_refused_thread_is_an_error_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let r = harrier()
        .args([
            "run",
            "--input",
            "synthetic:squares:64x48:2",
            "--no-progress",
        ])
        .args(["--threads", "2", "--out"])
        .arg(dir.path().join("o"))
        .env("RUST_MIN_STACK", (1u64 << 50).to_string())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot start thread harrier-core0"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
}

// Medium 11: kernels the hardware cannot take.
#[test]
fn kernel_refuses_absurd_magnitudes_and_scales_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let run = |text: &str| {
        let p = dir.path().join("k.txt");
        std::fs::write(&p, text).unwrap();
        harrier()
            .args(["kernel", "--json"])
            .arg(&p)
            .output()
            .unwrap()
    };
    for big in ["1e200", "1e308", "1e-310", "1e-30"] {
        let r = run(&format!("{big} 0 0\n0 {big} 0\n0 0 {big}\n"));
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{big}: {err}");
        assert!(err.contains("largest magnitude"), "{big}: {err}");
    }
    // Large but within the range: the same factoring as at unit scale, a finite norm,
    // the scale in the shift.
    let doc = |r: std::process::Output| -> serde_json::Value {
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        serde_json::from_slice(&r.stdout).unwrap()
    };
    let unit = doc(run("1 2 1\n2 4 2\n1 2 1\n"));
    let scaled = doc(run("1e15 2e15 1e15\n2e15 4e15 2e15\n1e15 2e15 1e15\n"));
    let norm = scaled["norm"].as_f64().unwrap();
    assert!(
        norm.is_finite() && (norm / 1e15 - 6.0).abs() < 1e-9,
        "{norm}"
    );
    let r0 = &scaled["ranks"][0];
    let e0 = unit["ranks"][0]["error"].as_f64().unwrap();
    assert!(r0["error"].as_f64().unwrap() <= e0 + 1e-3, "{r0}");
    assert!(r0["shift"].as_i64().unwrap() < unit["ranks"][0]["shift"].as_i64().unwrap() - 40);
}

// Low 12: a message budget; a half-closed client keeps its session.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flooding_client_is_cut_and_a_paced_one_is_not() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("f.sock");
    let (stop, server) = start(config(&sock, "client_messages_per_s = 5", CAMERA)).await;
    // 3000 Subscribes naming an unknown camera at once: each would cost an Error reply.
    let (mut s, mut w) = hello(&sock, "flood").await.into_split();
    let one = protocol::encode(&Message::Subscribe { cameras: vec![99] });
    let all: Vec<u8> = one.iter().copied().cycle().take(one.len() * 3000).collect();
    let flood = tokio::spawn(async move {
        let _ = w.write_all(&all).await;
        w
    });
    let mut errors = 0;
    loop {
        match recv(&mut s).await {
            Some(Message::Error { code: c, message }) if c == code::TOO_FAST => {
                assert!(message.contains("more than 5 messages"), "{message}");
                break;
            }
            Some(Message::Error { code: c, .. }) if c == code::UNKNOWN_CAMERA => errors += 1,
            Some(_) => {}
            None => panic!("closed without TOO_FAST"),
        }
    }
    // The burst (2 s of the rate), not the 3000.
    assert!(errors <= 10, "{errors} replies");
    let mut sink = Vec::new();
    let r = tokio::time::timeout(Duration::from_secs(20), s.read_to_end(&mut sink)).await;
    assert!(r.is_ok(), "the server closes the connection");
    let _ = flood.await;
    // 16 messages at 4 a second (under the rate, more than its burst): served.
    let mut c = Client::connect_unix(&sock, "paced").await.unwrap();
    for _ in 0..16 {
        c.request_stats().await.unwrap();
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    c.subscribe(&[]).await.unwrap();
    loop {
        match tokio::time::timeout(Duration::from_secs(20), c.next()).await {
            Ok(Ok(Some(Message::Frame(_)))) => break,
            Ok(Ok(Some(Message::Stats(_)))) => {}
            other => panic!("{other:?}"),
        }
    }
    stop.send(()).unwrap();
    server.await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_half_closed_client_keeps_receiving_frames() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("h.sock");
    let (stop, server) = start(config(&sock, "", CAMERA)).await;
    let mut s = hello(&sock, "socat-u").await;
    s.write_all(&protocol::encode(&Message::Subscribe { cameras: vec![] }))
        .await
        .unwrap();
    s.shutdown().await.unwrap(); // SHUT_WR, as `socat -u` does
    let mut frames = 0;
    while frames < 20 {
        match recv(&mut s).await {
            Some(Message::Frame(_)) => frames += 1,
            Some(_) => {}
            None => panic!("closed after {frames} frames"),
        }
    }
    stop.send(()).unwrap();
    // The stop still reaches it: a Shutdown, then the end.
    loop {
        match recv(&mut s).await {
            Some(Message::Shutdown { .. }) => break,
            Some(_) => {}
            None => panic!("no Shutdown"),
        }
    }
    server.await.unwrap();
}
