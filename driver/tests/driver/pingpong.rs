//! Two frames in flight per core (issue 17): the ping-pong halves of the input and output
//! buffers, the PL's waits for the host counted by the device model, and every fault with
//! a frame in each half (neither frame's report is lost).

use std::time::{Duration, Instant};

use harrier_driver::axi_dma::{Channel, DmaFault};
use harrier_driver::dmabuf::lines_spanned;
use harrier_driver::{
    CacheLines, Core, CoreOptions, DeviceModel, DmaBuffer, DriverError, Fault, FrameReport,
    PlCounters, Platform,
};
use harrier_sim::{model, Config};

use crate::helpers::*;

const W: u32 = 96;
const H: u32 = 64;

fn cfg() -> Config {
    Config::new(W, H).with_threshold(1000)
}

/// A core whose frames spend `tail` between their last input beat and their records (as
/// on the board, where the pipeline drains W + PIPE_LATENCY cycles after the last pixel).
fn core_with_tail(tail: Duration) -> (Core, DeviceModel) {
    let opts = CoreOptions {
        timeout: Duration::from_secs(2),
        ..fast()
    };
    let (core, model) = one_core(opts, &cfg());
    model.set_tail(0, tail);
    (core, model)
}

fn check(rep: &FrameReport, px: &[u8], frame_no: u32) {
    let want = model::run_frame(px, &cfg(), frame_no);
    assert_eq!(rep.records.corners, want.corners, "frame {frame_no}");
    assert_eq!(rep.records.end, want.end, "frame {frame_no}");
    assert!(!rep.records.corners.is_empty());
}

fn since(a: PlCounters, b: PlCounters) -> PlCounters {
    PlCounters {
        frames: a.frames - b.frames,
        input_waits: a.input_waits - b.input_waits,
        idle_cycles: a.idle_cycles - b.idle_cycles,
        output_waits: a.output_waits - b.output_waits,
    }
}

#[test]
fn one_frame_at_a_time_the_pl_waits_for_the_host_after_every_frame() {
    let (mut core, model) = core_with_tail(Duration::from_millis(20));
    for n in 0..4 {
        let px = squares(W, H, n);
        check(&core.run_frame_report(&px).unwrap(), &px, n);
    }
    let pl = model.pl_counters(0);
    assert_eq!(pl.frames, 4);
    // Each next frame's input is armed only after the previous frame's records are read.
    assert_eq!(pl.input_waits, 3, "{pl:?}");
    assert!(pl.idle_cycles > 0, "{pl:?}");
    assert_eq!(pl.output_waits, 0, "S2MM is armed before MM2S");
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

#[test]
fn two_frames_in_flight_the_pl_never_waits_and_the_records_are_bit_exact() {
    let (mut core, model) = core_with_tail(Duration::from_millis(250));
    assert_eq!(core.depth(), 2);
    let frames = 6u32;
    let px: Vec<Vec<u8>> = (0..frames).map(|n| squares(W, H, n)).collect();
    let t0 = core.submit(&px[0]).unwrap();
    let t1 = core.submit(&px[1]).unwrap();
    assert_eq!(core.in_flight(), 2);
    // The queue holds two: a third is refused, and so is a one-at-a-time frame.
    assert!(matches!(
        core.submit(&px[2]),
        Err(DriverError::Queue { .. })
    ));
    assert!(matches!(
        core.run_frame_report(&px[2]),
        Err(DriverError::Queue { .. })
    ));
    let first = model.pl_counters(0);
    let mut reports = Vec::new();
    for n in 0..frames {
        let rep = core.complete().unwrap();
        assert_eq!(
            rep.ticket,
            [t0.0, t1.0][..]
                .get(n as usize)
                .copied()
                .unwrap_or(rep.ticket)
        );
        check(&rep, &px[n as usize], n);
        if n + 2 < frames {
            core.submit(&px[n as usize + 2]).unwrap();
        }
        reports.push(rep);
    }
    assert!(matches!(core.complete(), Err(DriverError::Queue { .. })));
    let tickets: Vec<u64> = reports.iter().map(|r| r.ticket).collect();
    assert_eq!(tickets, (t0.0..t0.0 + frames as u64).collect::<Vec<_>>());
    let pl = since(model.pl_counters(0), first);
    assert_eq!(model.pl_counters(0).frames, frames as u64);
    // Every next frame's input was in its half, cleaned and armed, before the core was
    // done with the current one; its S2MM armed before its records came.
    assert_eq!(
        (pl.input_waits, pl.idle_cycles, pl.output_waits),
        (0, 0, 0),
        "{pl:?}"
    );
    // The host's share is unchanged: from the third frame on (each half's first lend
    // covers what an earlier owner may have left), the input's lines and the records'.
    for r in &reports[2..] {
        assert_eq!(
            r.lines,
            CacheLines {
                cleaned: lines_spanned(0, (W * H) as usize),
                invalidated: lines_spanned(0, r.s2mm_bytes),
            }
        );
    }
    let st = core.stats();
    assert_eq!((st.frames_ok, st.frames_failed, st.recoveries), (6, 0, 0));
    let sum: u64 = reports.iter().map(|_| (W * H) as u64).sum();
    assert_eq!(
        st.copied_bytes, sum,
        "the pixels in, once each; the records decoded where S2MM put them"
    );
    assert!(model.violations().is_empty(), "{:?}", model.violations());
    // The one-at-a-time path still runs on the same core.
    check(&core.run_frame_report(&px[0]).unwrap(), &px[0], frames);
}

#[test]
fn a_hung_frame_times_out_and_the_frame_behind_it_runs_again() {
    let (mut core, model) = one_core(fast(), &cfg());
    let (a, b) = (squares(W, H, 1), squares(W, H, 2));
    model.inject(0, Fault::CoreHang);
    core.submit(&a).unwrap();
    core.submit(&b).unwrap();
    let t = Instant::now();
    match core.complete() {
        Err(DriverError::Timeout { .. }) => {}
        other => panic!("{other:?}"),
    }
    assert!(t.elapsed() < Duration::from_secs(2));
    // B's input waited behind the hung frame; the reset dropped it; it ran again from
    // its half. Frame 0 was closed ABORTED, so B is frame 1.
    let rep = core.complete().unwrap();
    check(&rep, &b, 1);
    assert_eq!(core.stats().frames_failed, 1);
    assert_eq!(core.stats().frames_ok, 1);
    // And the queue goes on.
    core.submit(&a).unwrap();
    check(&core.complete().unwrap(), &a, 2);
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

#[test]
fn a_dma_error_on_the_first_frame_is_its_report_and_the_second_runs() {
    // With the model's DMA latency at 0 the second frame has run (its records queued in
    // the core behind the first's, which S2MM could not take) before the driver sees the
    // error: after the recovery its S2MM takes those stale records first, drops them by
    // their frame number, and takes the frame's own.
    for (channel, fault, latency) in [
        (Channel::S2mm, DmaFault::Slave, 200),
        (Channel::Mm2s, DmaFault::Decode, 200),
        (Channel::S2mm, DmaFault::Slave, 0),
        (Channel::Mm2s, DmaFault::Decode, 0),
    ] {
        let (mut core, model) = one_core(fast(), &cfg());
        model.set_latency(0, Duration::from_micros(latency));
        let (a, b) = (squares(W, H, 3), squares(W, H, 4));
        model.inject(0, Fault::DmaError { channel, fault });
        core.submit(&a).unwrap();
        core.submit(&b).unwrap();
        match core.complete() {
            Err(DriverError::Dma {
                channel: c,
                fault: f,
                ..
            }) => assert_eq!((c, f), (channel, fault)),
            other => panic!("{channel}: {other:?}"),
        }
        let rep = core.complete().unwrap();
        assert_eq!(rep.records.corners, model::run_frame(&b, &cfg(), 0).corners);
        assert_eq!(core.in_flight(), 0);
        core.submit(&a).unwrap();
        assert_eq!(
            core.complete().unwrap().records.corners,
            model::run_frame(&a, &cfg(), 0).corners
        );
        assert!(model.violations().is_empty(), "{:?}", model.violations());
    }
}

/// Waits until the model's core has taken `n` frames' input.
fn until_taken(model: &DeviceModel, n: u64) {
    let t = Instant::now();
    while model.pl_counters(0).frames < n {
        assert!(
            t.elapsed() < Duration::from_secs(2),
            "the model never took frame {n}"
        );
        std::thread::sleep(Duration::from_micros(200));
    }
}

#[test]
fn a_fault_on_the_second_frame_is_its_report_and_the_first_is_kept() {
    for fault in [
        Fault::DmaError {
            channel: Channel::Mm2s,
            fault: DmaFault::Slave,
        },
        Fault::DmaError {
            channel: Channel::S2mm,
            fault: DmaFault::Internal,
        },
        Fault::CoreHang,
    ] {
        let (mut core, model) = one_core(fast(), &cfg());
        let (a, b) = (squares(W, H, 5), squares(W, H, 6));
        core.submit(&a).unwrap();
        until_taken(&model, 1);
        // A is done (its records in half 0, not read yet) when B, in half 1, fails.
        model.inject(0, fault);
        core.submit(&b).unwrap();
        check(&core.complete().unwrap(), &a, 0);
        match (fault, core.complete()) {
            (Fault::DmaError { channel, .. }, Err(DriverError::Dma { channel: c, .. })) => {
                assert_eq!(c, channel)
            }
            (Fault::CoreHang, Err(DriverError::Timeout { .. })) => {}
            (f, other) => panic!("{f:?}: {other:?}"),
        }
        core.submit(&b).unwrap();
        let rep = core.complete().unwrap();
        assert_eq!(rep.records.corners, model::run_frame(&b, &cfg(), 0).corners);
        assert!(
            model.violations().is_empty(),
            "{fault:?}: {:?}",
            model.violations()
        );
    }
}

#[test]
fn a_recovery_with_frames_in_flight_reports_both_abandoned() {
    let (mut core, model) = core_with_tail(Duration::from_millis(30));
    core.submit(&squares(W, H, 0)).unwrap();
    core.submit(&squares(W, H, 1)).unwrap();
    assert!(matches!(
        core.configure(&cfg()),
        Err(DriverError::Queue { .. })
    ));
    core.recover().unwrap();
    for _ in 0..2 {
        match core.complete() {
            Err(DriverError::Abandoned { .. }) => {}
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(core.in_flight(), 0);
    let px = squares(W, H, 2);
    core.submit(&px).unwrap();
    let rep = core.complete().unwrap();
    assert_eq!(
        rep.records.corners,
        model::run_frame(&px, &cfg(), 0).corners
    );
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

#[test]
fn a_frame_too_big_for_half_the_input_runs_one_at_a_time() {
    // 2048x1100 pixels: more than half the 4 MiB input buffer.
    let big = Config::new(2048, 1100).with_threshold(1000);
    // Not a timeout test: a bound a loaded machine under qemu-arm meets (fast()'s 40 ms
    // timed out there once, the model's 2048-wide rows being slow to emulate).
    let opts = CoreOptions {
        timeout: Duration::from_secs(10),
        ..fast()
    };
    let (mut core, model) = one_core(opts, &big);
    assert_eq!(core.depth(), 1);
    let (_, off, _, cap) = core.next_input().unwrap();
    assert_eq!((off, cap), (0, core.max_frame_bytes()));
    // A short stream (the core flags SHORT_FRAME) keeps the test quick.
    let px = vec![12u8; 4096];
    core.submit(&px).unwrap();
    assert!(matches!(core.submit(&px), Err(DriverError::Queue { .. })));
    let rep = core.complete().unwrap();
    assert_eq!(rep.records.end, model::run_stream(&px, &big, 0).end);
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

#[test]
fn the_default_corner_cap_keeps_two_frames_in_flight() {
    // MAX_CORNERS 8192: 131,088 bytes of records, more than half the 256 KiB output
    // buffer; the ring places the next frame's S2MM after the records not yet read.
    let c = Config::new(W, H).with_threshold(1000);
    assert_eq!(c.max_corners, 8192);
    let (mut core, model) = one_core(fast(), &c);
    assert_eq!(core.depth(), 2);
    let px: Vec<Vec<u8>> = (0..5).map(|n| squares(W, H, n)).collect();
    core.submit(&px[0]).unwrap();
    core.submit(&px[1]).unwrap();
    for n in 0..5 {
        check(&core.complete().unwrap(), &px[n], n as u32);
        if n + 2 < 5 {
            core.submit(&px[n + 2]).unwrap();
        }
    }
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

#[test]
fn a_frame_a_device_wrote_into_the_slot_is_submitted_without_a_copy() {
    let (mut core, model) = one_core(fast(), &cfg());
    let px: Vec<Vec<u8>> = (0..4).map(|n| squares(W, H, n)).collect();
    for (n, p) in px.iter().enumerate() {
        let (buf, off, phys, cap) = core.next_input().unwrap();
        assert!(cap >= p.len() && phys % 8 == 0);
        model.device_write(&buf, off, p).unwrap();
        core.submit_in_place(p.len()).unwrap();
        let rep = core.complete().unwrap();
        check(&rep, p, n as u32);
        if n >= 2 {
            assert_eq!(rep.lines.cleaned, 0, "the CPU wrote none of it");
        }
        assert!(rep.s2mm_bytes > 0);
    }
    assert_eq!(
        core.stats().copied_bytes,
        0,
        "nothing is copied: the pixels are in place, the records decoded where they are"
    );
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

#[test]
fn the_frame_behind_is_timed_from_its_predecessors_completion() {
    // Frame 1's input is armed at frame 0's last input beat, then waits out frame 0's
    // tail: its records come two tails after its MM2S start. With a timeout between one
    // and two tails, it is on time only if its clock starts when frame 0 is done.
    let tail = Duration::from_millis(500);
    let opts = CoreOptions {
        timeout: Duration::from_millis(800),
        ..fast()
    };
    let (mut core, model) = one_core(opts, &cfg());
    model.set_tail(0, tail);
    let px: Vec<Vec<u8>> = (0..2).map(|n| squares(W, H, n)).collect();
    let t0 = Instant::now();
    core.submit(&px[0]).unwrap();
    core.submit(&px[1]).unwrap();
    check(&core.complete().unwrap(), &px[0], 0);
    check(&core.complete().unwrap(), &px[1], 1);
    assert!(t0.elapsed() >= 2 * tail, "{:?}", t0.elapsed());
    assert_eq!(core.stats().frames_failed, 0);
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

/// A camera ring in a capture buffer beside the core's (`harrier-capture`): `slots`
/// frames of `len` bytes, each slot line-aligned.
fn capture_ring(model: &DeviceModel, slots: usize, len: usize) -> (DmaBuffer, usize) {
    let stride = len.div_ceil(4096) * 4096;
    model.add_buffer("harrier-capture", slots * stride).unwrap();
    let buf = DmaBuffer::new(model.open_buffer("harrier-capture").unwrap());
    (buf, stride)
}

#[test]
fn a_frame_in_a_capture_buffer_is_read_where_it_is_two_in_flight() {
    let (mut core, model) = one_core(fast(), &cfg());
    let px: Vec<Vec<u8>> = (0..6).map(|n| squares(W, H, n)).collect();
    let len = px[0].len();
    let (mut capture, stride) = capture_ring(&model, 3, len);
    let mut lent = std::collections::VecDeque::new();
    let mut done = 0;
    for (n, p) in px.iter().enumerate() {
        // vivid fills its frames with the CPU, through the kernel's mapping: dirty lines.
        model
            .kernel_write("harrier-capture", (n % 3) * stride, p)
            .unwrap();
        let range = capture.lend_written((n % 3) * stride, len).unwrap();
        core.submit_from(&range).unwrap();
        lent.push_back(range);
        if core.in_flight() == 2 {
            let rep = core.complete().unwrap();
            check(&rep, &px[done], done as u32);
            assert_eq!(rep.lines.cleaned, 0, "the core cleaned nothing of its own");
            capture.reclaim_range(lent.pop_front().unwrap(), 0).unwrap();
            done += 1;
        }
    }
    while done < px.len() {
        check(&core.complete().unwrap(), &px[done], done as u32);
        capture.reclaim_range(lent.pop_front().unwrap(), 0).unwrap();
        done += 1;
    }
    assert_eq!(core.stats().copied_bytes, 0, "no copy of any frame");
    assert_eq!(
        capture.lines(),
        CacheLines {
            cleaned: 6 * lines_spanned(0, len),
            invalidated: 0
        },
        "each frame's lines cleaned once, by its lend"
    );
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

#[test]
fn a_cpu_written_capture_lent_as_a_device_write_is_a_violation() {
    // What lend_written's clean is for: lend_range cleans only what this mapping wrote,
    // so a frame vivid wrote through the kernel's mapping reaches MM2S dirty.
    let (mut core, model) = one_core(fast(), &cfg());
    let p = squares(W, H, 1);
    let (mut capture, _) = capture_ring(&model, 1, p.len());
    // A first frame through lend_written: clean, and the fresh buffer's lines with it.
    model.kernel_write("harrier-capture", 0, &p).unwrap();
    let range = capture.lend_written(0, p.len()).unwrap();
    core.submit_from(&range).unwrap();
    core.complete().unwrap();
    capture.reclaim_range(range, 0).unwrap();
    assert!(model.violations().is_empty(), "{:?}", model.violations());
    model.kernel_write("harrier-capture", 0, &p).unwrap();
    let range = capture
        .lend_range(0, p.len(), harrier_driver::hal::Direction::ToDevice)
        .unwrap();
    core.submit_from(&range).unwrap();
    core.complete().unwrap();
    capture.reclaim_range(range, 0).unwrap();
    let v = model.violations();
    assert!(
        v.iter()
            .any(|m| m.contains("MM2S read harrier-capture before sync_for_device")),
        "{v:?}"
    );
}

#[test]
fn a_capture_range_lent_the_wrong_way_or_unaligned_is_refused() {
    let (mut core, model) = one_core(fast(), &cfg());
    let p = squares(W, H, 1);
    let (mut capture, stride) = capture_ring(&model, 2, p.len());
    let wrong = capture
        .lend_range(0, p.len(), harrier_driver::hal::Direction::FromDevice)
        .unwrap();
    let e = core.submit_from(&wrong).unwrap_err();
    assert!(e.to_string().contains("lent the other way"), "{e}");
    let odd = capture.lend_written(stride + 4, p.len()).unwrap();
    let e = core.submit_from(&odd).unwrap_err();
    assert!(e.to_string().contains("64-bit"), "{e}");
    assert_eq!(core.in_flight(), 0);
    capture.reclaim_range(wrong, 0).unwrap();
    capture.reclaim_range(odd, 0).unwrap();
}

#[test]
fn a_dma_error_with_two_capture_frames_in_flight_reruns_the_second_from_the_capture() {
    let (mut core, model) = one_core(fast(), &cfg());
    model.set_latency(0, Duration::from_micros(200));
    let (a, b) = (squares(W, H, 3), squares(W, H, 4));
    let (mut capture, stride) = capture_ring(&model, 2, a.len());
    model.device_write("harrier-capture", 0, &a).unwrap();
    model.device_write("harrier-capture", stride, &b).unwrap();
    let ra = capture.lend_written(0, a.len()).unwrap();
    let rb = capture.lend_written(stride, b.len()).unwrap();
    model.inject(
        0,
        Fault::DmaError {
            channel: Channel::Mm2s,
            fault: DmaFault::Decode,
        },
    );
    core.submit_from(&ra).unwrap();
    core.submit_from(&rb).unwrap();
    assert!(matches!(core.complete(), Err(DriverError::Dma { .. })));
    let rep = core.complete().unwrap();
    assert_eq!(rep.records.corners, model::run_frame(&b, &cfg(), 0).corners);
    capture.reclaim_range(ra, 0).unwrap();
    capture.reclaim_range(rb, 0).unwrap();
    assert_eq!(core.stats().copied_bytes, 0);
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}
