//! The soak test: `harrier serve` with hostile clients (idle, slow-loris, never-reading,
//! flooding, garbage; another uid holding every slot it can; TCP clients without the
//! token) beside well-behaved subscribers, for a fixed number of frames.
//! Every well-behaved client gets every frame or an explicit drop (a `dropped` frame, or
//! its own `client_dropped` count); the server's RSS stays under [`RSS_BOUND`] and under
//! the documented worst case (docs/protocol.md, Limits: incoming `max_clients` x 64 KiB,
//! outgoing `queue_bytes`) above its RSS at the start; SIGTERM ends it within its grace and
//! removes the socket. Loopback only; every loop is bounded.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use harrier_runtime::client::Client;
use harrier_runtime::protocol::{self, Message};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::UnixStream;

use crate::hostile::try_rss;

/// Frames the camera gives (100 fps: 4 s).
const FRAMES: u64 = 400;
/// Well-behaved subscribers.
const GOOD: usize = 3;
/// The server's resident memory, at most: it peaks at ~8 MiB here; before issue 10's fixes
/// the same load took it to ~100 MiB in 4 s (the unbounded control queue of the
/// never-reading clients).
const RSS_BOUND: u64 = 48 << 20;
/// `service.shutdown_grace_s`.
const GRACE_S: u64 = 2;
/// `service.max_clients`.
const MAX_CLIENTS: u64 = 96;
/// `service.queue_bytes`: the frames queued for all clients, at most.
const QUEUE_BYTES: u64 = 8 << 20;
/// Room above the two budgets for what is not a client's (threads' stacks touched, the
/// frames being encoded, the allocator's slack).
const SLACK: u64 = 16 << 20;

/// What one well-behaved client saw.
#[derive(Debug)]
struct Seen {
    first: u64,
    frames: u64,
    dropped_records: u64,
    client_dropped: u64,
}

async fn good(sock: PathBuf, i: usize) -> Seen {
    let mut c = Client::connect_unix(&sock, &format!("good-{i}"))
        .await
        .unwrap();
    c.subscribe(&[]).await.unwrap();
    let mut first = None;
    let mut last = None;
    let mut frames = 0;
    let mut dropped_records = 0;
    let t = Instant::now();
    loop {
        assert!(
            t.elapsed() < Duration::from_secs(90),
            "good client {i} stuck"
        );
        match tokio::time::timeout(Duration::from_secs(1), c.next()).await {
            Ok(m) => match m.unwrap() {
                Some(Message::Frame(f)) => {
                    assert!(last.is_none_or(|l| f.seq > l), "in order");
                    first.get_or_insert(f.seq);
                    last = Some(f.seq);
                    frames += 1;
                    if f.outcome != protocol::WireOutcome::Corners {
                        dropped_records += 1;
                    }
                }
                Some(Message::Lagged { .. }) => {}
                Some(Message::Stats(s)) => {
                    // Done when the camera has given every frame and each is accounted.
                    let all = s.completed + s.dropped_queue + s.dropped_consumer + s.errors;
                    if s.submitted == FRAMES && all == FRAMES {
                        let first = first.expect("frames came");
                        assert_eq!(
                            frames + s.client_dropped,
                            FRAMES - first,
                            "client {i}: every frame from its first on came or was counted"
                        );
                        return Seen {
                            first,
                            frames,
                            dropped_records,
                            client_dropped: s.client_dropped,
                        };
                    }
                }
                Some(other) => panic!("good client {i}: {other:?}"),
                None => panic!("good client {i}: the server closed on it"),
            },
            // Quiet for a second: ask whether the camera is done.
            Err(_) => c.request_stats().await.unwrap(),
        }
    }
}

/// Runs `f` for each new connection until `done`; counts the connections made.
async fn hostile<F, Fut>(sock: PathBuf, done: Arc<AtomicBool>, made: Arc<AtomicU64>, f: F)
where
    F: Fn(UnixStream, Arc<AtomicBool>, u64) -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    let mut n = 0u64;
    while !done.load(Ordering::Relaxed) && n < 10_000 {
        let Ok(s) = UnixStream::connect(&sock).await else {
            tokio::time::sleep(Duration::from_millis(50)).await;
            continue;
        };
        made.fetch_add(1, Ordering::Relaxed);
        // Each connection gets at most 10 s (the server should cut it much sooner).
        let _ = tokio::time::timeout(Duration::from_secs(10), f(s, done.clone(), n)).await;
        n += 1;
    }
}

async fn until(done: &AtomicBool) {
    while !done.load(Ordering::Relaxed) {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

fn hello_bytes(name: &str) -> Vec<u8> {
    protocol::encode(&Message::Hello {
        version: protocol::VERSION,
        client: name.into(),
    })
}

/// Reads and discards until the server closes (or `done`).
async fn drain(s: &mut UnixStream, done: &AtomicBool) {
    let mut b = vec![0u8; 64 * 1024];
    tokio::select! {
        _ = async { while matches!(s.read(&mut b).await, Ok(n) if n > 0) {} } => {}
        _ = until(done) => {}
    }
}

#[test]
fn soak_hostile_clients_beside_good_subscribers() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("soak.sock");
    let conf = dir.path().join("harrier.toml");
    std::fs::write(
        &conf,
        format!(
            "[service]\nsocket = \"{}\"\nmax_clients = {MAX_CLIENTS}\nhello_timeout_s = 1\nmessage_timeout_s = 1\n\
             write_timeout_s = 1\nsubscribe_timeout_s = 1\nshutdown_grace_s = {GRACE_S}\n\
             max_clients_per_uid = 40\nsocket_group = \"nogroup\"\n\
             tcp = \"127.0.0.1:0\"\ntcp_token_file = \"{}\"\n\
             client_queue_bytes = 1048576\nqueue_bytes = {QUEUE_BYTES}\n[pipeline]\ncores = 1\n\
             [[camera]]\nsource = \"synthetic:squares:64x48:{FRAMES}\"\nfps = 100\n",
            sock.display(),
            crate::hostile::token_file(dir.path()).display()
        ),
    )
    .unwrap();
    crate::hostile::open_to_all(dir.path());
    let log = dir.path().join("stderr.log");
    let mut child = crate::hostile::Served(
        crate::harrier()
            .args(["serve", "--config"])
            .arg(&conf)
            .stdout(std::process::Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap(),
    );
    let pid = child.id().to_string();
    wait_for(&sock);
    let start_rss = try_rss(&pid).expect("the server runs");
    let tcp = tcp_addr(&log);
    // Another uid: 60 connections that say Hello and never subscribe, again and again
    // (its 40 slots are cut at the Subscribe deadline, the rest refused).
    let mut attacker = crate::hostile::Attacker::start(&sock, 60, true, true);
    let first = attacker.outcomes();
    let welcomed = first.iter().filter(|o| *o == "welcome").count();
    assert!(welcomed <= 40, "{first:?}");

    // The server's memory, sampled until the end.
    let peak = Arc::new(AtomicU64::new(0));
    let sampling = Arc::new(AtomicBool::new(true));
    let sampler = {
        let (peak, sampling, pid) = (peak.clone(), sampling.clone(), pid.clone());
        std::thread::spawn(move || {
            while sampling.load(Ordering::Relaxed) {
                // The server may have exited (a zombie has no VmRSS): skip, not panic.
                if let Some(r) = try_rss(&pid) {
                    peak.fetch_max(r, Ordering::Relaxed);
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        })
    };

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let done = Arc::new(AtomicBool::new(false));
    let made = Arc::new(AtomicU64::new(0));
    let seen = rt.block_on(async {
        let mut hostiles = Vec::new();
        let spawn = |kind: usize, k: usize| {
            let (sock, done, made) = (sock.clone(), done.clone(), made.clone());
            tokio::spawn(async move {
                match kind {
                    // Idle: connect and say nothing.
                    0 => {
                        hostile(sock, done, made, |mut s, done, _| async move {
                            drain(&mut s, &done).await
                        })
                        .await
                    }
                    // Slow-loris: a Hello one byte every 300 ms.
                    1 => {
                        hostile(sock, done, made, |mut s, done, _| async move {
                            for b in hello_bytes("loris") {
                                if done.load(Ordering::Relaxed) || s.write_all(&[b]).await.is_err()
                                {
                                    return;
                                }
                                tokio::time::sleep(Duration::from_millis(300)).await;
                            }
                        })
                        .await
                    }
                    // Never-reading: subscribes, asks for stats without end, reads nothing.
                    2 => {
                        hostile(sock, done, made, |mut s, done, _| async move {
                            let mut b = hello_bytes("deaf");
                            b.extend(protocol::encode(&Message::Subscribe { cameras: vec![] }));
                            let req = protocol::encode(&Message::StatsRequest);
                            for _ in 0..2000 {
                                b.extend_from_slice(&req);
                            }
                            let mut hello = true;
                            while !done.load(Ordering::Relaxed) {
                                let w = if hello {
                                    &b[..]
                                } else {
                                    &b[b.len() - 2000 * req.len()..]
                                };
                                hello = false;
                                match tokio::time::timeout(
                                    Duration::from_millis(500),
                                    s.write_all(w),
                                )
                                .await
                                {
                                    Ok(Ok(())) => {}
                                    Ok(Err(_)) => return,
                                    Err(_) => {
                                        // The server no longer reads us: wait for it to drop us.
                                        let mut x = [0u8; 1];
                                        let _ = s.try_read(&mut x);
                                        tokio::time::sleep(Duration::from_millis(100)).await;
                                    }
                                }
                            }
                        })
                        .await
                    }
                    // Flooding: reads, but sends requests and subscribes as fast as it can.
                    3 => {
                        hostile(sock, done, made, |s, done, _| async move {
                            let (mut rd, mut wr) = s.into_split();
                            let mut b = hello_bytes("flood");
                            for i in 0..500u32 {
                                b.extend(protocol::encode(&Message::Subscribe {
                                    cameras: vec![i % 2],
                                }));
                                b.extend(protocol::encode(&Message::StatsRequest));
                            }
                            let reading = tokio::spawn(async move {
                                let mut x = vec![0u8; 64 * 1024];
                                while matches!(rd.read(&mut x).await, Ok(n) if n > 0) {}
                            });
                            let mut first = true;
                            while !done.load(Ordering::Relaxed) {
                                let w = if first {
                                    &b[..]
                                } else {
                                    &b[hello_bytes("flood").len()..]
                                };
                                first = false;
                                if wr.write_all(w).await.is_err() {
                                    break;
                                }
                                tokio::task::yield_now().await;
                            }
                            reading.abort();
                        })
                        .await
                    }
                    // Garbage: random bytes.
                    _ => {
                        hostile(sock, done, made, |mut s, done, n| async move {
                            let mut x = (k as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ n;
                            let bytes: Vec<u8> = (0..4096)
                                .map(|_| {
                                    x ^= x << 13;
                                    x ^= x >> 7;
                                    x ^= x << 17;
                                    (x >> 24) as u8
                                })
                                .collect();
                            let _ = s.write_all(&bytes).await;
                            drain(&mut s, &done).await
                        })
                        .await
                    }
                }
            })
        };
        for (kind, count) in [(0, 8), (1, 8), (2, 6), (3, 3), (4, 6)] {
            for k in 0..count {
                hostiles.push(spawn(kind, k));
            }
        }
        // TCP without the token: connects, says Hello, subscribes; never gets a frame.
        let refused = Arc::new(AtomicU64::new(0));
        for _ in 0..4 {
            let (done, refused) = (done.clone(), refused.clone());
            hostiles.push(tokio::spawn(async move {
                while !done.load(Ordering::Relaxed) {
                    let Ok(mut s) = tokio::net::TcpStream::connect(tcp).await else {
                        tokio::time::sleep(Duration::from_millis(50)).await;
                        continue;
                    };
                    let mut b = hello_bytes("no-token");
                    b.extend(protocol::encode(&Message::Subscribe { cameras: vec![] }));
                    let _ = s.write_all(&b).await;
                    match tokio::time::timeout(
                        Duration::from_secs(10),
                        protocol::read_message(&mut s),
                    )
                    .await
                    {
                        Ok(Ok(Some(Message::Error { code, .. })))
                            if code == protocol::code::UNAUTHORIZED =>
                        {
                            refused.fetch_add(1, Ordering::Relaxed);
                        }
                        Ok(Ok(Some(Message::Error { code, .. })))
                            if code == protocol::code::BUSY => {}
                        other => panic!("a TCP client without the token got {other:?}"),
                    }
                }
            }));
        }
        let goods: Vec<_> = (0..GOOD)
            .map(|i| tokio::spawn(good(sock.clone(), i)))
            .collect();
        let mut seen = Vec::new();
        for g in goods {
            seen.push(
                tokio::time::timeout(Duration::from_secs(120), g)
                    .await
                    .expect("the good clients finish")
                    .unwrap(),
            );
        }
        done.store(true, Ordering::Relaxed);
        for h in hostiles {
            if let Ok(Err(e)) = tokio::time::timeout(Duration::from_secs(15), h).await {
                assert!(!e.is_panic(), "{e}");
            }
        }
        assert!(refused.load(Ordering::Relaxed) > 0, "the TCP clients ran");
        seen
    });
    drop(rt);
    drop(attacker);

    let peak_rss = peak.load(Ordering::Relaxed);
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    let t = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break Some(st);
        }
        if t.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let took = t.elapsed();
    sampling.store(false, Ordering::Relaxed);
    sampler.join().unwrap();

    eprintln!(
        "soak: {} hostile connections, another uid's first round {welcomed} of 60 welcomed; \
         server RSS {} MiB at the start, peak {} MiB; stopped in {took:?}; {seen:?}",
        made.load(Ordering::Relaxed),
        start_rss >> 20,
        peak_rss >> 20
    );
    for s in &seen {
        assert!(s.frames > 0 && s.first < FRAMES);
        assert!(s.frames >= s.dropped_records);
        let _ = s.client_dropped;
    }
    assert!(
        made.load(Ordering::Relaxed) >= 31,
        "the hostile clients ran"
    );
    assert!(
        peak_rss < RSS_BOUND,
        "server peak RSS {} MiB",
        peak_rss >> 20
    );
    // The documented worst case, both ways, above where it started.
    let worst = start_rss + MAX_CLIENTS * protocol::MAX_CLIENT_MESSAGE as u64 + QUEUE_BYTES + SLACK;
    assert!(
        peak_rss < worst,
        "server peak RSS {} MiB, above the worst case of {} MiB",
        peak_rss >> 20,
        worst >> 20
    );
    let status = status.expect("SIGTERM ends the server");
    assert!(status.success(), "{status:?}");
    // The grace, and 5 s for a loaded machine.
    assert!(
        took < Duration::from_secs(GRACE_S + 5),
        "stopped in {took:?}"
    );
    assert!(!sock.exists(), "the socket is removed");
}

fn wait_for(sock: &Path) {
    for _ in 0..400 {
        if sock.exists() {
            return;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    panic!("harrier serve did not start");
}

/// The TCP address `harrier serve` printed.
fn tcp_addr(log: &Path) -> std::net::SocketAddr {
    for _ in 0..400 {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        if let Some(a) = text
            .lines()
            .find_map(|l| l.strip_prefix("harrier serve: listening on tcp "))
        {
            return a.trim().parse().unwrap();
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    panic!("harrier serve did not say its TCP address");
}
