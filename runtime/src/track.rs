//! A small frame-to-frame tracker for VO consumers, and what the example VO consumer
//! (`examples/vo_track.rs`) is built of: corners matched by nearest neighbour with a patch
//! check, then the image motion refined by Lucas-Kanade (KLT) on the pixels around them.
//!
//! Also the synthetic test sequence: a real photo shifted by known sub-pixel amounts
//! (bicubic resampling), so that the estimate can be checked against the truth.

use crate::detection::Corner;
use crate::frame::Frame;

/// The pixel at (x, y), clamped to the frame.
fn px(f: &Frame, x: i64, y: i64) -> f64 {
    let x = x.clamp(0, f.width as i64 - 1) as usize;
    let y = y.clamp(0, f.height as i64 - 1) as usize;
    f.pixels[y * f.width as usize + x] as f64
}

/// Bilinear sample at a sub-pixel position (pixel centres at integers).
pub fn bilinear(f: &Frame, x: f64, y: f64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (ax, ay) = (x - x0, y - y0);
    let (xi, yi) = (x0 as i64, y0 as i64);
    let top = px(f, xi, yi) * (1.0 - ax) + px(f, xi + 1, yi) * ax;
    let bot = px(f, xi, yi + 1) * (1.0 - ax) + px(f, xi + 1, yi + 1) * ax;
    top * (1.0 - ay) + bot * ay
}

fn keys(t: f64) -> f64 {
    // Keys' cubic convolution kernel, a = -0.5.
    let t = t.abs();
    if t < 1.0 {
        1.5 * t * t * t - 2.5 * t * t + 1.0
    } else if t < 2.0 {
        -0.5 * t * t * t + 2.5 * t * t - 4.0 * t + 2.0
    } else {
        0.0
    }
}

/// Bicubic sample (Keys, a = -0.5).
pub fn bicubic(f: &Frame, x: f64, y: f64) -> f64 {
    let (x0, y0) = (x.floor() as i64, y.floor() as i64);
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let mut s = 0.0;
    for j in -1..=2i64 {
        let wy = keys(fy - j as f64);
        let mut row = 0.0;
        for i in -1..=2i64 {
            row += keys(fx - i as f64) * px(f, x0 + i, y0 + j);
        }
        s += wy * row;
    }
    s
}

/// A `w x h` window of `photo` whose content is moved by `(tx, ty)` px: the output pixel
/// (x, y) is the photo at `(x0 + x - tx, y0 + y - ty)`.
pub fn shifted_window(photo: &Frame, x0: f64, y0: f64, w: u32, h: u32, tx: f64, ty: f64) -> Frame {
    let mut out = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let v = bicubic(photo, x0 + x as f64 - tx, y0 + y as f64 - ty);
            out.push(v.round().clamp(0.0, 255.0) as u8);
        }
    }
    Frame {
        width: w,
        height: h,
        pixels: out,
    }
}

/// Sum of squared differences of the `(2r+1)²` patches around two integer positions,
/// per pixel.
fn patch_ssd(a: &Frame, ax: i64, ay: i64, b: &Frame, bx: i64, by: i64, r: i64) -> f64 {
    let mut s = 0.0;
    for dy in -r..=r {
        for dx in -r..=r {
            let d = px(a, ax + dx, ay + dy) - px(b, bx + dx, by + dy);
            s += d * d;
        }
    }
    s / ((2 * r + 1) * (2 * r + 1)) as f64
}

/// Matching settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchParams {
    /// Search radius around the predicted position, px.
    pub radius: f64,
    /// Patch half-size for the check.
    pub patch: i64,
    /// Largest mean squared grey-level difference of a match.
    pub max_ssd: f64,
}

impl Default for MatchParams {
    fn default() -> Self {
        MatchParams {
            radius: 4.0,
            patch: 3,
            max_ssd: 400.0,
        }
    }
}

/// Matches each corner of `prev` to the corner of `cur` near its predicted position
/// (`prev + predict`) whose patch is the most alike, if alike enough. Pairs `(i, j)`.
pub fn match_corners(
    prev: &Frame,
    prev_c: &[Corner],
    cur: &Frame,
    cur_c: &[Corner],
    predict: (f64, f64),
    p: MatchParams,
) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (i, a) in prev_c.iter().enumerate() {
        let (ex, ey) = (a.x + predict.0, a.y + predict.1);
        let mut best: Option<(f64, usize)> = None;
        for (j, b) in cur_c.iter().enumerate() {
            if (b.x - ex).abs() > p.radius || (b.y - ey).abs() > p.radius {
                continue;
            }
            let ssd = patch_ssd(
                prev,
                a.x.round() as i64,
                a.y.round() as i64,
                cur,
                b.x.round() as i64,
                b.y.round() as i64,
                p.patch,
            );
            if ssd <= p.max_ssd && best.is_none_or(|(s, _)| ssd < s) {
                best = Some((ssd, j));
            }
        }
        if let Some((_, j)) = best {
            out.push((i, j));
        }
    }
    out
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Lucas-Kanade for one global translation `d` with `cur(x + d) ≈ prev(x)`, over the
/// `(2·half+1)²` patches around `points` in `prev`, from `init`. Gauss-Newton on bilinear
/// samples (bicubic); `None` if the system is singular.
pub fn klt_translation(
    prev: &Frame,
    cur: &Frame,
    points: &[(f64, f64)],
    init: (f64, f64),
    half: i64,
    iters: usize,
) -> Option<(f64, f64)> {
    let (mut dx, mut dy) = init;
    let margin = (half + 3) as f64;
    let inside = |f: &Frame, x: f64, y: f64| {
        x >= margin && y >= margin && x < f.width as f64 - margin && y < f.height as f64 - margin
    };
    for _ in 0..iters {
        let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(px0, py0) in points {
            if !inside(prev, px0, py0) || !inside(cur, px0 + dx, py0 + dy) {
                continue;
            }
            for j in -half..=half {
                for i in -half..=half {
                    let (x, y) = (px0.round() + i as f64, py0.round() + j as f64);
                    let t = px(prev, x as i64, y as i64);
                    let (cx, cy) = (x + dx, y + dy);
                    let c = bicubic(cur, cx, cy);
                    let gx = bicubic(cur, cx + 0.5, cy) - bicubic(cur, cx - 0.5, cy);
                    let gy = bicubic(cur, cx, cy + 0.5) - bicubic(cur, cx, cy - 0.5);
                    let e = t - c;
                    a11 += gx * gx;
                    a12 += gx * gy;
                    a22 += gy * gy;
                    b1 += gx * e;
                    b2 += gy * e;
                }
            }
        }
        let det = a11 * a22 - a12 * a12;
        if det.abs() < 1e-9 {
            return None;
        }
        let sx = (a22 * b1 - a12 * b2) / det;
        let sy = (a11 * b2 - a12 * b1) / det;
        dx += sx;
        dy += sy;
        if sx.abs() < 1e-4 && sy.abs() < 1e-4 {
            break;
        }
    }
    Some((dx, dy))
}

/// The motion from one frame to the next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// The image content moved by this much, px (KLT-refined).
    pub dx: f64,
    /// Vertical.
    pub dy: f64,
    /// From the matched corner positions alone (median of the displacements).
    pub corners_dx: f64,
    /// Vertical.
    pub corners_dy: f64,
    /// Corners matched.
    pub matches: usize,
}

/// Matches the corners, takes the median displacement, then refines it with KLT on the
/// matched corners' patches.
pub fn estimate_motion(
    prev: &Frame,
    prev_c: &[Corner],
    cur: &Frame,
    cur_c: &[Corner],
    predict: (f64, f64),
) -> Option<Motion> {
    let m = match_corners(prev, prev_c, cur, cur_c, predict, MatchParams::default());
    if m.len() < 3 {
        return None;
    }
    let mut ddx: Vec<f64> = m.iter().map(|&(i, j)| cur_c[j].x - prev_c[i].x).collect();
    let mut ddy: Vec<f64> = m.iter().map(|&(i, j)| cur_c[j].y - prev_c[i].y).collect();
    let (mx, my) = (median(&mut ddx), median(&mut ddy));
    // Inliers: within a pixel of the median.
    let pts: Vec<(f64, f64)> = m
        .iter()
        .filter(|&&(i, j)| {
            (cur_c[j].x - prev_c[i].x - mx).abs() < 1.0
                && (cur_c[j].y - prev_c[i].y - my).abs() < 1.0
        })
        .map(|&(i, _)| (prev_c[i].x, prev_c[i].y))
        .collect();
    let (dx, dy) = klt_translation(prev, cur, &pts, (mx, my), 4, 20)?;
    Some(Motion {
        dx,
        dy,
        corners_dx: mx,
        corners_dy: my,
        matches: m.len(),
    })
}

/// A Gaussian blur (separable, radius 3σ): makes a photo band-limited enough that a
/// sub-pixel shift by interpolation is a true shift.
pub fn gaussian_blur(f: &Frame, sigma: f64) -> Frame {
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    let (w, h) = (f.width as i64, f.height as i64);
    let mut tmp = vec![0f64; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            tmp[(y * w + x) as usize] = (-r..=r)
                .map(|i| k[(i + r) as usize] * px(f, x + i, y))
                .sum::<f64>()
                / sum;
        }
    }
    let mut out = vec![0u8; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let v: f64 = (-r..=r)
                .map(|j| k[(j + r) as usize] * tmp[((y + j).clamp(0, h - 1) * w + x) as usize])
                .sum::<f64>()
                / sum;
            out[(y * w + x) as usize] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
    Frame {
        width: f.width,
        height: f.height,
        pixels: out,
    }
}
