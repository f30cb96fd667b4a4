//! The runtime library's integration tests (one binary; see each module; the `harrier`
//! binary's are in cli/tests).

mod backends;
mod scheduler;
mod vo;

use std::path::PathBuf;

use harrier_runtime::frame::Frame;

/// The shared data folder.
pub fn data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data")
}

/// A bright square (4 corners) on a dark field, offset by `shift` px.
pub fn square(w: u32, h: u32, shift: u32) -> Frame {
    let mut px = vec![10u8; (w * h) as usize];
    for y in 16 + shift..(h - 16).max(17 + shift) {
        for x in 16 + shift..(w - 16).max(17 + shift) {
            px[(y * w + x) as usize] = 200;
        }
    }
    Frame::new(w, h, px).unwrap()
}
