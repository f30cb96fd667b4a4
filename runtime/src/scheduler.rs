//! The scheduler: frames from one or more cameras onto N cores.
//!
//! ```text
//!  submit ─▶ [input queue, bounded] ─▶ dispatcher ─▶ core 0 worker ─┐
//!                                          │      ─▶ core 1 worker ─┤ events
//!                                          ◀──────────────────────────┘
//!                                          └─▶ reorder per camera ─▶ [result queue, bounded] ─▶ consumer
//! ```
//!
//! - **Assignment**: a shared pool (any idle core takes the next frame) or per camera
//!   (camera `c` runs on core `c mod N`, so each stream keeps its own core).
//! - **Order**: results leave in submission order per camera, whatever core finished first.
//! - **Accounting**: every submitted frame comes out once: corners, a `dropped` record (the
//!   drop-oldest policy) or an `error` record.
//! - **Failures**: a core that fails a frame is reset and the frame retried on it once; if it
//!   fails again the core becomes *suspect* (kept out of the pool, not yet retired) and the
//!   frame goes to another core. If a core fails it the same way as an earlier one, the
//!   frame is at fault: it gets an error record and those cores go back to the pool
//!   ([`CoreStats::cleared`]), a suspect that failed it another way is retired. If a core
//!   runs it, its suspects are taken out of the pool (reported in [`Stats`] and the log); a
//!   failure unlike every earlier one makes that core a suspect too. With no other core to
//!   ask, a core that fails twice is retired at once. Only when no core is left do frames get
//!   error records.
//!
//! ```
//! use harrier_runtime::backend::SoftwareBackend;
//! use harrier_runtime::frame::Frame;
//! use harrier_runtime::scheduler::{Job, Scheduler, SchedulerConfig};
//!
//! let (submit, results, handle) =
//!     Scheduler::start(&SoftwareBackend::sim(), SchedulerConfig::with_cores(2)).unwrap();
//! let feeder = std::thread::spawn(move || {
//!     for seq in 0..4 {
//!         let frame = Frame::new(32, 32, vec![0; 32 * 32]).unwrap();
//!         submit.submit(Job::new(0, seq, frame)).unwrap();
//!     }
//! }); // dropping the submitter ends the run
//! let seqs: Vec<u64> = results.map(|r| r.seq).collect();
//! assert_eq!(seqs, [0, 1, 2, 3]);
//! feeder.join().unwrap();
//! assert_eq!(handle.join().completed, 4);
//! ```

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};

use crossbeam_channel::{
    bounded, never, select, unbounded, Receiver, Sender, TryRecvError, TrySendError,
};
use harrier_sim::{spec, Config};

use crate::backend::{Backend, BackendError, Core, CoreError, FailureKind};
use crate::detection::Detection;
use crate::frame::Frame;
use crate::queue::{Policy, ResultQueue};
use crate::result::{DropReason, FrameResult, Outcome, Timings};
use crate::vo::{AdaptiveConfig, AdaptiveThreshold, Selection};

/// A frame, or where to get it: files are decoded on the core's worker thread, so an
/// offline run decodes in parallel and the pixels go straight to the core that uses them.
#[derive(Debug)]
pub enum FrameInput {
    /// The pixels.
    Ready(Frame),
    /// An image file to load.
    File(PathBuf),
    /// The source could not give this frame (it comes out as an error record).
    Failed(String),
}

impl FrameInput {
    fn load(self) -> Result<Frame, String> {
        match self {
            FrameInput::Ready(f) => Ok(f),
            FrameInput::File(p) => Frame::load(&p).map_err(|e| format!("{e:#}")),
            FrameInput::Failed(e) => Err(e),
        }
    }
}

/// One frame to run.
#[derive(Debug)]
pub struct Job {
    /// Camera (stream) id.
    pub camera: u32,
    /// Sequence number within the camera (also given to the core as its frame number).
    pub seq: u64,
    /// Where it came from.
    pub source: String,
    /// When it was captured.
    pub capture: SystemTime,
    /// The pixels.
    pub input: FrameInput,
}

impl Job {
    /// A frame captured now.
    pub fn new(camera: u32, seq: u64, frame: Frame) -> Self {
        Job {
            camera,
            seq,
            source: format!("camera{camera}"),
            capture: SystemTime::now(),
            input: FrameInput::Ready(frame),
        }
    }
}

/// How frames are spread over cores.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    clap::ValueEnum,
    serde::Deserialize,
    serde::Serialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Assignment {
    /// Any idle core takes the next frame (one fast camera on all cores).
    #[default]
    Pool,
    /// Camera `c` runs on core `c mod N` (one core per camera).
    PerCamera,
}

/// The core registers every frame runs with (the size comes from the frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Score threshold (hw/SPEC.md §4).
    pub threshold: u32,
    /// Harris k, Q0.16.
    pub k: u32,
    /// Hardware corner cap (MAX_CORNERS).
    pub max_corners: u32,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            threshold: spec::DEFAULT_THRESHOLD,
            k: spec::DEFAULT_K,
            max_corners: spec::DEFAULT_MAX_CORNERS,
        }
    }
}

/// How the scheduler runs.
#[derive(Debug, Clone)]
pub struct SchedulerConfig {
    /// Cores to open (5 for the FPGA).
    pub cores: usize,
    /// Pool or per camera.
    pub assignment: Assignment,
    /// Frames waiting for a core, at most.
    pub queue_depth: usize,
    /// Results waiting for the consumer, at most.
    pub output_depth: usize,
    /// What a full queue does.
    pub policy: Policy,
    /// Core registers.
    pub settings: Settings,
    /// Corner selection for a VO consumer.
    pub selection: Selection,
    /// Adaptive threshold (replaces `settings.threshold` after the first frames).
    pub adaptive: Option<AdaptiveConfig>,
    /// Hand each frame's pixels to the consumer with its result ([`FrameResult::frame`]).
    pub keep_frames: bool,
}

impl SchedulerConfig {
    /// Defaults with `cores` cores: a pool, queues of 2 frames per core, blocking.
    pub fn with_cores(cores: usize) -> Self {
        SchedulerConfig {
            cores,
            assignment: Assignment::Pool,
            queue_depth: 2 * cores.max(1),
            output_depth: 2 * cores.max(1),
            policy: Policy::Block,
            settings: Settings::default(),
            selection: Selection::default(),
            adaptive: None,
            keep_frames: false,
        }
    }
}

impl Default for SchedulerConfig {
    fn default() -> Self {
        Self::with_cores(5)
    }
}

/// One core's record.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct CoreStats {
    /// Core index.
    pub id: usize,
    /// Frames it finished.
    pub frames: u64,
    /// Frames it failed (each after a reset and a retry).
    pub failures: u64,
    /// Of those, frames that failed the same way on another core too: the frame's fault,
    /// not the core's (the core went back to the pool).
    pub cleared: u64,
    /// Resets it had.
    pub resets: u64,
    /// Time on frames.
    pub busy: Duration,
    /// Why it was taken out of the pool, if it was.
    pub retired: Option<String>,
}

/// Counts for a run; every submitted frame ends in exactly one of
/// `completed`, `dropped_queue`, `dropped_consumer`, `errors`.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct Stats {
    /// Frames submitted.
    pub submitted: u64,
    /// Frames with corners handed on.
    pub completed: u64,
    /// Frames dropped because the input queue was full (drop-oldest).
    pub dropped_queue: u64,
    /// Frames dropped because the consumer was slow (drop-oldest).
    pub dropped_consumer: u64,
    /// Frames with an error record.
    pub errors: u64,
    /// Corners handed on.
    pub corners: u64,
    /// Per core.
    pub cores: Vec<CoreStats>,
}

impl Stats {
    /// Frames accounted for so far.
    pub fn accounted(&self) -> u64 {
        self.completed + self.dropped_queue + self.dropped_consumer + self.errors
    }
    /// Cores still in the pool.
    pub fn active_cores(&self) -> usize {
        self.cores.iter().filter(|c| c.retired.is_none()).count()
    }
}

/// The submission has nowhere to go (the scheduler has stopped).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the scheduler has stopped")]
pub struct Closed;

#[derive(Debug)]
struct Meta {
    camera: u32,
    seq: u64,
    ticket: u64,
    source: String,
    capture: SystemTime,
    submitted: Instant,
    threshold: u32,
}

impl Meta {
    fn result(self, outcome: Outcome) -> (u64, Instant, FrameResult) {
        (
            self.ticket,
            self.submitted,
            FrameResult {
                camera: self.camera,
                seq: self.seq,
                source: self.source,
                capture: self.capture,
                width: 0,
                height: 0,
                threshold: self.threshold,
                outcome,
                timings: Timings::default(),
                core: None,
                frame: None,
            },
        )
    }
}

#[derive(Debug)]
struct Ticketed {
    meta: Meta,
    input: FrameInput,
    failed_on: Vec<usize>,
}

#[derive(Debug)]
enum Event {
    Done {
        core: usize,
        meta: Meta,
        started: Instant,
        on_core: Duration,
        width: u32,
        height: u32,
        outcome: Outcome,
        frame: Option<Frame>,
        /// The core's resets so far.
        resets: u64,
    },
    Failed {
        core: usize,
        job: Ticketed,
        error: CoreError,
        resets: u64,
    },
    Dropped {
        meta: Meta,
        reason: DropReason,
    },
}

/// Puts frames into the scheduler. Clone it for several feeding threads; the run ends
/// when every clone is dropped. Frames of one camera should come from one thread.
#[derive(Debug, Clone)]
pub struct Submitter {
    tx: Sender<Ticketed>,
    /// For drop-oldest: the submitter takes the oldest waiting frame out itself.
    steal: Option<Receiver<Ticketed>>,
    events: Sender<Event>,
    tickets: Arc<Mutex<HashMap<u32, u64>>>,
    stats: Arc<Mutex<Stats>>,
    settings: Settings,
    adaptive: Option<Arc<AdaptiveThreshold>>,
}

impl Submitter {
    /// Submits a frame. Under [`Policy::Block`] waits while the input queue is full; under
    /// [`Policy::DropOldest`] drops the oldest waiting frame instead (it comes out as a
    /// `dropped` record, in order).
    pub fn submit(&self, job: Job) -> Result<(), Closed> {
        let ticket = {
            let mut t = self.tickets.lock().expect("ticket lock");
            let n = t.entry(job.camera).or_insert(0);
            *n += 1;
            *n - 1
        };
        let threshold = match &self.adaptive {
            Some(a) => a.threshold_for(job.camera, ticket),
            None => self.settings.threshold,
        };
        self.stats.lock().expect("stats lock").submitted += 1;
        let mut t = Ticketed {
            meta: Meta {
                camera: job.camera,
                seq: job.seq,
                ticket,
                source: job.source,
                capture: job.capture,
                submitted: Instant::now(),
                threshold,
            },
            input: job.input,
            failed_on: Vec::new(),
        };
        match &self.steal {
            None => self.tx.send(t).map_err(|_| Closed),
            Some(steal) => loop {
                match self.tx.try_send(t) {
                    Ok(()) => return Ok(()),
                    Err(TrySendError::Disconnected(_)) => return Err(Closed),
                    Err(TrySendError::Full(back)) => {
                        t = back;
                        if let Ok(old) = steal.try_recv() {
                            self.events
                                .send(Event::Dropped {
                                    meta: old.meta,
                                    reason: DropReason::QueueFull,
                                })
                                .map_err(|_| Closed)?;
                        }
                    }
                }
            },
        }
    }
}

/// The results, in order per camera. Iterate it (blocking) or turn it into an async
/// [`Stream`](futures::Stream) with [`Results::into_stream`].
#[derive(Debug)]
pub struct Results {
    q: Arc<ResultQueue>,
}

impl Results {
    /// The next result, waiting; `None` when the run is over.
    pub fn recv(&self) -> Option<FrameResult> {
        self.q.recv()
    }
    /// The next result, awaiting; `None` when the run is over.
    pub async fn recv_async(&self) -> Option<FrameResult> {
        self.q.recv_async().await
    }
    /// An async stream of the results.
    pub fn into_stream(self) -> impl futures::Stream<Item = FrameResult> + Send + Unpin {
        Box::pin(futures::stream::unfold(self, |r| async move {
            let x = r.recv_async().await?;
            Some((x, r))
        }))
    }
}

impl Iterator for Results {
    type Item = FrameResult;
    fn next(&mut self) -> Option<FrameResult> {
        self.recv()
    }
}

impl Drop for Results {
    fn drop(&mut self) {
        self.q.disconnect();
    }
}

/// The running scheduler: its counters, and the end of the run.
#[derive(Debug)]
pub struct Handle {
    stats: Arc<Mutex<Stats>>,
    output: Arc<ResultQueue>,
    dispatcher: Option<JoinHandle<()>>,
}

impl Handle {
    /// The counters now.
    pub fn stats(&self) -> Stats {
        let mut s = self.stats.lock().expect("stats lock").clone();
        s.dropped_consumer = self.output.dropped();
        s.completed -= s.dropped_consumer.min(s.completed);
        s
    }
    /// Waits for the run to end (every submitter dropped, every frame out) and returns the
    /// final counters.
    pub fn join(mut self) -> Stats {
        if let Some(j) = self.dispatcher.take() {
            let _ = j.join();
        }
        self.stats()
    }
}

/// Starts a scheduler on a backend.
#[derive(Debug)]
pub struct Scheduler;

impl Scheduler {
    /// Opens `cfg.cores` cores of `backend` and starts the dispatcher and one worker
    /// thread per core.
    pub fn start(
        backend: &dyn Backend,
        cfg: SchedulerConfig,
    ) -> Result<(Submitter, Results, Handle), BackendError> {
        let mut cores = backend.open(cfg.cores.max(1))?;
        // The registers are checked once, here: a frame that cannot run because of them
        // would otherwise fail on every core in turn and retire them all.
        let probe = Config::new(64, 64)
            .with_threshold(cfg.settings.threshold)
            .with_k(cfg.settings.k)
            .with_max_corners(cfg.settings.max_corners);
        if let Some(c) = cores.first_mut() {
            c.check(&probe).map_err(|e| BackendError::Settings {
                backend: backend.name(),
                message: match e {
                    CoreError::BadFrame { message, .. }
                    | CoreError::Device { message, .. }
                    | CoreError::Driver { message, .. } => message,
                    e => e.to_string(),
                },
            })?;
        }
        Self::start_with(cores, cfg)
    }

    /// Starts on cores opened already. If the OS refuses a thread, the threads started
    /// already end (their channels close) and the cores are dropped.
    pub fn start_with(
        cores: Vec<Box<dyn Core>>,
        cfg: SchedulerConfig,
    ) -> Result<(Submitter, Results, Handle), BackendError> {
        let (tx, rx) = bounded::<Ticketed>(cfg.queue_depth.max(1));
        let (ev_tx, ev_rx) = unbounded::<Event>();
        let output = ResultQueue::new(cfg.output_depth, cfg.policy);
        let stats = Arc::new(Mutex::new(Stats {
            cores: (0..cores.len())
                .map(|id| CoreStats {
                    id,
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        }));
        let adaptive = cfg
            .adaptive
            .map(|a| Arc::new(AdaptiveThreshold::new(a, cfg.settings.threshold)));
        let mut slots = Vec::new();
        for (i, core) in cores.into_iter().enumerate() {
            // A core that holds several frames gets one more, waiting at its worker: the
            // worker submits it as soon as a frame is done, before the dispatcher hears.
            let depth = core.depth().max(1);
            let room = if depth > 1 { depth + 1 } else { 1 };
            let (wtx, wrx) = bounded::<Ticketed>(room);
            let ev = ev_tx.clone();
            let settings = cfg.settings;
            let selection = cfg.selection;
            let keep = cfg.keep_frames;
            let join = spawn(format!("harrier-core{i}"), move || {
                worker(i, core, wrx, ev, settings, selection, keep)
            })?;
            slots.push(Slot {
                tx: Some(wtx),
                queued: 0,
                room,
                join: Some(join),
                suspect: None,
            });
        }
        let mut d = Dispatcher {
            slots,
            held: VecDeque::new(),
            held_cap: cfg.queue_depth.max(1),
            assignment: cfg.assignment,
            camera_core: HashMap::new(),
            reorder: HashMap::new(),
            output: output.clone(),
            adaptive: adaptive.clone(),
            stats: stats.clone(),
            inflight: 0,
            next_core: 0,
        };
        let steal = (cfg.policy == Policy::DropOldest).then(|| rx.clone());
        let ev_keep = ev_tx.clone();
        let dispatcher = spawn("harrier-dispatch".into(), move || {
            d.run(rx, ev_rx);
            drop(ev_keep);
        })?;
        let submitter = Submitter {
            tx,
            steal,
            events: ev_tx,
            tickets: Arc::new(Mutex::new(HashMap::new())),
            stats: stats.clone(),
            settings: cfg.settings,
            adaptive,
        };
        Ok((
            submitter,
            Results { q: output.clone() },
            Handle {
                stats,
                output,
                dispatcher: Some(dispatcher),
            },
        ))
    }
}

/// Starts a named thread; the OS's refusal is an error, not a panic.
pub(crate) fn spawn<T: Send + 'static>(
    name: String,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<std::thread::JoinHandle<T>, BackendError> {
    std::thread::Builder::new()
        .name(name.clone())
        .spawn(f)
        .map_err(|source| BackendError::Thread {
            thread: name,
            source,
        })
}

fn worker(
    id: usize,
    core: Box<dyn Core>,
    rx: Receiver<Ticketed>,
    events: Sender<Event>,
    settings: Settings,
    selection: Selection,
    keep_frames: bool,
) {
    let depth = core.depth();
    let mut w = Worker {
        id,
        core,
        events,
        settings,
        selection,
        keep_frames,
        resets: 0,
    };
    if depth <= 1 {
        for t in rx {
            if let Some(job) = w.take(t) {
                let res = w.guarded(|c| c.detect(&job.frame, &job.cfg, job.number));
                let since = job.started;
                w.finish(job, res, since);
            }
        }
    } else {
        w.run_queued(rx, depth);
    }
}

/// A core's worker thread: it runs the frames the dispatcher gives it and reports each.
struct Worker {
    id: usize,
    core: Box<dyn Core>,
    events: Sender<Event>,
    settings: Settings,
    selection: Selection,
    keep_frames: bool,
    resets: u64,
}

/// A frame a worker took: decoded, with its registers.
struct Taken {
    meta: Meta,
    failed_on: Vec<usize>,
    frame: Frame,
    cfg: Config,
    number: u32,
    started: Instant,
}

impl Worker {
    /// Decodes the frame (a file that does not decode is its error record).
    fn take(&self, t: Ticketed) -> Option<Taken> {
        let started = Instant::now();
        let frame = match t.input.load() {
            Ok(f) => f,
            Err(e) => {
                self.send_done(
                    t.meta,
                    started,
                    Duration::ZERO,
                    (0, 0),
                    Outcome::Error(e),
                    None,
                );
                return None;
            }
        };
        let cfg = Config::new(frame.width, frame.height)
            .with_threshold(t.meta.threshold)
            .with_k(self.settings.k)
            .with_max_corners(self.settings.max_corners);
        Some(Taken {
            number: t.meta.seq as u32,
            meta: t.meta,
            failed_on: t.failed_on,
            frame,
            cfg,
            started,
        })
    }

    /// Calls the core; a panic in the backend is the core's error.
    fn guarded<R>(
        &mut self,
        f: impl FnOnce(&mut Box<dyn Core>) -> Result<R, CoreError>,
    ) -> Result<R, CoreError> {
        match std::panic::catch_unwind(AssertUnwindSafe(|| f(&mut self.core))) {
            Ok(r) => r,
            Err(_) => Err(CoreError::Device {
                core: self.id,
                message: "the backend panicked".into(),
            }),
        }
    }

    /// Reports a frame's result. A failure (not the frame's own refusal) resets the core
    /// and runs the frame again once; a second failure goes to the dispatcher. `since`:
    /// when the core began on it (its time on the core runs from then).
    fn finish(&mut self, job: Taken, mut res: Result<Detection, CoreError>, since: Instant) {
        if let Err(e) = &res {
            if !matches!(e, CoreError::BadFrame { .. }) {
                log::warn!("core {}: {e}; resetting and retrying the frame", self.id);
                self.resets += 1;
                res = match self.guarded(|c| c.reset()) {
                    Ok(()) => self.guarded(|c| c.detect(&job.frame, &job.cfg, job.number)),
                    Err(e) => Err(e),
                };
            }
        }
        let on_core = since.elapsed();
        let size = (job.frame.width, job.frame.height);
        let (outcome, frame) = match res {
            Ok(mut det) => {
                self.selection.apply(&mut det);
                (Outcome::Corners(det), self.keep_frames.then_some(job.frame))
            }
            Err(CoreError::BadFrame { message, .. }) => (Outcome::Error(message), None),
            Err(error) => {
                // The core stays open: the dispatcher retires it (closing this channel)
                // or, if the frame was at fault, gives it frames again.
                let _ = self.events.send(Event::Failed {
                    core: self.id,
                    job: Ticketed {
                        meta: job.meta,
                        input: FrameInput::Ready(job.frame),
                        failed_on: job.failed_on,
                    },
                    error,
                    resets: self.resets,
                });
                return;
            }
        };
        self.send_done(job.meta, job.started, on_core, size, outcome, frame);
    }

    /// Reports a frame's outcome (the receiver may be gone at shutdown).
    fn send_done(
        &self,
        meta: Meta,
        started: Instant,
        on_core: Duration,
        (width, height): (u32, u32),
        outcome: Outcome,
        frame: Option<Frame>,
    ) {
        let _ = self.events.send(Event::Done {
            core: self.id,
            meta,
            started,
            on_core,
            width,
            height,
            outcome,
            frame,
            resets: self.resets,
        });
    }

    /// A core that holds `depth` frames: the next frame is submitted while the core
    /// computes the current one, so that its input is ready when the core is (the fpga
    /// backend: the PL never waits for the host).
    fn run_queued(&mut self, rx: Receiver<Ticketed>, depth: usize) {
        let mut flying: VecDeque<Taken> = VecDeque::new();
        let mut last_done = Instant::now();
        let mut open = true;
        loop {
            if open && flying.len() < depth {
                let next = if flying.is_empty() {
                    rx.recv().ok()
                } else {
                    match rx.try_recv() {
                        Ok(t) => Some(t),
                        Err(TryRecvError::Empty) => None,
                        Err(TryRecvError::Disconnected) => {
                            open = false;
                            None
                        }
                    }
                };
                if flying.is_empty() && next.is_none() {
                    return;
                }
                if let Some(t) = next {
                    let Some(job) = self.take(t) else { continue };
                    // New registers wait for the frames in flight under the old ones; a
                    // frame the core holds fewer of (a large one) waits for room.
                    if flying.back().is_some_and(|f| f.cfg != job.cfg) {
                        self.complete_all(&mut flying, &mut last_done);
                    }
                    let room = self.core.depth_for(&job.cfg).clamp(1, depth);
                    while flying.len() >= room {
                        self.complete_front(&mut flying, &mut last_done);
                    }
                    match self.guarded(|c| c.submit(&job.frame, &job.cfg, job.number)) {
                        Ok(()) => flying.push_back(job),
                        Err(e) => {
                            // Its retry resets the core: the frames ahead finish first.
                            self.complete_all(&mut flying, &mut last_done);
                            self.finish(job, Err(e), Instant::now());
                            last_done = Instant::now();
                        }
                    }
                    continue;
                }
            }
            if flying.is_empty() {
                return;
            }
            self.complete_front(&mut flying, &mut last_done);
        }
    }

    fn complete_all(&mut self, flying: &mut VecDeque<Taken>, last_done: &mut Instant) {
        while !flying.is_empty() {
            self.complete_front(flying, last_done);
        }
    }

    /// Takes the oldest frame's result. Its time on the core runs from when the frame
    /// ahead was done (it waited behind it before that).
    fn complete_front(&mut self, flying: &mut VecDeque<Taken>, last_done: &mut Instant) {
        let job = flying.pop_front().expect("a frame in flight");
        let since = job.started.max(*last_done);
        let res = self.guarded(|c| c.complete());
        if matches!(&res, Err(e) if !matches!(e, CoreError::BadFrame { .. })) {
            // The retry resets the core, which would lose the frames behind: they finish
            // first (the core runs them again after its own fault).
            *last_done = Instant::now();
            self.complete_all(flying, last_done);
        }
        self.finish(job, res, since);
        *last_done = Instant::now();
    }
}

#[derive(Debug)]
struct Slot {
    tx: Option<Sender<Ticketed>>,
    /// Frames given to the core and not yet back.
    queued: usize,
    /// How many it may be given at once: [`Core::depth`], and one more waiting at its
    /// worker if that is more than one.
    room: usize,
    join: Option<JoinHandle<()>>,
    /// Out of the pool while another core runs the frame it failed.
    suspect: Option<Suspect>,
}

/// A core that failed a frame twice, waiting for another core's verdict on that frame.
#[derive(Debug)]
struct Suspect {
    camera: u32,
    ticket: u64,
    error: String,
    /// How it failed ([`CoreError::kind`]): another core failing the frame so convicts the frame.
    kind: FailureKind,
}

#[derive(Debug, Default)]
struct Reorder {
    next: u64,
    waiting: BTreeMap<u64, (Instant, FrameResult)>,
}

#[derive(Debug)]
struct Dispatcher {
    slots: Vec<Slot>,
    held: VecDeque<Ticketed>,
    held_cap: usize,
    assignment: Assignment,
    camera_core: HashMap<u32, usize>,
    reorder: HashMap<u32, Reorder>,
    output: Arc<ResultQueue>,
    adaptive: Option<Arc<AdaptiveThreshold>>,
    stats: Arc<Mutex<Stats>>,
    inflight: usize,
    next_core: usize,
}

impl Dispatcher {
    fn alive(&self, i: usize) -> bool {
        self.slots[i].tx.is_some()
    }

    /// Alive and in the pool (not suspect).
    fn usable(&self, i: usize) -> bool {
        self.alive(i) && self.slots[i].suspect.is_none()
    }

    /// The core can take another frame now.
    fn has_room(&self, i: usize) -> bool {
        self.slots[i].queued < self.slots[i].room
    }

    fn any_usable(&self) -> bool {
        (0..self.slots.len()).any(|i| self.usable(i))
    }

    /// The core for a frame now, if one is free.
    fn pick(&mut self, camera: u32, failed_on: &[usize]) -> Option<usize> {
        let n = self.slots.len();
        match self.assignment {
            Assignment::Pool => {
                // Round robin from the core after the last one given a frame, so that
                // every core is used (and a sick one is found) even when one could do all;
                // an idle core first, then one with room for a frame behind its current.
                let order = (0..n).map(|k| (self.next_core + k) % n);
                let ok = |i: usize| self.usable(i) && !failed_on.contains(&i);
                let c = order
                    .clone()
                    .find(|&i| ok(i) && self.slots[i].queued == 0)
                    .or_else(|| order.clone().find(|&i| ok(i) && self.has_room(i)))?;
                self.next_core = (c + 1) % n;
                Some(c)
            }
            Assignment::PerCamera => {
                let home = *self
                    .camera_core
                    .entry(camera)
                    .or_insert(camera as usize % n);
                let mut c = home;
                if !self.usable(c) || failed_on.contains(&c) {
                    // Its core is gone (the camera moves for good) or suspect, or failed
                    // this frame (this frame goes to the next live one).
                    c = (1..=n)
                        .map(|k| (home + k) % n)
                        .find(|&i| self.usable(i) && !failed_on.contains(&i))?;
                    if !self.alive(home) {
                        self.camera_core.insert(camera, c);
                    }
                }
                self.has_room(c).then_some(c)
            }
        }
    }

    /// A frame no live core can take.
    fn hopeless(&self, t: &Ticketed) -> bool {
        !(0..self.slots.len()).any(|i| self.usable(i) && !t.failed_on.contains(&i))
    }

    fn dispatch_held(&mut self) {
        let mut i = 0;
        while i < self.held.len() {
            if self.hopeless(&self.held[i]) {
                let t = self.held.remove(i).expect("index");
                let why = if t.failed_on.is_empty() {
                    "no core left in the pool".to_string()
                } else {
                    format!("failed on cores {:?}; no other core left", t.failed_on)
                };
                let (ticket, sub, r) = t.meta.result(Outcome::Error(why));
                self.complete(ticket, sub, r);
                continue;
            }
            let (camera, failed) = (self.held[i].meta.camera, self.held[i].failed_on.clone());
            let Some(c) = self.pick(camera, &failed) else {
                if self.assignment == Assignment::Pool {
                    break; // nothing free: the rest wait too
                }
                i += 1;
                continue;
            };
            let t = self.held.remove(i).expect("index");
            self.slots[c].queued += 1;
            self.inflight += 1;
            if let Err(e) = self.slots[c].tx.as_ref().expect("live core").send(t) {
                // The worker is gone (it cannot be: it only exits when told).
                self.slots[c].queued -= 1;
                self.inflight -= 1;
                self.held.insert(i, e.into_inner());
                self.slots[c].tx = None;
            }
        }
    }

    fn can_take(&self) -> bool {
        if self.held.len() >= self.held_cap {
            return false;
        }
        match self.assignment {
            Assignment::Pool => {
                !self.any_usable()
                    || (0..self.slots.len()).any(|i| self.usable(i) && self.has_room(i))
            }
            Assignment::PerCamera => true,
        }
    }

    fn handle(&mut self, ev: Event) {
        match ev {
            Event::Done {
                core,
                meta,
                started,
                on_core,
                width,
                height,
                outcome,
                frame,
                resets,
            } => {
                self.slots[core].queued -= 1;
                self.inflight -= 1;
                {
                    let mut s = self.stats.lock().expect("stats lock");
                    s.cores[core].frames += 1;
                    s.cores[core].resets = resets;
                    s.cores[core].busy += on_core;
                }
                // Another core's verdict on a frame a suspect failed: corners convict the
                // suspect; a refusal (an error record) is the frame's fault.
                let cleared = matches!(outcome, Outcome::Error(_));
                for j in self.suspects_for(meta.camera, meta.ticket) {
                    if cleared {
                        self.clear(j);
                    } else if self.slots[j].suspect.is_some() {
                        self.retire_suspect(j, "another core ran the frame it failed");
                    }
                }
                let queued = started.saturating_duration_since(meta.submitted);
                let (ticket, sub, mut r) = meta.result(outcome);
                r.width = width;
                r.height = height;
                r.core = Some(core);
                r.timings.queued = queued;
                r.timings.on_core = on_core;
                r.frame = frame.map(Arc::new);
                self.complete(ticket, sub, r);
            }
            Event::Failed {
                core,
                mut job,
                error,
                resets,
            } => {
                self.slots[core].queued -= 1;
                self.inflight -= 1;
                {
                    let mut s = self.stats.lock().expect("stats lock");
                    s.cores[core].failures += 1;
                    s.cores[core].resets = resets;
                }
                let kind = error.kind();
                // Every core that failed this frame before waits as a suspect (with its own
                // failure). One that failed it the same way convicts the frame, whichever
                // order the cores came in: the frame gets an error record, those cores go
                // back, and a suspect that failed it differently is retired (its failure was
                // its own). A failure unlike every earlier one is no verdict yet: this core
                // waits too, and the frame goes on to another.
                let suspects = self.suspects_for(job.meta.camera, job.meta.ticket);
                let same = |s: &Slot| s.suspect.as_ref().is_some_and(|x| x.kind == kind);
                if let Some(&j) = suspects.iter().find(|&&j| same(&self.slots[j])) {
                    log::warn!(
                        "cores {j} and {core} failed frame {} of camera {} the same way \
                         ({kind}); an error record for the frame, both cores stay",
                        job.meta.seq,
                        job.meta.camera
                    );
                    let (agree, differ): (Vec<usize>, Vec<usize>) =
                        suspects.into_iter().partition(|&i| same(&self.slots[i]));
                    for i in agree {
                        self.clear(i);
                    }
                    for i in differ {
                        if self.slots[i].suspect.is_some() {
                            self.retire_suspect(
                                i,
                                "it failed a frame that two other cores failed the same other way",
                            );
                        }
                    }
                    self.stats.lock().expect("stats lock").cores[core].cleared += 1;
                    let why = format!("failed the same way on two cores: {error}");
                    let (ticket, sub, r) = job.meta.result(Outcome::Error(why));
                    self.complete(ticket, sub, r);
                    return;
                }
                job.failed_on.push(core);
                if !self.usable(core) {
                    // A frame that was queued behind the one that made this core a suspect
                    // (or retired it): it goes on to another core, and the core's verdict
                    // still waits on that first frame.
                    self.held.push_front(job);
                    return;
                }
                let other = (0..self.slots.len()).any(|i| i != core && self.usable(i));
                if other {
                    log::warn!(
                        "core {core} failed twice ({error}); suspect, out of the pool while \
                         another core runs the frame"
                    );
                    self.slots[core].suspect = Some(Suspect {
                        camera: job.meta.camera,
                        ticket: job.meta.ticket,
                        error: error.to_string(),
                        kind,
                    });
                } else {
                    self.retire(core, error.to_string());
                }
                self.held.push_front(job);
            }
            Event::Dropped { meta, reason } => {
                let (ticket, sub, r) = meta.result(Outcome::Dropped(reason));
                self.complete(ticket, sub, r);
            }
        }
    }

    /// The suspect cores waiting on this frame.
    fn suspects_for(&self, camera: u32, ticket: u64) -> Vec<usize> {
        (0..self.slots.len())
            .filter(|&i| {
                self.slots[i]
                    .suspect
                    .as_ref()
                    .is_some_and(|x| x.camera == camera && x.ticket == ticket)
            })
            .collect()
    }

    /// The frame was at fault: the suspect goes back to the pool.
    fn clear(&mut self, core: usize) {
        self.slots[core].suspect = None;
        self.stats.lock().expect("stats lock").cores[core].cleared += 1;
    }

    fn retire_suspect(&mut self, core: usize, why: &str) {
        let s = self.slots[core].suspect.take().expect("a suspect");
        log::warn!("core {core}: {why}");
        self.retire(core, s.error);
    }

    /// Takes a core out of the pool for good. With no core left in the
    /// pool, suspects cannot be cleared by anyone: they go too.
    fn retire(&mut self, core: usize, why: String) {
        // Its worker ends once it has reported the frames still queued at it (joined at
        // the end of the run: a frame there may take a timeout or two).
        self.slots[core].tx = None;
        log::error!(
            "core {core} failed twice ({why}); taken out of the pool, {} left",
            (0..self.slots.len()).filter(|&i| self.usable(i)).count()
        );
        self.stats.lock().expect("stats lock").cores[core].retired = Some(why);
        if !self.any_usable() {
            let left: Vec<usize> = (0..self.slots.len())
                .filter(|&i| self.slots[i].suspect.is_some())
                .collect();
            for i in left {
                // Retiring one retires the rest (it finds no core left either).
                if self.slots[i].suspect.is_some() {
                    self.retire_suspect(i, "no core left to clear it");
                }
            }
        }
    }

    fn complete(&mut self, ticket: u64, submitted: Instant, r: FrameResult) {
        let camera = r.camera;
        let ro = self.reorder.entry(camera).or_default();
        ro.waiting.insert(ticket, (submitted, r));
        let mut ready = Vec::new();
        while let Some(x) = ro.waiting.remove(&ro.next) {
            ro.next += 1;
            ready.push(x);
        }
        for (sub, r) in ready {
            self.emit(sub, r);
        }
    }

    fn emit(&mut self, submitted: Instant, mut r: FrameResult) {
        if let Some(a) = &self.adaptive {
            let count = r.detection().map(|d| d.frame.detected);
            a.observe(r.camera, r.threshold, count);
        }
        {
            let mut s = self.stats.lock().expect("stats lock");
            match &r.outcome {
                Outcome::Corners(d) => {
                    s.completed += 1;
                    s.corners += d.corners.len() as u64;
                }
                Outcome::Dropped(_) => s.dropped_queue += 1,
                Outcome::Error(_) => s.errors += 1,
            }
        }
        r.timings.total = submitted.elapsed();
        self.output.push(r);
    }

    fn run(&mut self, input: Receiver<Ticketed>, events: Receiver<Event>) {
        let mut input_open = true;
        let none: Receiver<Ticketed> = never();
        loop {
            self.dispatch_held();
            if !input_open && self.held.is_empty() && self.inflight == 0 {
                break;
            }
            let take = input_open && self.can_take();
            let inp = if take { &input } else { &none };
            select! {
                recv(events) -> ev => if let Ok(ev) = ev { self.handle(ev) },
                recv(inp) -> t => match t {
                    Ok(t) => self.held.push_back(t),
                    Err(_) => input_open = false,
                },
            }
        }
        // Drops that submitters recorded before they went.
        while let Ok(ev) = events.try_recv() {
            self.handle(ev);
        }
        // Anything still out of order (cannot happen: every ticket has come back).
        let rest: Vec<_> = self
            .reorder
            .values_mut()
            .flat_map(|ro| std::mem::take(&mut ro.waiting).into_values())
            .collect();
        for (sub, r) in rest {
            self.emit(sub, r);
        }
        for s in &mut self.slots {
            s.tx = None;
        }
        for s in &mut self.slots {
            if let Some(j) = s.join.take() {
                let _ = j.join();
            }
        }
        self.output.close();
    }
}
