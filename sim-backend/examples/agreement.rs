//! Measures the model against the float reference on every image in a folder
//! (default `data/images`) at a threshold (default the spec's).
//!
//! `cargo run --release -p harrier-sim --example agreement -- [DIR] [THRESHOLD]`

use harrier_sim::{agreement, spec, Config};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = args
        .first()
        .cloned()
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../data/images").to_string());
    let threshold: u32 = args
        .get(1)
        .map(|t| t.parse().expect("threshold"))
        .unwrap_or(spec::DEFAULT_THRESHOLD);
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .expect("read image folder")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    paths.sort();
    println!("| image | size | model | float | matched | model in float | float in model | mean sub-px err | max sub-px err |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for p in paths {
        let img = image::open(&p).expect("decode").to_luma8();
        let (w, h) = img.dimensions();
        let cfg = Config::new(w, h).with_threshold(threshold);
        let a = agreement::measure(img.as_raw(), &cfg);
        println!(
            "| {} | {w}x{h} | {} | {} | {} | {:.2}% | {:.2}% | {:.4} | {:.4} |",
            p.file_stem().unwrap().to_string_lossy(),
            a.fixed,
            a.float,
            a.matched,
            100.0 * a.fixed_in_float(),
            100.0 * a.float_in_fixed(),
            a.mean_subpixel_error,
            a.max_subpixel_error
        );
    }
}
