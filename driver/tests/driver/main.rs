//! The driver's integration tests: everything above the OS layer against the device
//! model, fault by fault; the OS layer against a fake sysfs tree (see `os.rs` module).

mod bitstreams;
mod board_faults;
mod clock;
mod faults;
mod first_board;
mod helpers;
mod host_path;
mod model_regs;
mod os_layer;
mod pingpong;
#[cfg(feature = "rtl")]
mod rtl;
mod selftest;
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

#[test]
fn a_kitti_size_frame_needs_and_gets_a_wide_length_register() {
    let (w, h) = (1241u32, 376u32);
    let cfg = Config::new(w, h);
    let mut px = vec![0u8; (w * h) as usize];
    for y in 0..h as usize {
        for x in 0..w as usize {
            // A checkerboard of 40-pixel squares with a gentle ramp: many corners.
            let v = if (x / 40 + y / 40) % 2 == 0 { 40 } else { 200 };
            px[y * w as usize + x] = (v + (x % 7) as i32) as u8;
        }
    }
    let want = model::run_frame(&px, &cfg, 0);
    assert!(want.corners.len() > 100);
    let (mut core, _m) = one_core(CoreOptions::default(), &cfg);
    assert_eq!(core.dma().length_bits(), 23);
    let got = core.run_frame_report(&px).unwrap();
    assert_eq!(got.records.corners, want.corners);
    assert_eq!(got.s2mm_bytes, 16 * (want.corners.len() + 1));

    // The IP's default 14-bit LENGTH (16,383 bytes) cannot take it: refused up front.
    let mut manifest = harrier_driver::Manifest::model(1);
    manifest.cores[0].dma_length_bits = 14;
    let m = harrier_driver::DeviceModel::new(&manifest);
    let mut board = Board::open(&manifest, &m).unwrap();
    let core = board.core_mut(0).unwrap();
    match core.configure(&cfg) {
        Err(harrier_driver::DriverError::TransferLength { bytes, bits, .. }) => {
            assert_eq!((bytes, bits), (466_616, 14))
        }
        other => panic!("{other:?}"),
    }
}
