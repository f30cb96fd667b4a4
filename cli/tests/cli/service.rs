//! The feature service end to end on loopback: Rust and Python clients, TCP, slow and
//! malformed clients, shutdown mid-stream (in-process and by SIGTERM to the binary).

use std::path::Path;
use std::time::Duration;

use harrier_runtime::client::Client;
use harrier_runtime::config::ServiceConfig;
use harrier_runtime::protocol::{self, code, Message, WireOutcome};
use harrier_runtime::service::{self, Listeners, ServiceReport};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

fn config(socket: &Path, extra: &str, cameras: &str) -> ServiceConfig {
    let text = format!(
        "[service]\nsocket = \"{}\"\n{extra}\n[pipeline]\nbackend = \"sim\"\ncores = 2\n{cameras}",
        socket.display()
    );
    ServiceConfig::parse(&text).unwrap()
}

const TWO_CAMERAS: &str = r#"
[[camera]]
id = 0
source = "synthetic:squares:96x64:0"
fps = 100
[[camera]]
id = 1
source = "synthetic:checker:96x64:0"
fps = 100
"#;

async fn start(cfg: ServiceConfig) -> (oneshot::Sender<()>, JoinHandle<ServiceReport>, Listeners2) {
    let l = Listeners::bind(&cfg).await.unwrap();
    let tcp = l.tcp_addr();
    let (tx, rx) = oneshot::channel::<()>();
    let h = tokio::spawn(async move {
        service::run(cfg, l, async {
            let _ = rx.await;
        })
        .await
        .unwrap()
    });
    (tx, h, Listeners2 { tcp })
}

struct Listeners2 {
    tcp: Option<std::net::SocketAddr>,
}

/// A future's output within 20 s (no test waits forever).
async fn within<T>(f: impl std::future::Future<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(20), f)
        .await
        .expect("in time")
}

async fn next_frame(c: &mut Client) -> protocol::FrameMsg {
    loop {
        match tokio::time::timeout(Duration::from_secs(20), c.next())
            .await
            .expect("a frame in time")
            .unwrap()
        {
            Some(Message::Frame(f)) => return f,
            Some(Message::Lagged { .. }) | Some(Message::Stats(_)) => {}
            other => panic!("unexpected {other:?}"),
        }
    }
}

/// The next frame that has corners. A live service under load drops frames it cannot
/// keep up with (drop-oldest) and says so in a `dropped` frame: those are skipped, but
/// only those, and not forever.
async fn next_corners(c: &mut Client) -> protocol::FrameMsg {
    for _ in 0..1000 {
        let f = next_frame(c).await;
        match f.outcome {
            WireOutcome::Corners => return f,
            WireOutcome::Dropped => assert!(
                ["queue-full", "slow-consumer"].contains(&f.note.as_str()),
                "dropped for {:?}",
                f.note
            ),
            WireOutcome::Error => panic!("an error frame: {}", f.note),
        }
    }
    panic!("1000 frames in a row dropped")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rust_and_python_clients_then_shutdown_mid_stream() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("h.sock");
    // `block`: the cameras wait for the cores rather than drop frames, so that every frame
    // the clients read has corners however loaded the machine is.
    let cameras = format!("policy = \"block\"\n{TWO_CAMERAS}");
    let (stop, server, _) = start(config(&sock, "", &cameras)).await;
    use std::os::unix::fs::PermissionsExt;
    assert_eq!(
        std::fs::metadata(&sock).unwrap().permissions().mode() & 0o777,
        0o660
    );

    let mut c = Client::connect_unix(&sock, "rust-test").await.unwrap();
    assert_eq!(c.cameras.len(), 2);
    assert_eq!((c.cameras[0].width, c.cameras[0].height), (96, 64));
    c.subscribe(&[1]).await.unwrap();
    let mut last = None;
    for _ in 0..5 {
        let f = next_corners(&mut c).await;
        assert_eq!(f.camera, 1);
        assert!(!f.corners.is_empty());
        assert_eq!((f.width, f.height), (96, 64));
        if let Some(l) = last {
            assert!(f.seq > l, "in order");
        }
        last = Some(f.seq);
    }

    // The Python client (standard library only) reads the same service.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../runtime/examples/python_client.py");
    let out = tokio::process::Command::new("python3")
        .arg(&script)
        .arg("--socket")
        .arg(&sock)
        .args(["--frames", "6", "--quiet"])
        .output()
        .await
        .expect("python3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().unwrap()).unwrap();
    let s = &summary["summary"];
    assert_eq!(s["frames"], 6);
    assert_eq!(s["in_order"], true);
    assert_eq!(s["dropped"], 0);
    assert!(s["corners"].as_u64().unwrap() > 0);
    assert!(s["server"].as_str().unwrap().starts_with("harrier"));
    assert!(s["stats"]["submitted"].as_u64().unwrap() >= 6);

    // Shutdown mid-stream: the frames in flight come, then Shutdown, then the end.
    stop.send(()).unwrap();
    let mut got_shutdown = false;
    while let Some(m) = tokio::time::timeout(Duration::from_secs(20), c.next())
        .await
        .unwrap()
        .unwrap()
    {
        match m {
            Message::Frame(f) => {
                assert!(f.seq > last.unwrap());
                last = Some(f.seq);
            }
            Message::Shutdown { .. } => got_shutdown = true,
            Message::Lagged { .. } => {}
            other => panic!("{other:?}"),
        }
    }
    assert!(got_shutdown);
    let report = server.await.unwrap();
    let st = &report.stats;
    assert_eq!(
        st.accounted(),
        st.submitted,
        "every frame accounted for: {st:?}"
    );
    assert!(report.clients >= 2);
    assert!(!sock.exists(), "the socket is removed");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_configured_grid_reaches_the_clients() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("g.sock");
    let cameras = "[[camera]]\nsource = \"synthetic:checker:96x64:0\"\nfps = 100\n";
    let cfg = config(
        &sock,
        "",
        &format!("cells = \"3x2\"\nper_cell = 2\n{cameras}"),
    );
    let grid = harrier_sim::Grid::parse("3x2", 2).unwrap();
    let (stop, server, _) = start(cfg).await;
    let mut c = Client::connect_unix(&sock, "grid").await.unwrap();
    c.subscribe(&[]).await.unwrap();
    for _ in 0..3 {
        let f = next_corners(&mut c).await;
        assert!(
            !f.corners.is_empty() && f.corners.len() <= 12,
            "{}",
            f.corners.len()
        );
        let mut per = [0; 6];
        for &(x, y, _) in &f.corners {
            // a checkerboard's corners sit between pixels: the record's pixel is the one
            // the cell counts; skip the points half a pixel from a cell edge (96x64: 32x32)
            let edge = |v: f32| ((v + 0.5) / 32.0).fract() == 0.0;
            if !(edge(x) || edge(y)) {
                per[grid.cell_of(96, 64, x.round() as u32, y.round() as u32)] += 1;
            }
        }
        assert!(per.iter().all(|&n| n <= 2), "{per:?}");
    }
    stop.send(()).unwrap();
    server.await.unwrap();
    // The grid's limits are a config error when read.
    let bad = format!("[pipeline]\nper_cell = 2\n{cameras}");
    let e = ServiceConfig::parse(&bad).unwrap_err().to_string();
    assert!(e.contains("needs cells"), "{e}");
    let bad = format!("[pipeline]\ncells = \"4x40\"\n{cameras}");
    let e = ServiceConfig::parse(&bad).unwrap_err().to_string();
    assert!(e.contains("pipeline.cells"), "{e}");
    // So is the locator (the sim backend only so far).
    let fo = ServiceConfig::parse(&format!("[pipeline]\nlocator = \"forstner\"\n{cameras}"));
    assert_eq!(
        fo.unwrap().check().unwrap().settings.locator,
        harrier_sim::Locator::Forstner
    );
    let bad = format!("[pipeline]\nlocator = \"subpix\"\n{cameras}");
    let e = ServiceConfig::parse(&bad).unwrap_err().to_string();
    assert!(
        e.contains("pipeline.locator") && e.contains("expected fit or forstner"),
        "{e}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcp_on_loopback() {
    let dir = tempfile::tempdir().unwrap();
    let token = dir.path().join("token");
    std::fs::write(&token, "a-token-of-sixteen-bytes-or-more\n").unwrap();
    let cfg = ServiceConfig::parse(&format!(
        "[service]\nsocket = \"\"\ntcp = \"127.0.0.1:0\"\ntcp_token_file = \"{}\"\n[pipeline]\ncores = 1\n[[camera]]\nsource = \"synthetic:squares:64x48:0\"\nfps = 200\n",
        token.display()
    ))
    .unwrap();
    let (stop, server, l) = start(cfg).await;
    let mut c = Client::connect_tcp_token(
        l.tcp.unwrap(),
        "tcp-test",
        "a-token-of-sixteen-bytes-or-more",
    )
    .await
    .unwrap();
    c.subscribe(&[]).await.unwrap();
    for _ in 0..3 {
        assert!(!next_corners(&mut c).await.corners.is_empty());
    }
    // The frame ring is for the Unix socket: a file descriptor does not cross TCP.
    let m = no_ring(&mut c, 0).await;
    assert!(m.contains("Unix socket"), "{m}");
    assert!(!next_corners(&mut c).await.corners.is_empty(), "it goes on");
    stop.send(()).unwrap();
    server.await.unwrap();
    // A non-loopback address is refused.
    assert!(ServiceConfig::parse(
        "[service]\ntcp = \"0.0.0.0:7878\"\n[[camera]]\nsource = \"synthetic:noise\"\n"
    )
    .is_err());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_client_loses_its_own_frames_and_is_told_while_the_others_get_all() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("s.sock");
    // Big messages (a checkerboard has hundreds of corners) so that the slow client's
    // socket buffer fills quickly.
    let cams = "[[camera]]\nsource = \"synthetic:checker:320x240:0\"\nfps = 150\n";
    let (stop, server, _) = start(config(
        &sock,
        "client_queue = 32\nshutdown_grace_s = 0.3",
        cams,
    ))
    .await;
    let mut fast = Client::connect_unix(&sock, "fast").await.unwrap();
    fast.subscribe(&[]).await.unwrap();
    let mut slow = Client::connect_unix(&sock, "slow").await.unwrap();
    slow.subscribe(&[]).await.unwrap();
    let first = next_corners(&mut fast).await;
    assert!(first.corners.len() > 200, "{}", first.corners.len());
    // The fast client reads 150 frames (1 s) while the slow one reads nothing.
    // (On a loaded machine the fast client may lose frames to its own queue in a burst;
    // no wall-clock bound on that: the counters below say it lost fewer than the slow one.)
    let mut prev = first.seq;
    let mut fast_lost = 0;
    for _ in 0..150 {
        let f = next_frame(&mut fast).await;
        assert!(f.seq > prev, "in order");
        fast_lost += f.seq - prev - 1;
        prev = f.seq;
    }
    // Now the slow client reads: somewhere it is told that it lost frames.
    let mut told = 0;
    for _ in 0..400 {
        match tokio::time::timeout(Duration::from_secs(20), slow.next())
            .await
            .unwrap()
            .unwrap()
        {
            Some(Message::Lagged { total, .. }) => {
                told = total;
                break;
            }
            Some(Message::Frame(_)) => {}
            other => panic!("{other:?}"),
        }
    }
    assert!(told > 0, "the slow client is told it lost frames");
    // Its whole loss (the first Lagged may have been written early, on a loaded machine)
    // is in its stats: far more than the fast client's, since it can hold no more than
    // its queue and its socket's buffer of the frames the fast one read.
    slow.request_stats().await.unwrap();
    let slow_lost = loop {
        match tokio::time::timeout(Duration::from_secs(20), slow.next())
            .await
            .unwrap()
            .unwrap()
        {
            Some(Message::Stats(s)) => break s.client_dropped,
            Some(_) => {}
            None => panic!("closed"),
        }
    };
    assert!(slow_lost >= told);
    assert!(
        slow_lost > fast_lost,
        "slow lost {slow_lost}, fast {fast_lost}"
    );
    stop.send(()).unwrap();
    server.await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_malformed_client_gets_an_error_and_is_disconnected_alone() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("m.sock");
    let (stop, server, _) = start(config(&sock, "", TWO_CAMERAS)).await;
    let mut good = Client::connect_unix(&sock, "good").await.unwrap();
    good.subscribe(&[0]).await.unwrap();
    next_frame(&mut good).await;

    async fn expect_error_then_eof(s: &mut tokio::net::UnixStream, want: u16) {
        let m = tokio::time::timeout(Duration::from_secs(10), protocol::read_message(s))
            .await
            .unwrap()
            .unwrap();
        match m {
            Some(Message::Error { code, .. }) => assert_eq!(code, want),
            other => panic!("{other:?}"),
        }
        let mut rest = Vec::new();
        tokio::time::timeout(Duration::from_secs(10), s.read_to_end(&mut rest))
            .await
            .unwrap()
            .unwrap();
        assert!(rest.is_empty(), "then the connection closes");
    }
    let hello = protocol::encode(&Message::Hello {
        version: protocol::VERSION,
        client: "bad".into(),
    });
    // An unknown message type after hello.
    let mut s = tokio::net::UnixStream::connect(&sock).await.unwrap();
    s.write_all(&hello).await.unwrap();
    assert!(matches!(
        within(protocol::read_message(&mut s)).await.unwrap(),
        Some(Message::Welcome { .. })
    ));
    s.write_all(&[3, 0, 0, 0, 0x7f, 1, 2]).await.unwrap();
    expect_error_then_eof(&mut s, code::MALFORMED).await;
    // A length beyond the limit.
    let mut s = tokio::net::UnixStream::connect(&sock).await.unwrap();
    s.write_all(&u32::MAX.to_le_bytes()).await.unwrap();
    expect_error_then_eof(&mut s, code::TOO_LARGE).await;
    // Subscribe before hello.
    let mut s = tokio::net::UnixStream::connect(&sock).await.unwrap();
    s.write_all(&protocol::encode(&Message::Subscribe { cameras: vec![] }))
        .await
        .unwrap();
    expect_error_then_eof(&mut s, code::UNEXPECTED).await;
    // Another protocol version.
    let mut s = tokio::net::UnixStream::connect(&sock).await.unwrap();
    s.write_all(&protocol::encode(&Message::Hello {
        version: 99,
        client: "future".into(),
    }))
    .await
    .unwrap();
    expect_error_then_eof(&mut s, code::VERSION).await;
    // An unknown camera is an error but not fatal.
    let mut c = Client::connect_unix(&sock, "typo").await.unwrap();
    c.subscribe(&[7]).await.unwrap();
    match within(c.next()).await.unwrap() {
        Some(Message::Error {
            code: code::UNKNOWN_CAMERA,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    c.request_stats().await.unwrap();
    assert!(matches!(
        within(c.next()).await.unwrap(),
        Some(Message::Stats(_))
    ));

    // The good client never noticed.
    let a = next_frame(&mut good).await;
    let b = next_frame(&mut good).await;
    assert!(b.seq > a.seq && a.camera == 0);
    stop.send(()).unwrap();
    server.await.unwrap();
}

#[test]
fn harrier_serve_stops_cleanly_on_sigterm() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("t.sock");
    let conf = dir.path().join("harrier.toml");
    std::fs::write(
        &conf,
        format!(
            "[service]\nsocket = \"{}\"\n[pipeline]\ncores = 2\n{TWO_CAMERAS}",
            sock.display()
        ),
    )
    .unwrap();
    // Killed if the test fails: no server outlives it.
    let mut child = crate::hostile::Served(
        crate::harrier()
            .args(["serve", "--config"])
            .arg(&conf)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let pid = child.id();
    // A generous start: a loaded machine may take seconds.
    for _ in 0..1200 {
        if sock.exists() {
            break;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    assert!(sock.exists(), "harrier serve started");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut c = Client::connect_unix(&sock, "sigterm").await.unwrap();
        c.subscribe(&[]).await.unwrap();
        for _ in 0..3 {
            next_frame(&mut c).await;
        }
        nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(pid as i32),
            nix::sys::signal::Signal::SIGTERM,
        )
        .unwrap();
        let mut shutdown = false;
        while let Some(m) = tokio::time::timeout(Duration::from_secs(20), c.next())
            .await
            .unwrap()
            .unwrap()
        {
            if let Message::Shutdown { .. } = m {
                shutdown = true;
            }
        }
        assert!(shutdown, "clients are told");
    });
    let mut err = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(child.wait().unwrap().success(), "{err}");
    assert!(err.contains("SIGTERM") && err.contains("stopped"), "{err}");
    assert!(!sock.exists());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_on_the_fpga_backend_over_the_device_model() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("f.sock");
    let cfg = ServiceConfig::parse(&format!(
        "[service]\nsocket = \"{}\"\n[pipeline]\nbackend = \"fpga\"\ndevice_model = true\nassignment = \"per-camera\"\n{TWO_CAMERAS}",
        sock.display()
    ))
    .unwrap();
    let (stop, server, _) = start(cfg).await;
    let mut c = Client::connect_unix(&sock, "fpga").await.unwrap();
    c.subscribe(&[]).await.unwrap();
    let mut seen = std::collections::HashSet::new();
    for _ in 0..10 {
        let f = next_corners(&mut c).await;
        assert_eq!(f.core as u32, f.camera, "per-camera assignment");
        seen.insert(f.camera);
    }
    assert_eq!(seen.len(), 2);
    c.request_stats().await.unwrap();
    loop {
        if let Some(Message::Stats(s)) = within(c.next()).await.unwrap() {
            assert_eq!(s.cores.len(), 5);
            break;
        }
    }
    stop.send(()).unwrap();
    let r = server.await.unwrap();
    assert_eq!(r.stats.accounted(), r.stats.submitted);
}

/// The next message that is not Lagged or Stats.
async fn next_message(c: &mut Client) -> Message {
    loop {
        match within(c.next()).await.unwrap() {
            Some(Message::Lagged { .. }) | Some(Message::Stats(_)) => {}
            Some(m) => return m,
            None => panic!("the server closed"),
        }
    }
}

/// One camera `id` of 96x64 squares at 100 frames/s under `block`: every frame runs, so
/// frame `seq` is the pattern's frame `seq`.
fn blocked_squares(id: u32) -> String {
    format!("policy = \"block\"\n[[camera]]\nid = {id}\nsource = \"synthetic:squares:96x64:0\"\nfps = 100\n")
}

/// Asks for `camera`'s ring and expects Error NO_RING: its message.
async fn no_ring(c: &mut Client, camera: u32) -> String {
    match within(c.open_ring(camera)).await {
        Err(harrier_runtime::client::ClientError::Refused { code: k, message }) => {
            assert_eq!(k, code::NO_RING, "{message}");
            message
        }
        other => panic!("{other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn patches_are_the_pixels_around_each_corner_of_the_frame_before() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("h.sock");
    let cameras = &blocked_squares(0);
    let (stop, server, _) = start(config(&sock, "max_patch = 9", cameras)).await;
    let mut c = Client::connect_unix(&sock, "patches").await.unwrap();
    c.subscribe(&[]).await.unwrap();
    // An even size and one above max_patch are refused; the connection goes on.
    for bad in [4u8, 11] {
        c.request_patches(bad).await.unwrap();
        loop {
            match next_message(&mut c).await {
                Message::Error { code: k, message } => {
                    assert_eq!(k, code::BAD_PATCH);
                    assert!(message.contains(&format!("patch size {bad}")), "{message}");
                    break;
                }
                Message::Frame(_) => {}
                other => panic!("unexpected {other:?}"),
            }
        }
    }
    c.request_patches(7).await.unwrap();
    let mut checked = 0;
    let mut next_frame = None;
    while checked < 4 {
        let f = match next_frame.take() {
            Some(f) => f,
            None => match next_message(&mut c).await {
                Message::Frame(f) => f,
                other => panic!("a frame first: {other:?}"),
            },
        };
        if f.corners.is_empty() {
            continue;
        }
        // Frames already queued before the request have no patches; after it, each frame
        // with corners is followed by its patches. A frame that comes instead of patches
        // is the next one to check (it may have patches of its own).
        let p = match next_message(&mut c).await {
            Message::Patches(p) => p,
            Message::Frame(g) if checked == 0 => {
                next_frame = Some(g);
                continue;
            }
            other => panic!("patches after frame {}: {other:?}", f.seq),
        };
        assert_eq!((p.camera, p.seq, p.size), (f.camera, f.seq, 7));
        assert_eq!(p.count(), f.corners.len());
        let px = harrier_runtime::source::pattern_frame(
            harrier_runtime::source::Pattern::Squares,
            96,
            64,
            f.seq,
        )
        .pixels;
        for (i, &(x, y, _)) in f.corners.iter().enumerate() {
            let (cx, cy) = (x.round() as i64, y.round() as i64);
            let want: Vec<u8> = (cy - 3..=cy + 3)
                .flat_map(|yy| (cx - 3..=cx + 3).map(move |xx| (xx, yy)))
                .map(|(xx, yy)| px[(yy.clamp(0, 63) * 96 + xx.clamp(0, 95)) as usize])
                .collect();
            assert_eq!(
                p.patch(i).unwrap(),
                &want[..],
                "frame {} corner {i} at ({x}, {y})",
                f.seq
            );
        }
        checked += 1;
    }
    // 0 stops them: within a few frames, frames with corners come without.
    c.request_patches(0).await.unwrap();
    let mut bare = 0;
    for _ in 0..200 {
        match next_message(&mut c).await {
            Message::Frame(f) if !f.corners.is_empty() => bare += 1,
            Message::Frame(_) => {}
            Message::Patches(_) => bare = 0,
            other => panic!("unexpected {other:?}"),
        }
        if bare == 3 {
            break;
        }
    }
    assert_eq!(bare, 3, "patches did not stop");
    drop(c);
    let _ = stop.send(());
    within(server).await.unwrap();

    // A server with max_patch = 0 offers none, and says so.
    let sock = dir.path().join("h0.sock");
    let (stop, server, _) = start(config(&sock, "max_patch = 0", cameras)).await;
    let mut c = Client::connect_unix(&sock, "patches").await.unwrap();
    c.subscribe(&[]).await.unwrap();
    c.request_patches(7).await.unwrap();
    loop {
        match next_message(&mut c).await {
            Message::Error { code: k, message } => {
                assert_eq!(k, code::BAD_PATCH);
                assert!(message.contains("offers no patches"), "{message}");
                break;
            }
            Message::Frame(_) => {}
            other => panic!("unexpected {other:?}"),
        }
    }
    drop(c);
    let _ = stop.send(());
    within(server).await.unwrap();
}

/// The frame ring: a local client gets each camera's memfd over the Unix socket and reads
/// the pixels of the frames whose corners it receives, by sequence number; a frame the
/// ring no longer holds reads as lost. A server without rings, and an unknown camera, say
/// so (NO_RING), and the connection goes on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_frame_ring_gives_a_local_client_the_pixels_of_each_frame() {
    use harrier_runtime::source::{pattern_frame, Pattern};
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("h.sock");
    let cameras = &blocked_squares(3);
    let (stop, server, _) = start(config(&sock, "ring_slots = 4", cameras)).await;
    let mut c = Client::connect_unix(&sock, "ring").await.unwrap();
    let m = no_ring(&mut c, 9).await;
    assert!(m.contains("no such camera: 9"), "{m}");
    let ring = within(c.open_ring(3)).await.unwrap();
    let shape = ring.shape();
    assert_eq!(
        (shape.camera, shape.slots, shape.frame_bytes),
        (3, 4, 2048 * 2048)
    );
    c.subscribe(&[]).await.unwrap();
    let (mut read, mut lost, mut first) = (0, 0, None);
    while read < 8 {
        let f = next_corners(&mut c).await;
        first.get_or_insert(f.seq);
        match ring.read(f.seq).unwrap() {
            Some(r) => {
                assert_eq!((r.seq, r.width, r.height), (f.seq, 96, 64));
                assert_eq!((r.capture_ns, r.clock), (f.capture_ns, f.clock));
                assert_eq!(
                    r.pixels,
                    pattern_frame(Pattern::Squares, 96, 64, f.seq).pixels
                );
                read += 1;
            }
            // Four slots: a reader more than four frames behind the server loses frames.
            None => lost += 1,
        }
        assert!(lost < 100, "{lost} frames lost, {read} read");
    }
    // The first frame read is long overwritten: lost, not another frame's pixels.
    assert!(ring.read(first.unwrap()).unwrap().is_none());
    drop(c);
    let _ = stop.send(());
    within(server).await.unwrap();

    let sock = dir.path().join("h0.sock");
    let (stop, server, _) = start(config(&sock, "ring_slots = 0", cameras)).await;
    let mut c = Client::connect_unix(&sock, "ring").await.unwrap();
    let m = no_ring(&mut c, 3).await;
    assert!(m.contains("keeps no frame ring"), "{m}");
    c.subscribe(&[]).await.unwrap();
    assert!(!next_corners(&mut c).await.corners.is_empty(), "it goes on");
    drop(c);
    let _ = stop.send(());
    within(server).await.unwrap();
}
