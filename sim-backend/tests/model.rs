//! The model's stages against values worked out by hand, its invariants (proptest), and the
//! worst-case inputs of SPEC.md §3 (overflow checks are on in test builds, so any overflow
//! panics).

use harrier_sim::model::{self, Stages};
use harrier_sim::record::flags;
use harrier_sim::{reference, spec, Config};
use proptest::prelude::*;

mod frames;
use frames::{frame, worst_case_frames};

fn stages(p: &[u8], w: usize, h: usize) -> Stages {
    model::stages(p, &Config::new(w as u32, h as u32))
}

#[test]
fn impulse_moments_are_the_kernel_outer_product() {
    let (w, h, cx, cy) = (32, 32, 15, 17);
    let p = frame(w, h, |x, y| if (x, y) == (cx, cy) { 255 } else { 0 });
    let st = stages(&p, w, h);
    for y in 3..h - 3 {
        for x in 3..w - 3 {
            let (i, j) = (cx as i64 - x as i64 + 3, cy as i64 - y as i64 + 3);
            let inside = (0..7).contains(&i) && (0..7).contains(&j);
            let (ex, ey) = if inside {
                let (i, j) = (i as usize, j as usize);
                (
                    255 * spec::DERIV_SMOOTH[j] * spec::DERIV_DIFF[i],
                    255 * spec::DERIV_DIFF[j] * spec::DERIV_SMOOTH[i],
                )
            } else {
                (0, 0)
            };
            assert_eq!(st.ix[y * w + x], ex, "Ix at ({x}, {y})");
            assert_eq!(st.iy[y * w + x], ey, "Iy at ({x}, {y})");
        }
    }
}

#[test]
fn step_edge_by_hand() {
    // Dark left of column 16, bright from 16 on: Ix = 64·255·(sum of d over the bright taps).
    let (w, h) = (32, 24);
    let p = frame(w, h, |x, _| if x >= 16 { 255 } else { 0 });
    let st = stages(&p, w, h);
    let expect = [
        (12, 0),
        (13, 16_320),
        (14, 81_600),
        (15, 163_200),
        (16, 163_200),
        (17, 81_600),
        (18, 16_320),
        (19, 0),
    ];
    for y in 3..h - 3 {
        for (x, ix) in expect {
            assert_eq!(st.ix[y * w + x], ix, "Ix at ({x}, {y})");
            assert_eq!(st.iy[y * w + x], 0);
        }
    }
    // Gx = rsym(I, 3): 2040, 10200, 20400; Sxx at the edge = rsym(Σ w_i w_j Gx², 15) with the
    // row weights summing to 16: 16·(1·2040² + 4·10200² + 6·20400² + 4·20400² + 1·10200²)...
    let g = |ix: i64| spec::rsym(ix, 3);
    for x in 15..=16usize {
        let mut sum = 0i64;
        for (i, wi) in spec::SMOOTH.iter().enumerate() {
            let col = x + i - 2;
            let ix = expect.iter().find(|e| e.0 == col).map_or(0, |e| e.1) as i64;
            sum += 16 * wi * g(ix) * g(ix);
        }
        let y = 10;
        assert_eq!(
            st.sxx[y * w + x] as i64,
            spec::rsym(sum, 15),
            "Sxx at x = {x}"
        );
        assert_eq!(st.syy[y * w + x], 0);
        assert_eq!(st.sxy[y * w + x], 0);
        // An edge: R = −k·Sxx²: a negative score, never a corner.
        assert!(st.score[y * w + x] < 0);
    }
    assert!(!st.maxima.iter().any(|&m| m));
}

#[test]
fn square_has_four_symmetric_corners() {
    let (w, h) = (64, 64);
    let p = frame(w, h, |x, y| {
        if (20..44).contains(&x) && (20..44).contains(&y) {
            220
        } else {
            20
        }
    });
    let out = model::run_frame(&p, &Config::new(w as u32, h as u32), 3);
    assert_eq!(out.corners.len(), 4);
    assert_eq!(out.end.frame, 3);
    assert_eq!(out.end.status, 0);
    let c = &out.corners;
    // The corner of the square lies between pixels 19 and 20 (and 43, 44): mirrored pairs.
    assert_eq!(c[0].x + c[1].x, 63);
    assert_eq!(c[0].dx, -c[1].dx);
    assert_eq!(c[0].dy, c[1].dy);
    assert_eq!(c[0].score, c[3].score);
    for k in c {
        assert!((k.x_subpixel() - 19.5).abs() < 3.0 || (k.x_subpixel() - 43.5).abs() < 3.0);
    }
}

#[test]
fn constant_frames_have_no_corners_and_zero_stages() {
    for v in [0u8, 1, 128, 255] {
        let p = vec![v; 40 * 30];
        let st = stages(&p, 40, 30);
        assert!(st.ix.iter().chain(&st.iy).all(|&x| x == 0));
        assert!(st.score.iter().all(|&x| x == 0));
        assert!(!st.maxima.iter().any(|&m| m));
    }
}

#[test]
fn worst_case_inputs_stay_inside_the_spec_bounds() {
    for (name, w, h, p) in worst_case_frames() {
        let st = stages(&p, w, h);
        let max_i = st.ix.iter().chain(&st.iy).map(|v| v.abs()).max().unwrap();
        assert!(max_i <= 326_400, "{name}: |I| = {max_i}");
        let max_s = st.sxx.iter().chain(&st.syy).copied().max().unwrap();
        assert!(max_s <= 13_004_500, "{name}: S = {max_s}");
        assert!(st.sxx.iter().chain(&st.syy).all(|&v| v >= 0), "{name}");
        assert!(st.sxy.iter().all(|&v| v.abs() <= 13_004_500), "{name}");
        // The full run (corners, fit, records) is overflow-free too, and agrees with float.
        let cfg = Config::new(w as u32, h as u32);
        let out = model::run_frame(&p, &cfg, 0);
        assert_eq!(out.end.corners as usize, out.corners.len());
        let float = reference::detect(&p, w, h, cfg.threshold as f64, 0.04);
        let fixed: Vec<_> = out
            .corners
            .iter()
            .map(|c| (c.x as usize, c.y as usize))
            .collect();
        let flt: Vec<_> = float.iter().map(|c| (c.xi, c.yi)).collect();
        if !name.starts_with("checker") && name != "widest" {
            // Exact plateaus of equal score: ties resolve the same way only where no
            // rounding intervenes, so the checkerboards are compared by count only.
            assert_eq!(fixed, flt, "{name}");
        } else {
            assert_eq!(fixed.len(), flt.len(), "{name}");
        }
    }
}

#[test]
fn a_plateau_keeps_only_its_first_pixel() {
    // Scores are built from a frame; here we check the rule on the score map directly
    // through a frame with mirror symmetry, whose two maxima tie exactly.
    let (w, h) = (48, 48);
    let p = frame(w, h, |x, y| {
        if x == 23 || x == 24 {
            if y == 24 {
                255
            } else {
                0
            }
        } else {
            0
        }
    });
    let st = stages(&p, w, h);
    let peak = *st.score.iter().max().unwrap();
    let at_peak: Vec<usize> = (0..w * h).filter(|&i| st.score[i] == peak).collect();
    assert!(at_peak.len() >= 2, "the mirrored frame ties");
    let winners: Vec<usize> = at_peak.iter().copied().filter(|&i| st.maxima[i]).collect();
    assert_eq!(
        winners,
        vec![at_peak[0]],
        "only the first tied pixel in raster order wins"
    );
}

#[test]
fn short_long_and_bad_frames_follow_the_spec() {
    let (w, h) = (64u32, 48u32);
    let p = frame(w as usize, h as usize, |x, y| {
        ((x / 5 * 7919 + y / 5 * 104_729) % 251) as u8
    });
    let cfg = Config::new(w, h).with_max_corners(3);
    let good = model::run_stream(&p, &cfg, 9);
    // Short: the missing pixels are zeros.
    let short = model::run_stream(&p[..1000], &cfg, 9);
    let mut padded = p[..1000].to_vec();
    padded.resize(p.len(), 0);
    let pad = model::run_stream(&padded, &cfg, 9);
    assert_eq!(short.end.status & !flags::OVERFLOW, flags::SHORT_FRAME);
    assert_eq!(short.corners, pad.corners);
    // Long: the extra pixels are dropped.
    let mut long = p.clone();
    long.extend_from_slice(&[255; 77]);
    let l = model::run_stream(&long, &cfg, 9);
    assert_eq!(l.end.status & !flags::OVERFLOW, flags::LONG_FRAME);
    assert_eq!(l.corners, good.corners);
    // Overflow: the first MAX_CORNERS in raster order.
    assert!(good.detected > 3);
    assert_eq!(good.end.status, flags::OVERFLOW);
    assert_eq!(good.corners.len(), 3);
    let all = model::run_stream(&p, &cfg.with_max_corners(u32::MAX), 9);
    assert_eq!(&all.corners[..3], &good.corners[..]);
    // Bad config: only an end-of-frame record.
    let bad = model::run_stream(&p, &Config::new(8, 8), 9);
    assert_eq!(bad.end.status, flags::BAD_CONFIG);
    assert!(bad.corners.is_empty());
    assert_eq!(bad.bytes().len(), 16);
}

#[test]
fn ideal_cycles_formula() {
    assert_eq!(
        model::ideal_cycles(1241, 376, 466_616),
        466_616 + spec::tail_cycles(1241)
    );
    assert_eq!(
        model::ideal_cycles(100, 100, 5),
        10_000 + spec::tail_cycles(100)
    );
    assert_eq!(
        model::ideal_cycles(100, 100, 20_000),
        20_000 + spec::tail_cycles(100)
    );
}

fn random_frame() -> impl Strategy<Value = (usize, usize, Vec<u8>)> {
    // Blocky random texture: corners in abundance, ties rare.
    (24usize..48, 24usize..48).prop_flat_map(|(w, h)| {
        proptest::collection::vec(any::<u8>(), (w / 4 + 1) * (h / 4 + 1)).prop_map(move |blocks| {
            let bw = w / 4 + 1;
            let p = frame(w, h, |x, y| {
                blocks[(y / 4) * bw + x / 4] ^ ((x * 31 + y * 17) % 7) as u8
            });
            (w, h, p)
        })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn whole_pixel_translation_moves_corners_by_the_same_amount(
        (w, h, a) in random_frame(), tx in 0usize..9, ty in 0usize..9,
    ) {
        let (bw, bh) = (w + 12, h + 12);
        let b = frame(bw, bh, |x, y| {
            if x >= tx && y >= ty && x - tx < w && y - ty < h { a[(y - ty) * w + x - tx] } else { 77 }
        });
        let ca = model::corners_of(&stages(&a, w, h));
        let cb = model::corners_of(&stages(&b, bw, bh));
        // A corner decision reads pixels up to 7 px away: compare where that stays inside `a`.
        let inner = |x: usize, y: usize| x >= 7 && y >= 7 && x + 7 < w && y + 7 < h;
        let mut from_a: Vec<_> = ca.iter().filter(|c| inner(c.x as usize, c.y as usize))
            .map(|c| (c.x as usize + tx, c.y as usize + ty, c.dx, c.dy, c.score)).collect();
        let mut from_b: Vec<_> = cb.iter()
            .filter(|c| (c.x as usize) >= tx && (c.y as usize) >= ty && inner(c.x as usize - tx, c.y as usize - ty))
            .map(|c| (c.x as usize, c.y as usize, c.dx, c.dy, c.score)).collect();
        from_a.sort();
        from_b.sort();
        let vacuous = from_a.is_empty();
        prop_assert_eq!(from_a, from_b);
        // A frame whose corners all lie outside the interior proves nothing: it does not
        // count towards the cases (proptest draws another).
        prop_assume!(!vacuous, "no corner in the interior");
    }

    #[test]
    fn a_quarter_turn_maps_scores_and_corners_exactly((w, h, a) in random_frame()) {
        // b(x, y) = a(y, h-1-x): b is h wide and w high.
        let b = frame(h, w, |x, y| a[(h - 1 - x) * w + y]);
        let sa = stages(&a, w, h);
        let sb = stages(&b, h, w);
        for ya in 0..h {
            for xa in 0..w {
                let (xb, yb) = (h - 1 - ya, xa);
                prop_assert_eq!(sa.score[ya * w + xa], sb.score[yb * h + xb]);
                prop_assert_eq!(sa.ix[ya * w + xa], sb.iy[yb * h + xb]);
                prop_assert_eq!(sa.iy[ya * w + xa], -sb.ix[yb * h + xb]);
            }
        }
        // Corners map onto corners (the NMS tie rule is raster-order, so skip exact ties).
        let tied = |st: &Stages, ww: usize, i: usize| {
            let (x, y) = ((i % ww) as isize, (i / ww) as isize);
            (-2..=2).flat_map(|dy| (-2..=2).map(move |dx| (dx, dy))).filter(|&d| d != (0, 0))
                .any(|(dx, dy)| st.score[((y + dy) * ww as isize + x + dx) as usize] == st.score[i])
        };
        let ca = model::corners_of(&sa);
        let cb = model::corners_of(&sb);
        for c in &ca {
            let i = c.y as usize * w + c.x as usize;
            if tied(&sa, w, i) { continue; }
            let (xb, yb) = (h - 1 - c.y as usize, c.x as usize);
            let m = cb.iter().find(|d| (d.x as usize, d.y as usize) == (xb, yb));
            prop_assert!(m.is_some(), "corner {:?} lost by the rotation", c);
            let m = m.unwrap();
            prop_assert_eq!((m.dx, m.dy, m.score), (-c.dy, c.dx, c.score));
        }
        let untied_b = cb.iter().filter(|d| !tied(&sb, h, d.y as usize * h + d.x as usize)).count();
        let untied_a = ca.iter().filter(|c| !tied(&sa, w, c.y as usize * w + c.x as usize)).count();
        prop_assert_eq!(untied_a, untied_b);
    }

    #[test]
    fn constant_frames_never_have_corners(v in any::<u8>(), w in 16u32..64, h in 16u32..64) {
        let out = model::run_frame(&vec![v; (w * h) as usize], &Config::new(w, h).with_threshold(0), 0);
        prop_assert!(out.corners.is_empty());
        prop_assert_eq!(out.end.status, 0);
    }

    #[test]
    fn records_round_trip_through_the_decoder((w, h, a) in random_frame(), cap in 0u32..40) {
        let out = model::run_frame(&a, &Config::new(w as u32, h as u32).with_max_corners(cap), 5);
        let dec = harrier_sim::decode_frame(&out.bytes()).unwrap();
        prop_assert_eq!(dec.corners, out.corners);
        prop_assert_eq!(dec.end, out.end);
    }
}
