//! Sources feeding a scheduler: one thread per camera.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::backend::{Backend, BackendError};
use crate::scheduler::{
    FrameInput, Handle, Job, Results, Scheduler, SchedulerConfig, Stats, Submitter,
};
use crate::source::Source;

/// One camera: a source and how to read it.
#[derive(Debug)]
pub struct Feed {
    /// Camera id.
    pub camera: u32,
    /// Its frames.
    pub source: Source,
    /// Stop after this many frames.
    pub limit: Option<u64>,
    /// Pace the frames at this rate (a live camera); `None`: as fast as the cores take them.
    pub fps: Option<f64>,
}

/// Starts a thread per feed; each returns the frames it submitted. The threads stop early
/// when `stop` is set, and drop their submitter when done (the run ends when all have).
/// If the OS refuses a thread, `stop` is set (the feeds started already end) and the
/// error returned.
pub fn spawn_feeds(
    feeds: Vec<Feed>,
    submit: Submitter,
    stop: Arc<AtomicBool>,
) -> Result<Vec<JoinHandle<u64>>, BackendError> {
    feeds
        .into_iter()
        .map(|feed| {
            let submit = submit.clone();
            let stop_feed = stop.clone();
            crate::scheduler::spawn(format!("harrier-feed{}", feed.camera), move || {
                run_feed(feed, submit, stop_feed)
            })
            .inspect_err(|_| stop.store(true, Ordering::Relaxed))
        })
        .collect()
}

/// The longest a feeder sleeps before it looks at `stop` again (a slow camera must not
/// hold up a shutdown).
const STOP_POLL: Duration = Duration::from_millis(20);

fn run_feed(feed: Feed, submit: Submitter, stop: Arc<AtomicBool>) -> u64 {
    let period = match feed.fps.filter(|f| *f > 0.0) {
        None => None,
        Some(f) => match Duration::try_from_secs_f64(1.0 / f) {
            Ok(p) => Some(p),
            Err(_) => {
                // An error record, not a panic: the run says why this camera has no frames.
                let _ = submit.submit(Job {
                    camera: feed.camera,
                    seq: 0,
                    source: format!("camera{}", feed.camera),
                    capture: crate::capture::Capture::now(),
                    input: FrameInput::Failed(format!("fps {f} is out of range")),
                });
                return 1;
            }
        },
    };
    let start = Instant::now();
    let mut seq = 0u64;
    for item in feed.source.frames {
        if stop.load(Ordering::Relaxed) || feed.limit.is_some_and(|l| seq >= l) {
            break;
        }
        if let Some(p) = period {
            let due = p
                .checked_mul(seq.min(u32::MAX as u64) as u32)
                .and_then(|d| start.checked_add(d));
            loop {
                let now = Instant::now();
                match due {
                    Some(due) if due <= now => break,
                    _ if stop.load(Ordering::Relaxed) => return seq,
                    Some(due) => std::thread::sleep((due - now).min(STOP_POLL)),
                    None => std::thread::sleep(STOP_POLL),
                }
            }
        }
        let job = match item {
            Ok(f) => Job {
                camera: feed.camera,
                seq,
                source: f.source,
                capture: f.capture,
                input: f.input,
            },
            Err(e) => Job {
                camera: feed.camera,
                seq,
                source: format!("camera{}#{seq}", feed.camera),
                capture: crate::capture::Capture::now(),
                input: FrameInput::Failed(format!("{e:#}")),
            },
        };
        let failed = matches!(job.input, FrameInput::Failed(_));
        if submit.submit(job).is_err() {
            break;
        }
        seq += 1;
        if failed {
            break; // a source that failed does not recover
        }
    }
    seq
}

/// A running pipeline: sources feeding a scheduler; read [`Running::results`].
#[derive(Debug)]
pub struct Running {
    /// The results, in order per camera (iterate, or [`Results::into_stream`]).
    pub results: Results,
    /// The scheduler's counters.
    pub handle: Handle,
    stop: Arc<AtomicBool>,
    feeders: Vec<(u32, JoinHandle<u64>)>,
}

impl Running {
    /// Stops the sources; the frames in flight still come out, then the results end.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }

    /// A handle to stop the sources from elsewhere.
    pub fn stopper(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }

    /// Everything, for a consumer that watches each camera's feeder itself (`harrier run`
    /// merges the cameras as each one ends; `harrier serve` reports a feeder that fails):
    /// the results, the scheduler, the stop flag, and each camera's feeder (it returns the
    /// frames it submitted).
    pub fn into_parts(self) -> Parts {
        Parts {
            results: self.results,
            handle: self.handle,
            stop: self.stop,
            feeders: self.feeders,
        }
    }

    /// Splits into the results and a [`Finish`] to wait on once they are read.
    pub fn split(self) -> (Results, Finish) {
        (
            self.results,
            Finish {
                handle: self.handle,
                feeders: self.feeders.into_iter().map(|(_, f)| f).collect(),
            },
        )
    }
}

/// A running pipeline taken apart ([`Running::into_parts`]).
#[derive(Debug)]
pub struct Parts {
    /// The results, in order per camera.
    pub results: Results,
    /// The scheduler's counters and its end.
    pub handle: Handle,
    /// Set to stop the sources.
    pub stop: Arc<AtomicBool>,
    /// Each camera's id and its feeder thread, in the order of the feeds.
    pub feeders: Vec<(u32, JoinHandle<u64>)>,
}

/// The end of a run: wait for it after reading the results.
#[derive(Debug)]
pub struct Finish {
    handle: Handle,
    feeders: Vec<JoinHandle<u64>>,
}

impl Finish {
    /// The counters now.
    pub fn stats(&self) -> Stats {
        self.handle.stats()
    }
    /// Waits for the sources and the scheduler; the final counters.
    pub fn join(self) -> Stats {
        for f in self.feeders {
            let _ = f.join();
        }
        self.handle.join()
    }
}

/// What a pipeline is made of: the one input of [`start`].
///
/// The backend, the scheduler (its cores, assignment, queue policy, the core settings and the
/// VO selection: [`SchedulerConfig`]), and the cameras that feed it. Where the results go is
/// the caller's: it reads [`Running::results`] (`harrier run` writes them to a file,
/// `harrier serve` to its clients, `harrier bench` times them).
#[derive(Debug)]
pub struct Plan<'a> {
    /// The cores' kind (opened `scheduler.cores` times).
    pub backend: &'a dyn Backend,
    /// The scheduler's configuration.
    pub scheduler: SchedulerConfig,
    /// One per camera.
    pub feeds: Vec<Feed>,
}

impl<'a> Plan<'a> {
    /// A plan of `backend` under `scheduler`, with no camera yet.
    pub fn new(backend: &'a dyn Backend, scheduler: SchedulerConfig) -> Self {
        Plan {
            backend,
            scheduler,
            feeds: Vec::new(),
        }
    }

    /// Adds a camera.
    pub fn feed(mut self, feed: Feed) -> Self {
        self.feeds.push(feed);
        self
    }
}

/// Starts a [`Plan`]: its sources on a scheduler of its backend. The one way `harrier run`,
/// `harrier serve` and `harrier bench` build their pipeline.
pub fn start(plan: Plan<'_>) -> Result<Running, BackendError> {
    let Plan {
        backend,
        scheduler,
        feeds,
    } = plan;
    let (submit, results, handle) = Scheduler::start(backend, scheduler)?;
    let stop = Arc::new(AtomicBool::new(false));
    let ids: Vec<u32> = feeds.iter().map(|f| f.camera).collect();
    let feeders = ids
        .into_iter()
        .zip(spawn_feeds(feeds, submit, stop.clone())?)
        .collect();
    Ok(Running {
        results,
        handle,
        stop,
        feeders,
    })
}
