//! The Verilated `harris_core` behind the device model's register window: the driver's
//! register sequences run against the real register file and streams (feature `rtl`).

use harrier_driver::axi_dma::{Channel, DmaFault};
use harrier_driver::model::rtl::RtlEmulator;
use harrier_driver::model::{CoreEmulator, SimCore};
use harrier_driver::{Board, DeviceModel, DriverError, Fault, Manifest};
use harrier_sim::record::flags;
use harrier_sim::regs::{bits, offset};
use harrier_sim::{decode_frame, model, Config};

use crate::helpers::*;

fn rtl_board(n: usize) -> (Board, DeviceModel) {
    let manifest = Manifest::model(n);
    let dm = DeviceModel::with_cores(&manifest, |_| {
        Box::new(RtlEmulator::new().expect("harrier-rtl built with Verilator"))
    });
    let mut opts = fast();
    opts.timeout = std::time::Duration::from_secs(5);
    (Board::open_with(&manifest, &dm, opts).unwrap(), dm)
}

#[test]
fn the_driver_runs_frames_on_the_verilated_core() {
    let (mut board, dm) = rtl_board(1);
    let core = board.core_mut(0).unwrap();
    // Core::open checked ID, VERSION and CAPS as the RTL's register file reads them.
    assert_eq!(core.harris().identity().id, harrier_sim::regs::ID_VALUE);
    for (i, (w, h)) in [(64u32, 48u32), (80, 40), (48, 64)].into_iter().enumerate() {
        let cfg = Config::new(w, h).with_threshold(1000);
        core.configure(&cfg).unwrap();
        let px = squares(w, h, i as u32);
        let frames = core.counters().frames;
        let want = model::run_stream(&px, &cfg, frames);
        let got = core.run_frame_report(&px).unwrap();
        assert!(!want.corners.is_empty());
        assert_eq!(got.records.corners, want.corners, "frame {i}");
        assert_eq!(got.records.end.frame, want.end.frame);
        assert_eq!(got.records.end.status, want.end.status);
        assert_eq!(got.counters.detected, want.detected);
        assert_eq!(
            got.counters.cycles, got.records.end.cycles,
            "CYCLES is the record's"
        );
    }
    // A short frame: the RTL flags it and pads with zeros, as the model does.
    let cfg = Config::new(64, 48).with_threshold(1000);
    core.configure(&cfg).unwrap();
    let px = squares(64, 48, 1);
    let frames = core.counters().frames;
    let got = core.run_frame(&px[..2000]).unwrap();
    let want = model::run_stream(&px[..2000], &cfg, frames);
    assert_eq!(got.corners, want.corners);
    assert_eq!(got.end.status, want.end.status);
    assert!(dm.violations().is_empty());
}

#[test]
fn the_verilated_core_recovers_after_a_dma_fault() {
    let (mut board, dm) = rtl_board(1);
    let core = board.core_mut(0).unwrap();
    let cfg = Config::new(64, 48).with_threshold(1000);
    core.configure(&cfg).unwrap();
    let px = squares(64, 48, 2);
    dm.inject(
        0,
        Fault::DmaError {
            channel: Channel::S2mm,
            fault: DmaFault::Slave,
        },
    );
    assert!(matches!(core.run_frame(&px), Err(DriverError::Dma { .. })));
    next_frames_exact(core, &px, &cfg);
    // The frame's records waited in the core for the drain after the restart.
    assert_eq!(core.stats().stale_transfers, 1);

    // An MM2S error leaves the RTL's frame in flight: the driver's SOFT_RESET closes it
    // with an ABORTED end-of-frame record, taken before the DMA reset.
    let frames = core.counters().frames;
    dm.inject(
        0,
        Fault::DmaError {
            channel: Channel::Mm2s,
            fault: DmaFault::Slave,
        },
    );
    assert!(matches!(core.run_frame(&px), Err(DriverError::Dma { .. })));
    assert_eq!(
        core.counters().frames,
        frames + 1,
        "the ABORTED record counts"
    );
    assert_ne!(core.harris().status().flags() & flags::ABORTED, 0);
    assert_eq!(
        core.stats().stale_transfers,
        1,
        "drained before the DMA reset"
    );
    next_frames_exact(core, &px, &cfg);
    assert!(dm.violations().is_empty());
}

fn next_frames_exact(core: &mut harrier_driver::Core, px: &[u8], cfg: &Config) {
    for _ in 0..2 {
        let frames = core.counters().frames;
        let want = model::run_stream(px, cfg, frames);
        let got = core.run_frame_report(px).unwrap();
        assert_eq!(got.records.corners, want.corners);
        assert_eq!(got.records.end.frame, frames);
        assert_eq!(got.records.end.status, want.end.status);
        assert_eq!(got.s2mm_bytes, want.bytes().len());
        assert!(!got.aborted);
    }
}

/// The model's core does on SOFT_RESET what the RTL does: nothing between frames; a frame
/// in flight closed by an ABORTED end-of-frame record that counts in FRAMES and sets
/// STATUS.ABORTED; with ENABLE set, the rest of the input transfer dropped.
#[test]
fn the_models_soft_reset_is_the_rtls() {
    let cfg = Config::new(64, 48).with_threshold(1000);
    let px = squares(64, 48, 2);
    let mut rtl = RtlEmulator::new().unwrap();
    let mut sim = SimCore::default();
    let cores: [&mut dyn CoreEmulator; 2] = [&mut rtl, &mut sim];
    let mut seen = Vec::new();
    for c in cores {
        for (off, v) in [
            (offset::WIDTH, cfg.width),
            (offset::HEIGHT, cfg.height),
            (offset::THRESHOLD, cfg.threshold),
            (offset::CONTROL, bits::CONTROL_ENABLE),
        ] {
            c.write32(off, v);
        }
        let mut got = Vec::new();
        let regs = |c: &mut dyn CoreEmulator| {
            [
                offset::STATUS,
                offset::FRAMES,
                offset::CORNERS,
                offset::SIZE_ERRORS,
            ]
            .map(|o| c.read32(o))
        };
        // Between frames: no record.
        c.write32(offset::CONTROL, bits::CONTROL_SOFT_RESET);
        got.push((c.take_output().map(|o| o.len()), regs(c)));
        // A frame cut before its TLAST, then SOFT_RESET with ENABLE clear.
        c.write32(offset::CONTROL, bits::CONTROL_ENABLE);
        c.feed(&px[..64]);
        assert!(!c.ready(), "a frame is in flight");
        c.write32(offset::CONTROL, bits::CONTROL_SOFT_RESET);
        let out = c.take_output().expect("an ABORTED end-of-frame record");
        let rec = decode_frame(&out).unwrap();
        assert!(rec.corners.is_empty());
        got.push((Some(out.len()), regs(c)));
        got.push((
            Some(rec.end.frame as usize),
            [rec.end.status as u32, 0, 0, 0],
        ));
        // The next whole frame is exact, numbered after the ABORTED one.
        c.write32(offset::CONTROL, bits::CONTROL_ENABLE);
        let out = c.stream(&px).unwrap();
        let want = model::run_stream(&px, &cfg, 1);
        assert_eq!(decode_frame(&out).unwrap().corners, want.corners);
        // SOFT_RESET with ENABLE set mid-frame: the rest of the transfer is dropped, then
        // the ABORTED record goes out; the transfer after it is the next frame.
        c.feed(&px[..64]);
        c.write32(
            offset::CONTROL,
            bits::CONTROL_ENABLE | bits::CONTROL_SOFT_RESET,
        );
        assert!(
            c.take_output().is_none(),
            "the record waits for the input's TLAST"
        );
        let aborted = decode_frame(&c.stream(&px[64..]).unwrap()).unwrap();
        assert!(aborted.corners.is_empty());
        assert_eq!((aborted.end.frame, aborted.end.status), (2, flags::ABORTED));
        let out = decode_frame(&c.stream(&px).unwrap()).unwrap();
        assert_eq!(out.corners, model::run_stream(&px, &cfg, 3).corners);
        assert_eq!(out.end.frame, 3);
        seen.push(got);
    }
    assert_eq!(seen[0], seen[1], "RTL vs model");
    assert_eq!(seen[0][1].1[0] & bits::STATUS_BUSY, 0);
    assert_eq!(
        seen[0][2].1[0],
        flags::ABORTED as u32,
        "status ABORTED alone"
    );
}
