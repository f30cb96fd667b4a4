//! The dispatcher: one thread that gives held frames to cores with room, takes their events,
//! decides on failures (suspects, verdicts, retirement) and reorders results per camera.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

use crossbeam_channel::{never, select, Receiver, Sender};

use super::{Assignment, Event, Stats, Ticketed};
use crate::backend::FailureKind;
use crate::queue::ResultQueue;
use crate::result::{FrameResult, Outcome};
use crate::vo::AdaptiveThreshold;

#[derive(Debug)]
pub(super) struct Slot {
    tx: Option<Sender<Ticketed>>,
    /// Frames given to the core and not yet back.
    queued: usize,
    /// How many it may be given at once: [`Core::depth`](crate::backend::Core::depth), and one more waiting at its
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
    /// How it failed ([`CoreError::kind`](crate::backend::CoreError::kind)): another core failing the frame so convicts the frame.
    kind: FailureKind,
}

#[derive(Debug, Default)]
struct Reorder {
    next: u64,
    waiting: BTreeMap<u64, (Instant, FrameResult)>,
}

#[derive(Debug)]
pub(super) struct Dispatcher {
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

impl Slot {
    pub(super) fn new(tx: Sender<Ticketed>, room: usize, join: JoinHandle<()>) -> Slot {
        Slot {
            tx: Some(tx),
            queued: 0,
            room,
            join: Some(join),
            suspect: None,
        }
    }
}

impl Dispatcher {
    pub(super) fn new(
        slots: Vec<Slot>,
        held_cap: usize,
        assignment: Assignment,
        output: Arc<ResultQueue>,
        adaptive: Option<Arc<AdaptiveThreshold>>,
        stats: Arc<Mutex<Stats>>,
    ) -> Dispatcher {
        Dispatcher {
            slots,
            held: VecDeque::new(),
            held_cap,
            assignment,
            camera_core: HashMap::new(),
            reorder: HashMap::new(),
            output,
            adaptive,
            stats,
            inflight: 0,
            next_core: 0,
        }
    }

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

    pub(super) fn run(&mut self, input: Receiver<Ticketed>, events: Receiver<Event>) {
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
