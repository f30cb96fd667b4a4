//! `harrier selftest` on the device model: every core bit-exact, and a core that
//! returns wrong bytes found and named.

use harrier_driver::model::{FrameEngine, SimCore, SimEngine};
use harrier_driver::{selftest, Board, DeviceModel, Manifest};
use harrier_sim::model::FrameOutput;
use harrier_sim::Config;

/// harrier-sim with one bit of the second corner's sub-pixel dx flipped.
struct OffByOne;

impl FrameEngine for OffByOne {
    fn run(&mut self, stream: &[u8], cfg: &Config, frame: u32) -> FrameOutput {
        let mut out = SimEngine.run(stream, cfg, frame);
        out.corners[1].dx ^= 1;
        out
    }
}

#[test]
fn every_core_of_the_model_passes() {
    let (mut board, _m) = Board::open_model(5).unwrap();
    let r = selftest::run(&mut board);
    assert!(r.passed(), "{r}");
    let text = r.to_string();
    assert_eq!(text.lines().count(), 6, "{text}");
    assert!(
        text.lines().next().unwrap().starts_with("core0    ok"),
        "{text}"
    );
    assert!(
        text.ends_with("5/5 cores bit-exact with harrier-sim"),
        "{text}"
    );
}

#[test]
fn a_core_returning_wrong_bytes_fails_and_is_named() {
    let m = Manifest::model(5);
    let model = DeviceModel::with_cores(&m, |i| {
        if i == 3 {
            Box::new(SimCore::new(OffByOne))
        } else {
            Box::new(SimCore::default())
        }
    });
    let mut board = Board::open(&m, &model).unwrap();
    let r = selftest::run(&mut board);
    assert!(!r.passed());
    let bad: Vec<&str> = r
        .cores
        .iter()
        .filter(|c| !c.ok)
        .map(|c| c.name.as_str())
        .collect();
    assert_eq!(bad, ["core3"]);
    // Record 1, bytes 4..6 (dx).
    assert!(
        r.cores[3].detail.contains("at byte 20 (record 1)"),
        "{}",
        r.cores[3].detail
    );
}
