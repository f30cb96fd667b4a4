//! The scheduler: order, bounded queues, the slow-consumer policies, accounting, failing
//! and hanging cores.

use harrier_sim::Locator;
use std::collections::HashSet;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use harrier_driver::CoreOptions;
use harrier_runtime::backend::fpga::FpgaBackend;
use harrier_runtime::backend::{Backend, BackendError, Core, CoreError, SoftwareBackend};
use harrier_runtime::detection::Detection;
use harrier_runtime::frame::Frame;
use harrier_runtime::queue::Policy;
use harrier_runtime::result::{DropReason, FrameResult, Outcome};
use harrier_runtime::scheduler::{Assignment, Job, Scheduler, SchedulerConfig};
use harrier_runtime::vo::AdaptiveConfig;
use harrier_sim::Config;

use crate::square;

/// A core that takes a while (longer for some frames) and can be told to fail.
#[derive(Debug)]
struct Slow {
    id: usize,
    /// Fails every frame from this many frames on (usize::MAX: never).
    fail_from: usize,
    /// A frame number that fails on every core (the frame's fault), with a message that
    /// names the core.
    poison: Option<u32>,
    done: Arc<AtomicUsize>,
}

impl Core for Slow {
    fn id(&self) -> usize {
        self.id
    }
    fn detect(&mut self, f: &Frame, cfg: &Config, n: u32) -> Result<Detection, CoreError> {
        let k = self.done.fetch_add(1, Ordering::SeqCst);
        if k >= self.fail_from {
            return Err(CoreError::Device {
                core: self.id,
                message: "injected".into(),
            });
        }
        if Some(n) == self.poison {
            return Err(CoreError::Device {
                core: self.id,
                message: format!("frame {n} wedges core {}", self.id),
            });
        }
        // Uneven times, so that frames finish out of order.
        std::thread::sleep(Duration::from_micros(
            200 + 700 * ((n as u64 * 7 + self.id as u64) % 3),
        ));
        Ok(harrier_runtime::backend::detect_sim(f, cfg, n))
    }
}

#[derive(Debug)]
struct SlowBackend {
    failing: Option<usize>,
    poison: Option<u32>,
}

impl Backend for SlowBackend {
    fn name(&self) -> &'static str {
        "slow"
    }
    fn max_cores(&self) -> Option<usize> {
        None
    }
    fn open(&self, n: usize) -> Result<Vec<Box<dyn Core>>, BackendError> {
        Ok((0..n)
            .map(|id| {
                Box::new(Slow {
                    id,
                    fail_from: if Some(id) == self.failing {
                        2
                    } else {
                        usize::MAX
                    },
                    poison: self.poison,
                    done: Arc::new(AtomicUsize::new(0)),
                }) as Box<dyn Core>
            })
            .collect())
    }
}

fn feed(
    submit: harrier_runtime::scheduler::Submitter,
    cameras: u32,
    n: u64,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        for seq in 0..n {
            for cam in 0..cameras {
                submit
                    .submit(Job::new(cam, seq, square(48, 48, (seq % 4) as u32)))
                    .unwrap();
            }
        }
    })
}

/// Every (camera, seq) exactly once and in order per camera.
fn check_accounting(out: &[FrameResult], cameras: u32, n: u64) {
    assert_eq!(out.len() as u64, cameras as u64 * n);
    for cam in 0..cameras {
        let seqs: Vec<u64> = out
            .iter()
            .filter(|r| r.camera == cam)
            .map(|r| r.seq)
            .collect();
        assert_eq!(seqs, (0..n).collect::<Vec<_>>(), "camera {cam}");
    }
}

#[test]
fn results_come_in_order_per_camera_from_a_pool_and_per_camera() {
    for assignment in [Assignment::Pool, Assignment::PerCamera] {
        let mut cfg = SchedulerConfig::with_cores(3);
        cfg.assignment = assignment;
        let (submit, results, handle) = Scheduler::start(
            &SlowBackend {
                failing: None,
                poison: None,
            },
            cfg,
        )
        .unwrap();
        let f = feed(submit, 3, 12);
        let out: Vec<_> = results.collect();
        f.join().unwrap();
        check_accounting(&out, 3, 12);
        assert!(out.iter().all(|r| r.corners().len() == 4));
        if assignment == Assignment::PerCamera {
            for r in &out {
                assert_eq!(
                    r.core,
                    Some(r.camera as usize),
                    "camera {} keeps its core",
                    r.camera
                );
            }
        }
        let s = handle.join();
        assert_eq!((s.submitted, s.completed, s.errors), (36, 36, 0));
        let on_cores: u64 = s.cores.iter().map(|c| c.frames).sum();
        assert_eq!(on_cores, 36);
    }
}

#[test]
fn a_slow_consumer_with_drop_oldest_gets_drop_records_and_nothing_vanishes() {
    let mut cfg = SchedulerConfig::with_cores(2);
    cfg.policy = Policy::DropOldest;
    cfg.queue_depth = 2;
    cfg.output_depth = 2;
    let (submit, results, handle) = Scheduler::start(&SoftwareBackend::sim(), cfg).unwrap();
    let f = feed(submit, 1, 60);
    let mut out = Vec::new();
    while let Some(r) = results.recv() {
        std::thread::sleep(Duration::from_millis(2)); // slower than the cores
        out.push(r);
    }
    f.join().unwrap();
    check_accounting(&out, 1, 60);
    let dropped = out
        .iter()
        .filter(|r| matches!(r.outcome, Outcome::Dropped(_)))
        .count() as u64;
    assert!(dropped > 0, "the consumer was slow: some frames must drop");
    let s = handle.join();
    assert_eq!(s.submitted, 60);
    assert_eq!(s.accounted(), 60, "{s:?}");
    assert_eq!(s.dropped_queue + s.dropped_consumer, dropped);
    assert!(out
        .iter()
        .all(|r| !matches!(r.outcome, Outcome::Dropped(DropReason::Shutdown))));
}

#[test]
fn a_slow_consumer_with_block_loses_nothing() {
    let mut cfg = SchedulerConfig::with_cores(2);
    cfg.policy = Policy::Block;
    cfg.queue_depth = 1;
    cfg.output_depth = 1;
    let (submit, results, handle) = Scheduler::start(&SoftwareBackend::sim(), cfg).unwrap();
    let f = feed(submit, 2, 15);
    let mut out = Vec::new();
    for r in results {
        std::thread::sleep(Duration::from_millis(1));
        out.push(r);
    }
    f.join().unwrap();
    check_accounting(&out, 2, 15);
    assert!(out.iter().all(|r| r.corners().len() == 4));
    assert_eq!(handle.join().completed, 30);
}

#[test]
fn a_failing_core_is_retried_then_taken_out_and_the_others_go_on() {
    let (submit, results, handle) = Scheduler::start(
        &SlowBackend {
            failing: Some(1),
            poison: None,
        },
        SchedulerConfig::with_cores(3),
    )
    .unwrap();
    let f = feed(submit, 1, 30);
    let out: Vec<_> = results.collect();
    f.join().unwrap();
    check_accounting(&out, 1, 30);
    assert!(
        out.iter().all(|r| r.corners().len() == 4),
        "the failed frame went to another core"
    );
    let s = handle.join();
    assert_eq!(s.completed, 30);
    assert_eq!(s.active_cores(), 2);
    let c1 = &s.cores[1];
    assert!(c1.retired.as_deref().unwrap().contains("injected"));
    assert_eq!(c1.failures, 1);
    assert_eq!(c1.resets, 1, "reset once before it was retired");
    assert!(s.cores.iter().all(|c| c.cleared == 0), "{s:?}");
}

/// The corners of `n` frames of `feed`'s camera 0, from the software model on one core.
fn reference(n: u64) -> Vec<FrameResult> {
    let (submit, results, handle) =
        Scheduler::start(&SoftwareBackend::sim(), SchedulerConfig::with_cores(1)).unwrap();
    let f = feed(submit, 1, n);
    let out: Vec<_> = results.collect();
    f.join().unwrap();
    handle.join();
    out
}

#[test]
fn a_frame_that_fails_the_same_way_on_two_cores_gets_an_error_and_no_core_is_retired() {
    let want = reference(20);
    for assignment in [Assignment::Pool, Assignment::PerCamera] {
        let mut cfg = SchedulerConfig::with_cores(3);
        cfg.assignment = assignment;
        let backend = SlowBackend {
            failing: None,
            poison: Some(5),
        };
        let (submit, results, handle) = Scheduler::start(&backend, cfg).unwrap();
        let f = feed(submit, 1, 20);
        let out: Vec<_> = results.collect();
        f.join().unwrap();
        check_accounting(&out, 1, 20);
        for (r, w) in out.iter().zip(&want) {
            if r.seq == 5 {
                let Outcome::Error(e) = &r.outcome else {
                    panic!("{assignment:?}: frame 5 has no error record: {r:?}");
                };
                assert!(e.contains("failed the same way on two cores"), "{e}");
                assert!(e.contains("frame 5 wedges core"), "{e}");
            } else {
                assert_eq!(r.corners(), w.corners(), "{assignment:?} frame {}", r.seq);
                assert_eq!(r.corners().len(), 4);
            }
        }
        let s = handle.join();
        assert_eq!((s.completed, s.errors), (19, 1), "{assignment:?} {s:?}");
        assert_eq!(s.active_cores(), 3, "no core retired: {s:?}");
        let failures: u64 = s.cores.iter().map(|c| c.failures).sum();
        let cleared: u64 = s.cores.iter().map(|c| c.cleared).sum();
        assert_eq!(
            (failures, cleared),
            (2, 2),
            "two cores, each cleared: {s:?}"
        );
        assert!(s.cores.iter().all(|c| c.cleared == c.failures), "{s:?}");
    }
}

#[test]
fn a_core_that_fails_every_frame_beside_a_bad_frame_is_still_retired() {
    let want = reference(30);
    let backend = SlowBackend {
        failing: Some(1),
        poison: Some(7),
    };
    let (submit, results, handle) =
        Scheduler::start(&backend, SchedulerConfig::with_cores(3)).unwrap();
    let f = feed(submit, 1, 30);
    let out: Vec<_> = results.collect();
    f.join().unwrap();
    check_accounting(&out, 1, 30);
    for (r, w) in out.iter().zip(&want) {
        if r.seq == 7 {
            assert!(
                matches!(&r.outcome, Outcome::Error(e) if e.contains("the same way")),
                "{r:?}"
            );
        } else {
            assert_eq!(r.corners(), w.corners(), "frame {}", r.seq);
            assert_eq!(r.corners().len(), 4);
        }
    }
    let s = handle.join();
    assert_eq!((s.completed, s.errors), (29, 1), "{s:?}");
    assert_eq!(s.accounted(), 30);
    assert!(s.cores[1].retired.is_some(), "{s:?}");
    assert_eq!(s.cores[1].cleared, 0, "{s:?}");
    assert!(
        s.cores[1].frames <= 2,
        "it fails from its third run on: {s:?}"
    );
    assert!(
        s.cores[0].retired.is_none() && s.cores[2].retired.is_none(),
        "{s:?}"
    );
    assert_eq!(s.cores[0].cleared + s.cores[2].cleared, 2, "{s:?}");
}

#[test]
fn a_bad_frame_on_a_single_core_retires_it_as_before() {
    let backend = SlowBackend {
        failing: None,
        poison: Some(2),
    };
    let (submit, results, handle) =
        Scheduler::start(&backend, SchedulerConfig::with_cores(1)).unwrap();
    let f = feed(submit, 1, 5);
    let out: Vec<_> = results.collect();
    f.join().unwrap();
    check_accounting(&out, 1, 5);
    let s = handle.join();
    assert_eq!(
        (s.completed, s.errors, s.active_cores()),
        (2, 3, 0),
        "{s:?}"
    );
    assert_eq!(s.cores[0].cleared, 0);
}

#[test]
fn when_every_core_has_failed_frames_get_error_records() {
    let (submit, results, handle) = Scheduler::start(
        &SlowBackend {
            failing: Some(0),
            poison: None,
        },
        SchedulerConfig::with_cores(1),
    )
    .unwrap();
    let f = feed(submit, 1, 6);
    let out: Vec<_> = results.collect();
    f.join().unwrap();
    check_accounting(&out, 1, 6);
    assert_eq!(out.iter().filter(|r| r.corners().len() == 4).count(), 2);
    assert!(out[2..]
        .iter()
        .all(|r| matches!(r.outcome, Outcome::Error(_))));
    let s = handle.join();
    assert_eq!((s.completed, s.errors, s.active_cores()), (2, 4, 0));
}

#[test]
fn a_core_that_hangs_mid_run_on_the_device_model_is_retired_and_the_run_finishes() {
    let opts = CoreOptions {
        timeout: Duration::from_secs(1),
        ..CoreOptions::default()
    };
    let (fpga, model) = FpgaBackend::model(5, opts).unwrap();
    let (submit, results, handle) =
        Scheduler::start(&fpga, SchedulerConfig::with_cores(5)).unwrap();
    // The feeder sends 8 frames, waits until they are all back, then sends 32 more: the
    // faults land mid-run whatever the machine's load (no frame is in flight when they do).
    let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
    let f = std::thread::spawn(move || {
        for seq in 0..40 {
            if seq == 8 {
                go_rx.recv().unwrap();
            }
            submit
                .submit(Job::new(0, seq, square(48, 48, (seq % 4) as u32)))
                .unwrap();
        }
    });
    let mut out = Vec::new();
    for r in results {
        out.push(r);
        if out.len() == 8 {
            // Core 2 stops finishing frames (far slower than the driver's timeout), and
            // core 4 hangs once (a reset and a retry recover it).
            model.set_latency(2, Duration::from_secs(30));
            model.inject(4, harrier_driver::Fault::CoreHang);
            go_tx.send(()).unwrap();
        }
    }
    f.join().unwrap();
    check_accounting(&out, 1, 40);
    assert!(
        out.iter().all(|r| r.corners().len() == 4),
        "every frame has its corners"
    );
    let s = handle.join();
    assert_eq!(s.completed, 40);
    assert!(
        s.cores[2].retired.as_deref().unwrap().contains("timed out"),
        "{s:?}"
    );
    assert_eq!(s.active_cores(), 4);
    model.set_latency(2, Duration::from_micros(200));
}

/// The driver's messages name the core (`core3: AXI DMA MM2S error ...`) and carry its
/// registers' figures: only the typed error kind shows that five cores failed alike.
#[test]
fn a_frame_that_fails_every_fpga_core_the_same_way_is_the_frames_fault_not_each_cores() {
    use harrier_driver::axi_dma::{Channel, DmaFault};
    let opts = CoreOptions {
        timeout: Duration::from_secs(1),
        ..CoreOptions::default()
    };
    let (fpga, model) = FpgaBackend::model(5, opts).unwrap();
    let (submit, results, handle) =
        Scheduler::start(&fpga, SchedulerConfig::with_cores(5)).unwrap();
    // Frames 0..5 run; then every core fails its next two MM2S transfers (a try and the
    // retry after the reset), whichever core frame 5 lands on; then the faults go.
    let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
    let f = std::thread::spawn(move || {
        for seq in 0..20 {
            if seq == 5 || seq == 6 {
                go_rx.recv().unwrap();
            }
            submit
                .submit(Job::new(0, seq, square(48, 48, (seq % 4) as u32)))
                .unwrap();
        }
    });
    let mut out = Vec::new();
    for r in results {
        out.push(r);
        match out.len() {
            5 => {
                for core in 0..5 {
                    for _ in 0..2 {
                        model.inject(
                            core,
                            harrier_driver::Fault::DmaError {
                                channel: Channel::Mm2s,
                                fault: DmaFault::Slave,
                            },
                        );
                    }
                }
                go_tx.send(()).unwrap();
            }
            6 => {
                (0..5).for_each(|core| model.clear_faults(core));
                go_tx.send(()).unwrap();
            }
            _ => {}
        }
    }
    f.join().unwrap();
    check_accounting(&out, 1, 20);
    for r in &out {
        if r.seq == 5 {
            let Outcome::Error(e) = &r.outcome else {
                panic!("frame 5 has no error record: {r:?}");
            };
            assert!(e.contains("failed the same way on two cores"), "{e}");
            assert!(e.contains("AXI DMA MM2S error"), "{e}");
        } else {
            assert_eq!(r.corners().len(), 4, "frame {}: {r:?}", r.seq);
        }
    }
    let s = handle.join();
    assert_eq!((s.completed, s.errors), (19, 1), "{s:?}");
    assert_eq!(s.active_cores(), 5, "no core retired: {s:?}");
    let failures: u64 = s.cores.iter().map(|c| c.failures).sum();
    let cleared: u64 = s.cores.iter().map(|c| c.cleared).sum();
    assert_eq!(
        (failures, cleared),
        (2, 2),
        "two cores, each cleared: {s:?}"
    );
    assert!(s.cores.iter().all(|c| c.cleared == c.failures), "{s:?}");
}

#[test]
fn the_adaptive_threshold_steers_and_is_the_same_for_any_core_count() {
    let run = |cores: usize| {
        let mut cfg = SchedulerConfig::with_cores(cores);
        cfg.adaptive = Some(AdaptiveConfig {
            target: 60,
            lag: 4,
            ..Default::default()
        });
        let (submit, results, handle) = Scheduler::start(&SoftwareBackend::sim(), cfg).unwrap();
        let f = std::thread::spawn(move || {
            for seq in 0..30 {
                let frame = harrier_runtime::source::pattern_frame(
                    harrier_runtime::source::Pattern::Squares,
                    320,
                    240,
                    seq,
                );
                submit.submit(Job::new(0, seq, frame)).unwrap();
            }
        });
        let out: Vec<(u32, usize)> = results.map(|r| (r.threshold, r.corners().len())).collect();
        f.join().unwrap();
        handle.join();
        out
    };
    let one = run(1);
    assert_eq!(one, run(3), "deterministic in the frame index");
    let first = one[0];
    let last = one[one.len() - 1];
    assert!(first.1.abs_diff(60) > last.1.abs_diff(60), "{one:?}");
    let thresholds: HashSet<u32> = one.iter().map(|x| x.0).collect();
    assert!(thresholds.len() > 1);
}

#[test]
fn the_consumer_stream_is_async() {
    use futures::StreamExt;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let (submit, results, handle) =
        Scheduler::start(&SoftwareBackend::sim(), SchedulerConfig::with_cores(2)).unwrap();
    let f = feed(submit, 2, 5);
    let got: Vec<(u32, u64)> =
        rt.block_on(results.into_stream().map(|r| (r.camera, r.seq)).collect());
    f.join().unwrap();
    assert_eq!(got.len(), 10);
    for cam in 0..2 {
        let s: Vec<u64> = got.iter().filter(|x| x.0 == cam).map(|x| x.1).collect();
        assert_eq!(s, vec![0, 1, 2, 3, 4]);
    }
    handle.join();
}

/// One fpga core on the device model whose frames spend `tail` between their last input
/// beat and their records (the pipeline's drain), with a timeout a loaded machine meets.
fn one_fpga_core_with_tail(tail: Duration) -> (FpgaBackend, harrier_driver::DeviceModel) {
    let opts = CoreOptions {
        timeout: Duration::from_secs(10),
        ..CoreOptions::default()
    };
    let (fpga, model) = FpgaBackend::model(1, opts).unwrap();
    model.set_tail(0, tail);
    (fpga, model)
}

/// The fpga backend holds two frames per core: the scheduler submits the next frame while
/// the core computes the current one (and keeps a third waiting at the worker), so that
/// on the device model, with each frame's records 100 ms behind its last input beat, the
/// PL does not wait for the host between frames; one frame at a time it waits after each.
#[test]
fn the_scheduler_keeps_two_frames_in_flight_on_an_fpga_core() {
    let (fpga, model) = one_fpga_core_with_tail(Duration::from_millis(100));
    let (submit, results, handle) =
        Scheduler::start(&fpga, SchedulerConfig::with_cores(1)).unwrap();
    let frames = 8u64;
    let f = std::thread::spawn(move || {
        for seq in 0..frames {
            let job = Job::new(0, seq, square(96, 64, seq as u32 % 4));
            submit.submit(job).unwrap();
        }
    });
    let out: Vec<FrameResult> = results.collect();
    f.join().unwrap();
    check_accounting(&out, 1, frames);
    let sw = SoftwareBackend::sim();
    let mut sim = sw.open(1).unwrap().remove(0);
    for r in &out {
        let frame = square(96, 64, r.seq as u32 % 4);
        let cfg = Config::new(96, 64).with_threshold(r.threshold);
        let want = sim.detect(&frame, &cfg, 0).unwrap();
        assert!(!want.corners.is_empty());
        assert_eq!(r.corners(), &want.corners[..], "frame {}", r.seq);
    }
    let pl = model.pl_counters(0);
    assert_eq!(pl.frames, frames);
    // The first frame may reach the worker alone (the second not yet dispatched): at
    // most that one wait; one frame at a time is a wait after every frame (7).
    assert!(pl.input_waits <= 1, "{pl:?}");
    let s = handle.join();
    assert_eq!(s.completed, frames);
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

/// A fault with two frames in flight on an fpga core: the frame it belongs to is retried
/// after a reset, the frame behind it is kept (the driver ran it again), and every frame
/// has its corners, in order, on the one core.
#[test]
fn a_fault_with_two_frames_in_flight_loses_neither_frame() {
    use harrier_driver::axi_dma::{Channel, DmaFault};
    let (fpga, model) = one_fpga_core_with_tail(Duration::from_millis(50));
    let (submit, results, handle) =
        Scheduler::start(&fpga, SchedulerConfig::with_cores(1)).unwrap();
    let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
    let f = std::thread::spawn(move || {
        for seq in 0..10u64 {
            if seq == 4 {
                go_rx.recv().unwrap();
            }
            submit
                .submit(Job::new(0, seq, square(96, 64, seq as u32 % 4)))
                .unwrap();
        }
    });
    let mut out = Vec::new();
    for r in results {
        out.push(r);
        if out.len() == 2 {
            // Frames 2 and 3 are at the core (one running, one behind or waiting): the
            // next S2MM transfer fails.
            model.inject(
                0,
                harrier_driver::Fault::DmaError {
                    channel: Channel::S2mm,
                    fault: DmaFault::Slave,
                },
            );
            go_tx.send(()).unwrap();
        }
    }
    f.join().unwrap();
    check_accounting(&out, 1, 10);
    assert!(out.iter().all(|r| r.corners().len() == 4), "{out:?}");
    let s = handle.join();
    assert_eq!((s.completed, s.errors, s.active_cores()), (10, 0, 1));
    assert_eq!(s.cores[0].resets, 1, "{s:?}");
}

// Moved from the service's hostile-client tests (issue 10's Medium 9): a library test.
// ---- Medium 9: drop-oldest with keep_frames ----

#[test]
fn dropped_frames_give_back_their_pixels() {
    use std::time::Instant;

    use harrier_runtime::backend::SoftwareBackend;
    use harrier_runtime::queue::Policy;
    use harrier_runtime::result::Outcome;
    use harrier_runtime::scheduler::{Job, Scheduler, SchedulerConfig};
    let mut cfg = SchedulerConfig::with_cores(1);
    cfg.policy = Policy::DropOldest;
    cfg.keep_frames = true;
    cfg.output_depth = 4;
    let (submit, results, handle) = Scheduler::start(&SoftwareBackend::sim(), cfg).unwrap();
    // A stalled consumer: nothing is read until every frame is in. Each frame is let
    // through the core before the next (counters, not timing), so all reach the output.
    let n = 100;
    for seq in 0..n {
        submit
            .submit(Job::new(0, seq, square(64, 64, (seq % 4) as u32)))
            .unwrap();
        let t = Instant::now();
        while handle.stats().accounted() < seq + 1 && t.elapsed() < Duration::from_secs(20) {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    drop(submit);
    let out: Vec<_> = results.collect();
    handle.join();
    assert_eq!(out.len() as u64, n);
    let with_pixels = out.iter().filter(|r| r.frame.is_some()).count();
    assert!(
        with_pixels <= 4 + 1,
        "{with_pixels} frames kept their pixels"
    );
    assert!(out
        .iter()
        .filter(|r| matches!(r.outcome, Outcome::Dropped(_)))
        .all(|r| r.frame.is_none()));
}

/// A camera ring in the device model's `harrier-capture`: frames written there as vivid
/// writes them (the CPU, through the kernel's mapping), each slot handed back to the
/// "camera" when the pipeline drops its frame. Runs `frames` of them through `backend`
/// and returns the results, the bus address range of the ring, and the slots returned.
fn run_captured(
    backend: &dyn Backend,
    model: &harrier_driver::DeviceModel,
    frames: u64,
    locator: harrier_sim::Locator,
) -> (Vec<FrameResult>, std::ops::Range<u64>, usize) {
    use harrier_driver::{DmaBuffer, Platform};
    use harrier_runtime::dma_frame::{CaptureBuffer, DmaFrame};
    use harrier_runtime::scheduler::FrameInput;
    const SLOTS: usize = 3;
    const STRIDE: usize = 8192;
    let phys = model.add_buffer("harrier-capture", SLOTS * STRIDE).unwrap();
    let buf = DmaBuffer::new(model.open_buffer("harrier-capture").unwrap());
    let capture = Arc::new(CaptureBuffer::new(buf));
    let (free_tx, free_rx) = crossbeam_channel::unbounded::<usize>();
    for s in 0..SLOTS {
        free_tx.send(s).unwrap();
    }
    let mut cfg = SchedulerConfig::with_cores(1);
    cfg.settings.locator = locator;
    let (submit, results, handle) = Scheduler::start(backend, cfg).unwrap();
    let camera = {
        let model = model.clone();
        let free_rx = free_rx.clone();
        std::thread::spawn(move || {
            for seq in 0..frames {
                let slot = free_rx.recv().unwrap();
                let px = square(96, 64, seq as u32 % 4).pixels;
                model
                    .kernel_write("harrier-capture", slot * STRIDE, &px)
                    .unwrap();
                let tx = free_tx.clone();
                let release = Box::new(move || {
                    let _ = tx.send(slot);
                });
                let frame =
                    DmaFrame::new(capture.clone(), slot * STRIDE, 96, 64, Some(release)).unwrap();
                let mut job = Job::new(0, seq, square(96, 64, 0));
                job.input = FrameInput::Captured(frame);
                submit.submit(job).unwrap();
            }
        })
    };
    let out: Vec<FrameResult> = results.collect();
    camera.join().unwrap();
    handle.join();
    let returned = free_rx.try_iter().count();
    (out, phys..phys + (SLOTS * STRIDE) as u64, returned)
}

fn check_against_sim(out: &[FrameResult], locator: harrier_sim::Locator) {
    let sw = SoftwareBackend::sim();
    let mut sim = sw.open(1).unwrap().remove(0);
    for r in out {
        let frame = square(96, 64, r.seq as u32 % 4);
        let cfg = Config::new(96, 64)
            .with_threshold(r.threshold)
            .with_locator(locator);
        let want = sim.detect(&frame, &cfg, 0).unwrap();
        assert!(!want.corners.is_empty());
        assert_eq!(r.corners(), &want.corners[..], "frame {}", r.seq);
    }
}

/// Frames a camera captured into DMA memory reach an fpga core where they are: its MM2S
/// reads the capture buffer (no copy into the core's own input buffer), two in flight,
/// and every slot goes back to the camera.
#[test]
fn captured_frames_are_read_by_the_fpga_core_where_the_camera_put_them() {
    let (fpga, model) = one_fpga_core_with_tail(Duration::from_millis(20));
    let (out, ring, returned) = run_captured(&fpga, &model, 10, Locator::Fit);
    check_accounting(&out, 1, 10);
    check_against_sim(&out, Locator::Fit);
    // The copy path writes each frame into the core's input buffer: it stays all zero.
    use harrier_driver::Platform;
    let input = model.open_buffer("harrier-in0").unwrap();
    let mut px = vec![0u8; input.size()];
    input.read(0, &mut px).unwrap();
    assert!(
        px.iter().all(|&b| b == 0),
        "a frame was copied into harrier-in0"
    );
    // The register log keeps the last 4096 accesses: the MM2S source addresses in it.
    let sa: Vec<u32> = model
        .take_log(0)
        .iter()
        .filter(|a| a.device == harrier_driver::model::Device::Dma && a.write)
        .filter(|a| a.offset == harrier_driver::axi_dma::reg::MM2S_SA)
        .map(|a| a.value)
        .collect();
    assert!(!sa.is_empty());
    assert!(
        sa.iter().all(|&a| ring.contains(&(a as u64))),
        "MM2S read {sa:x?}, the ring is {ring:x?}"
    );
    assert_eq!(returned, 3, "every slot back with the camera");
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

/// A core that reads pixels on the CPU (sim) gets a copy of a captured frame: the same
/// corners, and the slots go back all the same.
#[test]
fn captured_frames_are_copied_for_a_software_core() {
    let model = harrier_driver::DeviceModel::new(&harrier_driver::Manifest::model(1));
    let sim = SoftwareBackend::sim();
    let (out, _, returned) = run_captured(&sim, &model, 6, Locator::Fit);
    check_accounting(&out, 1, 6);
    check_against_sim(&out, Locator::Fit);
    assert_eq!(returned, 3);
}

/// With `locator = forstner` an fpga core runs the fit where the camera put the frame and
/// the host locates its records in a copy taken at submission: the model's corners, two
/// frames in flight, every slot back with the camera.
#[test]
fn captured_frames_are_located_on_the_host_for_forstner() {
    let (fpga, model) = one_fpga_core_with_tail(Duration::from_millis(20));
    let (out, _, returned) = run_captured(&fpga, &model, 8, Locator::Forstner);
    check_accounting(&out, 1, 8);
    check_against_sim(&out, Locator::Forstner);
    let fit = Config::new(96, 64);
    let mut sim = SoftwareBackend::sim().open(1).unwrap().remove(0);
    let f = sim.detect(&square(96, 64, 1), &fit, 0).unwrap();
    assert_ne!(out[1].corners(), &f.corners[..], "the fit's corners");
    assert_eq!(returned, 3);
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}
