//! The model on the paper's frame size: `cargo bench -p harrier-sim --bench model`.
//! `model (bit-exact)` is `model::run_frame` (the fast path at the CPU's best level, what
//! every user of the model runs); the other lines are its builds for each SIMD level, the
//! clear implementation it is tested against, the float reference, and the Förstner locator
//! in the model and on the host (`locator::relocate`, the rtl and fpga backends' step).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use harrier_sim::fast::Level;
use harrier_sim::{locator, model, reference, Config, Locator};

fn frame() -> (u32, u32, Vec<u8>) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/images/wide_sail_1241x376.png"
    );
    let img = image::open(path)
        .expect("wide_sail_1241x376.png")
        .to_luma8();
    let (w, h) = img.dimensions();
    (w, h, img.into_raw())
}

fn bench(c: &mut Criterion) {
    let (w, h, pixels) = frame();
    let cfg = Config::new(w, h);
    let mut g = c.benchmark_group("1241x376");
    g.throughput(Throughput::Elements(u64::from(w * h)));
    g.sample_size(20);
    g.bench_function("model (bit-exact)", |b| {
        b.iter(|| model::run_frame(&pixels, &cfg, 0))
    });
    for level in Level::available() {
        g.bench_function(format!("model fast path, {level:?}"), |b| {
            b.iter(|| model::run_stream_at(level, &pixels, &cfg, 0))
        });
    }
    g.bench_function("model oracle (clear implementation)", |b| {
        b.iter(|| model::run_stream_oracle(&pixels, &cfg, 0))
    });
    g.bench_function("float reference", |b| {
        b.iter(|| reference::detect(&pixels, w as usize, h as usize, cfg.threshold as f64, 0.04))
    });
    // Förstner in the model, and on the host over the fit's records (what the rtl and fpga
    // backends add to the core's frame).
    let fo = cfg.with_locator(Locator::Forstner);
    g.bench_function("model with locator = forstner", |b| {
        b.iter(|| model::run_frame(&pixels, &fo, 0))
    });
    let fit = model::run_frame(&pixels, &cfg, 0);
    g.bench_function(
        format!("host locator over the fit's {} records", fit.corners.len()),
        |b| b.iter(|| locator::relocate(&pixels, w as usize, &fit, fo.max_corners)),
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
