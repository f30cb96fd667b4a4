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
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, UnixListener};
use tokio::sync::{mpsc, watch};
use tokio::time::Instant;

use crate::backend::{self, OpenOptions};
use crate::config::ServiceConfig;
use crate::pipeline::{self, Feed, Plan};
use crate::protocol::{self, code, CameraInfo, Message, MessageReader, ReadError, StatsMsg};
use crate::ring::RingWriter;
use crate::scheduler::{Handle, SchedulerConfig, Stats};
use crate::source;

mod admission;
mod client;
mod distribute;
mod listen;
#[cfg(test)]
mod tests;

use admission::*;
use client::*;
pub use listen::Listeners;
use listen::*;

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
    /// The largest patch a client may ask for (0: none).
    max_patch: u8,
    /// Each camera's frame ring (none with `service.ring_slots` = 0, or if the memfd
    /// could not be made: then why).
    rings: HashMap<u32, Result<RingWriter, String>>,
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
    let derived = cfg.check()?;
    let (feeds, cameras) = open_cameras(&cfg)?;
    let backend = backend::open(
        cfg.pipeline.backend,
        &OpenOptions {
            device_model: cfg.pipeline.device_model,
            manifest: cfg.pipeline.manifest.clone(),
        },
    )?;
    let scheduler = scheduler_config(&cfg, derived, backend.as_ref());
    let cores = scheduler.cores;
    let pipeline::Parts {
        results,
        handle,
        stop,
        feeders,
    } = pipeline::start(Plan {
        backend: backend.as_ref(),
        scheduler,
        feeds,
    })?
    .into_parts();
    log::info!(
        "serving {} cameras on {} x{cores}",
        cameras.len(),
        backend.name()
    );
    let shared = Arc::new(Shared::new(
        &cfg.service,
        cameras,
        handle,
        listeners.token.clone(),
    ));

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
    let mut run = Serving {
        dist: distribute::spawn(results, shared.clone()),
        dist_done: false,
        feeders: feeders.into_iter().map(Some).collect(),
        faults: Vec::new(),
        shared,
    };
    run.watch(shutdown).await;

    // Shutdown: everything below is bounded by the grace.
    let grace = Duration::from_secs_f64(cfg.service.shutdown_grace_s);
    let deadline = Instant::now() + grace;
    log::info!("shutting down: finishing the frames in flight (grace {grace:?})");
    stop.store(true, Ordering::Relaxed);
    run.finish_frames(deadline, grace).await;
    let Serving { shared, faults, .. } = run;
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

/// The cameras of the configuration: each one's feed and what clients are told of it.
fn open_cameras(cfg: &ServiceConfig) -> Result<(Vec<Feed>, Vec<CameraInfo>), ServiceError> {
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
    Ok((feeds, cameras))
}

/// The scheduler of `[pipeline]`: the cores (the backend's default when not given), the
/// assignment, the queues, the core settings and the VO selection.
fn scheduler_config(
    cfg: &ServiceConfig,
    derived: crate::config::Derived,
    backend: &dyn backend::Backend,
) -> SchedulerConfig {
    let cores = cfg
        .pipeline
        .cores
        .unwrap_or_else(|| backend::default_cores(backend, false));
    let mut sc = SchedulerConfig::with_cores(cores);
    sc.assignment = cfg.pipeline.assignment;
    sc.policy = cfg.pipeline.policy;
    if let Some(d) = cfg.pipeline.queue_depth {
        sc.queue_depth = d;
    }
    sc.settings = derived.settings;
    sc.selection = derived.selection;
    sc.adaptive = derived.adaptive;
    // The pixels stay with the result for the clients that ask for patches, and for the
    // frame rings.
    sc.keep_frames = cfg.service.max_patch > 0 || cfg.service.ring_slots > 0;
    sc
}

impl Shared {
    fn new(
        svc: &crate::config::Listen,
        cameras: Vec<CameraInfo>,
        handle: Handle,
        token: Option<String>,
    ) -> Self {
        let rings = if svc.ring_slots == 0 {
            HashMap::new()
        } else {
            cameras
                .iter()
                .map(|c| {
                    let r = RingWriter::new(c.id, svc.ring_slots, svc.ring_frame_bytes)
                        .map_err(|e| e.to_string());
                    if let Err(e) = &r {
                        log::warn!("camera {}: no frame ring: {e}", c.id);
                    }
                    (c.id, r)
                })
                .collect()
        };
        Shared {
            rings,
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
            token,
            queued_bytes: Arc::new(AtomicUsize::new(0)),
            client_queue_bytes: svc.client_queue_bytes,
            queue_bytes: svc.queue_bytes,
            rate: svc.client_messages_per_s,
            max_patch: svc.max_patch,
            deadlines: Deadlines {
                hello: Duration::from_secs_f64(svc.hello_timeout_s),
                subscribe: Duration::from_secs_f64(svc.subscribe_timeout_s),
                message: Duration::from_secs_f64(svc.message_timeout_s),
                write: Duration::from_secs_f64(svc.write_timeout_s),
            },
        }
    }
}

/// The service between its start and its shutdown: the distributor and the camera
/// feeders it watches, and the faults found.
struct Serving {
    shared: Arc<Shared>,
    dist: tokio::task::JoinHandle<()>,
    dist_done: bool,
    feeders: Vec<Option<(u32, std::thread::JoinHandle<u64>)>>,
    faults: Vec<String>,
}

impl Serving {
    /// Serves until `shutdown`, or until the distributor dies; a feeder that panics is a
    /// fault told to every client.
    async fn watch(&mut self, shutdown: impl Future<Output = ()>) {
        tokio::pin!(shutdown);
        let mut tick = tokio::time::interval(Duration::from_millis(200));
        loop {
            tokio::select! {
                _ = &mut shutdown => break,
                r = &mut self.dist, if !self.dist_done => {
                    self.dist_done = true;
                    if let Err(e) = r {
                        let why = format!("the distributor died ({}); no more frames can be served", panic_text(e));
                        fault(&self.shared, &mut self.faults, why);
                        break;
                    }
                }
                _ = tick.tick() => self.reap_feeders(false),
            }
        }
    }

    /// Joins the feeders that have ended (`all`: and forgets the rest, stuck in a read),
    /// reporting a panic as a fault.
    fn reap_feeders(&mut self, all: bool) {
        for f in self.feeders.iter_mut() {
            if f.as_ref().is_some_and(|(_, h)| h.is_finished()) {
                let (cam, h) = f.take().expect("feeder");
                if let Err(e) = h.join() {
                    let why = format!(
                        "camera {cam} stopped: its feeder panicked ({})",
                        panic_text(e)
                    );
                    fault(&self.shared, &mut self.faults, why);
                }
            } else if all {
                f.take();
            }
        }
    }

    /// After the sources were told to stop: the frames in flight finish and go out, until
    /// `deadline`. The scheduler drains once the feeders have dropped their submitters; a
    /// feeder stuck in a read (a silent FIFO, a camera) is left behind, and so is what it
    /// holds.
    async fn finish_frames(&mut self, deadline: Instant, grace: Duration) {
        if !self.dist_done
            && tokio::time::timeout_at(deadline, &mut self.dist)
                .await
                .is_err()
        {
            let why = format!(
                "the sources or cores did not stop within the grace of {grace:?}; \
                 the frames in flight are abandoned"
            );
            log::warn!("{why}");
            self.faults.push(why);
            self.dist.abort();
        }
        self.reap_feeders(true);
    }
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
