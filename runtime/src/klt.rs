//! Pyramidal Lucas-Kanade tracking of points from one frame to the next (Bouguet's
//! formulation, as OpenCV's `calcOpticalFlowPyrLK`): a Gaussian pyramid of each frame, the
//! displacement solved coarse to fine in a square window by Newton steps on the image
//! difference, with the spatial gradient matrix of the first frame.

use crate::frame::Frame;

/// One level of a pyramid: a float image.
#[derive(Debug, Clone)]
struct Level {
    w: usize,
    h: usize,
    px: Vec<f32>,
}

impl Level {
    /// Bilinear sample; pixel centres at integers, edges clamped.
    #[inline]
    fn at(&self, x: f64, y: f64) -> f64 {
        let x = x.clamp(0.0, (self.w - 1) as f64);
        let y = y.clamp(0.0, (self.h - 1) as f64);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.w - 1), (y0 + 1).min(self.h - 1));
        let (ax, ay) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let p = |x: usize, y: usize| self.px[y * self.w + x];
        let top = p(x0, y0) * (1.0 - ax) + p(x1, y0) * ax;
        let bot = p(x0, y1) * (1.0 - ax) + p(x1, y1) * ax;
        (top * (1.0 - ay) + bot * ay) as f64
    }

    /// Half the size, after a 5-tap binomial blur ([1 4 6 4 1] / 16 each way).
    fn down(&self) -> Level {
        let (w, h) = (self.w.div_ceil(2), self.h.div_ceil(2));
        let k = [1.0f32, 4.0, 6.0, 4.0, 1.0];
        let p = |x: isize, y: isize| {
            let x = x.clamp(0, self.w as isize - 1) as usize;
            let y = y.clamp(0, self.h as isize - 1) as usize;
            self.px[y * self.w + x]
        };
        let mut px = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (cx, cy) = (2 * x as isize, 2 * y as isize);
                let mut s = 0.0;
                for (j, kj) in k.iter().enumerate() {
                    for (i, ki) in k.iter().enumerate() {
                        s += kj * ki * p(cx + i as isize - 2, cy + j as isize - 2);
                    }
                }
                px[y * w + x] = s / 256.0;
            }
        }
        Level { w, h, px }
    }
}

/// A frame's Gaussian pyramid, level 0 the frame itself.
#[derive(Debug, Clone)]
pub struct Pyramid {
    levels: Vec<Level>,
}

impl Pyramid {
    /// `levels` levels (at least 1; fewer when the frame gets smaller than 16 px).
    pub fn new(f: &Frame, levels: usize) -> Pyramid {
        let mut v = vec![Level {
            w: f.width as usize,
            h: f.height as usize,
            px: f.pixels.iter().map(|&p| p as f32).collect(),
        }];
        while v.len() < levels.max(1) {
            let last = v.last().expect("level 0");
            if last.w < 32 || last.h < 32 {
                break;
            }
            v.push(last.down());
        }
        Pyramid { levels: v }
    }
}

/// Tracking settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KltParams {
    /// Half-size of the window (OpenCV's default 21x21: 10).
    pub radius: usize,
    /// Newton steps at most a level.
    pub iterations: usize,
    /// Stop when a step is shorter than this (px).
    pub epsilon: f64,
    /// Lose a point whose gradient matrix's smaller eigenvalue, per window pixel, is below
    /// this (grey levels² a pixel; OpenCV's minEigThreshold 1e-4 is on a normalised scale).
    pub min_eigen: f64,
    /// Lose a point whose final mean absolute difference is above this (grey levels).
    pub max_residual: f64,
}

impl Default for KltParams {
    fn default() -> Self {
        KltParams {
            radius: 10,
            iterations: 30,
            epsilon: 0.01,
            min_eigen: 1.0,
            max_residual: 8.0,
        }
    }
}

/// Where each of `points` (in `prev`) is in `next`, or `None` where it was lost (flat
/// window, left the frame, or the windows do not agree).
pub fn track(
    prev: &Pyramid,
    next: &Pyramid,
    points: &[(f64, f64)],
    p: &KltParams,
) -> Vec<Option<(f64, f64)>> {
    points
        .iter()
        .map(|&pt| track_one(prev, next, pt, p))
        .collect()
}

fn track_one(prev: &Pyramid, next: &Pyramid, pt: (f64, f64), p: &KltParams) -> Option<(f64, f64)> {
    let top = prev.levels.len().min(next.levels.len());
    let r = p.radius as isize;
    let full = ((2 * r + 1) * (2 * r + 1)) as usize;
    let mut g = (0.0, 0.0); // the guess carried down the levels
    let mut residual = f64::INFINITY;
    for l in (0..top).rev() {
        let (a, b) = (&prev.levels[l], &next.levels[l]);
        let s = (1u32 << l) as f64;
        let (x, y) = (pt.0 / s, pt.1 / s);
        // The window's gradients (central differences) and the spatial gradient matrix.
        let mut win = Vec::with_capacity(full);
        let (mut gxx, mut gxy, mut gyy) = (0.0, 0.0, 0.0);
        let inside = |l: &Level, u: f64, v: f64| {
            (1.0..=(l.w - 2) as f64).contains(&u) && (1.0..=(l.h - 2) as f64).contains(&v)
        };
        for j in -r..=r {
            for i in -r..=r {
                let (u, v) = (x + i as f64, y + j as f64);
                if !inside(a, u, v) {
                    continue; // the window past the frame's edge has no pixels to match
                }
                let ix = (a.at(u + 1.0, v) - a.at(u - 1.0, v)) / 2.0;
                let iy = (a.at(u, v + 1.0) - a.at(u, v - 1.0)) / 2.0;
                gxx += ix * ix;
                gxy += ix * iy;
                gyy += iy * iy;
                win.push((u, v, a.at(u, v), ix, iy));
            }
        }
        let n = win.len() as f64;
        let det = gxx * gyy - gxy * gxy;
        let min_eig = (gxx + gyy - ((gxx - gyy).powi(2) + 4.0 * gxy * gxy).sqrt()) / 2.0;
        if win.len() < 16 || min_eig / n < p.min_eigen || det <= 0.0 {
            return None;
        }
        let mut d = (0.0, 0.0);
        for _ in 0..p.iterations {
            let (mut bx, mut by) = (0.0, 0.0);
            for &(u, v, iv, ix, iy) in &win {
                let diff = iv - b.at(u + g.0 + d.0, v + g.1 + d.1);
                bx += diff * ix;
                by += diff * iy;
            }
            let step = ((gyy * bx - gxy * by) / det, (gxx * by - gxy * bx) / det);
            d = (d.0 + step.0, d.1 + step.1);
            if step.0.hypot(step.1) < p.epsilon {
                break;
            }
        }
        if l == 0 {
            residual = win
                .iter()
                .map(|&(u, v, iv, _, _)| (iv - b.at(u + g.0 + d.0, v + g.1 + d.1)).abs())
                .sum::<f64>()
                / n;
            g = (g.0 + d.0, g.1 + d.1);
        } else {
            g = (2.0 * (g.0 + d.0), 2.0 * (g.1 + d.1));
        }
    }
    let (nx, ny) = (pt.0 + g.0, pt.1 + g.1);
    let (w, h) = (next.levels[0].w as f64, next.levels[0].h as f64);
    let inside = (0.0..=w - 1.0).contains(&nx) && (0.0..=h - 1.0).contains(&ny);
    (inside && residual <= p.max_residual).then_some((nx, ny))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::shifted_window;

    fn photo() -> Frame {
        Frame::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../data/images/scipy_ascent.png"
        )))
        .unwrap()
    }

    #[test]
    fn tracks_a_known_shift_large_and_small() {
        let ph = photo();
        let a = shifted_window(&ph, 100.0, 100.0, 200, 160, 0.0, 0.0);
        // The points a VO front end tracks: the frame's corners (the bit-exact model's).
        let cfg = harrier_sim::Config::new(200, 160).with_threshold(500);
        let pts: Vec<(f64, f64)> = harrier_sim::model::run_stream(&a.pixels, &cfg, 0)
            .corners
            .iter()
            .map(|c| (c.x_subpixel(), c.y_subpixel()))
            .collect();
        assert!(pts.len() >= 30, "{} corners", pts.len());
        let pa = Pyramid::new(&a, 3);
        for (tx, ty) in [(0.37, -0.21), (7.6, 3.3), (-14.2, 9.8)] {
            let b = shifted_window(&ph, 100.0, 100.0, 200, 160, tx, ty);
            let out = track(&pa, &Pyramid::new(&b, 3), &pts, &KltParams::default());
            // The corners whose window is inside both frames (at the coarsest level too:
            // 4·10 px) are tracked to bilinear interpolation's precision (a few lost: the
            // photo's stairs repeat); nearer the edge, more may be lost.
            let m = 41.0;
            let interior =
                |x: f64, y: f64| (m..200.0 - m).contains(&x) && (m..160.0 - m).contains(&y);
            let (mut errs, mut lost) = (Vec::new(), 0);
            for (&(x, y), o) in pts.iter().zip(&out) {
                if !(interior(x, y) && interior(x + tx, y + ty)) {
                    continue;
                }
                match o {
                    Some((u, v)) => errs.push((u - x - tx).hypot(v - y - ty)),
                    None => lost += 1,
                }
            }
            let mean = errs.iter().sum::<f64>() / errs.len() as f64;
            let worst = errs.iter().copied().fold(0.0, f64::max);
            eprintln!(
                "({tx}, {ty}): {} interior corners tracked, {lost} lost, mean {mean:.3} px, \
                 worst {worst:.3}",
                errs.len()
            );
            assert!(errs.len() >= 8 && lost * 5 <= errs.len(), "{lost} lost");
            assert!(mean < 0.05 && worst < 0.3, "{errs:.3?}");
        }
    }

    #[test]
    fn a_flat_window_is_lost() {
        let flat = Frame {
            width: 64,
            height: 64,
            pixels: vec![90; 64 * 64],
        };
        let p = Pyramid::new(&flat, 2);
        assert_eq!(
            track(&p, &p, &[(32.0, 32.0)], &KltParams::default()),
            vec![None]
        );
    }
}
