//! The relative pose of two views from matched points: the essential matrix by the
//! normalised eight-point algorithm inside RANSAC (Sampson distance), refitted on its
//! inliers, then split into the rotation and the direction of translation whose
//! triangulated points lie in front of both cameras (Hartley and Zisserman, §9.6 and §11).
//!
//! Points are normalised image coordinates (`K⁻¹ [u v 1]`); the pose is `x₂ = R x₁ + t`,
//! `|t| = 1` (the scale is not in two views), and `E = [t]ₓ R`, so `x₂ᵀ E x₁ = 0`.

use nalgebra::{Matrix3, SMatrix, Vector3};

/// A point (normalised or in pixels).
pub type Point = (f64, f64);
/// A point in the first view and the same point in the second.
pub type Pair = (Point, Point);

/// RANSAC settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// Hypotheses drawn.
    pub iterations: usize,
    /// A point pair is an inlier when its Sampson distance is below this (normalised
    /// units: pixels / focal length).
    pub threshold: f64,
    /// The seed of the draws (the result is a function of the input and this).
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        RansacParams {
            iterations: 300,
            threshold: 1e-3,
            seed: 0x5eed,
        }
    }
}

/// What [`relative_pose`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct RelativePose {
    /// `x₂ = R x₁ + t`.
    pub r: [[f64; 3]; 3],
    /// The direction of translation (unit).
    pub t: [f64; 3],
    /// Which pairs were inliers of the final fit.
    pub inliers: Vec<bool>,
}

fn sampson(e: &Matrix3<f64>, a: (f64, f64), b: (f64, f64)) -> f64 {
    let x1 = Vector3::new(a.0, a.1, 1.0);
    let x2 = Vector3::new(b.0, b.1, 1.0);
    let ex1 = e * x1;
    let etx2 = e.transpose() * x2;
    let num = x2.dot(&ex1);
    let den = ex1.x * ex1.x + ex1.y * ex1.y + etx2.x * etx2.x + etx2.y * etx2.y;
    if den <= 0.0 {
        return f64::INFINITY;
    }
    (num * num / den).sqrt()
}

/// The eight-point estimate from `pairs` (at least 8), projected onto the essential
/// manifold (two equal singular values, one zero); points normalised first (centroid at
/// 0, mean distance √2) for conditioning.
fn eight_point(pairs: &[Pair]) -> Option<Matrix3<f64>> {
    if pairs.len() < 8 {
        return None;
    }
    let norm = |pts: &mut dyn Iterator<Item = (f64, f64)>| -> Matrix3<f64> {
        let v: Vec<(f64, f64)> = pts.collect();
        let n = v.len() as f64;
        let (mx, my) = v
            .iter()
            .fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
        let d = v.iter().map(|p| (p.0 - mx).hypot(p.1 - my)).sum::<f64>() / n;
        let s = if d > 0.0 { 2f64.sqrt() / d } else { 1.0 };
        Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
    };
    let t1 = norm(&mut pairs.iter().map(|p| p.0));
    let t2 = norm(&mut pairs.iter().map(|p| p.1));
    let mut a = nalgebra::DMatrix::<f64>::zeros(pairs.len().max(9), 9);
    for (i, &(p, q)) in pairs.iter().enumerate() {
        let x1 = t1 * Vector3::new(p.0, p.1, 1.0);
        let x2 = t2 * Vector3::new(q.0, q.1, 1.0);
        for r in 0..3 {
            for c in 0..3 {
                a[(i, 3 * r + c)] = x2[r] * x1[c];
            }
        }
    }
    let svd = a.svd(false, true);
    let vt = svd.v_t?;
    // The right singular vector of the smallest singular value.
    let (k, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let e = SMatrix::<f64, 3, 3>::from_fn(|r, c| vt[(k, 3 * r + c)]);
    let e = t2.transpose() * e * t1;
    let svd = e.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    Some(u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0)) * vt)
}

/// The (R, t) of `e` (of the four) that puts the most of `pairs` in front of both cameras.
fn decompose(e: &Matrix3<f64>, pairs: &[Pair]) -> (Matrix3<f64>, Vector3<f64>) {
    let svd = e.svd(true, true);
    let (mut u, mut vt) = (svd.u.expect("u"), svd.v_t.expect("v_t"));
    if u.determinant() < 0.0 {
        u = -u;
    }
    if vt.determinant() < 0.0 {
        vt = -vt;
    }
    let w = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let t = u.column(2).into_owned();
    let candidates = [
        (u * w * vt, t),
        (u * w * vt, -t),
        (u * w.transpose() * vt, t),
        (u * w.transpose() * vt, -t),
    ];
    let in_front = |r: &Matrix3<f64>, t: &Vector3<f64>| {
        pairs
            .iter()
            .filter(|&&(p, q)| {
                // Depths z₁, z₂ with z₂ x₂ = z₁ R x₁ + t, least squares.
                let x1 = Vector3::new(p.0, p.1, 1.0);
                let x2 = Vector3::new(q.0, q.1, 1.0);
                let rx1 = r * x1;
                let m = nalgebra::Matrix3x2::from_columns(&[rx1, -x2]);
                let Some(z) = (m.transpose() * m)
                    .try_inverse()
                    .map(|i| i * m.transpose() * -t)
                else {
                    return false;
                };
                z[0] > 0.0 && z[1] > 0.0
            })
            .count()
    };
    candidates
        .into_iter()
        .max_by_key(|(r, t)| in_front(r, t))
        .expect("four candidates")
}

/// The relative pose from normalised point pairs `(x₁, x₂)`, or `None` with fewer than 8
/// pairs or no consistent fit.
pub fn relative_pose(pairs: &[Pair], p: &RansacParams) -> Option<RelativePose> {
    if pairs.len() < 8 {
        return None;
    }
    let mut rng = p.seed | 1;
    let mut next = || {
        // xorshift64*
        rng ^= rng >> 12;
        rng ^= rng << 25;
        rng ^= rng >> 27;
        rng.wrapping_mul(0x2545_f491_4f6c_dd1d)
    };
    let inliers_of = |e: &Matrix3<f64>| -> Vec<bool> {
        pairs
            .iter()
            .map(|&(a, b)| sampson(e, a, b) < p.threshold)
            .collect()
    };
    let mut best: Option<(usize, Vec<bool>)> = None;
    for _ in 0..p.iterations {
        let mut pick: Vec<usize> = Vec::with_capacity(8);
        while pick.len() < 8 {
            let i = (next() % pairs.len() as u64) as usize;
            if !pick.contains(&i) {
                pick.push(i);
            }
        }
        let sample: Vec<_> = pick.iter().map(|&i| pairs[i]).collect();
        let Some(e) = eight_point(&sample) else {
            continue;
        };
        let inl = inliers_of(&e);
        let n = inl.iter().filter(|&&b| b).count();
        if best.as_ref().is_none_or(|(m, _)| n > *m) {
            best = Some((n, inl));
        }
    }
    let (_, inl) = best?;
    let chosen: Vec<_> = pairs
        .iter()
        .zip(&inl)
        .filter(|(_, &b)| b)
        .map(|(p, _)| *p)
        .collect();
    let e = eight_point(&chosen)?;
    let inliers = inliers_of(&e);
    let final_pairs: Vec<_> = pairs
        .iter()
        .zip(&inliers)
        .filter(|(_, &b)| b)
        .map(|(p, _)| *p)
        .collect();
    if final_pairs.len() < 8 {
        return None;
    }
    let (r, t) = decompose(&e, &final_pairs);
    Some(RelativePose {
        r: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
        t: [t.x, t.y, t.z],
        inliers,
    })
}

/// The angle between two rotations, in degrees.
pub fn rotation_error_deg(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> f64 {
    // trace(A Bᵀ)
    let tr: f64 = (0..3)
        .map(|i| (0..3).map(|k| a[i][k] * b[i][k]).sum::<f64>())
        .sum();
    ((tr - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The angle between two directions, in degrees (`None` if either is zero).
pub fn direction_error_deg(a: [f64; 3], b: [f64; 3]) -> Option<f64> {
    let n = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let (na, nb) = (n(a), n(b));
    if na == 0.0 || nb == 0.0 {
        return None;
    }
    let c = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (na * nb);
    Some(c.clamp(-1.0, 1.0).acos().to_degrees())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::corridor::{mul, rotation};

    /// Points in front of two cameras with a known motion, projected exactly, with a
    /// quarter of the pairs replaced by garbage: RANSAC recovers the motion.
    #[test]
    fn recovers_a_known_motion_through_outliers() {
        let r = rotation(0.02, -0.015, 0.01);
        let t = [0.1, -0.05, -0.99];
        let mut s = 7u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pairs = Vec::new();
        for i in 0..200 {
            let x = [rnd() * 8.0 - 4.0, rnd() * 6.0 - 3.0, 4.0 + rnd() * 20.0];
            let y = mul(&r, x);
            let y = [y[0] + t[0], y[1] + t[1], y[2] + t[2]];
            let a = (x[0] / x[2], x[1] / x[2]);
            let b = if i % 4 == 0 {
                (rnd() - 0.5, rnd() - 0.5) // an outlier
            } else {
                (y[0] / y[2], y[1] / y[2])
            };
            pairs.push((a, b));
        }
        // Exact projections: a tight threshold keeps the inliers only, and the fit is exact.
        let tight = RansacParams {
            threshold: 1e-6,
            ..Default::default()
        };
        let got = relative_pose(&pairs, &tight).expect("a pose");
        let (er, et) = (
            rotation_error_deg(&got.r, &r),
            direction_error_deg(got.t, t).unwrap(),
        );
        assert!(er < 1e-6 && et < 1e-6, "{er} {et}: {:?} {:?}", got.r, got.t);
        let kept: Vec<usize> = (0..200).filter(|&i| got.inliers[i]).collect();
        assert_eq!(kept, (0..200).filter(|i| i % 4 != 0).collect::<Vec<_>>());
        assert!(relative_pose(&pairs[..7], &RansacParams::default()).is_none());
    }
}
