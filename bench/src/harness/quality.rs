//! Scoring corners: matching against the float reference, precision and recall,
//! repeatability under warps, the shift error, and a backend's row of the report.

use super::*;

/// Greedy nearest matching of `a` to `b` within `r`: `(i, j, distance)`.
pub fn match_points(a: &[(f64, f64)], b: &[(f64, f64)], r: f64) -> Vec<(usize, usize, f64)> {
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (j, p) in b.iter().enumerate() {
        grid.entry((p.0.floor() as i64, p.1.floor() as i64))
            .or_default()
            .push(j);
    }
    let reach = r.ceil() as i64;
    let mut used = vec![false; b.len()];
    let mut out = Vec::new();
    for (i, p) in a.iter().enumerate() {
        let (gx, gy) = (p.0.floor() as i64, p.1.floor() as i64);
        let mut best: Option<(usize, f64)> = None;
        for cy in gy - reach..=gy + reach {
            for cx in gx - reach..=gx + reach {
                for &j in grid.get(&(cx, cy)).into_iter().flatten() {
                    let d = (b[j].0 - p.0).hypot(b[j].1 - p.1);
                    if !used[j] && d <= r && best.is_none_or(|(_, e)| d < e) {
                        best = Some((j, d));
                    }
                }
            }
        }
        if let Some((j, d)) = best {
            used[j] = true;
            out.push((i, j, d));
        }
    }
    out
}

pub(super) fn points(d: &Detection) -> Vec<(f64, f64)> {
    d.corners.iter().map(|c| (c.x, c.y)).collect()
}

/// Precision, recall (within 1 px and at the same pixel) and the matched distances.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Quality {
    pub(super) found: usize,
    pub(super) truth: usize,
    pub(super) matched: usize,
    pub(super) same_pixel: usize,
    pub(super) sq: f64,
}

impl Quality {
    pub(super) fn merge(&mut self, o: &Quality) {
        self.found += o.found;
        self.truth += o.truth;
        self.matched += o.matched;
        self.same_pixel += o.same_pixel;
        self.sq += o.sq;
    }
    pub(super) fn add(&mut self, got: &[(f64, f64)], truth: &[reference::FloatCorner]) {
        let t: Vec<(f64, f64)> = truth.iter().map(|c| (c.x, c.y)).collect();
        let m = match_points(got, &t, MATCH_RADIUS);
        let pix: std::collections::HashSet<(i64, i64)> =
            truth.iter().map(|c| (c.xi as i64, c.yi as i64)).collect();
        self.found += got.len();
        self.truth += truth.len();
        self.matched += m.len();
        self.sq += m.iter().map(|x| x.2 * x.2).sum::<f64>();
        // The same integer maximum: a sub-pixel position within half a pixel of it (the
        // fit's offset is clamped to ±0.5, so rounding alone would miss +0.5).
        self.same_pixel += got
            .iter()
            .filter(|p| {
                let (x, y) = (p.0.round() as i64, p.1.round() as i64);
                (-1..=1).any(|dy| {
                    (-1..=1).any(|dx| {
                        let (i, j) = (x + dx, y + dy);
                        pix.contains(&(i, j))
                            && (p.0 - i as f64).abs() <= 0.5
                            && (p.1 - j as f64).abs() <= 0.5
                    })
                })
            })
            .count();
    }
    /// `a / b`, or null when there was nothing to count (`b == 0`): an empty detection is
    /// not a perfect one.
    pub(super) fn ratio(a: usize, b: usize) -> Option<f64> {
        (b > 0).then(|| a as f64 / b as f64)
    }
}

/// Repeatability of `d0` (on `f`) in `d1` (on `w.apply(f)`): corners whose image lies at
/// least `margin` inside the other frame, matched within [`REPEAT_RADIUS`]:
/// `(matched, min(n0, n1))`.
pub(super) fn repeat(f: &Frame, w: &Warp, d0: &Detection, d1: &Detection) -> (usize, usize) {
    let margin = harrier_sim::spec::CORNER_MARGIN as f64 + 2.0;
    let inside = |p: (f64, f64)| {
        p.0 >= margin
            && p.1 >= margin
            && p.0 <= f.width as f64 - 1.0 - margin
            && p.1 <= f.height as f64 - 1.0 - margin
    };
    let a: Vec<(f64, f64)> = points(d0)
        .into_iter()
        .map(|p| w.map(f, p))
        .filter(|&p| inside(p))
        .collect();
    let b: Vec<(f64, f64)> = points(d1)
        .into_iter()
        .filter(|&p| inside(w.unmap(f, p)))
        .collect();
    (
        match_points(&a, &b, REPEAT_RADIUS).len(),
        a.len().min(b.len()),
    )
}

/// What scoring one backend's corners gave, over every frame.
#[derive(Debug, Default)]
pub(super) struct Scored {
    pub(super) q: Quality,
    pub(super) agreement: Option<Agreement>,
    pub(super) repeatability: BTreeMap<String, Option<f64>>,
    pub(super) shift_errors: Vec<f64>,
}

pub(super) fn row(
    name: &str,
    threads: usize,
    frames: usize,
    t: &Timed,
    sc: &Scored,
    o: &Options,
) -> Row {
    let q = &sc.q;
    let fps = median(&t.fps_runs);
    let errs = &sc.shift_errors;
    let (sw, sh, n) = shift_scene(o.quick);
    Row {
        name: name.into(),
        threads,
        frames,
        frames_timed: frames * t.fps_runs.len(),
        warmup: o.warmup,
        repeats: t.fps_runs.len(),
        fps,
        fps_min: t.fps_runs.iter().copied().fold(f64::INFINITY, f64::min),
        fps_max: t.fps_runs.iter().copied().fold(0.0, f64::max),
        mpix_s: fps * t.mpix_per_frame,
        latency_ms_p50: pct(&t.total, 0.5),
        latency_ms_p99: p99(&t.total),
        compute_ms_p50: pct(&t.compute, 0.5),
        compute_ms_p99: p99(&t.compute),
        queue_ms_p50: t.queue.as_ref().map(|v| pct(v, 0.5)),
        latency_samples: t.total.len(),
        precision: Quality::ratio(q.matched, q.found),
        recall: Quality::ratio(q.matched, q.truth),
        precision_same_pixel: Quality::ratio(q.same_pixel, q.found),
        recall_same_pixel: Quality::ratio(q.same_pixel, q.truth),
        subpixel_rms: (q.matched > 0).then(|| (q.sq / q.matched as f64).sqrt()),
        corners: q.found,
        reference_corners: q.truth,
        opencv_agreement: sc.agreement,
        repeatability: sc.repeatability.clone(),
        repeatability_frames: if sc.repeatability.is_empty() {
            0
        } else {
            frames
        },
        pr_curve_frames: if sc.repeatability.is_empty() {
            0
        } else {
            frames
        },
        shift_error_px: (!errs.is_empty()).then(|| errs.iter().sum::<f64>() / errs.len() as f64),
        shift_error_p95_px: (!errs.is_empty()).then(|| pct(errs, 0.95)),
        shift_matches: errs.len(),
        shift_scene: if errs.is_empty() && sc.repeatability.is_empty() {
            "not measured".into()
        } else {
            format!("synthetic {sw}x{sh}, {n} shifts")
        },
        cycles_per_frame: t.cycles,
        pl_fps_one_core_derived: t.cycles.map(|c| PL_CLOCK_HZ / c),
    }
}

/// The shift-error scene's size and the shifts.
pub(super) fn shift_scene(quick: bool) -> (u32, u32, usize) {
    let (w, h) = if quick { (160, 128) } else { (320, 240) };
    (w, h, shifts(quick).len())
}

/// The known sub-pixel shifts of the shift measure (fewer with `quick`).
pub fn shifts(quick: bool) -> &'static [(f64, f64)] {
    if quick {
        &[(0.25, 0.5), (0.5, 0.0), (0.75, 0.25)]
    } else {
        &[
            (0.1, 0.3),
            (0.25, 0.5),
            (0.5, 0.0),
            (0.5, 0.5),
            (0.75, 0.25),
            (0.9, 0.6),
            (0.33, 0.67),
            (0.0, 0.8),
        ]
    }
}
