//! # harrier-bench
//!
//! `harrier bench`, as a library the `harrier` binary links behind its default `bench`
//! feature (the only crate that pulls the plotting): the command's arguments and its two
//! modes are in [`cli`].
//!
//! The runtime's own cost: frames through the scheduler on a backend that answers at once
//! (`null`), so that what is measured is the queues, the dispatcher, the reordering and the
//! buffers: the budget is 50 µs a frame, so that one ARM core keeps five hardware cores
//! fed at 325 fps each (1625 frames/s, 615 µs a frame) (`harrier bench --runtime-cost`).
//!
//! The benchmark harness against CPU Harris (`harrier bench --input ... --backends ...`)
//! is in [`harness`], its report in [`report`].

pub mod cli;
mod cv2;
pub mod harness;
pub mod limits;
pub mod opencv;
pub mod report;
pub mod vo;
pub mod warp;

use std::time::{Duration, Instant};

use harrier_runtime::backend::Backend;
use harrier_runtime::frame::Frame;
use harrier_runtime::scheduler::{Job, Scheduler, SchedulerConfig};

/// What [`measure`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostReport {
    /// Frames run.
    pub frames: u64,
    /// Wall time.
    pub elapsed: Duration,
    /// Median submit-to-result latency.
    pub latency_p50: Duration,
    /// 99th percentile latency.
    pub latency_p99: Duration,
}

impl CostReport {
    /// Wall time per frame (the runtime's cost per frame when the backend is free).
    pub fn per_frame(&self) -> Duration {
        self.elapsed / self.frames.max(1) as u32
    }
    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.frames as f64 / self.elapsed.as_secs_f64().max(1e-12)
    }
}

/// Runs `frames` frames of `w x h` pixels from `cameras` cameras through a scheduler of
/// `cores` cores of `backend`, a fresh pixel buffer per frame (as a source gives them).
pub fn measure(
    backend: &dyn Backend,
    cores: usize,
    cameras: u32,
    frames: u64,
    w: u32,
    h: u32,
) -> CostReport {
    let cfg = SchedulerConfig::with_cores(cores);
    let (submit, results, handle) = Scheduler::start(backend, cfg).expect("backend opens");
    let start = Instant::now();
    let feeder = std::thread::spawn(move || {
        for seq in 0..frames {
            let cam = (seq % cameras as u64) as u32;
            let f = Frame {
                width: w,
                height: h,
                pixels: vec![0u8; (w * h) as usize],
            };
            submit
                .submit(Job::new(cam, seq / cameras as u64, f))
                .expect("scheduler runs");
        }
    });
    let mut lat: Vec<Duration> = results.map(|r| r.timings.total).collect();
    let elapsed = start.elapsed();
    feeder.join().expect("feeder");
    handle.join();
    lat.sort_unstable();
    let pick = |q: f64| {
        lat.get(((lat.len() as f64 - 1.0) * q) as usize)
            .copied()
            .unwrap_or_default()
    };
    CostReport {
        frames,
        elapsed,
        latency_p50: pick(0.5),
        latency_p99: pick(0.99),
    }
}
