//! The Förstner corner locator (issue 20, `harrier_sim::locator`): the fast path equals the
//! clear model bit for bit (photos, adversarial and random frames, every SIMD level, no
//! tolerance); on rendered polygon scenes with known vertices its error is bounded (and the
//! fit's 2 px error fails the same bound); a checkerboard's crossing is one corner, not four;
//! the default (`fit`) output is unchanged.

use harrier_sim::fast::Level;
use harrier_sim::polygons::{self, VertexErrors};
use harrier_sim::{locator, model, spec, Config, Grid, Locator};

mod frames;
use frames::{frame, worst_case_frames};

fn forstner(w: u32, h: u32) -> Vec<Config> {
    let c = Config::new(w, h).with_locator(Locator::Forstner);
    vec![
        c,
        c.with_threshold(0),
        c.with_k(spec::K_MAX),
        c.with_max_corners(1),
        c.with_threshold(0).with_max_corners(7),
    ]
}

fn check(name: &str, stream: &[u8], cfg: &Config) -> u32 {
    let want = model::run_stream_oracle(stream, cfg, 3);
    for level in Level::available() {
        let got = model::run_stream_at(level, stream, cfg, 3);
        assert_eq!(got.bytes(), want.bytes(), "{name} {cfg:?} at {level:?}");
        assert_eq!(got, want, "{name} {cfg:?} at {level:?}");
    }
    let mut scratch = harrier_sim::fast::Scratch::default();
    assert_eq!(
        model::run_stream_in(&mut scratch, stream, cfg, 3),
        want,
        "{name}"
    );
    want.detected
}

fn photos() -> Vec<(String, u32, u32, Vec<u8>)> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/images");
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .expect("data/images")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let img = image::open(&p).unwrap().to_luma8();
            let (w, h) = img.dimensions();
            (p.display().to_string(), w, h, img.into_raw())
        })
        .collect()
}

#[test]
fn forstner_fast_path_is_the_oracle_on_every_photo() {
    let all = photos();
    assert!(all.len() >= 20, "expected the photos, found {}", all.len());
    for (i, (name, w, h, p)) in all.iter().enumerate() {
        // Under qemu-arm (one level, emulated) every fourth photo keeps CI time in bounds.
        if cfg!(target_arch = "arm") && i % 4 != 0 {
            continue;
        }
        let cfgs = forstner(*w, *h);
        // Every photo at the default, three more settings on a rotating subset.
        let found = check(name, p, &cfgs[0]);
        assert!(found > 0, "{name}: no corners");
        check(name, p, &cfgs[1 + i % 4]);
        // The record is the fit's format: every decoder reads it.
        let out = model::run_stream(p, &cfgs[0], 0);
        let back = harrier_sim::decode_frame(&out.bytes()).expect("decodes");
        assert_eq!(back.corners, out.corners);
    }
}

#[test]
fn forstner_fast_path_is_the_oracle_on_adversarial_and_random_frames() {
    for (name, w, h, p) in worst_case_frames() {
        for cfg in forstner(w as u32, h as u32) {
            check(&name, &p, &cfg);
        }
    }
    let mut x = 0x0BAD_5EEDu32;
    for (w, h) in [(16usize, 16usize), (17, 31), (64, 48), (203, 97)] {
        let p: Vec<u8> = (0..w * h)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                (x >> 24) as u8
            })
            .collect();
        for cfg in forstner(w as u32, h as u32) {
            check(&format!("random {w}x{h}"), &p, &cfg);
        }
    }
    // Short and long streams.
    let p = polygons::scene(9, 2, 2).pixels;
    let cfg = Config::new(140, 140).with_locator(Locator::Forstner);
    check("short", &p[..p.len() / 2], &cfg);
    let mut long = p.clone();
    long.extend_from_slice(&p[..1000]);
    check("long", &long, &cfg);
}

/// The fit's records of `stream` located on the host ([`locator::relocate`], with a grid
/// [`locator::relocate_cells`]) against the model with `cfg` (Förstner), byte for byte: the
/// rtl and fpga backends' path. Returns whether the case had corners.
fn check_relocated(name: &str, stream: &[u8], cfg: &Config) -> bool {
    let want = model::run_stream(stream, cfg, 3);
    // The frame as the core read it: a short stream padded with zeros, a long one cut.
    let mut frame = stream.to_vec();
    frame.resize(cfg.pixels(), 0);
    let fit_cfg = cfg
        .with_locator(Locator::Fit)
        .with_max_corners(cfg.max_corners.max(spec::DEFAULT_MAX_CORNERS));
    let fit = model::run_stream(stream, &fit_cfg, 3);
    assert!(!fit.end.overflow(), "{name}: the fit's list was cut");
    let locate = match cfg.grid {
        None => locator::relocate,
        Some(_) => locator::relocate_cells,
    };
    let got = locate(&frame, cfg.width as usize, &fit, cfg.max_corners)
        .expect("records inside the scored region");
    assert_eq!(got.bytes(), want.bytes(), "{name} {cfg:?}");
    assert_eq!(got, want, "{name} {cfg:?}");
    !want.corners.is_empty()
}

#[test]
fn the_fits_records_located_on_the_host_are_the_model_byte_for_byte() {
    let mut with_corners = 0;
    for (i, (name, w, h, p)) in photos().iter().enumerate() {
        if cfg!(target_arch = "arm") && i % 4 != 0 {
            continue;
        }
        let cfgs = forstner(*w, *h);
        with_corners += check_relocated(name, p, &cfgs[0]) as usize;
        // The caps: the dedupe comes before MAX_CORNERS.
        check_relocated(name, p, &cfgs[3]);
        check_relocated(name, p, &cfgs[0].with_max_corners(50));
        // The grid's kept records, located: with the cells' cap and MAX_CORNERS.
        let grid = cfgs[0].with_grid(Some(Grid::parse("8x6", 4).unwrap()));
        assert!(
            check_relocated(name, p, &grid),
            "{name}: the grid kept none"
        );
        check_relocated(name, p, &grid.with_max_corners(20));
    }
    assert!(with_corners >= 5, "{with_corners} photos with corners");
    for (name, w, h, p) in worst_case_frames() {
        for cfg in forstner(w as u32, h as u32) {
            // THRESHOLD 0 on a random or checker frame has more candidates than any cap.
            if model::run_stream(
                &p,
                &cfg.with_locator(Locator::Fit).with_max_corners(8192),
                3,
            )
            .end
            .overflow()
            {
                continue;
            }
            check_relocated(&name, &p, &cfg);
        }
    }
    let p = polygons::scene(9, 2, 2).pixels;
    let cfg = Config::new(140, 140).with_locator(Locator::Forstner);
    assert!(check_relocated("polygons", &p, &cfg));
    check_relocated("short", &p[..p.len() / 2], &cfg);
    let chk = frame(
        96,
        80,
        |x, y| if (x / 8 + y / 8) % 2 == 0 { 30 } else { 220 },
    );
    let cfg = Config::new(96, 80).with_locator(Locator::Forstner);
    assert!(check_relocated("checkerboard", &chk, &cfg));
    assert!(check_relocated(
        "checkerboard, 4x4/8",
        &chk,
        &cfg.with_grid(Some(Grid::parse("4x4", 8).unwrap()))
    ));
}

/// With a grid, Förstner locates what the cells kept and dedupes it in raster order of the NMS
/// pixels, whatever order the cells give: a grid whose cells keep every candidate gives the
/// corners (and DETECTED) Förstner gives without one, in the grid's order. A checkerboard has
/// four candidates at each crossing, a cell of 6x5 px holds at most one crossing, and the
/// dedupe drops three of them; the polygons' corners leave their 9x9 cells out of raster
/// order.
#[test]
fn with_a_grid_that_keeps_everything_forstner_gives_the_corners_it_gives_without_one() {
    let chk = frame(
        96,
        80,
        |x, y| if (x / 8 + y / 8) % 2 == 0 { 30 } else { 220 },
    );
    let p = polygons::scene(9, 2, 2).pixels;
    let mut reordered = false;
    for (name, px, w, h) in [("checkerboard", &chk, 96, 80), ("polygons", &p, 140, 140)] {
        let cfg = Config::new(w, h).with_locator(Locator::Forstner);
        let plain = model::run_stream(px, &cfg, 0);
        let fit = model::run_stream(px, &cfg.with_locator(Locator::Fit), 0);
        let g = Grid::parse("16x16", 8).unwrap();
        let fit_cells =
            model::run_stream(px, &cfg.with_locator(Locator::Fit).with_grid(Some(g)), 0);
        assert_eq!(
            fit_cells.corners.len(),
            fit.corners.len(),
            "{name}: the cells keep every fit corner"
        );
        let cells = model::run_stream(px, &cfg.with_grid(Some(g)), 0);
        if name == "checkerboard" {
            assert!(
                plain.corners.len() < fit.corners.len(),
                "the dedupe drops some ({} of {})",
                plain.corners.len(),
                fit.corners.len()
            );
        }
        let sorted = |v: &[harrier_sim::CornerRecord]| {
            let mut v = v.to_vec();
            v.sort_by_key(|c| (c.y, c.x, c.dy, c.dx, c.score));
            v
        };
        assert_eq!(sorted(&cells.corners), sorted(&plain.corners), "{name}");
        assert_eq!(cells.detected, plain.detected, "{name}");
        assert!(!cells.end.overflow(), "{name}");
        reordered |= cells.corners != plain.corners;
    }
    assert!(reordered, "a case whose grid order is not raster order");
    // Whatever the order: the checkerboard's fit records reversed keep the same corners.
    let fit = model::run_stream(&chk, &Config::new(96, 80), 0).corners;
    let (fwd, dropped) = locator::locate_records(&chk, 96, &fit).unwrap();
    let rev: Vec<_> = fit.iter().rev().copied().collect();
    let (back, dropped_back) = locator::locate_records(&chk, 96, &rev).unwrap();
    assert!(dropped > 0);
    assert_eq!(dropped_back, dropped);
    assert_eq!(back.iter().rev().copied().collect::<Vec<_>>(), fwd);
}

#[test]
fn a_record_outside_the_scored_region_is_refused_not_read_past_the_frame() {
    let p = polygons::scene(9, 2, 2).pixels;
    let cfg = Config::new(140, 140);
    let mut fit = model::run_stream(&p, &cfg, 0);
    assert!(locator::relocate(&p, 140, &fit, 8192).is_some());
    for (x, y) in [(139, 70), (70, 0), (5, 70), (70, 134)] {
        let mut bad = fit.clone();
        bad.corners[0].x = x;
        bad.corners[0].y = y;
        assert!(
            locator::relocate(&p, 140, &bad, 8192).is_none(),
            "({x}, {y})"
        );
    }
    fit.corners[0].x = 133;
    fit.corners[0].y = 6;
    assert!(
        locator::relocate(&p, 140, &fit, 8192).is_some(),
        "the last corner pixel"
    );
}

#[test]
fn fit_is_still_the_default_and_unchanged() {
    assert_eq!(Config::new(64, 64).locator, Locator::Fit);
    assert_eq!("forstner".parse::<Locator>(), Ok(Locator::Forstner));
    assert!("paraboloid".parse::<Locator>().is_err());
    let s = polygons::scene(5, 2, 2);
    let (w, h) = (s.width as u32, s.height as u32);
    let fit = model::run_stream(&s.pixels, &Config::new(w, h), 0);
    let explicit = model::run_stream(&s.pixels, &Config::new(w, h).with_locator(Locator::Fit), 0);
    assert_eq!(fit, explicit);
    let located = model::run_stream(
        &s.pixels,
        &Config::new(w, h).with_locator(Locator::Forstner),
        0,
    );
    assert_ne!(fit.corners, located.corners);
}

fn points(c: &[harrier_sim::CornerRecord]) -> Vec<(f64, f64)> {
    c.iter().map(|c| (c.x_subpixel(), c.y_subpixel())).collect()
}

/// The mean absolute vertex error over scenes 1..=n (4x3 cells each).
fn accuracy(locator: Locator, n: u64) -> VertexErrors {
    let mut all = VertexErrors::default();
    for seed in 1..=n {
        let s = polygons::scene(seed, 4, 3);
        let cfg = Config::new(s.width as u32, s.height as u32).with_locator(locator);
        let out = model::run_stream(&s.pixels, &cfg, 0);
        all.add(&VertexErrors::of(
            &s.vertices,
            &points(&out.corners),
            polygons::GATE,
        ));
    }
    all
}

#[test]
fn forstner_puts_corners_where_the_vertices_are() {
    let n = 4;
    let fit = accuracy(Locator::Fit, n);
    let fo = accuracy(Locator::Forstner, n);
    let (mf, mo) = (fit.mean().unwrap(), fo.mean().unwrap());
    eprintln!(
        "{n} scenes, {} vertices: fit {mf:.3} px ({} matched, {} missed), forstner {mo:.3} px ({} matched, {} missed)",
        fit.errors.len() + fit.misses,
        fit.errors.len(),
        fit.misses,
        fo.errors.len(),
        fo.misses
    );
    // The bound is the goal (measured 0.103 px on these 205 vertices); a broken
    // locator (the fit's peak is 1.5-2.3 px inside) fails it.
    const BOUND: f64 = 0.15;
    assert!(mf > 2.0 * BOUND, "the fit must not pass the bound: {mf}");
    assert!(mo <= BOUND, "forstner mean error {mo:.3} px > {BOUND}");
    // Recall: most vertices have a detection within the gate.
    // Measured 27 of 205 (the obtuse ones score below the default threshold).
    assert!(
        fo.misses * 5 <= fo.errors.len() + fo.misses,
        "misses {}",
        fo.misses
    );
}

#[test]
fn a_checkerboard_crossing_is_one_corner() {
    // Squares of 12 px with the crossings between pixels (at x.5, y.5), blurred a little:
    // the score has equal peaks around each crossing.
    let (w, h) = (100usize, 100usize);
    let sq = 12;
    let sharp = frame(w, h, |x, y| {
        if ((x + 2) / sq + (y + 2) / sq) % 2 == 0 {
            200
        } else {
            40
        }
    });
    // A 3x3 binomial blur (integer).
    let p = frame(w, h, |x, y| {
        let at = |dx: isize, dy: isize| {
            let (xx, yy) = (
                (x as isize + dx).clamp(0, w as isize - 1) as usize,
                (y as isize + dy).clamp(0, h as isize - 1) as usize,
            );
            sharp[yy * w + xx] as u32
        };
        let mut s = 0;
        for dy in -1..=1isize {
            for dx in -1..=1isize {
                s += at(dx, dy) * (2 - dx.unsigned_abs() as u32) * (2 - dy.unsigned_abs() as u32);
            }
        }
        ((s + 8) / 16) as u8
    });
    let cfg = Config::new(w as u32, h as u32);
    let fit = model::run_stream(&p, &cfg, 0).corners;
    let fo = model::run_stream(&p, &cfg.with_locator(Locator::Forstner), 0).corners;
    // The crossings inside the corner region: x = 12k − 2.5 for k = 1..=8.
    let crossings: Vec<(f64, f64)> = (1..=8)
        .flat_map(|j| (1..=8).map(move |i| ((12 * i) as f64 - 2.5, (12 * j) as f64 - 2.5)))
        .filter(|&(x, y)| x > 8.0 && y > 8.0 && x < w as f64 - 9.0 && y < h as f64 - 9.0)
        .collect();
    let per = |c: &[harrier_sim::CornerRecord]| -> Vec<usize> {
        crossings
            .iter()
            .map(|v| {
                points(c)
                    .iter()
                    .filter(|d| (d.0 - v.0).abs() <= 3.0 && (d.1 - v.1).abs() <= 3.0)
                    .count()
            })
            .collect()
    };
    let (nf, no) = (per(&fit), per(&fo));
    eprintln!(
        "{} crossings: fit {} detections ({} crossings with more than one), forstner {} ({})",
        crossings.len(),
        nf.iter().sum::<usize>(),
        nf.iter().filter(|&&n| n > 1).count(),
        no.iter().sum::<usize>(),
        no.iter().filter(|&&n| n > 1).count()
    );
    assert!(
        no.iter().all(|&n| n == 1),
        "forstner: detections per crossing {no:?}"
    );
    let e = VertexErrors::of(&crossings, &points(&fo), polygons::GATE);
    assert_eq!(e.misses, 0);
    let m = e.mean().unwrap();
    eprintln!("crossing error: forstner {m:.3} px");
    // Measured 0.039 px (0.138 with the separable weights of the first version): the
    // blurred saddle at the crossing bends the gradients there, and the ring weighs it less.
    assert!(m <= 0.1, "{m}");
}
