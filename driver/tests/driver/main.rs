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

/// A core built without the per-cell grid (harris_core GRID = 0): GRID ignores writes.
struct NoGridCore(harrier_driver::model::SimCore);

impl harrier_driver::model::CoreEmulator for NoGridCore {
    fn read32(&mut self, offset: u32) -> u32 {
        self.0.read32(offset)
    }
    fn write32(&mut self, offset: u32, value: u32) {
        if offset != harrier_sim::regs::offset::GRID {
            self.0.write32(offset, value);
        }
    }
    fn ready(&mut self) -> bool {
        self.0.ready()
    }
    fn stream(&mut self, data: &[u8]) -> Option<Vec<u8>> {
        self.0.stream(data)
    }
    fn irq(&mut self) -> bool {
        self.0.irq()
    }
}

#[test]
fn the_grid_runs_on_the_core_and_a_build_without_it_is_refused() {
    use harrier_driver::model::{DeviceModel, SimCore};
    let (w, h) = (160u32, 96u32);
    let grid = harrier_sim::Grid::parse("4x3", 2).unwrap();
    let cfg = Config::new(w, h).with_threshold(800).with_grid(Some(grid));
    // The model core keeps its thresholds from frame to frame, as the RTL does: the
    // records equal the adaptive model's over a sequence.
    let (mut board, _model) = Board::open_model(1).unwrap();
    let core = board.core_mut(0).unwrap();
    core.configure(&cfg).unwrap();
    let mut state = harrier_sim::GridState::default();
    for n in 0..4u32 {
        let px = squares(w, h, n);
        let want = model::run_stream_adaptive(&mut state, &px, &cfg, n);
        let got = core.run_frame_report(&px).unwrap();
        assert_eq!(got.records.corners, want.corners, "frame {n}");
        assert_eq!(got.records.end, want.end);
        assert!(got.records.corners.len() <= 4 * 3 * 2);
        assert_eq!(got.counters.detected, want.detected);
    }
    // A bitstream without the grid: the driver says so, and the core still runs without it.
    let manifest = harrier_driver::Manifest::model(1);
    let dm = DeviceModel::with_cores(&manifest, |_| Box::new(NoGridCore(SimCore::default())));
    let mut board = Board::open_with(&manifest, &dm, CoreOptions::default()).unwrap();
    let core = board.core_mut(0).unwrap();
    let err = core.configure(&cfg).unwrap_err().to_string();
    assert!(err.contains("has no per-cell grid"), "{err}");
    let plain = cfg.with_grid(None);
    core.configure(&plain).unwrap();
    let px = squares(w, h, 9);
    let got = core.run_frame(&px).unwrap();
    assert_eq!(
        got,
        harrier_sim::decode_frame(&model::run_frame(&px, &plain, 0).bytes()).unwrap()
    );
    // A build whose CAPS says so (CAPS.GRID = 0, as the board manifests list the default
    // build): refused by the check before any register is written, and the model of that
    // build ignores GRID as its RTL does. The device model's own manifest is a grid build.
    use harrier_sim::regs::{offset, CAPS_GRID, CAPS_VALUE};
    let (mut grid_board, _m) = Board::open_model(1).unwrap();
    assert!(grid_board
        .core_mut(0)
        .unwrap()
        .harris()
        .identity()
        .has_grid());
    let mut manifest = harrier_driver::Manifest::model(1);
    manifest.cores[0].caps = Some(CAPS_VALUE);
    let dm = DeviceModel::new(&manifest);
    let mut board = Board::open_with(&manifest, &dm, CoreOptions::default()).unwrap();
    let core = board.core_mut(0).unwrap();
    assert!(!core.harris().identity().has_grid());
    let err = core.harris().check_config(&cfg).unwrap_err().to_string();
    assert!(err.contains("CAPS.GRID is 0"), "{err}");
    assert!(core.configure(&cfg).is_err());
    core.configure(&plain).unwrap();
    assert_eq!(core.run_frame(&px).unwrap(), got);
    use harrier_driver::model::CoreEmulator;
    let word = harrier_sim::grid::register(Some(grid));
    for (caps, reads) in [(CAPS_VALUE, 0), (CAPS_VALUE | CAPS_GRID, word)] {
        let mut c = SimCore::with_caps(harrier_driver::model::SimEngine, caps);
        c.write32(offset::GRID, word);
        assert_eq!(
            (c.read32(offset::CAPS), c.read32(offset::GRID)),
            (caps, reads)
        );
    }
    assert_eq!(
        SimCore::default().read32(offset::CAPS),
        CAPS_VALUE | CAPS_GRID
    );
}
