//! The service's clocks on tokio's paused clock: where time is the subject (the deadlines,
//! the message budget), it is virtual, so each test is exact and instant instead of a
//! sleep that a loaded machine can outrun.

use tokio::io::{AsyncWriteExt, DuplexStream};

use super::*;
use crate::backend::SoftwareBackend;
use crate::config::Listen;

/// A service's shared state over a one-core null scheduler (kept running by the submitter
/// returned beside it), with `svc`'s limits.
fn shared(svc: &Listen) -> (Arc<Shared>, crate::scheduler::Submitter) {
    let (submit, _results, handle) = crate::scheduler::Scheduler::start(
        &SoftwareBackend::null(),
        SchedulerConfig::with_cores(1),
    )
    .expect("the null backend opens");
    let cameras = vec![CameraInfo {
        id: 0,
        width: 64,
        height: 48,
        name: "test".into(),
    }];
    (Arc::new(Shared::new(svc, cameras, handle, None)), submit)
}

/// One connection served by [`client`] on an in-memory stream, its server side started
/// (waiting for the first byte) at the current instant: the client's end.
async fn connect(sh: &Arc<Shared>) -> (DuplexStream, watch::Sender<bool>) {
    let (ours, theirs) = tokio::io::duplex(1 << 16);
    let (stop_tx, stop_rx) = watch::channel(true);
    let peer = Peer::Unix {
        uid: 1000,
        gid: 1000,
        pid: None,
    };
    tokio::spawn(client(theirs, peer, None, sh.clone(), stop_rx));
    // The test's runtime has one thread: yielding lets the connection start now, not at
    // the test's next await (which may be a jump of the clock).
    tokio::task::yield_now().await;
    (ours, stop_tx)
}

/// The server's next message, or `None` once it has closed.
async fn next(r: &mut MessageReader, s: &mut DuplexStream) -> Option<Message> {
    loop {
        if let Some(m) = r.try_next().expect("the server speaks the protocol") {
            return Some(m);
        }
        if !r.fill(s).await.expect("reads") {
            return None;
        }
    }
}

/// The first Error the server sends (what came before it is skipped), and when.
async fn first_error(s: &mut DuplexStream) -> (u16, String, Instant) {
    let mut r = MessageReader::with_limit(protocol::MAX_MESSAGE);
    while let Some(m) = next(&mut r, s).await {
        if let Message::Error { code, message } = m {
            return (code, message, Instant::now());
        }
    }
    panic!("the server closed without an Error");
}

#[tokio::test(start_paused = true)]
async fn a_silent_client_is_cut_at_the_hello_deadline_not_before() {
    let svc = Listen::default();
    let (sh, _keep) = shared(&svc);
    let start = Instant::now();
    let (mut s, _stop) = connect(&sh).await;
    let (code, message, at) = first_error(&mut s).await;
    assert_eq!(code, code::TIMEOUT, "{message}");
    assert!(message.contains("no Hello"), "{message}");
    assert_eq!(at - start, Duration::from_secs_f64(svc.hello_timeout_s));
}

#[tokio::test(start_paused = true)]
async fn a_client_that_never_subscribes_is_cut_at_the_subscribe_deadline() {
    let svc = Listen {
        hello_timeout_s: 5.0,
        subscribe_timeout_s: 7.0,
        ..Listen::default()
    };
    let (sh, _keep) = shared(&svc);
    let (mut s, _stop) = connect(&sh).await;
    let hello = Message::Hello {
        version: protocol::VERSION,
        client: "slow".into(),
    };
    tokio::time::advance(Duration::from_secs(3)).await;
    let welcomed = Instant::now();
    s.write_all(&protocol::encode(&hello)).await.unwrap();
    let (code, message, at) = first_error(&mut s).await;
    assert_eq!(code, code::TIMEOUT, "{message}");
    assert!(message.contains("no Subscribe"), "{message}");
    // From the Welcome, not from the connection (3 s + 7 s, not 7 s).
    assert_eq!(at - welcomed, Duration::from_secs(7));
}

#[tokio::test(start_paused = true)]
async fn a_message_begun_and_not_finished_is_cut_at_the_message_deadline() {
    let svc = Listen {
        message_timeout_s: 2.0,
        subscribe_timeout_s: 60.0,
        ..Listen::default()
    };
    let (sh, _keep) = shared(&svc);
    let (mut s, _stop) = connect(&sh).await;
    let hello = Message::Hello {
        version: protocol::VERSION,
        client: "half".into(),
    };
    s.write_all(&protocol::encode(&hello)).await.unwrap();
    // Half a Subscribe, then nothing.
    let sub = protocol::encode(&Message::Subscribe { cameras: vec![0] });
    tokio::time::advance(Duration::from_secs(1)).await;
    let begun = Instant::now();
    s.write_all(&sub[..sub.len() / 2]).await.unwrap();
    let (code, message, at) = first_error(&mut s).await;
    assert_eq!(code, code::TIMEOUT, "{message}");
    assert!(message.contains("a message not finished"), "{message}");
    assert_eq!(at - begun, Duration::from_secs(2));
}

#[tokio::test(start_paused = true)]
async fn the_message_budget_refills_at_its_rate_and_bursts_to_twice_it() {
    let mut b = client::Budget::new(100.0);
    for i in 0..200 {
        assert!(b.spend(), "message {i} of the burst");
    }
    assert!(!b.spend(), "the 201st message at once");
    let mut b = client::Budget::new(100.0);
    for _ in 0..200 {
        b.spend();
    }
    // 10 ms at 100 a second: one message more, exactly.
    tokio::time::advance(Duration::from_millis(10)).await;
    assert!(b.spend());
    assert!(!b.spend());
    // A long silence refills to the burst, no further.
    tokio::time::advance(Duration::from_secs(60)).await;
    let spent = (0..1000).take_while(|_| b.spend()).count();
    assert_eq!(spent, 200);
}
