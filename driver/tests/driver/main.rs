//! The driver's integration tests: everything above the OS layer against the device
//! model, fault by fault; the OS layer against a fake sysfs tree (see `os.rs` module).

mod bitstreams;
mod faults;
mod helpers;
mod model_regs;
mod os_layer;
#[cfg(feature = "rtl")]
mod rtl;
mod tools;

use harrier_driver::{Board, CoreOptions, WaitMode};
use harrier_sim::{model, Config};
use helpers::*;

#[test]
fn a_frame_runs_end_to_end_and_matches_the_model() {
    let (mut board, model) = Board::open_model(5).unwrap();
    assert_eq!(board.len(), 5);
    for i in 0..5 {
        let core = board.core_mut(i).unwrap();
        let (w, h) = (96 + 8 * i as u32, 64);
        let cfg = Config::new(w, h).with_threshold(1000);
        core.configure(&cfg).unwrap();
        for frame_no in 0..3u32 {
            let px = squares(w, h, frame_no + i as u32);
            let want = model::run_frame(&px, &cfg, frame_no);
            let got = core.run_frame_report(&px).unwrap();
            assert_eq!(
                got.records.corners, want.corners,
                "core {i} frame {frame_no}"
            );
            assert_eq!(got.records.end, want.end);
            assert!(!got.records.corners.is_empty());
            assert_eq!(got.counters.frames, frame_no + 1);
            assert_eq!(got.counters.detected, want.detected);
            assert_eq!(got.s2mm_bytes, want.bytes().len());
        }
        assert_eq!(core.stats().frames_ok, 3);
        assert_eq!(core.stats().spurious_interrupts, 0);
    }
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}

#[test]
fn polling_mode_gives_the_same_records() {
    let opts = CoreOptions {
        wait: WaitMode::Poll,
        ..CoreOptions::default()
    };
    let (mut board, _model) = Board::open_model_with(1, opts).unwrap();
    let mut core = board.take_core(0).unwrap();
    let cfg = Config::new(80, 60);
    core.configure(&cfg).unwrap();
    let px = squares(80, 60, 1);
    let got = core.run_frame(&px).unwrap();
    assert_eq!(
        got,
        harrier_sim::decode_frame(&model::run_frame(&px, &cfg, 0).bytes()).unwrap()
    );
}
