//! The bounded queue between the scheduler and its consumer, with the slow-consumer policy.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex};

use crate::result::{DropReason, FrameResult, Outcome};

/// What to do when the consumer does not keep up.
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
pub enum Policy {
    /// Wait: the cores stop, then the sources (offline runs: nothing is ever lost).
    #[default]
    Block,
    /// Keep going: the oldest waiting frame loses its corners and becomes a `dropped`
    /// record (a live camera cannot wait).
    DropOldest,
}

#[derive(Debug)]
struct Inner {
    q: VecDeque<FrameResult>,
    /// Entries of `q` that still hold corners (dropped records are small and not counted).
    full: usize,
    /// No entry before this index holds corners (drop-oldest looks from here: O(1) a push).
    scan: usize,
    closed: bool,
    receiver_gone: bool,
    dropped: u64,
}

/// A bounded multi-producer, single-consumer queue of results, for sync and async consumers.
#[derive(Debug)]
pub struct ResultQueue {
    inner: Mutex<Inner>,
    space: Condvar,
    avail: Condvar,
    notify: tokio::sync::Notify,
    cap: usize,
    policy: Policy,
}

impl ResultQueue {
    /// A queue holding at most `cap` results with corners.
    pub fn new(cap: usize, policy: Policy) -> Arc<Self> {
        Arc::new(ResultQueue {
            inner: Mutex::new(Inner {
                q: VecDeque::new(),
                full: 0,
                scan: 0,
                closed: false,
                receiver_gone: false,
                dropped: 0,
            }),
            space: Condvar::new(),
            avail: Condvar::new(),
            notify: tokio::sync::Notify::new(),
            cap: cap.max(1),
            policy,
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().expect("result queue lock")
    }

    /// Adds a result; under [`Policy::Block`] waits for room. Returns the number of
    /// results turned into drop records to make room (drop-oldest).
    pub fn push(&self, r: FrameResult) -> usize {
        let mut g = self.lock();
        let mut dropped = 0;
        let has_corners = matches!(r.outcome, Outcome::Corners(_));
        if has_corners {
            match self.policy {
                Policy::Block => {
                    while g.full >= self.cap && !g.receiver_gone {
                        g = self.space.wait(g).expect("result queue lock");
                    }
                }
                Policy::DropOldest => {
                    if g.full >= self.cap {
                        let from = g.scan.min(g.q.len());
                        let at =
                            g.q.range(from..)
                                .position(|e| matches!(e.outcome, Outcome::Corners(_)))
                                .map(|i| from + i);
                        if let Some(i) = at {
                            // The record stays (in order, counted); its corners and its
                            // pixels go, so the queue holds at most `cap` frames' worth.
                            let old = &mut g.q[i];
                            old.outcome = Outcome::Dropped(DropReason::SlowConsumer);
                            old.frame = None;
                            g.scan = i + 1;
                            g.full -= 1;
                            g.dropped += 1;
                            dropped = 1;
                        }
                    }
                }
            }
        }
        if g.receiver_gone {
            return dropped;
        }
        if has_corners {
            g.full += 1;
        }
        g.q.push_back(r);
        drop(g);
        self.avail.notify_one();
        self.notify.notify_one();
        dropped
    }

    /// No more results will come.
    pub fn close(&self) {
        self.lock().closed = true;
        self.avail.notify_all();
        self.notify.notify_one();
    }

    fn pop(&self, g: &mut Inner) -> Option<FrameResult> {
        let r = g.q.pop_front()?;
        g.scan = g.scan.saturating_sub(1);
        if matches!(r.outcome, Outcome::Corners(_)) {
            g.full -= 1;
            self.space.notify_one();
        }
        Some(r)
    }

    /// The next result, waiting for it; `None` once the queue is closed and empty.
    pub fn recv(&self) -> Option<FrameResult> {
        let mut g = self.lock();
        loop {
            if let Some(r) = self.pop(&mut g) {
                return Some(r);
            }
            if g.closed {
                return None;
            }
            g = self.avail.wait(g).expect("result queue lock");
        }
    }

    /// The next result if one is ready.
    pub fn try_recv(&self) -> Option<FrameResult> {
        let mut g = self.lock();
        self.pop(&mut g)
    }

    /// The next result, awaiting it; `None` once closed and empty.
    pub async fn recv_async(&self) -> Option<FrameResult> {
        loop {
            {
                let mut g = self.lock();
                if let Some(r) = self.pop(&mut g) {
                    return Some(r);
                }
                if g.closed {
                    return None;
                }
            }
            self.notify.notified().await;
        }
    }

    /// The consumer has gone: producers stop waiting and discard.
    pub fn disconnect(&self) {
        let mut g = self.lock();
        g.receiver_gone = true;
        g.q.clear();
        g.full = 0;
        g.scan = 0;
        drop(g);
        self.space.notify_all();
    }

    /// Results turned into drop records so far.
    pub fn dropped(&self) -> u64 {
        self.lock().dropped
    }

    /// Results waiting.
    pub fn len(&self) -> usize {
        self.lock().q.len()
    }

    /// No results waiting.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
