//! A core's worker thread: it takes the frames the dispatcher gives it, runs them (one at a
//! time, or several in flight on a core that holds more), retries a failed frame once after a
//! reset, and reports each frame as an [`Event`].

use std::collections::VecDeque;
use std::panic::AssertUnwindSafe;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TryRecvError};
use harrier_sim::Config;

use super::{CoreFrame, Event, Meta, Settings, Ticketed};
use crate::backend::{Core, CoreError};
use crate::detection::Detection;
use crate::frame::Frame;
use crate::result::Outcome;
use crate::vo::Selection;

pub(super) fn worker(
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
                let res = w.detect(&job);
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
    frame: CoreFrame,
    cfg: Config,
    number: u32,
    started: Instant,
}

impl Worker {
    /// Decodes the frame (a file that does not decode is its error record).
    fn take(&self, t: Ticketed) -> Option<Taken> {
        let started = Instant::now();
        let in_place = self.core.reads_dma_frames();
        let frame = match t.input.load(in_place) {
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
        let (width, height) = frame.size();
        let cfg = Config::new(width, height)
            .with_threshold(t.meta.threshold)
            .with_k(self.settings.k)
            .with_max_corners(self.settings.max_corners)
            .with_grid(self.settings.grid)
            .with_locator(self.settings.locator);
        Some(Taken {
            number: t.meta.seq as u32,
            meta: t.meta,
            failed_on: t.failed_on,
            frame,
            cfg,
            started,
        })
    }

    /// Runs a frame alone on the core.
    fn detect(&mut self, job: &Taken) -> Result<Detection, CoreError> {
        self.guarded(|c| match &job.frame {
            CoreFrame::Host(f) => c.detect(f, &job.cfg, job.number),
            CoreFrame::Dma(d) => c.detect_dma(d, &job.cfg, job.number),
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
                    Ok(()) => self.detect(&job),
                    Err(e) => Err(e),
                };
            }
        }
        let on_core = since.elapsed();
        let size = job.frame.size();
        let (outcome, frame) = match res {
            Ok(mut det) => {
                self.selection.apply(&mut det);
                let keep = self.keep_frames;
                (
                    Outcome::Corners(det),
                    keep.then(|| job.frame.into_frame()).flatten(),
                )
            }
            Err(CoreError::BadFrame { message, .. }) => (Outcome::Error(message), None),
            Err(error) => {
                // The core stays open: the dispatcher retires it (closing this channel)
                // or, if the frame was at fault, gives it frames again.
                let _ = self.events.send(Event::Failed {
                    core: self.id,
                    job: Ticketed {
                        meta: job.meta,
                        input: job.frame.into_input(),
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
                    let submitted = self.guarded(|c| match &job.frame {
                        CoreFrame::Host(f) => c.submit(f, &job.cfg, job.number),
                        CoreFrame::Dma(d) => c.submit_dma(d, &job.cfg, job.number),
                    });
                    match submitted {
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
