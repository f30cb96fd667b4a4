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

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{bounded, unbounded, Receiver, Sender, TrySendError};
use harrier_sim::{spec, Config};

use crate::backend::{Backend, BackendError, Core, CoreError};
use crate::capture::Capture;
use crate::dma_frame::DmaFrame;
use crate::frame::Frame;
use crate::queue::{Policy, ResultQueue};
use crate::result::{DropReason, FrameResult, Outcome, Timings};
use crate::vo::{AdaptiveConfig, AdaptiveThreshold, Selection};

mod dispatch;
mod worker;

use dispatch::{Dispatcher, Slot};
use worker::worker;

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
    /// Pixels a camera captured into DMA memory: a core that reads them there (the fpga
    /// backend) gets them as they are, any other a copy.
    Captured(DmaFrame),
}

impl FrameInput {
    /// The pixels in host memory: a file decoded, a captured frame copied out of its
    /// DMA buffer (its slot goes back to the camera).
    pub fn into_frame(self) -> Result<Frame, String> {
        match self.load(false)? {
            CoreFrame::Host(f) => Ok(f),
            CoreFrame::Dma(_) => unreachable!("load(false) copies a captured frame"),
        }
    }

    /// The frame for a core: a captured one stays in DMA memory if `in_place`.
    fn load(self, in_place: bool) -> Result<CoreFrame, String> {
        match self {
            FrameInput::Ready(f) => Ok(CoreFrame::Host(f)),
            FrameInput::File(p) => Frame::load(&p)
                .map(CoreFrame::Host)
                .map_err(|e| format!("{e:#}")),
            FrameInput::Failed(e) => Err(e),
            FrameInput::Captured(d) if in_place => Ok(CoreFrame::Dma(d)),
            FrameInput::Captured(d) => d
                .to_frame()
                .map(CoreFrame::Host)
                .map_err(|e| format!("{e:#}")),
        }
    }
}

/// A frame as a core takes it: in host memory, or where a camera captured it.
#[derive(Debug)]
pub(crate) enum CoreFrame {
    Host(Frame),
    Dma(DmaFrame),
}

impl CoreFrame {
    fn size(&self) -> (u32, u32) {
        match self {
            CoreFrame::Host(f) => (f.width, f.height),
            CoreFrame::Dma(d) => (d.width(), d.height()),
        }
    }

    /// A frame for the results (the service's pixel patches): a captured one is copied.
    fn into_frame(self) -> Option<Frame> {
        match self {
            CoreFrame::Host(f) => Some(f),
            CoreFrame::Dma(d) => d.to_frame().ok(),
        }
    }

    fn into_input(self) -> FrameInput {
        match self {
            CoreFrame::Host(f) => FrameInput::Ready(f),
            CoreFrame::Dma(d) => FrameInput::Captured(d),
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
    pub capture: Capture,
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
            capture: Capture::now(),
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
    /// The per-cell grid (hw/SPEC.md §5b), or none.
    #[serde(skip)]
    pub grid: Option<harrier_sim::Grid>,
    /// The sub-pixel locator (hw/SPEC.md §5a; on the rtl and fpga backends the host locates).
    #[serde(skip)]
    pub locator: harrier_sim::Locator,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            threshold: spec::DEFAULT_THRESHOLD,
            k: spec::DEFAULT_K,
            max_corners: spec::DEFAULT_MAX_CORNERS,
            grid: None,
            locator: harrier_sim::Locator::Fit,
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
    capture: Capture,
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
            .with_max_corners(cfg.settings.max_corners)
            .with_grid(cfg.settings.grid)
            .with_locator(cfg.settings.locator);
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
            slots.push(Slot::new(wtx, room, join));
        }
        let mut d = Dispatcher::new(
            slots,
            cfg.queue_depth.max(1),
            cfg.assignment,
            output.clone(),
            adaptive.clone(),
            stats.clone(),
        );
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
