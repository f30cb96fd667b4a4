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
//! The errors against the truth: rotation (degrees per frame) and the direction of
//! translation (degrees), the two things two views fix.

use crate::corridor::{Camera, Pose};
use crate::epipolar::{self, Pair, RansacParams};
use crate::frame::Frame;
use crate::klt::{self, KltParams, Pyramid};

/// How the second frame's points are found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Tracked by KLT.
    Klt,
    /// The second frame's corners, associated through the KLT predictions.
    Redetect,
}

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
}

impl Default for Params {
    fn default() -> Self {
        Params {
            klt: KltParams::default(),
            levels: 3,
            ransac: RansacParams::default(),
            threshold_px: 1.0,
            gate_px: 1.5,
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

/// The point pairs (pixels) from `a` to `b` by `method`.
pub fn pairs(
    method: Method,
    a: &Frame,
    b: &Frame,
    corners_a: &[(f64, f64)],
    corners_b: &[(f64, f64)],
    p: &Params,
) -> Vec<Pair> {
    let (pa, pb) = (Pyramid::new(a, p.levels), Pyramid::new(b, p.levels));
    let tracked = klt::track(&pa, &pb, corners_a, &p.klt);
    let moved = corners_a
        .iter()
        .zip(&tracked)
        .filter_map(|(&x, t)| t.map(|y| (x, y)));
    match method {
        Method::Klt => moved.collect(),
        Method::Redetect => {
            // The nearest detection to each prediction, kept when both choose each other.
            let near = |q: (f64, f64), set: &[(f64, f64)]| {
                set.iter()
                    .enumerate()
                    .map(|(i, &c)| (i, (c.0 - q.0).hypot(c.1 - q.1)))
                    .min_by(|x, y| x.1.total_cmp(&y.1))
            };
            let tracks: Vec<_> = moved.collect();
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
    }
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
    /// bit-exact model's corners (the fit's, 8x6 cells of 4). Measured: KLT 0.086° rotation
    /// and 3.7° direction (medians of 7 pairs), re-detection 0.165° and 7.4° (worse: the fit's
    /// corners sit inside the corner by an amount that changes with scale, which forward
    /// motion changes; see `examples/vo_corridor.rs` for the other detectors).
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
        let mut scene = Scene::corridor(cam, 2.0, 1.5, 60.0, 0.016, &tex);
        scene.samples = 2;
        let path = forward_path(8, 0.1, 6.0);
        let frames: Vec<Frame> = path.iter().map(|p| scene.render(p)).collect();
        let cfg = harrier_sim::Config::new(320, 180)
            .with_threshold(2000)
            .with_grid(Some(harrier_sim::Grid::parse("8x6", 4).unwrap()));
        let corners: Vec<Vec<(f64, f64)>> = frames
            .iter()
            .map(|f| {
                harrier_sim::model::run_stream(&f.pixels, &cfg, 0)
                    .corners
                    .iter()
                    .map(|c| (c.x_subpixel(), c.y_subpixel()))
                    .collect()
            })
            .collect();
        let p = Params::default();
        for method in [Method::Klt, Method::Redetect] {
            let (mut rot, mut dir) = (Vec::new(), Vec::new());
            for i in 0..frames.len() - 1 {
                let pp = pairs(
                    method,
                    &frames[i],
                    &frames[i + 1],
                    &corners[i],
                    &corners[i + 1],
                    &p,
                );
                let s = solve(&cam, &pp, &path[i], &path[i + 1], &p).expect("a pose");
                rot.push(s.rotation_deg);
                dir.push(s.direction_deg);
            }
            let (mr, md) = (median(&rot).unwrap(), median(&dir).unwrap());
            eprintln!("{method:?}: median rotation {mr:.4} deg, direction {md:.3} deg");
            let (max_r, max_d) = match method {
                Method::Klt => (0.15, 6.0),
                Method::Redetect => (0.3, 12.0),
            };
            assert!(mr < max_r && md < max_d, "{method:?}: {rot:?} {dir:?}");
        }
    }
}
