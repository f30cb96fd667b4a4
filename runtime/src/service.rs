//! The feature service (`harrier serve`): the pipeline's results to many clients over a
//! Unix socket (and TCP on loopback), in the protocol of [`crate::protocol`].
//!
//! - Every client has a bounded queue: a slow client loses frames (counted, and told in a
//!   Lagged message), never the others.
//! - A malformed message gets an Error message, then that client alone is disconnected.
//! - Shutdown (the future passed to [`run`], e.g. SIGTERM): the sources stop, the frames in
//!   flight finish and are sent, every client gets a Shutdown message, the socket is removed.

use std::collections::{HashMap, HashSet};
use std::future::Future;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, UnixListener};
use tokio::sync::{mpsc, watch};

use crate::backend::{self, OpenOptions};
use crate::config::ServiceConfig;
use crate::pipeline::{self, Feed};
use crate::protocol::{self, code, CameraInfo, FrameMsg, Message, ReadError, StatsMsg};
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
}

/// The bound sockets (bind first, then [`run`]: a test learns the TCP port this way).
#[derive(Debug)]
pub struct Listeners {
    unix: Option<(UnixListener, PathBuf)>,
    tcp: Option<TcpListener>,
}

impl Listeners {
    /// Binds what the configuration asks for. A stale socket file is replaced.
    pub async fn bind(cfg: &ServiceConfig) -> Result<Listeners, ServiceError> {
        let mut l = Listeners {
            unix: None,
            tcp: None,
        };
        let path = &cfg.service.socket;
        if !path.as_os_str().is_empty() {
            let what = path.display().to_string();
            let err = |source| ServiceError::Listen {
                what: what.clone(),
                source,
            };
            if let Some(dir) = path.parent() {
                if !dir.as_os_str().is_empty() && !dir.exists() {
                    std::fs::create_dir_all(dir).map_err(err)?;
                }
            }
            if std::fs::symlink_metadata(path).is_ok() {
                // Refuse to take over a socket someone is still serving on.
                if std::os::unix::net::UnixStream::connect(path).is_ok() {
                    return Err(err(std::io::Error::new(
                        std::io::ErrorKind::AddrInUse,
                        "another server is listening there",
                    )));
                }
                std::fs::remove_file(path).map_err(err)?;
            }
            let ul = UnixListener::bind(path).map_err(err)?;
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(cfg.socket_mode()?))
                .map_err(err)?;
            l.unix = Some((ul, path.clone()));
        }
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
    Frame(Arc<Vec<u8>>),
}

struct ClientSlot {
    frames: mpsc::Sender<Outgoing>,
    control: mpsc::UnboundedSender<Message>,
    /// `None` until the client subscribes; an empty set is every camera.
    subs: Mutex<Option<HashSet<u32>>>,
    counts: Arc<ClientCounts>,
}

#[derive(Default)]
struct ClientCounts {
    dropped: AtomicU64,
    sent: AtomicU64,
}

struct Shared {
    clients: Mutex<HashMap<u64, Arc<ClientSlot>>>,
    cameras: Vec<CameraInfo>,
    handle: Handle,
    client_queue: usize,
    next_id: AtomicU64,
    stopping: AtomicBool,
}

impl Shared {
    fn stats_for(&self, c: &ClientSlot) -> StatsMsg {
        StatsMsg::new(
            &self.handle.stats(),
            c.counts.sent.load(Ordering::Relaxed),
            c.counts.dropped.load(Ordering::Relaxed),
        )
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
    let feeders = pipeline::spawn_feeds(feeds, submit, stop.clone());
    log::info!(
        "serving {} cameras on {} x{cores}",
        cameras.len(),
        backend.name()
    );

    let shared = Arc::new(Shared {
        clients: Mutex::new(HashMap::new()),
        cameras,
        handle,
        client_queue: cfg.service.client_queue,
        next_id: AtomicU64::new(0),
        stopping: AtomicBool::new(false),
    });

    // Accept loops stop when `accepting` turns false.
    let (accept_tx, accept_rx) = watch::channel(true);
    let mut tasks = tokio::task::JoinSet::new();
    let Listeners { unix, tcp } = listeners;
    let socket_path = unix.as_ref().map(|(_, p)| p.clone());
    if let Some((ul, _)) = unix {
        tasks.spawn(accept_clients(ul, shared.clone(), accept_rx.clone()));
    }
    if let Some(tl) = tcp {
        tasks.spawn(accept_clients(tl, shared.clone(), accept_rx.clone()));
    }

    // The distributor: every result to every subscribed client.
    let dist = {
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
                    if c.frames.try_send(Outgoing::Frame(bytes.clone())).is_err() {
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
                    for c in sh.clients.lock().expect("clients").values() {
                        let _ = c.control.send(msg.clone());
                    }
                }
            }
        })
    };

    shutdown.await;
    log::info!("shutting down: finishing the frames in flight");
    stop.store(true, Ordering::Relaxed);
    let _ = tokio::task::spawn_blocking(move || {
        for f in feeders {
            let _ = f.join();
        }
    })
    .await;
    // The scheduler drains once the feeders have dropped their submitters.
    let _ = dist.await;
    shared.stopping.store(true, Ordering::Relaxed);
    let clients: Vec<Arc<ClientSlot>> = shared
        .clients
        .lock()
        .expect("clients")
        .values()
        .cloned()
        .collect();
    for c in &clients {
        let _ = c.control.send(Message::Shutdown {
            reason: "the service is stopping".into(),
        });
    }
    drop(clients);
    let _ = accept_tx.send(false);
    let grace = Duration::from_secs_f64(cfg.service.shutdown_grace_s.max(0.0));
    let served = shared.next_id.load(Ordering::Relaxed);
    if tokio::time::timeout(grace, async { while tasks.join_next().await.is_some() {} })
        .await
        .is_err()
    {
        log::warn!("some clients did not finish reading in {grace:?}; closing them");
        tasks.abort_all();
    }
    if let Some(p) = socket_path {
        let _ = std::fs::remove_file(p);
    }
    let stats = shared.handle.stats();
    Ok(ServiceReport {
        stats,
        clients: served,
    })
}

fn synthetic_size(spec: &str) -> Option<(u32, u32)> {
    let rest = spec.strip_prefix("synthetic:")?;
    source::parse_size(rest.split(':').nth(1).unwrap_or("640x480"))
}

/// A listening socket: Unix or TCP, one accept loop for both.
trait Listener: Send + 'static {
    type Stream: AsyncRead + AsyncWrite + Send + 'static;
    fn accept_stream(&self) -> impl Future<Output = std::io::Result<Self::Stream>> + Send;
}

impl Listener for UnixListener {
    type Stream = tokio::net::UnixStream;
    async fn accept_stream(&self) -> std::io::Result<Self::Stream> {
        self.accept().await.map(|(s, _)| s)
    }
}

impl Listener for TcpListener {
    type Stream = tokio::net::TcpStream;
    async fn accept_stream(&self) -> std::io::Result<Self::Stream> {
        let (s, _) = self.accept().await?;
        let _ = s.set_nodelay(true); // frame messages are small and latency matters
        Ok(s)
    }
}

/// Takes clients until `stop` changes, then waits for the ones it took to finish.
async fn accept_clients<L: Listener>(
    listener: L,
    sh: Arc<Shared>,
    mut stop: watch::Receiver<bool>,
) {
    let mut conns = tokio::task::JoinSet::new();
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            a = listener.accept_stream() => match a {
                Ok(s) => { conns.spawn(client(s, sh.clone(), stop.clone())); }
                Err(e) => log::warn!("accept: {e}"),
            },
        }
    }
    while conns.join_next().await.is_some() {}
}

async fn client<S: AsyncRead + AsyncWrite + Send + 'static>(
    stream: S,
    sh: Arc<Shared>,
    mut stop: watch::Receiver<bool>,
) {
    let id = sh.next_id.fetch_add(1, Ordering::Relaxed);
    let (mut rd, wr) = tokio::io::split(stream);
    let (ftx, frx) = mpsc::channel(sh.client_queue);
    let (ctx, crx) = mpsc::unbounded_channel();
    let slot = Arc::new(ClientSlot {
        frames: ftx,
        control: ctx.clone(),
        subs: Mutex::new(None),
        counts: Arc::new(ClientCounts::default()),
    });
    let writer = tokio::spawn(writer(wr, frx, crx, slot.counts.clone()));
    let fatal = |code: u16, message: String| {
        log::info!("client {id}: {message}; disconnecting it");
        let _ = ctx.send(Message::Error { code, message });
    };
    let mut hello = false;
    loop {
        let read = tokio::select! {
            r = protocol::read_message(&mut rd) => r,
            _ = stop.wait_for(|v| !*v) => break,
        };
        let msg = match read {
            Ok(Some(m)) => m,
            Ok(None) => break,
            Err(ReadError::Io(_)) => break,
            Err(ReadError::Protocol(e)) => {
                let c = if matches!(e, protocol::ProtocolError::Length(_)) {
                    code::TOO_LARGE
                } else {
                    code::MALFORMED
                };
                fatal(c, e.to_string());
                break;
            }
        };
        match msg {
            Message::Hello { version, client } if !hello => {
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
                log::info!("client {id} ({client}) connected");
                hello = true;
                let _ = ctx.send(Message::Welcome {
                    version: protocol::VERSION,
                    server: format!("harrier {}", env!("CARGO_PKG_VERSION")),
                    cameras: sh.cameras.clone(),
                });
                if sh.stopping.load(Ordering::Relaxed) {
                    let _ = ctx.send(Message::Shutdown {
                        reason: "the service is stopping".into(),
                    });
                    break;
                }
                sh.clients.lock().expect("clients").insert(id, slot.clone());
            }
            _ if !hello => {
                fatal(code::UNEXPECTED, "the first message must be Hello".into());
                break;
            }
            Message::Subscribe { cameras } => {
                let known: HashSet<u32> = sh.cameras.iter().map(|c| c.id).collect();
                let unknown: Vec<u32> = cameras
                    .iter()
                    .copied()
                    .filter(|c| !known.contains(c))
                    .collect();
                if !unknown.is_empty() {
                    let _ = ctx.send(Message::Error {
                        code: code::UNKNOWN_CAMERA,
                        message: format!("no such camera: {unknown:?}"),
                    });
                }
                let set: HashSet<u32> = cameras.into_iter().filter(|c| known.contains(c)).collect();
                let all = set.is_empty() && unknown.is_empty();
                if all || !set.is_empty() {
                    *slot.subs.lock().expect("subs") = Some(set);
                }
            }
            Message::StatsRequest => {
                let _ = ctx.send(Message::Stats(sh.stats_for(&slot)));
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
    }
    sh.clients.lock().expect("clients").remove(&id);
    drop(ctx);
    drop(slot);
    let _ = writer.await;
}

async fn writer<W: AsyncWrite + Send + Unpin>(
    mut wr: W,
    mut frames: mpsc::Receiver<Outgoing>,
    mut control: mpsc::UnboundedReceiver<Message>,
    slot: Arc<ClientCounts>,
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
                Some(m) => {
                    let last = matches!(m, Message::Shutdown { .. } | Message::Error { code: code::MALFORMED | code::VERSION | code::UNEXPECTED | code::TOO_LARGE, .. });
                    if last {
                        // Frames already queued go out before the goodbye.
                        while let Ok(Outgoing::Frame(b)) = frames.try_recv() {
                            if wr.write_all(&b).await.is_err() { break 'outer; }
                            slot.sent.fetch_add(1, Ordering::Relaxed);
                        }
                        frames_open = false;
                    }
                    ok = wr.write_all(&protocol::encode(&m)).await.is_ok();
                }
                None => break,
            },
            f = frames.recv(), if frames_open => match f {
                Some(Outgoing::Frame(b)) => {
                    let d = slot.dropped.load(Ordering::Relaxed);
                    if d > reported {
                        let lag = Message::Lagged { dropped: d - reported, total: d };
                        reported = d;
                        if wr.write_all(&protocol::encode(&lag)).await.is_err() { break; }
                    }
                    ok = wr.write_all(&b).await.is_ok();
                    slot.sent.fetch_add(1, Ordering::Relaxed);
                }
                None => frames_open = false,
            },
        }
    }
    let _ = wr.flush().await;
    let _ = wr.shutdown().await;
}
