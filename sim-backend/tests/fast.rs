//! The fast path (`harrier_sim::fast`, behind `model::run_stream`) against the clear
//! implementation (`model::run_stream_oracle`), bit for bit: every output byte, the
//! DETECTED count and the status, at every SIMD level this CPU has, on the photos, the
//! adversarial frames, random frames, and sizes from the smallest legal frame to 2048 wide.

use harrier_sim::fast::Level;
use harrier_sim::{model, spec, Config};
use proptest::prelude::*;

mod frames;
use frames::{frame, worst_case_frames};

/// The register settings the model's tests use: the defaults, threshold 0, the k extremes,
/// MAX_CORNERS 0 and caps that overflow.
fn settings(w: u32, h: u32) -> Vec<Config> {
    let c = Config::new(w, h);
    vec![
        c,
        c.with_threshold(0),
        c.with_k(0),
        c.with_k(spec::K_MAX),
        c.with_threshold(0).with_k(spec::K_MAX),
        c.with_threshold(1_000_000),
        c.with_max_corners(0),
        c.with_max_corners(1),
        c.with_threshold(0).with_max_corners(7),
    ]
}

/// Asserts that every level gives the oracle's output for `stream` under `cfg`; returns
/// the number of corners found.
fn check(name: &str, stream: &[u8], cfg: &Config) -> u32 {
    let want = model::run_stream_oracle(stream, cfg, 11);
    for level in Level::available() {
        let got = model::run_stream_at(level, stream, cfg, 11);
        assert_eq!(got.bytes(), want.bytes(), "{name} {cfg:?} at {level:?}");
        assert_eq!(got, want, "{name} {cfg:?} at {level:?}");
    }
    assert_eq!(model::run_stream(stream, cfg, 11), want, "{name} {cfg:?}");
    want.detected
}

#[test]
fn the_best_level_is_available_and_listed() {
    let all = Level::available();
    assert_eq!(all[0], Level::Portable);
    assert!(all.contains(&Level::best()));
    eprintln!("levels on this CPU: {all:?}");
}

#[test]
fn fast_path_is_the_oracle_on_every_photo() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/images");
    let mut n = 0;
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .expect("data/images")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    paths.sort();
    for path in paths {
        let img = image::open(&path).unwrap().to_luma8();
        let (w, h) = img.dimensions();
        let name = path.display().to_string();
        let mut found = 0;
        // Under qemu-arm (one level, emulated) three of the nine settings keep CI time in
        // bounds; the other tests run every setting there too.
        let all = settings(w, h);
        let cfgs = if cfg!(target_arch = "arm") {
            vec![all[0], all[4], all[8]]
        } else {
            all
        };
        for cfg in cfgs {
            found += check(&name, img.as_raw(), &cfg);
        }
        assert!(found > 0, "{name}: no corners under any setting");
        n += 1;
    }
    assert!(n >= 20, "expected the photos, found {n}");
}

#[test]
fn fast_path_is_the_oracle_on_the_adversarial_frames() {
    for (name, w, h, p) in worst_case_frames() {
        for cfg in settings(w as u32, h as u32) {
            check(&name, &p, &cfg);
        }
    }
}

#[test]
fn fast_path_is_the_oracle_at_many_sizes() {
    // Smallest legal, odd widths and heights, widths around the vector lengths, 2048 wide.
    let sizes = [
        (16, 16),
        (17, 16),
        (16, 17),
        (17, 19),
        (23, 16),
        (31, 33),
        (33, 31),
        (47, 21),
        (63, 40),
        (64, 64),
        (65, 17),
        (129, 20),
        (255, 18),
        (1241, 30),
        (2047, 17),
        (2048, 16),
        (2048, 24),
    ];
    for (w, h) in sizes {
        let p = frame(w, h, |x, y| {
            // Blocks of random grey with a ramp: corners, edges and flat parts.
            let b = (x / 3 * 7919 + y / 3 * 104_729 + (x / 3) * (y / 3) * 31) % 251;
            (b + x + 2 * y) as u8
        });
        for cfg in settings(w as u32, h as u32) {
            check(&format!("{w}x{h}"), &p, &cfg);
        }
    }
}

#[test]
fn one_scratch_through_frames_of_changing_sizes_is_the_oracle() {
    // A wide frame leaves its rows in the buffers; narrower, shorter and taller frames after
    // it (and the adversarial frames) must not see them.
    let sizes = [
        (1241, 40),
        (64, 64),
        (17, 300),
        (2048, 16),
        (16, 16),
        (300, 17),
    ];
    let blocks = |w: usize, h: usize| {
        frame(w, h, |x, y| {
            ((x / 3 * 7919 + y / 3 * 104_729) % 251 + x) as u8
        })
    };
    let mut frames: Vec<_> = sizes
        .iter()
        .map(|&(w, h)| (format!("{w}x{h}"), w, h, blocks(w, h)))
        .collect();
    frames.extend(worst_case_frames());
    let mut scratch = harrier_sim::fast::Scratch::default();
    let mut corners = 0;
    for (name, w, h, p) in &frames {
        let cfg = Config::new(*w as u32, *h as u32).with_threshold(0);
        let want = model::run_stream_oracle(p, &cfg, 3);
        assert_eq!(
            model::run_stream_in(&mut scratch, p, &cfg, 3),
            want,
            "{name}"
        );
        corners += want.detected;
    }
    assert!(corners > 0);
}

#[test]
fn short_long_and_bad_streams_match_the_oracle() {
    let (w, h) = (40u32, 30u32);
    let p = frame(w as usize, h as usize, |x, y| {
        ((x * 37 + y * 101) % 256) as u8
    });
    let cfg = Config::new(w, h).with_threshold(0).with_max_corners(5);
    check("exact", &p, &cfg);
    check("short", &p[..500], &cfg);
    check("empty", &[], &cfg);
    let mut long = p.clone();
    long.extend_from_slice(&[255; 99]);
    check("long", &long, &cfg);
    check("bad size", &p, &Config::new(15, 80));
    check("bad k", &p, &Config::new(w, h).with_k(spec::K_MAX + 1));
}

fn random_frame() -> impl Strategy<Value = (usize, usize, Vec<u8>)> {
    (16usize..90, 16usize..70, 1usize..6).prop_flat_map(|(w, h, b)| {
        let (bw, bh) = (w / b + 1, h / b + 1);
        (
            proptest::collection::vec(any::<u8>(), bw * bh),
            proptest::collection::vec(0u8..8, w * h),
        )
            .prop_map(move |(blocks, noise)| {
                let p = frame(w, h, |x, y| {
                    blocks[(y / b) * bw + x / b].wrapping_add(noise[y * w + x])
                });
                (w, h, p)
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn fast_path_is_the_oracle_on_random_frames(
        (w, h, p) in random_frame(),
        threshold in prop_oneof![Just(0u32), 0u32..30_000, any::<u32>()],
        k in prop_oneof![Just(0u32), Just(spec::K_MAX), 0..=spec::K_MAX],
        cap in prop_oneof![Just(u32::MAX), 0u32..20],
        cut in 0usize..4,
    ) {
        let cfg = Config::new(w as u32, h as u32).with_threshold(threshold).with_k(k).with_max_corners(cap);
        // Mostly whole frames; sometimes short or long streams.
        let stream = match cut {
            0 => p[..p.len() / 2].to_vec(),
            1 => [p.as_slice(), &[200; 50]].concat(),
            _ => p,
        };
        let want = model::run_stream_oracle(&stream, &cfg, 3);
        for level in Level::available() {
            prop_assert_eq!(&model::run_stream_at(level, &stream, &cfg, 3), &want, "{:?}", level);
        }
    }
}

/// The Zynq build (armv7 with `+neon`, `.cargo/config.toml`) runs the NEON level: a build
/// that lost the flag would fall back to scalar code without a word.
#[test]
#[cfg(target_arch = "arm")]
fn the_zynq_build_runs_the_neon_level() {
    assert_eq!(Level::best(), Level::Neon, "armv7 built without +neon");
    assert_eq!(Level::available(), [Level::Portable, Level::Neon]);
}
