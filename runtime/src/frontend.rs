//! A small visual-odometry front end (issue 20, part 4): the relative pose of consecutive
//! frames from their corners, two ways.
//!
//! - **KLT:** the corners of the first frame tracked into the second by pyramidal
//!   Lucas-Kanade ([`crate::klt`]), then the pose by RANSAC on the essential matrix
//!   ([`crate::epipolar`]).
//! - **Re-detection:** the core detects in every frame at no host cost, so the second
//!   frame's own corners are there too: each KLT track takes the second frame's corner
//!   nearest its prediction (within a gate, and only if no other track claims it), and the
//!   pose is solved on the detected positions, the KLT only associating them.
//!
//! Tracks that do not come back (tracked back into the first frame, they land more than
//! `backward_px` from where they started) are dropped first: weak corners track poorly, and
//! this finds them whatever the scene's contrast (chosen on the tuning corridor of
//! `examples/vo_corridor.rs`: at 0.25 px the KLT direction error of every detector there fell
//! by 18-40% over 79 frame pairs).
//!
//! The errors against the truth: rotation (degrees per frame) and the direction of
//! translation (degrees), the two things two views fix.

use crate::corridor::{Camera, Pose};
use crate::epipolar::{self, Pair, RansacParams};
use crate::frame::Frame;
use crate::klt::{self, KltParams, Pyramid};

/// The front end's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// The tracker.
    pub klt: KltParams,
    /// Pyramid levels.
    pub levels: usize,
    /// RANSAC (its threshold in pixels is `threshold_px`).
    pub ransac: RansacParams,
    /// Inlier threshold in pixels.
    pub threshold_px: f64,
    /// Re-detection: the gate around a prediction (px).
    pub gate_px: f64,
    /// Forward-backward check: a track is kept only when tracking its end back into the
    /// first frame lands within this many px of where it started (`None`: no check).
    pub backward_px: Option<f64>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            // A flatter window than 10 grey levels² a pixel tracks poorly (neutral on the
            // tuning corridor, better on the first held-out one's blank wall).
            klt: KltParams {
                min_eigen: 10.0,
                ..KltParams::default()
            },
            levels: 3,
            ransac: RansacParams::default(),
            threshold_px: 1.0,
            gate_px: 1.5,
            backward_px: Some(0.25),
        }
    }
}

/// One frame pair's estimate and its errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Point pairs given to RANSAC.
    pub pairs: usize,
    /// Its inliers.
    pub inliers: usize,
    /// Rotation error (degrees).
    pub rotation_deg: f64,
    /// Translation-direction error (degrees).
    pub direction_deg: f64,
}

/// The KLT front end's pairs: each of `corners_a` where KLT tracks it in frame `b`, those that
/// do not come back (`p.backward_px`) dropped.
pub fn tracks(pa: &Pyramid, pb: &Pyramid, corners_a: &[(f64, f64)], p: &Params) -> Vec<Pair> {
    let mut tracked = klt::track(pa, pb, corners_a, &p.klt);
    if let Some(limit) = p.backward_px {
        let ends: Vec<(f64, f64)> = tracked.iter().flatten().copied().collect();
        let mut back = klt::track(pb, pa, &ends, &p.klt).into_iter();
        for (t, &start) in tracked.iter_mut().zip(corners_a) {
            if t.is_some() {
                let ok = back
                    .next()
                    .flatten()
                    .is_some_and(|b| (b.0 - start.0).hypot(b.1 - start.1) <= limit);
                if !ok {
                    *t = None;
                }
            }
        }
    }
    corners_a
        .iter()
        .zip(&tracked)
        .filter_map(|(&x, t)| t.map(|y| (x, y)))
        .collect()
}

/// The re-detection front end's pairs from the KLT's `tracks`: each track's start with the
/// detection in frame `b` (`corners_b`) nearest its prediction, within `p.gate_px`, kept when
/// that detection's nearest prediction is this track's.
pub fn associate(tracks: &[Pair], corners_b: &[(f64, f64)], p: &Params) -> Vec<Pair> {
    let near = |q: (f64, f64), set: &[(f64, f64)]| {
        set.iter()
            .enumerate()
            .map(|(i, &c)| (i, (c.0 - q.0).hypot(c.1 - q.1)))
            .min_by(|x, y| x.1.total_cmp(&y.1))
    };
    let preds: Vec<_> = tracks.iter().map(|t| t.1).collect();
    tracks
        .iter()
        .filter_map(|&(x, pred)| {
            let (j, d) = near(pred, corners_b)?;
            let (back, _) = near(corners_b[j], &preds)?;
            (d <= p.gate_px && preds[back] == pred).then_some((x, corners_b[j]))
        })
        .collect()
}

/// The pose from `a` to `b` (taken from `truth_a` and `truth_b`) estimated from `pairs`,
/// with its errors; `None` when RANSAC finds none.
pub fn solve(
    camera: &Camera,
    pairs: &[Pair],
    truth_a: &Pose,
    truth_b: &Pose,
    p: &Params,
) -> Option<Step> {
    let n = |q: (f64, f64)| ((q.0 - camera.cx) / camera.f, (q.1 - camera.cy) / camera.f);
    let norm: Vec<_> = pairs.iter().map(|&(a, b)| (n(a), n(b))).collect();
    let ransac = RansacParams {
        threshold: p.threshold_px / camera.f,
        ..p.ransac
    };
    let est = epipolar::relative_pose(&norm, &ransac)?;
    let (r, t) = truth_a.relative(truth_b);
    Some(Step {
        pairs: pairs.len(),
        inliers: est.inliers.iter().filter(|&&b| b).count(),
        rotation_deg: epipolar::rotation_error_deg(&est.r, &r),
        direction_deg: epipolar::direction_error_deg(est.t, t)?,
    })
}

/// A front end over a sequence: medians over its frame pairs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Frame pairs.
    pub pairs: usize,
    /// Pairs with a pose (the medians are over these).
    pub solved: usize,
    /// Median rotation error, degrees per frame (`None`: none solved).
    pub rotation_deg: Option<f64>,
    /// Median translation-direction error, degrees.
    pub direction_deg: Option<f64>,
    /// The 95% intervals of the two medians ([`median_interval`]; `None`: fewer than
    /// [`INTERVAL_MIN`] pairs solved): how far a median of this many pairs can move.
    pub rotation_interval: Option<(f64, f64)>,
    /// See `rotation_interval`.
    pub direction_interval: Option<(f64, f64)>,
    /// Mean point pairs a frame pair given to RANSAC.
    pub mean_pairs: f64,
}

/// One front end over a sequence: every frame pair's estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    /// Frame pairs.
    pub pairs: usize,
    /// The pairs with a pose: `(i, step)` for frames `i` and `i + 1`, in order.
    pub steps: Vec<(usize, Step)>,
    /// Point pairs given to RANSAC, all pairs together.
    pub given: usize,
}

impl Sequence {
    /// The medians over the pairs and their intervals.
    pub fn summary(&self) -> Summary {
        let rot: Vec<f64> = self.steps.iter().map(|s| s.1.rotation_deg).collect();
        let dir: Vec<f64> = self.steps.iter().map(|s| s.1.direction_deg).collect();
        Summary {
            pairs: self.pairs,
            solved: self.steps.len(),
            rotation_deg: median(&rot),
            direction_deg: median(&dir),
            rotation_interval: median_interval(&rot),
            direction_interval: median_interval(&dir),
            mean_pairs: self.given as f64 / self.pairs.max(1) as f64,
        }
    }
}

/// Both front ends over `frames` (filmed by `camera` from `poses`), each frame's corners in
/// `corners`: `[KLT, re-detection]`, each pair's estimate. Each frame's pyramid is built
/// once. Panics unless the three lists are as long as each other.
pub fn run(
    camera: &Camera,
    frames: &[Frame],
    poses: &[Pose],
    corners: &[Vec<(f64, f64)>],
    p: &Params,
) -> [Sequence; 2] {
    assert!(frames.len() == poses.len() && frames.len() == corners.len());
    let pairs = frames.len().saturating_sub(1);
    let mut out: [Sequence; 2] = std::array::from_fn(|_| Sequence {
        pairs,
        steps: Vec::new(),
        given: 0,
    });
    let mut prev: Option<Pyramid> = None;
    for i in 0..frames.len() {
        let next = Pyramid::new(&frames[i], p.levels);
        if let Some(pa) = &prev {
            // The KLT runs once a pair: re-detection associates its tracks.
            let klt = tracks(pa, &next, &corners[i - 1], p);
            let redetect = associate(&klt, &corners[i], p);
            for (seq, pp) in out.iter_mut().zip([klt, redetect]) {
                seq.given += pp.len();
                let step = solve(camera, &pp, &poses[i - 1], &poses[i], p);
                seq.steps.extend(step.map(|s| (i - 1, s)));
            }
        }
        prev = Some(next);
    }
    out
}

/// [`run`]'s medians: `[KLT, re-detection]`.
pub fn evaluate(
    camera: &Camera,
    frames: &[Frame],
    poses: &[Pose],
    corners: &[Vec<(f64, f64)>],
    p: &Params,
) -> [Summary; 2] {
    run(camera, frames, poses, corners, p).map(|s| s.summary())
}

/// The bit-exact model's corners on each of `images` as `(x, y, score)` (`cfg` sized to
/// them), one cell-threshold state carried from frame to frame as a core carries it.
pub fn model_corners(images: &[Frame], cfg: &harrier_sim::Config) -> Vec<Vec<(f64, f64, f64)>> {
    let mut state = harrier_sim::GridState::default();
    images
        .iter()
        .enumerate()
        .map(|(i, f)| {
            harrier_sim::model::run_stream_adaptive(&mut state, &f.pixels, cfg, i as u32)
                .corners
                .iter()
                .map(|c| (c.x_subpixel(), c.y_subpixel(), c.score as f64))
                .collect()
        })
        .collect()
}

/// The OpenCV-style baseline's corners (Harris k = 0.04, `R > quality · max R`,
/// `cornerSubPix`) on each of `images` as `(x, y, R)`.
pub fn opencv_style_corners(images: &[Frame], quality: f64) -> Vec<Vec<(f64, f64, f64)>> {
    images
        .iter()
        .map(|f| {
            let (w, h) = (f.width as usize, f.height as usize);
            harrier_sim::opencv_style::detect(&f.pixels, w, h, 0.04, quality)
                .iter()
                .map(|c| (c.x, c.y, c.response))
                .collect()
        })
        .collect()
}

/// The strongest `n` of `(x, y, score)`.
pub fn strongest(mut v: Vec<(f64, f64, f64)>, n: usize) -> Vec<(f64, f64)> {
    v.sort_by(|a, b| b.2.total_cmp(&a.2));
    v.truncate(n);
    v.into_iter().map(|(x, y, _)| (x, y)).collect()
}

/// The strongest first, none within `d` px of one kept before, at most `n`
/// (goodFeaturesToTrack's selection).
pub fn min_distance(mut v: Vec<(f64, f64, f64)>, n: usize, d: f64) -> Vec<(f64, f64)> {
    v.sort_by(|a, b| b.2.total_cmp(&a.2));
    let mut kept: Vec<(f64, f64)> = Vec::new();
    for (x, y, _) in v {
        if kept.len() == n {
            break;
        }
        if kept.iter().all(|k| (k.0 - x).hypot(k.1 - y) >= d) {
            kept.push((x, y));
        }
    }
    kept
}

/// Frame pairs a block of [`median_interval`]'s bootstrap: neighbouring pairs see the same
/// walls, so their errors are not independent, and resampling them one by one would make
/// the interval too narrow.
pub const INTERVAL_BLOCK: usize = 10;
/// Fewest values [`median_interval`] gives an interval for (two blocks).
pub const INTERVAL_MIN: usize = 2 * INTERVAL_BLOCK;
/// Resamples a [`median_interval`].
pub const INTERVAL_RESAMPLES: usize = 2000;

/// The 95% interval of the median of the series `v` by a moving-block bootstrap
/// ([`block_bootstrap`]). `None` below [`INTERVAL_MIN`] values.
pub fn median_interval(v: &[f64]) -> Option<(f64, f64)> {
    let mut pick = Vec::with_capacity(v.len());
    block_bootstrap(v.len(), |idx| {
        pick.clear();
        pick.extend(idx.iter().map(|&i| v[i]));
        median(&pick)
    })
}

/// A front end's error relative to another's on the same frame pairs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ratio {
    /// Frame pairs both solved (the ratio is over these).
    pub pairs: usize,
    /// The median translation-direction error of one over the other's.
    pub ratio: f64,
    /// Its 95% interval ([`block_bootstrap`], the same resampled pairs for both).
    pub interval: (f64, f64),
}

/// `a`'s median translation-direction error over `b`'s, on the frame pairs both solved, with
/// its interval: both resampled by the same blocks of pairs, so a hard stretch of the
/// sequence counts against both (paired: tighter than two independent medians' intervals
/// would make it, though on the bench's corridors about as wide as one median's own).
/// `None` below [`INTERVAL_MIN`] common pairs or when `b`'s median is 0.
pub fn direction_ratio(a: &Sequence, b: &Sequence) -> Option<Ratio> {
    let common: Vec<(f64, f64)> = a
        .steps
        .iter()
        .filter_map(|(i, sa)| {
            let sb = b.steps.iter().find(|(j, _)| j == i)?;
            Some((sa.direction_deg, sb.1.direction_deg))
        })
        .collect();
    let (mut pa, mut pb) = (Vec::new(), Vec::new());
    let mut ratio = |idx: &[usize]| {
        pa.clear();
        pb.clear();
        pa.extend(idx.iter().map(|&i| common[i].0));
        pb.extend(idx.iter().map(|&i| common[i].1));
        let (ma, mb) = (median(&pa)?, median(&pb)?);
        (mb > 0.0).then(|| ma / mb)
    };
    let all: Vec<usize> = (0..common.len()).collect();
    let r = ratio(&all)?;
    let interval = block_bootstrap(common.len(), ratio)?;
    Some(Ratio {
        pairs: common.len(),
        ratio: r,
        interval,
    })
}

/// The 95% interval of a statistic of a series of `n` by a moving-block bootstrap: `stat`
/// of [`INTERVAL_RESAMPLES`] resamples, each `n` indices made of runs of [`INTERVAL_BLOCK`]
/// consecutive ones started at random (a fixed seed: the same input gives the same
/// interval), their 2.5th and 97.5th percentiles. `None` below [`INTERVAL_MIN`], or when
/// `stat` gives `None` for a resample.
pub fn block_bootstrap(
    n: usize,
    mut stat: impl FnMut(&[usize]) -> Option<f64>,
) -> Option<(f64, f64)> {
    if n < INTERVAL_MIN {
        return None;
    }
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        // xorshift64*
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        state.wrapping_mul(0x2545_F491_4F6C_DD1D)
    };
    let starts = (n - INTERVAL_BLOCK + 1) as u64;
    let mut idx = Vec::with_capacity(n + INTERVAL_BLOCK);
    let mut values = Vec::with_capacity(INTERVAL_RESAMPLES);
    for _ in 0..INTERVAL_RESAMPLES {
        idx.clear();
        while idx.len() < n {
            let s = (next() % starts) as usize;
            idx.extend(s..s + INTERVAL_BLOCK);
        }
        idx.truncate(n);
        values.push(stat(&idx)?);
    }
    values.sort_by(f64::total_cmp);
    let r = INTERVAL_RESAMPLES;
    Some((values[r * 25 / 1000], values[r * 975 / 1000 - 1]))
}

/// The median of `v` (`None` when empty).
pub fn median(v: &[f64]) -> Option<f64> {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    (n > 0).then(|| {
        if n % 2 == 1 {
            s[n / 2]
        } else {
            (s[n / 2 - 1] + s[n / 2]) / 2.0
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::corridor::{forward_path, Scene};

    /// On eight frames of the rendered corridor, both front ends recover the motion from the
    /// bit-exact model's corners (the fit's, 8x6 cells of 4, thresholds adapting). Measured:
    /// KLT 0.018° rotation and 1.26° direction (medians of 7 pairs), re-detection 0.161° and
    /// 7.2° (worse at this size: the fit's corners sit inside the corner by an amount that
    /// changes with scale, which forward motion changes; `examples/vo_corridor.rs` and
    /// `harrier bench --vo-frames` measure the full-size sequences).
    #[test]
    fn both_front_ends_recover_the_corridor_motion() {
        let data = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/images/");
        let tex: Vec<Frame> = [
            "skimage_gravel.png",
            "skimage_brick.png",
            "sporco_barbara.png",
        ]
        .iter()
        .map(|n| Frame::load(std::path::Path::new(&format!("{data}{n}"))).unwrap())
        .collect();
        let cam = Camera::with_fov(320, 180, 70.0);
        let mut scene = Scene::photo_corridor(cam, &tex);
        scene.samples = 2;
        let path = forward_path(8, 0.1, 6.0);
        let frames: Vec<Frame> = path.iter().map(|p| scene.render(p)).collect();
        let cfg = harrier_sim::Config::new(320, 180)
            .with_threshold(2000)
            .with_grid(Some(harrier_sim::Grid::parse("8x6", 4).unwrap()));
        let corners: Vec<Vec<(f64, f64)>> = model_corners(&frames, &cfg)
            .into_iter()
            .map(|c| c.into_iter().map(|(x, y, _)| (x, y)).collect())
            .collect();
        let p = Params::default();
        let [klt, redetect] = evaluate(&cam, &frames, &path, &corners, &p);
        for (name, s, (max_r, max_d)) in [
            ("KLT", klt, (0.06, 4.0)),
            ("re-detection", redetect, (0.3, 12.0)),
        ] {
            eprintln!("{name}: {s:?}");
            assert_eq!((s.pairs, s.solved), (7, 7), "{name}: a pose for every pair");
            let (mr, md) = (s.rotation_deg.unwrap(), s.direction_deg.unwrap());
            assert!(mr < max_r && md < max_d, "{name}: {s:?}");
        }
    }

    /// Selection: the strongest, and goodFeaturesToTrack's minimum distance.
    #[test]
    fn selection_keeps_the_strongest_and_spaces_them() {
        let v = vec![
            (0.0, 0.0, 1.0),
            (1.0, 0.0, 3.0),
            (20.0, 0.0, 2.0),
            (21.0, 0.0, 0.5),
        ];
        assert_eq!(strongest(v.clone(), 2), vec![(1.0, 0.0), (20.0, 0.0)]);
        assert_eq!(
            min_distance(v.clone(), 9, 5.0),
            vec![(1.0, 0.0), (20.0, 0.0)]
        );
        assert_eq!(min_distance(v, 1, 5.0), vec![(1.0, 0.0)]);
    }

    /// The interval: none below two blocks, a point for a constant series, and on i.i.d.
    /// uniform series of 199 (the bench's pairs) it holds the true median 0.5 in at least 34
    /// of 40 draws (95% nominal; the blocks cost some coverage on independent data).
    #[test]
    fn the_median_interval_holds_the_median() {
        assert_eq!(median_interval(&[1.0; INTERVAL_MIN - 1]), None);
        assert_eq!(median_interval(&[0.25; 50]), Some((0.25, 0.25)));
        let mut state = 12345u64;
        let mut uniform = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut held = 0;
        for _ in 0..40 {
            let v: Vec<f64> = (0..199).map(|_| uniform()).collect();
            let (lo, hi) = median_interval(&v).unwrap();
            let m = median(&v).unwrap();
            assert!(lo <= m && m <= hi && lo < hi, "{lo} {m} {hi}");
            held += usize::from(lo <= 0.5 && 0.5 <= hi);
        }
        assert!(held >= 34, "{held} of 40");
    }

    /// The paired ratio: a series against itself scaled by 2 is exactly 2 with a point
    /// interval; against an independent copy its interval is far tighter than its median's
    /// own when the pairs share a hard stretch; pairs only one solved are left out.
    #[test]
    fn the_direction_ratio_is_paired() {
        let step = |d: f64| Step {
            pairs: 8,
            inliers: 8,
            rotation_deg: 0.0,
            direction_deg: d,
        };
        let seq = |v: &[f64]| Sequence {
            pairs: v.len(),
            steps: v.iter().enumerate().map(|(i, &d)| (i, step(d))).collect(),
            given: 0,
        };
        // A hard stretch (pairs 60..100) both detectors find hard.
        let hard = |i: usize| if (60..100).contains(&i) { 5.0 } else { 1.0 };
        let a: Vec<f64> = (0..200)
            .map(|i| hard(i) * (1.0 + (i % 7) as f64 / 10.0))
            .collect();
        let b: Vec<f64> = (0..200)
            .map(|i| hard(i) * (1.0 + (i % 5) as f64 / 10.0))
            .collect();
        let twice: Vec<f64> = a.iter().map(|x| 2.0 * x).collect();
        let r = direction_ratio(&seq(&twice), &seq(&a)).unwrap();
        assert_eq!((r.pairs, r.ratio, r.interval), (200, 2.0, (2.0, 2.0)));
        let r = direction_ratio(&seq(&a), &seq(&b)).unwrap();
        let (lo, hi) = r.interval;
        assert!(lo <= r.ratio && r.ratio <= hi, "{r:?}");
        let own = median_interval(&a).unwrap();
        let m = median(&a).unwrap();
        assert!(
            (hi - lo) < (own.1 - own.0) / m,
            "paired {lo}..{hi}, own {own:?}"
        );
        // Pair 3 solved by one only: left out.
        let mut gappy = seq(&a);
        gappy.steps.retain(|(i, _)| *i != 3);
        assert_eq!(direction_ratio(&gappy, &seq(&b)).unwrap().pairs, 199);
        assert_eq!(direction_ratio(&seq(&a[..19]), &seq(&b[..19])), None);
    }
}
