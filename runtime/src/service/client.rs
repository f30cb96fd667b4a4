//! One connection: the handshake, the subscription, its deadlines and message rate, and
//! its writer with the frames queued for it under their byte budgets.

use std::os::fd::{AsRawFd, RawFd};

use crate::protocol::RingMsg;

use super::*;

pub(super) enum Outgoing {
    Frame(Charged),
}

/// A frame's bytes queued for one client, charged to its budget and the global one until
/// dropped (written, or thrown away with the queue).
pub(super) struct Charged {
    pub(super) bytes: Arc<Vec<u8>>,
    pub(super) client: Arc<AtomicUsize>,
    pub(super) global: Arc<AtomicUsize>,
}

impl Charged {
    /// Charges `bytes` to both budgets, or `None` if either would go over.
    pub(super) fn new(
        bytes: Arc<Vec<u8>>,
        client: &Arc<AtomicUsize>,
        sh: &Shared,
    ) -> Option<Charged> {
        let n = bytes.len();
        let take = |c: &AtomicUsize, max: usize| {
            c.fetch_update(Ordering::AcqRel, Ordering::Acquire, |v| {
                (v + n <= max).then_some(v + n)
            })
            .is_ok()
        };
        if !take(client, sh.client_queue_bytes) {
            return None;
        }
        if !take(&sh.queued_bytes, sh.queue_bytes) {
            client.fetch_sub(n, Ordering::AcqRel);
            return None;
        }
        Some(Charged {
            bytes,
            client: client.clone(),
            global: sh.queued_bytes.clone(),
        })
    }
}

impl Drop for Charged {
    fn drop(&mut self) {
        self.client.fetch_sub(self.bytes.len(), Ordering::AcqRel);
        self.global.fetch_sub(self.bytes.len(), Ordering::AcqRel);
    }
}

pub(super) struct ClientSlot {
    pub(super) frames: mpsc::Sender<Outgoing>,
    pub(super) control: mpsc::Sender<Message>,
    /// A Stats reply is queued and not yet written (at most one is).
    pub(super) stats_pending: Arc<AtomicBool>,
    /// `None` until the client subscribes; an empty set is every camera.
    pub(super) subs: Mutex<Option<HashSet<u32>>>,
    pub(super) counts: Arc<ClientCounts>,
    /// Bytes of frames queued for it (see [`Charged`]).
    pub(super) queued_bytes: Arc<AtomicUsize>,
    /// The side of the patches it asked for (0: none).
    pub(super) patch: AtomicU8,
}

impl ClientSlot {
    /// Queues a control message; `false` if the queue is full (the client is not reading).
    pub(super) fn tell(&self, m: Message) -> bool {
        self.control.try_send(m).is_ok()
    }
}

#[derive(Default)]
pub(super) struct ClientCounts {
    pub(super) dropped: AtomicU64,
    pub(super) sent: AtomicU64,
}

/// A client's name as logged: cut and escaped.
pub(super) fn printable(name: &str) -> String {
    let mut s: String = name
        .chars()
        .take(MAX_LOGGED_NAME)
        .collect::<String>()
        .escape_debug()
        .collect();
    if name.chars().count() > MAX_LOGGED_NAME {
        s.push_str("...");
    }
    s
}

/// Where a connection is in the conversation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Stage {
    /// Waiting for Hello.
    Hello,
    /// Hello came on TCP; waiting for Auth.
    Auth,
    /// Welcomed; waiting for the first Subscribe.
    Subscribe,
    /// Subscribed.
    Serving,
}

/// A per-connection message budget: `rate` a second, bursts of twice as many (a token
/// bucket).
pub(super) struct Budget {
    pub(super) rate: f64,
    pub(super) tokens: f64,
    pub(super) at: Instant,
}

impl Budget {
    pub(super) fn new(rate: f64) -> Self {
        Budget {
            rate,
            tokens: 2.0 * rate,
            at: Instant::now(),
        }
    }

    /// Spends one message; `false` once the client is over its budget.
    pub(super) fn spend(&mut self) -> bool {
        let now = Instant::now();
        let refill = (now - self.at).as_secs_f64() * self.rate;
        self.tokens = (self.tokens + refill).min(2.0 * self.rate);
        self.at = now;
        self.tokens -= 1.0;
        self.tokens >= 0.0
    }
}

/// Serves one connection. `sock`: the socket's descriptor where file descriptors can be
/// passed on it (the Unix socket: the frame ring), valid while `stream` lives.
pub(super) async fn client<S: AsyncRead + AsyncWrite + Send + 'static>(
    stream: S,
    peer: Peer,
    sock: Option<RawFd>,
    sh: Arc<Shared>,
    mut stop: watch::Receiver<bool>,
) {
    let id = sh.next_id.fetch_add(1, Ordering::Relaxed);
    let (mut rd, wr) = tokio::io::split(stream);
    let (ftx, frx) = mpsc::channel(sh.client_queue);
    let (ctx, crx) = mpsc::channel(CONTROL_QUEUE);
    let slot = Arc::new(ClientSlot {
        frames: ftx,
        control: ctx,
        stats_pending: Arc::new(AtomicBool::new(false)),
        subs: Mutex::new(None),
        counts: Arc::new(ClientCounts::default()),
        queued_bytes: Arc::new(AtomicUsize::new(0)),
        patch: AtomicU8::new(0),
    });
    let mut writer = tokio::spawn(writer(
        wr,
        frx,
        crx,
        Writing {
            sh: sh.clone(),
            counts: slot.counts.clone(),
            stats_pending: slot.stats_pending.clone(),
            deadline: sh.deadlines.write,
            id,
            sock,
        },
    ));
    let fatal = |code: u16, message: String| {
        log::info!("client {id} ({peer}): {message}; disconnecting it");
        let _ = slot.tell(Message::Error { code, message });
    };
    let connected = Instant::now();
    let mut reader = MessageReader::with_limit(protocol::MAX_CLIENT_MESSAGE);
    // When the message now arriving began (its deadline runs from there).
    let mut begun: Option<Instant> = None;
    let mut stage = Stage::Hello;
    let mut welcomed = connected;
    let mut name = String::new();
    let mut budget = Budget::new(sh.rate);
    let mut writer_done = false;
    let mut half_closed = false;
    loop {
        let msg = match reader.try_next() {
            Ok(Some(m)) => {
                begun = (reader.buffered() > 0).then(Instant::now);
                m
            }
            Ok(None) => {
                let deadline = match stage {
                    Stage::Hello | Stage::Auth => Some((
                        connected + sh.deadlines.hello,
                        sh.deadlines.hello,
                        "no Hello",
                    )),
                    _ => begun.map(|b| {
                        (
                            b + sh.deadlines.message,
                            sh.deadlines.message,
                            "a message not finished",
                        )
                    }),
                };
                let deadline = match (stage, deadline) {
                    (Stage::Subscribe, d) => {
                        let s = (
                            welcomed + sh.deadlines.subscribe,
                            sh.deadlines.subscribe,
                            "no Subscribe",
                        );
                        Some(d.map_or(s, |d| if d.0 < s.0 { d } else { s }))
                    }
                    (_, d) => d,
                };
                let expired = async {
                    match deadline {
                        Some((d, _, _)) => tokio::time::sleep_until(d).await,
                        None => std::future::pending().await,
                    }
                };
                tokio::select! {
                    r = reader.fill(&mut rd) => match r {
                        Ok(true) => {
                            if begun.is_none() {
                                begun = Some(Instant::now());
                            }
                            continue;
                        }
                        Ok(false) if stage == Stage::Serving && reader.buffered() == 0 => {
                            // Half-closed (`shutdown(SHUT_WR)`, `socat -u`): it still reads.
                            log::info!("client {id} ({peer}) closed its sending side; serving it until it closes");
                            half_closed = true;
                            break;
                        }
                        Ok(false) | Err(ReadError::Io(_)) => break,
                        Err(ReadError::Protocol(e)) => {
                            fatal(error_code(&e), e.to_string());
                            break;
                        }
                    },
                    _ = expired => {
                        let (_, t, what) = deadline.expect("a deadline");
                        if stage == Stage::Auth {
                            log::warn!("client {id} ({name}, {peer}): no token; disconnecting it");
                            let _ = slot.tell(Message::Error {
                                code: code::UNAUTHORIZED,
                                message: format!("no Auth with the token within {t:?}: TCP clients must send one right after Hello"),
                            });
                        } else {
                            fatal(code::TIMEOUT, format!("{what} within {t:?}"));
                        }
                        break;
                    }
                    _ = stop.wait_for(|v| !*v) => break,
                    _ = &mut writer, if !writer_done => { writer_done = true; break; }
                }
            }
            Err(e) => {
                fatal(error_code(&e), e.to_string());
                break;
            }
        };
        if !budget.spend() {
            fatal(
                code::TOO_FAST,
                format!(
                    "more than {} messages a second (bursts of {})",
                    sh.rate,
                    2.0 * sh.rate
                ),
            );
            break;
        }
        match msg {
            Message::Hello { version, client } if stage == Stage::Hello => {
                if version != protocol::VERSION {
                    fatal(
                        code::VERSION,
                        format!(
                            "protocol version {version} is not supported; this server speaks {}",
                            protocol::VERSION
                        ),
                    );
                    break;
                }
                name = printable(&client);
                if matches!(peer, Peer::Tcp(_)) {
                    stage = Stage::Auth;
                    continue;
                }
                stage = Stage::Subscribe;
            }
            Message::Auth { token } if stage == Stage::Auth => {
                let want = sh.token.as_deref().unwrap_or_default();
                if want.is_empty() || !same_token(token.as_bytes(), want.as_bytes()) {
                    log::warn!("client {id} ({name}, {peer}): a wrong token; disconnecting it");
                    let _ = slot.tell(Message::Error {
                        code: code::UNAUTHORIZED,
                        message: "a wrong token".into(),
                    });
                    break;
                }
                stage = Stage::Subscribe;
            }
            _ if stage == Stage::Auth => {
                log::warn!("client {id} ({name}, {peer}): no token; disconnecting it");
                let _ = slot.tell(Message::Error {
                    code: code::UNAUTHORIZED,
                    message: "TCP clients must send Auth with the token right after Hello".into(),
                });
                break;
            }
            // On the Unix socket the file mode is the access control: a token is not needed.
            Message::Auth { .. } if stage != Stage::Hello => continue,
            Message::Hello { .. } if stage != Stage::Hello => {
                fatal(
                    code::UNEXPECTED,
                    "a second Hello; one per connection".into(),
                );
                break;
            }
            _ if stage == Stage::Hello => {
                fatal(code::UNEXPECTED, "the first message must be Hello".into());
                break;
            }
            Message::Subscribe { cameras } => {
                stage = Stage::Serving;
                let known: HashSet<u32> = sh.cameras.iter().map(|c| c.id).collect();
                let unknown: Vec<u32> = cameras
                    .iter()
                    .copied()
                    .filter(|c| !known.contains(c))
                    .collect();
                if !unknown.is_empty() {
                    let shown: Vec<u32> = unknown.iter().copied().take(8).collect();
                    let more = if unknown.len() > shown.len() {
                        format!(" and {} more", unknown.len() - shown.len())
                    } else {
                        String::new()
                    };
                    if !slot.tell(Message::Error {
                        code: code::UNKNOWN_CAMERA,
                        message: format!("no such camera: {shown:?}{more}"),
                    }) {
                        log::info!("client {id}: its control queue is full (it does not read); disconnecting it");
                        break;
                    }
                }
                let set: HashSet<u32> = cameras.into_iter().filter(|c| known.contains(c)).collect();
                let all = set.is_empty() && unknown.is_empty();
                if all || !set.is_empty() {
                    *slot.subs.lock().expect("subs") = Some(set);
                }
                continue;
            }
            Message::StatsRequest => {
                // At most one reply pending: the writer fills in the counters when it writes.
                if !slot.stats_pending.swap(true, Ordering::AcqRel)
                    && !slot.tell(Message::Stats(StatsMsg::default()))
                {
                    log::info!("client {id}: its control queue is full (it does not read); disconnecting it");
                    break;
                }
                continue;
            }
            Message::PatchRequest { size } => {
                let refused = if sh.max_patch == 0 {
                    Some("this server offers no patches (service.max_patch = 0)".to_string())
                } else if size != 0 && (size % 2 == 0 || size > sh.max_patch) {
                    Some(format!(
                        "patch size {size}: an odd side of 1..={} pixels, or 0 for none",
                        sh.max_patch
                    ))
                } else {
                    None
                };
                match refused {
                    None => slot.patch.store(size, Ordering::Relaxed),
                    Some(message) => {
                        if !slot.tell(Message::Error {
                            code: code::BAD_PATCH,
                            message,
                        }) {
                            log::info!("client {id}: its control queue is full (it does not read); disconnecting it");
                            break;
                        }
                    }
                }
                continue;
            }
            Message::RingRequest { camera } => {
                let refused = if sock.is_none() {
                    Some("the frame ring is for clients on the Unix socket (a file descriptor does not cross TCP)".to_string())
                } else {
                    match sh.rings.get(&camera) {
                        Some(Ok(_)) => None,
                        Some(Err(e)) => Some(format!("camera {camera} has no frame ring: {e}")),
                        None if sh.rings.is_empty() => {
                            Some("this server keeps no frame ring (service.ring_slots = 0)".into())
                        }
                        None => Some(format!("no such camera: {camera}")),
                    }
                };
                let reply = match (refused, sh.rings.get(&camera)) {
                    (None, Some(Ok(r))) => {
                        let shape = r.shape();
                        Message::Ring(RingMsg {
                            camera,
                            slots: shape.slots,
                            slot_bytes: shape.slot_bytes,
                            frame_bytes: shape.frame_bytes,
                        })
                    }
                    (refused, _) => Message::Error {
                        code: code::NO_RING,
                        message: refused.unwrap_or_default(),
                    },
                };
                if !slot.tell(reply) {
                    log::info!("client {id}: its control queue is full (it does not read); disconnecting it");
                    break;
                }
                continue;
            }
            Message::Bye => break,
            other => {
                fatal(
                    code::UNEXPECTED,
                    format!(
                        "a server message ({:#04x}) sent to the server",
                        protocol::encode_body(&other)[0]
                    ),
                );
                break;
            }
        }
        // Hello (and on TCP its token) accepted: welcome.
        log::info!("client {id} ({name}, {peer}) connected");
        welcomed = Instant::now();
        let _ = slot.tell(Message::Welcome {
            version: protocol::VERSION,
            server: format!("harrier {}", env!("CARGO_PKG_VERSION")),
            cameras: sh.cameras.clone(),
        });
        if sh.stopping.load(Ordering::Relaxed) {
            let _ = slot.tell(Message::Shutdown {
                reason: "the service is stopping".into(),
            });
            break;
        }
        sh.clients.lock().expect("clients").insert(id, slot.clone());
    }
    if half_closed && !writer_done {
        tokio::select! {
            _ = stop.wait_for(|v| !*v) => {}
            _ = &mut writer => writer_done = true,
        }
    }
    sh.clients.lock().expect("clients").remove(&id);
    // The writer ends once the slot (the channels' senders) is gone: what is queued first.
    drop(slot);
    if !writer_done {
        let _ = writer.await;
    }
}

pub(super) fn error_code(e: &protocol::ProtocolError) -> u16 {
    match e {
        protocol::ProtocolError::Length(_)
        | protocol::ProtocolError::TooLong { .. }
        | protocol::ProtocolError::TooMany { .. } => code::TOO_LARGE,
        _ => code::MALFORMED,
    }
}

/// What a client's writer needs besides its channels (not the slot: the channels close
/// when the slot goes, and that ends the writer).
pub(super) struct Writing {
    pub(super) sh: Arc<Shared>,
    pub(super) counts: Arc<ClientCounts>,
    pub(super) stats_pending: Arc<AtomicBool>,
    pub(super) deadline: Duration,
    pub(super) id: u64,
    /// The socket's descriptor, to pass a ring's file on (Unix only).
    pub(super) sock: Option<RawFd>,
}

/// Writes a Ring message with the ring's read-only file as SCM_RIGHTS, within the write
/// deadline; `false` if the client is gone or does not read.
async fn put_ring<W: AsyncWrite + Unpin>(wr: &mut W, r: &RingMsg, w: &Writing) -> bool {
    use nix::sys::socket::{sendmsg, ControlMessage, MsgFlags};
    let bytes = protocol::encode(&Message::Ring(*r));
    let (Some(sock), Some(Ok(ring))) = (w.sock, w.sh.rings.get(&r.camera)) else {
        return false;
    };
    let file = match ring.reader() {
        Ok(f) => f,
        Err(e) => {
            log::warn!("client {}: camera {}'s ring: {e}", w.id, r.camera);
            return false;
        }
    };
    let fds = [file.as_raw_fd()];
    let end = Instant::now() + w.deadline;
    loop {
        let iov = [std::io::IoSlice::new(&bytes)];
        match sendmsg::<()>(
            sock,
            &iov,
            &[ControlMessage::ScmRights(&fds)],
            MsgFlags::MSG_NOSIGNAL,
            None,
        ) {
            // The file went with the first byte; what did not fit follows as plain bytes
            // (this task is the socket's only writer, and it has written nothing else).
            Ok(n) => return n == bytes.len() || put(wr, &bytes[n..], w).await,
            Err(nix::errno::Errno::EAGAIN) if Instant::now() < end => {
                tokio::time::sleep(Duration::from_millis(1)).await;
            }
            Err(e) => {
                log::info!("client {}: the ring's file was not sent: {e}", w.id);
                return false;
            }
        }
    }
}

/// Writes within the deadline; `false` if the client is gone or does not read.
pub(super) async fn put<W: AsyncWrite + Unpin>(wr: &mut W, b: &[u8], w: &Writing) -> bool {
    match tokio::time::timeout(w.deadline, wr.write_all(b)).await {
        Ok(r) => r.is_ok(),
        Err(_) => {
            log::info!(
                "client {}: a write took longer than {:?} (it does not read); dropping it",
                w.id,
                w.deadline
            );
            false
        }
    }
}

pub(super) async fn writer<W: AsyncWrite + Send + Unpin>(
    mut wr: W,
    mut frames: mpsc::Receiver<Outgoing>,
    mut control: mpsc::Receiver<Message>,
    w: Writing,
) {
    let mut reported = 0u64;
    let mut ok = true;
    // Ends when the control channel closes (the client task is done): what is queued is
    // written first. Frames stop at a Shutdown or fatal Error.
    let mut frames_open = true;
    'outer: while ok {
        tokio::select! {
            biased;
            m = control.recv() => match m {
                Some(mut m) => {
                    let last = matches!(m, Message::Shutdown { .. } | Message::Error { code: code::MALFORMED | code::VERSION | code::UNEXPECTED | code::TOO_LARGE | code::TIMEOUT | code::BUSY | code::UNAUTHORIZED | code::TOO_FAST, .. });
                    if last {
                        // Frames already queued go out before the goodbye.
                        while let Ok(Outgoing::Frame(b)) = frames.try_recv() {
                            if !put(&mut wr, &b.bytes, &w).await { break 'outer; }
                            w.counts.sent.fetch_add(1, Ordering::Relaxed);
                        }
                        frames_open = false;
                    }
                    if let Message::Stats(st) = &mut m {
                        // The counters as of now, not as of the request.
                        w.stats_pending.store(false, Ordering::Release);
                        *st = StatsMsg::new(
                            &w.sh.handle.stats(),
                            w.counts.sent.load(Ordering::Relaxed),
                            w.counts.dropped.load(Ordering::Relaxed),
                        );
                    }
                    ok = match &m {
                        Message::Ring(r) => put_ring(&mut wr, r, &w).await,
                        m => put(&mut wr, &protocol::encode(m), &w).await,
                    };
                }
                None => break,
            },
            f = frames.recv(), if frames_open => match f {
                Some(Outgoing::Frame(b)) => {
                    let d = w.counts.dropped.load(Ordering::Relaxed);
                    if d > reported {
                        let lag = Message::Lagged { dropped: d - reported, total: d };
                        reported = d;
                        if !put(&mut wr, &protocol::encode(&lag), &w).await { break; }
                    }
                    ok = put(&mut wr, &b.bytes, &w).await;
                    drop(b);
                    w.counts.sent.fetch_add(1, Ordering::Relaxed);
                }
                None => frames_open = false,
            },
        }
    }
    let _ = tokio::time::timeout(w.deadline, async {
        let _ = wr.flush().await;
        let _ = wr.shutdown().await;
    })
    .await;
}
