//! The Verilated `harris_core` behind the device model's register window: the driver's
//! register sequences run against the real register file and streams (feature `rtl`).

use harrier_driver::axi_dma::{Channel, DmaFault};
use harrier_driver::model::rtl::RtlEmulator;
use harrier_driver::{Board, DeviceModel, DriverError, Fault, Manifest};
use harrier_sim::{model, Config};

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
    for _ in 0..2 {
        let frames = core.counters().frames;
        let got = core.run_frame(&px).unwrap();
        assert_eq!(got.corners, model::run_stream(&px, &cfg, frames).corners);
        assert_eq!(got.end.frame, frames);
    }
}
