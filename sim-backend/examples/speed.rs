//! Times the model (`model::run_frame`, the fast path) on raw 8-bit frames, one thread:
//! `cargo run --release -p harrier-sim --example speed -- FRAMES.raw WxH [PASSES [portable|avx2|avx512]]`.
//! Prints `model: X ms a frame` (the median pass over all frames), the line
//! scripts/speed-vs-opencv.py reads.

use std::time::Instant;

use harrier_sim::fast::Level;
use harrier_sim::{model, Config};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: speed FRAMES.raw WxH [PASSES [portable|avx2|avx512]]");
        std::process::exit(2);
    }
    let data = std::fs::read(&args[1]).unwrap_or_else(|e| {
        eprintln!("speed: cannot read {}: {e}", args[1]);
        std::process::exit(1)
    });
    let size: Vec<u32> = args[2].split('x').filter_map(|v| v.parse().ok()).collect();
    let [w, h] = size[..] else {
        eprintln!("speed: bad size '{}', expected WxH", args[2]);
        std::process::exit(2)
    };
    let passes: usize = args.get(3).and_then(|p| p.parse().ok()).unwrap_or(3);
    let level = match args.get(4).map(String::as_str) {
        None => Level::best(),
        Some("portable") => Level::Portable,
        Some("avx2") => Level::Avx2,
        Some("avx512") => Level::Avx512,
        Some("neon") => Level::Neon,
        Some(l) => {
            eprintln!("speed: unknown level '{l}'");
            std::process::exit(2)
        }
    };
    if !level.is_available() {
        eprintln!("speed: this CPU cannot run {level:?}");
        std::process::exit(2);
    }
    let cfg = Config::new(w, h);
    if let Err(e) = cfg.validate() {
        eprintln!("speed: {e}");
        std::process::exit(2);
    }
    let n = cfg.pixels();
    if data.is_empty() || data.len() % n != 0 {
        eprintln!("speed: {} is not a whole number of {w}x{h} frames", args[1]);
        std::process::exit(1);
    }
    let frames: Vec<&[u8]> = data.chunks_exact(n).collect();
    let mut corners = 0;
    let mut times: Vec<f64> = (0..passes.max(1))
        .map(|_| {
            let t = Instant::now();
            corners = frames
                .iter()
                .map(|f| model::run_stream_at(level, f, &cfg, 0).corners.len())
                .sum::<usize>();
            t.elapsed().as_secs_f64() / frames.len() as f64
        })
        .collect();
    times.sort_by(f64::total_cmp);
    println!(
        "model: {:.3} ms a frame ({} frames of {w}x{h}, median of {} passes, best {:.3} ms, {corners} corners a pass, level {:?})",
        times[times.len() / 2] * 1e3,
        frames.len(),
        times.len(),
        times[0] * 1e3,
        level
    );
}
