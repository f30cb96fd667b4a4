//! The feature service (`harrier serve`): the pipeline's results to many clients over a
//! Unix socket (and TCP on loopback), in the protocol of [`crate::protocol`].
//!
//! - Every client has a bounded queue: a slow client loses frames (counted, and told in a
//!   Lagged message), never the others.
//! - A malformed message gets an Error message, then that client alone is disconnected.
//! - Shutdown (the future passed to [`run`], e.g. SIGTERM): the sources stop, the frames in
//!   flight finish and are sent, every client gets a Shutdown message, the socket is removed;
//!   all of it within `service.shutdown_grace_s` whatever the sources and cores are doing.
//! - Hostile clients are bounded: `service.max_clients` at once (per uid, per address, with
//!   slots kept for the Unix socket), a deadline for Hello, for the first Subscribe and for
//!   each message once it has begun, client messages of at most 64 KiB in buffers that grow
//!   only with the bytes received, a message rate per connection, a bounded control queue
//!   (at most one Stats reply pending), a byte budget on the frames queued per client and in
//!   all, and a write deadline after which a client that does not read is dropped.
//! - TCP clients give the token of `service.tcp_token_file` (compared in constant time);
//!   every peer is logged by uid (Unix) or address (TCP).

use std::collections::{HashMap, HashSet};
use std::future::Future;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, UnixListener};
use tokio::sync::{mpsc, watch};
use tokio::time::Instant;

use crate::backend::{self, OpenOptions};
use crate::config::ServiceConfig;
use crate::pipeline::{self, Feed};
use crate::protocol::{
    self, code, CameraInfo, FrameMsg, Message, MessageReader, ReadError, StatsMsg,
};
use crate::scheduler::{Handle, Scheduler, SchedulerConfig, Stats};
use crate::source;

/// Why the service could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// Bad configuration.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// A source would not open.
    #[error(transparent)]
    Source(#[from] source::SourceError),
    /// The backend would not open.
    #[error(transparent)]
    Backend(#[from] backend::BackendError),
    /// A socket could not be bound.
    #[error("cannot listen on {what}")]
    Listen {
        /// The address.
        what: String,
        /// The cause.
        source: std::io::Error,
    },
}

/// What the service did, when it stopped.
#[derive(Debug, Clone, Default)]
pub struct ServiceReport {
    /// The scheduler's counters.
    pub stats: Stats,
    /// Clients served.
    pub clients: u64,
    /// What went wrong inside the service (a feeder or the distributor died, the sources
    /// did not stop within the grace); empty after a clean run.
    pub faults: Vec<String>,
}

/// Control messages queued per client, at most (a client that lets more pile up is not
/// reading, and is dropped).
const CONTROL_QUEUE: usize = 16;
/// The longest client name logged (the rest is cut, control characters escaped).
const MAX_LOGGED_NAME: usize = 64;

/// The bound sockets (bind first, then [`run`]: a test learns the TCP port this way).
/// Dropping them removes the socket file (if it is still the one bound).
#[derive(Debug)]
pub struct Listeners {
    unix: Option<(UnixListener, SocketFile)>,
    tcp: Option<TcpListener>,
    token: Option<String>,
}

/// A bound socket's file, removed on drop if it is still that socket (same inode); and the
/// lock beside it, held while the socket lives.
#[derive(Debug)]
struct SocketFile {
    path: PathBuf,
    ino: Option<(u64, u64)>,
    _lock: nix::fcntl::Flock<std::fs::File>,
}

/// The lock file beside a socket: `<socket>.lock`.
fn lock_path(socket: &std::path::Path) -> PathBuf {
    let mut p = socket.as_os_str().to_owned();
    p.push(".lock");
    PathBuf::from(p)
}

impl Drop for SocketFile {
    fn drop(&mut self) {
        use std::os::unix::fs::MetadataExt;
        if let Ok(m) = std::fs::symlink_metadata(&self.path) {
            if Some((m.dev(), m.ino())) == self.ino {
                let _ = std::fs::remove_file(&self.path);
            }
        }
    }
}

impl Listeners {
    /// Binds what the configuration asks for. A stale socket file is replaced; anything
    /// else at the path (a file, a symlink, a live socket) is refused.
    pub async fn bind(cfg: &ServiceConfig) -> Result<Listeners, ServiceError> {
        let mut l = Listeners {
            unix: None,
            tcp: None,
            token: cfg.tcp_token()?,
        };
        // TCP first: a failure there leaves no socket file behind.
        if let Some(addr) = cfg.service.tcp {
            l.tcp = Some(
                TcpListener::bind(addr)
                    .await
                    .map_err(|source| ServiceError::Listen {
                        what: addr.to_string(),
                        source,
                    })?,
            );
        }
        let path = &cfg.service.socket;
        if !path.as_os_str().is_empty() {
            let what = path.display().to_string();
            let err = |source| ServiceError::Listen {
                what: what.clone(),
                source,
            };
            let refuse =
                |why: &str| err(std::io::Error::new(std::io::ErrorKind::AlreadyExists, why));
            if let Some(dir) = path.parent() {
                if !dir.as_os_str().is_empty() && !dir.exists() {
                    std::fs::create_dir_all(dir).map_err(err)?;
                }
            }
            // One server per socket: the lock beside it, held for the socket's life.
            let lock = lock_path(path);
            let lock_file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&lock)
                .or_else(|_| std::fs::File::open(&lock))
                .map_err(|source| ServiceError::Listen {
                    what: lock.display().to_string(),
                    source,
                })?;
            let lock =
                nix::fcntl::Flock::lock(lock_file, nix::fcntl::FlockArg::LockExclusiveNonblock)
                    .map_err(|(_, e)| {
                        err(std::io::Error::new(
                            std::io::ErrorKind::AddrInUse,
                            format!(
                                "another harrier serve holds {} ({e})",
                                lock_path(path).display()
                            ),
                        ))
                    })?;
            if let Ok(m) = std::fs::symlink_metadata(path) {
                use std::os::unix::fs::FileTypeExt;
                if !m.file_type().is_socket() {
                    return Err(refuse(
                        "the path exists and is not a socket; refusing to replace it",
                    ));
                }
                // Only a refused connection means nobody serves there; any other answer
                // (it accepts, EACCES: another user's live socket) leaves it alone.
                match std::os::unix::net::UnixStream::connect(path) {
                    Ok(_) => {
                        return Err(err(std::io::Error::new(
                            std::io::ErrorKind::AddrInUse,
                            "another server is listening there",
                        )))
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
                    Err(e) => {
                        return Err(err(std::io::Error::new(
                            e.kind(),
                            format!("a socket is there and connecting to it fails ({e}); it may be live, refusing to replace it"),
                        )))
                    }
                }
                std::fs::remove_file(path).map_err(err)?;
            }
            let mode = cfg.socket_mode()?;
            let gid = cfg.socket_gid()?;
            if mode & 0o002 != 0 {
                log::warn!(
                    "service.socket_mode = {:?} is world-writable: every local user can connect to {}",
                    cfg.service.socket_mode,
                    path.display()
                );
            }
            // The socket is created owner-only (no window in which anyone may connect):
            // the umask is narrowed around the bind, the group set, then the final mode.
            use nix::sys::stat::{umask, Mode};
            let old = umask(Mode::from_bits_truncate(0o077));
            let bound = UnixListener::bind(path);
            umask(old);
            let ul = bound.map_err(err)?;
            use std::os::unix::fs::{MetadataExt, PermissionsExt};
            let file = SocketFile {
                path: path.clone(),
                ino: std::fs::symlink_metadata(path)
                    .ok()
                    .map(|m| (m.dev(), m.ino())),
                _lock: lock,
            };
            if let Some(g) = gid {
                std::os::unix::fs::lchown(path, None, Some(g)).map_err(err)?;
            }
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).map_err(err)?;
            l.unix = Some((ul, file));
        }
        if l.unix.is_none() && l.tcp.is_none() {
            return Err(ServiceError::Config(crate::config::ConfigError::Invalid(
                "neither service.socket nor service.tcp is set".into(),
            )));
        }
        Ok(l)
    }

    /// The TCP address, if listening on TCP.
    pub fn tcp_addr(&self) -> Option<std::net::SocketAddr> {
        self.tcp.as_ref().and_then(|t| t.local_addr().ok())
    }
}

enum Outgoing {
    Frame(Charged),
}

/// A frame's bytes queued for one client, charged to its budget and the global one until
/// dropped (written, or thrown away with the queue).
struct Charged {
    bytes: Arc<Vec<u8>>,
    client: Arc<AtomicUsize>,
    global: Arc<AtomicUsize>,
}

impl Charged {
    /// Charges `bytes` to both budgets, or `None` if either would go over.
    fn new(bytes: Arc<Vec<u8>>, client: &Arc<AtomicUsize>, sh: &Shared) -> Option<Charged> {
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

/// Who is at the other end of a connection.
#[derive(Debug, Clone, Copy)]
enum Peer {
    /// `SO_PEERCRED` of a Unix socket.
    Unix {
        uid: u32,
        gid: u32,
        pid: Option<i32>,
    },
    /// A TCP address.
    Tcp(std::net::SocketAddr),
    /// Not known (the kernel would not say).
    Unknown,
}

impl Peer {
    /// What the per-peer limit counts by: the uid, or the address without its port.
    fn key(&self) -> Option<PeerKey> {
        match *self {
            Peer::Unix { uid, .. } => Some(PeerKey::Uid(uid)),
            Peer::Tcp(a) => Some(PeerKey::Ip(a.ip())),
            Peer::Unknown => None,
        }
    }
}

impl std::fmt::Display for Peer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Peer::Unix { uid, gid, pid } => {
                write!(f, "uid {uid} gid {gid}")?;
                if let Some(p) = pid {
                    write!(f, " pid {p}")?;
                }
                Ok(())
            }
            Peer::Tcp(a) => write!(f, "tcp {a}"),
            Peer::Unknown => write!(f, "an unknown peer"),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum PeerKey {
    Uid(u32),
    Ip(std::net::IpAddr),
}

/// The clients connected: in all, on TCP, per peer.
#[derive(Default)]
struct SlotCounts {
    total: usize,
    tcp: usize,
    per_peer: HashMap<PeerKey, usize>,
}

/// The limits of [`SlotCounts`].
#[derive(Debug, Clone, Copy)]
struct SlotLimits {
    total: usize,
    tcp: usize,
    per_uid: usize,
    per_address: usize,
}

/// One client's slot, given back on drop.
struct SlotGuard {
    sh: Arc<Shared>,
    peer: Peer,
}

impl Drop for SlotGuard {
    fn drop(&mut self) {
        let mut c = self.sh.slots.lock().expect("slots");
        c.total -= 1;
        if matches!(self.peer, Peer::Tcp(_)) {
            c.tcp -= 1;
        }
        if let Some(k) = self.peer.key() {
            if let Some(n) = c.per_peer.get_mut(&k) {
                *n -= 1;
                if *n == 0 {
                    c.per_peer.remove(&k);
                }
            }
        }
    }
}

/// A slot for a new connection from `peer`, or why there is none.
fn admit(sh: &Arc<Shared>, peer: Peer) -> Result<SlotGuard, String> {
    let l = sh.limits;
    let mut c = sh.slots.lock().expect("slots");
    if c.total >= l.total {
        return Err(format!("the server has its {} clients; try later", l.total));
    }
    let tcp = matches!(peer, Peer::Tcp(_));
    if tcp && c.tcp >= l.tcp {
        return Err(format!(
            "TCP has its {} clients (the other {} are kept for the Unix socket); try later",
            l.tcp,
            l.total - l.tcp
        ));
    }
    if let Some(k) = peer.key() {
        let max = if tcp { l.per_address } else { l.per_uid };
        let n = c.per_peer.entry(k).or_insert(0);
        if *n >= max {
            return Err(format!("{peer} has its {max} clients already; try later"));
        }
        *n += 1;
    }
    c.total += 1;
    if tcp {
        c.tcp += 1;
    }
    Ok(SlotGuard {
        sh: sh.clone(),
        peer,
    })
}

/// Equal bytes, in time that depends only on their lengths (a token is not guessed a
/// byte at a time).
fn same_token(given: &[u8], want: &[u8]) -> bool {
    let mut diff = (given.len() != want.len()) as u8;
    for (i, w) in want.iter().enumerate() {
        diff |= w ^ given.get(i).copied().unwrap_or(!w);
    }
    std::hint::black_box(diff) == 0
}

struct ClientSlot {
    frames: mpsc::Sender<Outgoing>,
    control: mpsc::Sender<Message>,
    /// A Stats reply is queued and not yet written (at most one is).
    stats_pending: Arc<AtomicBool>,
    /// `None` until the client subscribes; an empty set is every camera.
    subs: Mutex<Option<HashSet<u32>>>,
    counts: Arc<ClientCounts>,
    /// Bytes of frames queued for it (see [`Charged`]).
    queued_bytes: Arc<AtomicUsize>,
}

impl ClientSlot {
    /// Queues a control message; `false` if the queue is full (the client is not reading).
    fn tell(&self, m: Message) -> bool {
        self.control.try_send(m).is_ok()
    }
}

#[derive(Default)]
struct ClientCounts {
    dropped: AtomicU64,
    sent: AtomicU64,
}

/// The deadlines of [`crate::config::Listen`].
#[derive(Debug, Clone, Copy)]
struct Deadlines {
    hello: Duration,
    subscribe: Duration,
    message: Duration,
    write: Duration,
}

struct Shared {
    clients: Mutex<HashMap<u64, Arc<ClientSlot>>>,
    cameras: Vec<CameraInfo>,
    handle: Handle,
    client_queue: usize,
    next_id: AtomicU64,
    stopping: AtomicBool,
    slots: Mutex<SlotCounts>,
    limits: SlotLimits,
    deadlines: Deadlines,
    /// What TCP clients must give in Auth.
    token: Option<String>,
    /// Bytes of frames queued for all clients, and the budgets.
    queued_bytes: Arc<AtomicUsize>,
    client_queue_bytes: usize,
    queue_bytes: usize,
    /// Messages a second per client (and the burst).
    rate: f64,
}

impl Shared {
    fn tell_all(&self, m: &Message) {
        for c in self.clients.lock().expect("clients").values() {
            let _ = c.tell(m.clone());
        }
    }
}

/// Runs the service until `shutdown` completes (then shuts down gracefully).
pub async fn run(
    cfg: ServiceConfig,
    listeners: Listeners,
    shutdown: impl Future<Output = ()>,
) -> Result<ServiceReport, ServiceError> {
    cfg.check()?;
    // Sources.
    let mut feeds = Vec::new();
    let mut cameras = Vec::new();
    for (i, c) in cfg.cameras.iter().enumerate() {
        let raw = match &c.raw {
            Some(s) => Some(source::parse_size(s).ok_or_else(|| {
                crate::config::ConfigError::Invalid(format!("camera raw = {s:?}: expected WxH"))
            })?),
            None => None,
        };
        let id = c.id.unwrap_or(i as u32);
        let src = source::open(&c.source, raw)?;
        let (width, height) = raw.or_else(|| synthetic_size(&c.source)).unwrap_or((0, 0));
        cameras.push(CameraInfo {
            id,
            width,
            height,
            name: c.source.clone(),
        });
        feeds.push(Feed {
            camera: id,
            source: src,
            limit: c.limit,
            fps: c.fps,
        });
    }
    // Backend and scheduler.
    let backend = backend::open(
        cfg.pipeline.backend,
        &OpenOptions {
            device_model: cfg.pipeline.device_model,
            manifest: cfg.pipeline.manifest.clone(),
        },
    )?;
    let cores = cfg
        .pipeline
        .cores
        .unwrap_or_else(|| backend::default_cores(backend.as_ref(), false));
    let mut sc = SchedulerConfig::with_cores(cores);
    sc.assignment = cfg.pipeline.assignment;
    sc.policy = cfg.pipeline.policy;
    if let Some(d) = cfg.pipeline.queue_depth {
        sc.queue_depth = d;
    }
    sc.settings = cfg.settings()?;
    sc.selection = cfg.selection()?;
    sc.adaptive = cfg.adaptive();
    let (submit, results, handle) = Scheduler::start(backend.as_ref(), sc)?;
    let stop = Arc::new(AtomicBool::new(false));
    let ids: Vec<u32> = feeds.iter().map(|f| f.camera).collect();
    let mut feeders: Vec<Option<(u32, std::thread::JoinHandle<u64>)>> = ids
        .into_iter()
        .zip(pipeline::spawn_feeds(feeds, submit, stop.clone())?)
        .map(Some)
        .collect();
    log::info!(
        "serving {} cameras on {} x{cores}",
        cameras.len(),
        backend.name()
    );

    let svc = &cfg.service;
    let shared = Arc::new(Shared {
        clients: Mutex::new(HashMap::new()),
        cameras,
        handle,
        client_queue: svc.client_queue,
        next_id: AtomicU64::new(0),
        stopping: AtomicBool::new(false),
        slots: Mutex::new(SlotCounts::default()),
        limits: SlotLimits {
            total: svc.max_clients,
            tcp: svc.max_clients.saturating_sub(svc.unix_reserved_clients),
            per_uid: svc.max_clients_per_uid,
            per_address: svc.max_clients_per_address,
        },
        token: listeners.token.clone(),
        queued_bytes: Arc::new(AtomicUsize::new(0)),
        client_queue_bytes: svc.client_queue_bytes,
        queue_bytes: svc.queue_bytes,
        rate: svc.client_messages_per_s,
        deadlines: Deadlines {
            hello: Duration::from_secs_f64(svc.hello_timeout_s),
            subscribe: Duration::from_secs_f64(svc.subscribe_timeout_s),
            message: Duration::from_secs_f64(svc.message_timeout_s),
            write: Duration::from_secs_f64(svc.write_timeout_s),
        },
    });

    // Accept loops stop when `accepting` turns false.
    let (accept_tx, accept_rx) = watch::channel(true);
    let mut tasks = tokio::task::JoinSet::new();
    let Listeners { unix, tcp, .. } = listeners;
    let (unix, socket_file) = match unix {
        Some((ul, f)) => (Some(ul), Some(f)),
        None => (None, None),
    };
    if let Some(ul) = unix {
        tasks.spawn(accept_clients(ul, shared.clone(), accept_rx.clone()));
    }
    if let Some(tl) = tcp {
        tasks.spawn(accept_clients(tl, shared.clone(), accept_rx.clone()));
    }

    // The distributor: every result to every subscribed client.
    let mut dist = {
        let sh = shared.clone();
        tokio::spawn(async move {
            let mut retired = 0usize;
            while let Some(r) = results.recv_async().await {
                let bytes = Arc::new(protocol::encode(&Message::Frame(FrameMsg::from_result(&r))));
                let clients: Vec<Arc<ClientSlot>> = sh
                    .clients
                    .lock()
                    .expect("clients")
                    .values()
                    .cloned()
                    .collect();
                for c in clients {
                    let want = match &*c.subs.lock().expect("subs") {
                        None => false,
                        Some(s) => s.is_empty() || s.contains(&r.camera),
                    };
                    if !want {
                        continue;
                    }
                    let queued = Charged::new(bytes.clone(), &c.queued_bytes, &sh)
                        .is_some_and(|f| c.frames.try_send(Outgoing::Frame(f)).is_ok());
                    if !queued {
                        c.counts.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
                let st = sh.handle.stats();
                let now_retired: Vec<_> = st.cores.iter().filter(|c| c.retired.is_some()).collect();
                if now_retired.len() > retired {
                    retired = now_retired.len();
                    let msg = Message::Error {
                        code: code::CORE_RETIRED,
                        message: format!(
                            "{} of {} cores taken out of the pool: {}",
                            retired,
                            st.cores.len(),
                            now_retired
                                .iter()
                                .map(|c| format!(
                                    "core {}: {}",
                                    c.id,
                                    c.retired.as_deref().unwrap_or("")
                                ))
                                .collect::<Vec<_>>()
                                .join("; ")
                        ),
                    };
                    sh.tell_all(&msg);
                }
            }
        })
    };

    // Serve until the signal, watching the feeders and the distributor meanwhile.
    let mut faults = Vec::new();
    let mut dist_done = false;
    tokio::pin!(shutdown);
    let mut tick = tokio::time::interval(Duration::from_millis(200));
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            r = &mut dist, if !dist_done => {
                dist_done = true;
                if let Err(e) = r {
                    let why = format!("the distributor died ({}); no more frames can be served", panic_text(e));
                    fault(&shared, &mut faults, why);
                    break;
                }
            }
            _ = tick.tick() => {
                for f in feeders.iter_mut() {
                    if f.as_ref().is_some_and(|(_, h)| h.is_finished()) {
                        let (cam, h) = f.take().expect("feeder");
                        if let Err(e) = h.join() {
                            let why = format!("camera {cam} stopped: its feeder panicked ({})", panic_text(e));
                            fault(&shared, &mut faults, why);
                        }
                    }
                }
            }
        }
    }

    // Shutdown: everything below is bounded by the grace.
    let grace = Duration::from_secs_f64(cfg.service.shutdown_grace_s);
    let deadline = Instant::now() + grace;
    log::info!("shutting down: finishing the frames in flight (grace {grace:?})");
    stop.store(true, Ordering::Relaxed);
    // The scheduler drains once the feeders have dropped their submitters; a feeder stuck
    // in a read (a silent FIFO, a camera) is left behind, and so is what it holds.
    if !dist_done && tokio::time::timeout_at(deadline, &mut dist).await.is_err() {
        let why = format!(
            "the sources or cores did not stop within the grace of {grace:?}; \
             the frames in flight are abandoned"
        );
        log::warn!("{why}");
        faults.push(why);
        dist.abort();
    }
    for (cam, h) in feeders.into_iter().flatten() {
        if h.is_finished() {
            if let Err(e) = h.join() {
                fault(
                    &shared,
                    &mut faults,
                    format!(
                        "camera {cam} stopped: its feeder panicked ({})",
                        panic_text(e)
                    ),
                );
            }
        }
    }
    shared.stopping.store(true, Ordering::Relaxed);
    shared.tell_all(&Message::Shutdown {
        reason: "the service is stopping".into(),
    });
    let _ = accept_tx.send(false);
    let served = shared.next_id.load(Ordering::Relaxed);
    if tokio::time::timeout_at(deadline, async {
        while tasks.join_next().await.is_some() {}
    })
    .await
    .is_err()
    {
        log::warn!("some clients did not finish reading in {grace:?}; closing them");
        tasks.abort_all();
    }
    drop(socket_file);
    let stats = shared.handle.stats();
    Ok(ServiceReport {
        stats,
        clients: served,
        faults,
    })
}

/// Logs a fault, tells every client, records it for the report.
fn fault(sh: &Shared, faults: &mut Vec<String>, why: String) {
    log::error!("{why}");
    sh.tell_all(&Message::Error {
        code: code::FAULT,
        message: why.clone(),
    });
    faults.push(why);
}

fn panic_text(e: impl std::any::Any) -> String {
    let e: Box<dyn std::any::Any> = Box::new(e);
    // A JoinError or a thread's panic payload: whatever text it carries.
    if let Some(j) = e.downcast_ref::<tokio::task::JoinError>() {
        return j.to_string();
    }
    if let Some(b) = e.downcast_ref::<Box<dyn std::any::Any + Send>>() {
        if let Some(s) = b.downcast_ref::<&str>() {
            return (*s).to_string();
        }
        if let Some(s) = b.downcast_ref::<String>() {
            return s.clone();
        }
    }
    "a panic".into()
}

fn synthetic_size(spec: &str) -> Option<(u32, u32)> {
    let rest = spec.strip_prefix("synthetic:")?;
    source::parse_size(rest.split(':').nth(1).unwrap_or("640x480"))
}

/// A listening socket: Unix or TCP, one accept loop for both.
trait Listener: Send + 'static {
    type Stream: AsyncRead + AsyncWrite + Send + 'static;
    fn accept_stream(&self) -> impl Future<Output = std::io::Result<(Self::Stream, Peer)>> + Send;
    /// Writes what fits without waiting (a refusal to a client over the limit).
    fn try_write(s: &Self::Stream, b: &[u8]);
}

impl Listener for UnixListener {
    type Stream = tokio::net::UnixStream;
    async fn accept_stream(&self) -> std::io::Result<(Self::Stream, Peer)> {
        let (s, _) = self.accept().await?;
        let peer = match s.peer_cred() {
            Ok(c) => Peer::Unix {
                uid: c.uid(),
                gid: c.gid(),
                pid: c.pid(),
            },
            Err(_) => Peer::Unknown,
        };
        Ok((s, peer))
    }
    fn try_write(s: &Self::Stream, b: &[u8]) {
        let _ = s.try_write(b);
    }
}

impl Listener for TcpListener {
    type Stream = tokio::net::TcpStream;
    async fn accept_stream(&self) -> std::io::Result<(Self::Stream, Peer)> {
        let (s, a) = self.accept().await?;
        let _ = s.set_nodelay(true); // frame messages are small and latency matters
        Ok((s, Peer::Tcp(a)))
    }
    fn try_write(s: &Self::Stream, b: &[u8]) {
        let _ = s.try_write(b);
    }
}

/// Takes clients until `stop` changes, then waits for the ones it took to finish.
/// Finished clients are reaped as they end; accept errors (out of file descriptors, say)
/// back off, with one log line per burst.
async fn accept_clients<L: Listener>(
    listener: L,
    sh: Arc<Shared>,
    mut stop: watch::Receiver<bool>,
) {
    let mut conns = tokio::task::JoinSet::new();
    let mut errors = 0u64;
    let mut backoff = Duration::from_millis(10);
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            Some(_) = conns.join_next(), if !conns.is_empty() => {}
            a = listener.accept_stream() => match a {
                Ok((s, peer)) => {
                    if errors > 0 {
                        log::warn!("accept works again after {errors} errors");
                        errors = 0;
                        backoff = Duration::from_millis(10);
                    }
                    match admit(&sh, peer) {
                        Ok(slot) => {
                            let (sh, stop) = (sh.clone(), stop.clone());
                            conns.spawn(async move {
                                client(s, peer, sh, stop).await;
                                drop(slot);
                            });
                        }
                        Err(why) => {
                            log::debug!("a client ({peer}) refused: {why}");
                            L::try_write(&s, &protocol::encode(&Message::Error {
                                code: code::BUSY,
                                message: why,
                            }));
                        }
                    }
                }
                Err(e) => {
                    if errors == 0 {
                        log::warn!("accept: {e}; backing off (further errors not logged until it works)");
                    }
                    errors += 1;
                    tokio::select! {
                        _ = stop.changed() => break,
                        _ = tokio::time::sleep(backoff) => {}
                    }
                    backoff = (backoff * 2).min(Duration::from_secs(1));
                }
            },
        }
    }
    while conns.join_next().await.is_some() {}
}

/// A client's name as logged: cut and escaped.
fn printable(name: &str) -> String {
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
enum Stage {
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
struct Budget {
    rate: f64,
    tokens: f64,
    at: Instant,
}

impl Budget {
    fn new(rate: f64) -> Self {
        Budget {
            rate,
            tokens: 2.0 * rate,
            at: Instant::now(),
        }
    }

    /// Spends one message; `false` once the client is over its budget.
    fn spend(&mut self) -> bool {
        let now = Instant::now();
        let refill = (now - self.at).as_secs_f64() * self.rate;
        self.tokens = (self.tokens + refill).min(2.0 * self.rate);
        self.at = now;
        self.tokens -= 1.0;
        self.tokens >= 0.0
    }
}

async fn client<S: AsyncRead + AsyncWrite + Send + 'static>(
    stream: S,
    peer: Peer,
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

fn error_code(e: &protocol::ProtocolError) -> u16 {
    match e {
        protocol::ProtocolError::Length(_)
        | protocol::ProtocolError::TooLong { .. }
        | protocol::ProtocolError::TooMany { .. } => code::TOO_LARGE,
        _ => code::MALFORMED,
    }
}

/// What a client's writer needs besides its channels (not the slot: the channels close
/// when the slot goes, and that ends the writer).
struct Writing {
    sh: Arc<Shared>,
    counts: Arc<ClientCounts>,
    stats_pending: Arc<AtomicBool>,
    deadline: Duration,
    id: u64,
}

/// Writes within the deadline; `false` if the client is gone or does not read.
async fn put<W: AsyncWrite + Unpin>(wr: &mut W, b: &[u8], w: &Writing) -> bool {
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

async fn writer<W: AsyncWrite + Send + Unpin>(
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
                    ok = put(&mut wr, &protocol::encode(&m), &w).await;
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
