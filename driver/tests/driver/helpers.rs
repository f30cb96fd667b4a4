//! Small helpers shared by the tests.
#![allow(dead_code)]

use std::time::Duration;

use harrier_driver::{Board, Core, CoreOptions, DeviceModel};
use harrier_sim::Config;

/// Bright squares on a dark field, shifted by `seed`: a few corners each.
pub fn squares(w: u32, h: u32, seed: u32) -> Vec<u8> {
    let (w, h) = (w as usize, h as usize);
    let mut p = vec![12u8; w * h];
    let s = seed as usize % 7;
    for (x0, y0, side) in [(12 + s, 12, 20), (w / 2 + s, h / 3, 14)] {
        for y in y0..(y0 + side).min(h) {
            for x in x0..(x0 + side).min(w) {
                p[y * w + x] = 200;
            }
        }
    }
    p
}

/// Short timeouts so that fault tests stay fast.
pub fn fast() -> CoreOptions {
    CoreOptions {
        timeout: Duration::from_millis(40),
        reset_timeout: Duration::from_millis(20),
        ..CoreOptions::default()
    }
}

/// One configured core on a fresh model.
pub fn one_core(opts: CoreOptions, cfg: &Config) -> (Core, DeviceModel) {
    let (mut board, model) = Board::open_model_with(1, opts).unwrap();
    let mut core = board.take_core(0).unwrap();
    core.configure(cfg).unwrap();
    (core, model)
}
