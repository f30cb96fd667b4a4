//! The known transformations of the repeatability measure, and the synthetic scene of the
//! sub-pixel shift measure.

use harrier_runtime::frame::Frame;

/// A known change of a frame: geometric (an affine map about the frame's centre) and
/// photometric (gain, offset, seeded Gaussian noise).
#[derive(Debug, Clone, PartialEq)]
pub struct Warp {
    /// Family: `shift`, `rotate`, `scale`, `affine`, `brightness`, `noise`.
    pub family: &'static str,
    /// Its strength in the family's unit (px, degrees, factor, shear, gain, sigma).
    pub strength: f64,
    /// `p' = a·(p − c) + c + t`, row-major 2x2.
    a: [f64; 4],
    t: (f64, f64),
    gain: f64,
    offset: f64,
    noise: f64,
}

impl Warp {
    fn geometric(family: &'static str, strength: f64, a: [f64; 4], t: (f64, f64)) -> Self {
        Warp {
            family,
            strength,
            a,
            t,
            gain: 1.0,
            offset: 0.0,
            noise: 0.0,
        }
    }
    fn photometric(
        family: &'static str,
        strength: f64,
        gain: f64,
        offset: f64,
        noise: f64,
    ) -> Self {
        Warp {
            family,
            strength,
            a: [1.0, 0.0, 0.0, 1.0],
            t: (0.0, 0.0),
            gain,
            offset,
            noise,
        }
    }
    /// A sub-pixel shift of `(s, s/2)` px.
    pub fn shift(s: f64) -> Self {
        Warp::geometric("shift", s, [1.0, 0.0, 0.0, 1.0], (s, s / 2.0))
    }
    /// A rotation by `deg` degrees.
    pub fn rotate(deg: f64) -> Self {
        let (s, c) = deg.to_radians().sin_cos();
        Warp::geometric("rotate", deg, [c, -s, s, c], (0.0, 0.0))
    }
    /// A zoom by `f`.
    pub fn scale(f: f64) -> Self {
        Warp::geometric("scale", f, [f, 0.0, 0.0, f], (0.0, 0.0))
    }
    /// A shear `s` with a slight anisotropic scale (a viewpoint change, to first order).
    pub fn affine(s: f64) -> Self {
        Warp::geometric(
            "affine",
            s,
            [1.0 + s / 2.0, s, 0.0, 1.0 - s / 2.0],
            (0.0, 0.0),
        )
    }
    /// Brightness: a gain and an offset of `30·(gain − 1)` grey levels.
    pub fn brightness(gain: f64) -> Self {
        Warp::photometric("brightness", gain, gain, 30.0 * (gain - 1.0), 0.0)
    }
    /// Added Gaussian noise of `sigma` grey levels.
    pub fn noise(sigma: f64) -> Self {
        Warp::photometric("noise", sigma, 1.0, 0.0, sigma)
    }
    /// The JSON key: `rotate_10`, `shift_0.5`, ...
    pub fn key(&self) -> String {
        format!("{}_{}", self.family, self.strength)
    }

    /// The full set, or the quick one (one of each family).
    pub fn set(quick: bool) -> Vec<Warp> {
        if quick {
            return vec![
                Warp::shift(0.5),
                Warp::rotate(10.0),
                Warp::scale(0.9),
                Warp::affine(0.1),
                Warp::brightness(1.3),
                Warp::noise(5.0),
            ];
        }
        let mut v: Vec<Warp> = [0.25, 0.5].into_iter().map(Warp::shift).collect();
        v.extend([2.0, 5.0, 10.0, 20.0, 45.0].map(Warp::rotate));
        v.extend([0.8, 0.9, 1.1, 1.25].map(Warp::scale));
        v.extend([0.05, 0.1, 0.2].map(Warp::affine));
        v.extend([0.7, 1.3].map(Warp::brightness));
        v.extend([2.0, 5.0, 10.0].map(Warp::noise));
        v
    }

    fn centre(f: &Frame) -> (f64, f64) {
        ((f.width as f64 - 1.0) / 2.0, (f.height as f64 - 1.0) / 2.0)
    }

    /// Where a point of `f` lands in the warped frame.
    pub fn map(&self, f: &Frame, (x, y): (f64, f64)) -> (f64, f64) {
        let (cx, cy) = Self::centre(f);
        let (dx, dy) = (x - cx, y - cy);
        let a = &self.a;
        (
            a[0] * dx + a[1] * dy + cx + self.t.0,
            a[2] * dx + a[3] * dy + cy + self.t.1,
        )
    }

    /// Where a point of the warped frame comes from in `f`.
    pub fn unmap(&self, f: &Frame, (x, y): (f64, f64)) -> (f64, f64) {
        let (cx, cy) = Self::centre(f);
        let (dx, dy) = (x - cx - self.t.0, y - cy - self.t.1);
        let a = &self.a;
        let det = a[0] * a[3] - a[1] * a[2];
        (
            (a[3] * dx - a[1] * dy) / det + cx,
            (-a[2] * dx + a[0] * dy) / det + cy,
        )
    }

    /// The warped frame (same size; bilinear, edges replicated; noise seeded by `seed`).
    pub fn apply(&self, f: &Frame, seed: u64) -> Frame {
        let (w, h) = (f.width as usize, f.height as usize);
        let mut rng = seed ^ 0x9e37_79b9_7f4a_7c15;
        let mut px = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let (sx, sy) = self.unmap(f, (x as f64, y as f64));
                let mut v = bilinear(f, sx, sy) * self.gain + self.offset;
                if self.noise > 0.0 {
                    v += self.noise * gauss(&mut rng);
                }
                px.push(v.round().clamp(0.0, 255.0) as u8);
            }
        }
        Frame {
            width: f.width,
            height: f.height,
            pixels: px,
        }
    }
}

fn bilinear(f: &Frame, x: f64, y: f64) -> f64 {
    let (w, h) = (f.width as isize, f.height as isize);
    let (x0, y0) = (x.floor(), y.floor());
    let (a, b) = (x - x0, y - y0);
    let at =
        |i: isize, j: isize| f.pixels[(j.clamp(0, h - 1) * w + i.clamp(0, w - 1)) as usize] as f64;
    let (i, j) = (x0 as isize, y0 as isize);
    (1.0 - b) * ((1.0 - a) * at(i, j) + a * at(i + 1, j))
        + b * ((1.0 - a) * at(i, j + 1) + a * at(i + 1, j + 1))
}

fn uniform(s: &mut u64) -> f64 {
    *s = s
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
}

fn gauss(s: &mut u64) -> f64 {
    let (u, v) = (uniform(s), uniform(s));
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// Samples a side in a pixel an edge crosses: an edge's coverage to 1/1024 of the pixel.
const EDGE_SAMPLES: usize = 32;

/// The distance from `p` to the segment `a`–`b`.
fn segment_distance(a: (f64, f64), b: (f64, f64), p: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let t = (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    (a.0 + t * dx - p.0).hypot(a.1 + t * dy - p.1)
}

/// The synthetic scene of the shift measure: seeded convex quadrilaterals and triangles at
/// several grey levels on a mid-grey ground, at a sub-pixel offset `(sx, sy)` (the scene
/// moves by it), `w x h` pixels. A pixel is the mean over its area: 32x32 samples where an
/// edge crosses it, so the image moves by the shift to within 1/64 px; the first version's
/// 4x4 samples everywhere moved an edge in steps of up to 1/4 px, and that floor (0.05 px)
/// was in every detector's shift error.
pub fn scene(w: u32, h: u32, (sx, sy): (f64, f64)) -> Frame {
    let mut seed = 0x5eed_0011_u64;
    let mut polys: Vec<(Vec<(f64, f64)>, f64)> = Vec::new();
    let n = (w as usize * h as usize / 2400).max(4);
    for i in 0..n {
        let cx = 16.0 + uniform(&mut seed) * (w as f64 - 32.0);
        let cy = 16.0 + uniform(&mut seed) * (h as f64 - 32.0);
        let r = 7.0 + uniform(&mut seed) * 8.0;
        let rot = uniform(&mut seed) * std::f64::consts::TAU;
        let sides = 3 + i % 2;
        let pts = (0..sides)
            .map(|k| {
                let a = rot + k as f64 * std::f64::consts::TAU / sides as f64;
                (cx + r * a.cos(), cy + r * a.sin())
            })
            .collect();
        let level = if i % 3 == 0 {
            25.0
        } else {
            170.0 + 70.0 * uniform(&mut seed)
        };
        polys.push((pts, level));
    }
    render(&polys, w, h, (sx, sy))
}

/// Convex counter-clockwise polygons and their grey levels, later ones on top, on a ground of
/// 100, moved by `(sx, sy)`: each pixel the mean over its area (see [`scene`]).
fn render(polys: &[(Vec<(f64, f64)>, f64)], w: u32, h: u32, (sx, sy): (f64, f64)) -> Frame {
    let inside = |pts: &[(f64, f64)], x: f64, y: f64| {
        // Convex, counter-clockwise: every edge has the point on its left.
        (0..pts.len()).all(|k| {
            let (a, b) = (pts[k], pts[(k + 1) % pts.len()]);
            (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0) >= 0.0
        })
    };
    let level = |x: f64, y: f64| {
        polys
            .iter()
            .rev()
            .find(|(pts, _)| inside(pts, x, y))
            .map_or(100.0, |p| p.1)
    };
    // A pixel no edge crosses is one level throughout: its centre is exact. An edge crosses
    // a pixel only within half its diagonal (0.71 px) of the centre.
    let crossed = |x: f64, y: f64| {
        polys.iter().any(|(pts, _)| {
            (0..pts.len())
                .any(|k| segment_distance(pts[k], pts[(k + 1) % pts.len()], (x, y)) < 0.75)
        })
    };
    let mut px = Vec::with_capacity(w as usize * h as usize);
    for y in 0..h {
        for x in 0..w {
            let (cx, cy) = (x as f64 - sx, y as f64 - sy);
            let v = if crossed(cx, cy) {
                let n = EDGE_SAMPLES;
                let mut acc = 0.0;
                for j in 0..n {
                    for i in 0..n {
                        acc += level(
                            cx + (i as f64 + 0.5) / n as f64 - 0.5,
                            cy + (j as f64 + 0.5) / n as f64 - 0.5,
                        );
                    }
                }
                acc / (n * n) as f64
            } else {
                level(cx, cy)
            };
            px.push(v.round() as u8);
        }
    }
    Frame {
        width: w,
        height: h,
        pixels: px,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_and_unmap_are_inverse() {
        let f = Frame {
            width: 64,
            height: 48,
            pixels: vec![0; 64 * 48],
        };
        for w in Warp::set(false) {
            let p = (10.3, 40.7);
            let q = w.unmap(&f, w.map(&f, p));
            assert!(
                (q.0 - p.0).abs() < 1e-9 && (q.1 - p.1).abs() < 1e-9,
                "{}",
                w.key()
            );
        }
    }

    #[test]
    fn an_edge_is_rendered_where_it_is() {
        // A square of level 250 with one edge at x = 20.2 + shift (and one tilted by 1/8): a
        // row's sum of coverage puts the edge where it is, to within 1/64 px and the rounding of
        // the two pixels it crosses (4x4 samples put it up to 1/8 px off).
        let square = |tilt: f64| {
            let x0 = |y: f64| 20.2 + tilt * (y - 20.0);
            vec![(x0(0.0), 0.0), (80.0, 0.0), (80.0, 40.0), (x0(40.0), 40.0)]
        };
        for tilt in [0.0, 0.125] {
            for shift in [0.0, 0.1, 0.33, 0.6, 0.9] {
                let f = render(&[(square(tilt), 250.0)], 60, 40, (shift, 0.0));
                for y in 5..35 {
                    let row = &f.pixels[y * 60..y * 60 + 60];
                    // Columns 10..50 from 100 to 250: the edge is where the coverage ends.
                    let covered: f64 = row[10..50]
                        .iter()
                        .map(|&v| (v as f64 - 100.0) / 150.0)
                        .sum();
                    let got = 49.5 - covered;
                    let want = 20.2 + tilt * (y as f64 - 20.0) + shift;
                    assert!(
                        (got - want).abs() <= 1.0 / 64.0 + 2.0 * 0.5 / 150.0,
                        "tilt {tilt} shift {shift} row {y}: {got} against {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_shifted_scene_moves_by_the_shift() {
        // The centroid of the scene's contrast moves by the shift, to within sampling.
        let c = |f: &Frame| {
            let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
            for (i, &v) in f.pixels.iter().enumerate() {
                let m = (v as f64 - 100.0).abs();
                sx += m * (i % f.width as usize) as f64;
                sy += m * (i / f.width as usize) as f64;
                s += m;
            }
            (sx / s, sy / s)
        };
        let (a, b) = (
            c(&scene(120, 100, (0.0, 0.0))),
            c(&scene(120, 100, (0.5, 0.25))),
        );
        assert!(
            (b.0 - a.0 - 0.5).abs() < 0.05 && (b.1 - a.1 - 0.25).abs() < 0.05,
            "{a:?} {b:?}"
        );
    }
}
