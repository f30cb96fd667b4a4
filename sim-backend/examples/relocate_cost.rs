//! The host's Förstner step on its own, for counting it on the A9 (`scripts/host-cost-arm.sh`):
//! `relocate_cost FRAME.raw W H REPS` runs the model's fit on the frame once and locates its
//! records `REPS` times ([`harrier_sim::locator::relocate`], what the rtl and fpga backends do
//! after each frame with `locator = forstner`), then prints the records and their check sum.
use harrier_sim::{locator, model, Config};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let usage = "usage: relocate_cost FRAME.raw W H REPS";
    let (w, h, reps): (u32, u32, u32) = match (a.get(2), a.get(3), a.get(4)) {
        (Some(w), Some(h), Some(r)) => (
            w.parse().expect(usage),
            h.parse().expect(usage),
            r.parse().expect(usage),
        ),
        _ => panic!("{usage}"),
    };
    let px = std::fs::read(a.get(1).expect(usage)).expect("the frame");
    assert_eq!(px.len(), (w * h) as usize, "a {w}x{h} frame");
    let cfg = Config::new(w, h);
    let fit = model::run_frame(&px, &cfg, 0);
    let mut sum = 0u64;
    for _ in 0..reps {
        let out = locator::relocate(&px, w as usize, &fit, cfg.max_corners).expect("in the region");
        sum = out.corners.iter().fold(sum, |s, c| {
            s.wrapping_mul(31)
                .wrapping_add(((c.x as u64) << 32) ^ ((c.y as u64) << 16) ^ (c.dx as u16 as u64))
        });
    }
    println!(
        "{{\"records\": {}, \"reps\": {reps}, \"sum\": {sum}}}",
        fit.corners.len()
    );
}
