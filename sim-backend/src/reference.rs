//! The float CPU reference: the algorithm of SPEC.md in `f64`, with no rounding, no
//! shifts and no clamping of intermediate values. It is the `cpu` backend and the
//! yardstick for accuracy; it is never part of a bit-exact comparison.
//!
//! Scales match the fixed-point model's (G = I/8, S = ΣwP/2^15, score = R/2^16), so a
//! threshold means the same in both.

use crate::spec;

/// One corner of the float pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloatCorner {
    /// Integer column of the maximum.
    pub xi: usize,
    /// Integer row of the maximum.
    pub yi: usize,
    /// Sub-pixel column.
    pub x: f64,
    /// Sub-pixel row.
    pub y: f64,
    /// Score in the model's units.
    pub score: f64,
}

/// The float score map (zero outside the scored region, as in the model).
pub fn score_map(p: &[u8], w: usize, h: usize, k: f64) -> Vec<f64> {
    assert_eq!(p.len(), w * h, "pixel count");
    let r0 = spec::DERIV_RADIUS;
    let (s, d) = (spec::DERIV_SMOOTH, spec::DERIV_DIFF);
    let g_scale = (1u64 << spec::G_SHIFT) as f64;
    let mut gx = vec![0f64; w * h];
    let mut gy = vec![0f64; w * h];
    for y in r0..h - r0 {
        for x in r0..w - r0 {
            let (mut ax, mut ay) = (0f64, 0f64);
            for j in 0..7 {
                for i in 0..7 {
                    let v = p[(y + j - r0) * w + x + i - r0] as f64;
                    ax += (s[j] * d[i]) as f64 * v;
                    ay += (d[j] * s[i]) as f64 * v;
                }
            }
            gx[y * w + x] = ax / g_scale;
            gy[y * w + x] = ay / g_scale;
        }
    }
    let m = spec::SCORE_MARGIN;
    let r = spec::SMOOTH_RADIUS;
    let s_scale = (1u64 << spec::S_SHIFT) as f64;
    let r_scale = (1u64 << spec::R_SHIFT) as f64;
    let mut score = vec![0f64; w * h];
    for y in m..h - m {
        for x in m..w - m {
            let (mut a, mut b, mut c) = (0f64, 0f64, 0f64);
            for j in 0..5 {
                for i in 0..5 {
                    let q = (y + j - r) * w + x + i - r;
                    let wt = (spec::SMOOTH[j] * spec::SMOOTH[i]) as f64;
                    a += wt * gx[q] * gx[q];
                    c += wt * gy[q] * gy[q];
                    b += wt * gx[q] * gy[q];
                }
            }
            let (a, b, c) = (a / s_scale, b / s_scale, c / s_scale);
            score[y * w + x] = (a * c - b * b - k * (a + c) * (a + c)) / r_scale;
        }
    }
    score
}

/// The float pipeline's corners in raster order: the same threshold, the same 5x5 NMS
/// and tie rule, and the same paraboloid fit as the model, without quantisation.
pub fn detect(p: &[u8], w: usize, h: usize, threshold: f64, k: f64) -> Vec<FloatCorner> {
    let score = score_map(p, w, h, k);
    let m = spec::CORNER_MARGIN;
    let r = spec::NMS_RADIUS as isize;
    let mut out = Vec::new();
    for y in m..h - m {
        for x in m..w - m {
            let s = score[y * w + x];
            if s <= threshold {
                continue;
            }
            let at = |dx: isize, dy: isize| {
                score[(y as isize + dy) as usize * w + (x as isize + dx) as usize]
            };
            let is_max = (-r..=r).all(|dy| {
                (-r..=r).all(|dx| {
                    let q = at(dx, dy);
                    if dy < 0 || (dy == 0 && dx < 0) {
                        q < s
                    } else {
                        q <= s
                    }
                })
            });
            if !is_max {
                continue;
            }
            // The same paraboloid fit as the model (neighbours clamped at −f₀), unshifted.
            let h = |dx: isize, dy: isize| at(dx, dy).max(-s);
            let (mut nx, mut dx, mut ny, mut dy) = (0f64, 0f64, 0f64, 0f64);
            for t in -1..=1 {
                nx += h(1, t) - h(-1, t);
                dx += 2.0 * h(0, t) - h(1, t) - h(-1, t);
                ny += h(t, 1) - h(t, -1);
                dy += 2.0 * h(t, 0) - h(t, 1) - h(t, -1);
            }
            let q = h(1, 1) + h(-1, -1) - h(1, -1) - h(-1, 1);
            let den = 16.0 * dx * dy - 9.0 * q * q;
            let (ox, oy) = if dx > 0.0 && den > 0.0 {
                (
                    ((8.0 * dy * nx + 6.0 * q * ny) / den).clamp(-0.5, 0.5),
                    ((8.0 * dx * ny + 6.0 * q * nx) / den).clamp(-0.5, 0.5),
                )
            } else {
                (0.0, 0.0)
            };
            out.push(FloatCorner {
                xi: x,
                yi: y,
                x: x as f64 + ox,
                y: y as f64 + oy,
                score: s,
            });
        }
    }
    out
}
