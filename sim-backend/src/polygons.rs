//! Polygon scenes with known vertices: the accuracy bench of the corner locator (issue 20).
//!
//! The project's own renderer (no one else's data): one convex polygon per 60x60 cell (a 10 px border around the cells),
//! 3 to 6 vertices, random size (radius 12–24 px), orientation and corner angles (interior
//! angles 30°–150°, edges at least 10 px), light on dark or dark on light, 80–110 grey
//! levels of contrast on a background of 120–140; anti-aliased by 8x8 supersampling (the share of 64 sample points inside), then
//! a Gaussian blur of σ = 0.8 px and additive Gaussian noise of σ = 2 grey levels, both from
//! a fixed seed, rounded to u8. Vertices are in the pixel-centre convention of every output
//! (pixel (i, j)'s centre at (i, j)).

/// A rendered scene.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// The 8-bit frame, row-major.
    pub pixels: Vec<u8>,
    /// Every polygon's vertices (x, y).
    pub vertices: Vec<(f64, f64)>,
}

/// Side of a cell.
pub const CELL: usize = 60;
/// Frame border around the cells.
pub const PAD: usize = 10;
/// Blur σ, px.
pub const BLUR_SIGMA: f64 = 0.8;
/// Noise σ, grey levels.
pub const NOISE_SIGMA: f64 = 2.0;
/// Supersampling per axis.
pub const SUPERSAMPLE: usize = 8;

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        // splitmix64
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn gauss(&mut self) -> f64 {
        let (u, v) = (self.unit().max(1e-300), self.unit());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// A random convex polygon around (cx, cy) whose angles and edges are in range.
fn polygon(r: &mut Rng, cx: f64, cy: f64) -> Vec<(f64, f64)> {
    loop {
        let k = 3 + (r.next() % 4) as usize;
        let radius = r.range(12.0, 24.0);
        let a0 = r.range(0.0, 2.0 * std::f64::consts::PI);
        let step = 2.0 * std::f64::consts::PI / k as f64;
        let pts: Vec<(f64, f64)> = (0..k)
            .map(|i| {
                let a = a0 + step * (i as f64 + r.range(-0.3, 0.3));
                let rr = radius * r.range(0.8, 1.0);
                (cx + rr * a.cos(), cy + rr * a.sin())
            })
            .collect();
        let ok = (0..k).all(|i| {
            let (p, q, n) = (pts[(i + k - 1) % k], pts[i], pts[(i + 1) % k]);
            let (ax, ay, bx, by) = (p.0 - q.0, p.1 - q.1, n.0 - q.0, n.1 - q.1);
            let (la, lb) = (ax.hypot(ay), bx.hypot(by));
            let ang = ((ax * bx + ay * by) / (la * lb))
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees();
            // convex: every turn the same way (counter-clockwise by construction)
            let turn = (q.0 - p.0) * (n.1 - q.1) - (q.1 - p.1) * (n.0 - q.0);
            la >= 10.0 && (30.0..=150.0).contains(&ang) && turn > 0.0
        });
        if ok {
            return pts;
        }
    }
}

/// Renders scene `seed` of `cols x rows` cells.
pub fn scene(seed: u64, cols: usize, rows: usize) -> Scene {
    let (w, h) = (cols * CELL + 2 * PAD, rows * CELL + 2 * PAD);
    let mut r = Rng(seed ^ 0x6861_7272_6965_7220);
    let ss = SUPERSAMPLE;
    let mut img = vec![0f64; w * h];
    let mut vertices = Vec::new();
    let bg = r.range(120.0, 140.0);
    img.fill(bg);
    for cy in 0..rows {
        for cx in 0..cols {
            let (ox, oy) = (
                (PAD + cx * CELL) as f64 + CELL as f64 / 2.0 + r.range(-3.0, 3.0),
                (PAD + cy * CELL) as f64 + CELL as f64 / 2.0 + r.range(-3.0, 3.0),
            );
            let pts = polygon(&mut r, ox, oy);
            let light = r.next() % 2 == 0;
            let contrast = r.range(80.0, 110.0);
            let fg = if light { bg + contrast } else { bg - contrast };
            let k = pts.len();
            let inside = |x: f64, y: f64| {
                (0..k).all(|i| {
                    let (a, b) = (pts[i], pts[(i + 1) % k]);
                    (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0) >= 0.0
                })
            };
            let (x0, x1) = (ox as usize - CELL / 2 + 1, ox as usize + CELL / 2 - 1);
            let (y0, y1) = (oy as usize - CELL / 2 + 1, oy as usize + CELL / 2 - 1);
            for y in y0..y1.min(h) {
                for x in x0..x1.min(w) {
                    let mut n = 0;
                    for j in 0..ss {
                        for i in 0..ss {
                            let sx = x as f64 - 0.5 + (i as f64 + 0.5) / ss as f64;
                            let sy = y as f64 - 0.5 + (j as f64 + 0.5) / ss as f64;
                            n += inside(sx, sy) as usize;
                        }
                    }
                    let f = n as f64 / (ss * ss) as f64;
                    img[y * w + x] = bg + f * (fg - bg);
                }
            }
            vertices.extend(pts);
        }
    }
    // Gaussian blur, separable, radius 3 (beyond it the taps are < 1e-3 of the centre),
    // the frame's edge clamped.
    let rad = 3isize;
    let taps: Vec<f64> = (-rad..=rad)
        .map(|i| (-(i * i) as f64 / (2.0 * BLUR_SIGMA * BLUR_SIGMA)).exp())
        .collect();
    let sum: f64 = taps.iter().sum();
    let taps: Vec<f64> = taps.iter().map(|t| t / sum).collect();
    let clampi = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
    let mut tmp = vec![0f64; w * h];
    for y in 0..h {
        for x in 0..w {
            tmp[y * w + x] = (-rad..=rad)
                .map(|i| taps[(i + rad) as usize] * img[y * w + clampi(x as isize + i, w)])
                .sum();
        }
    }
    let mut pixels = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let v: f64 = (-rad..=rad)
                .map(|j| taps[(j + rad) as usize] * tmp[clampi(y as isize + j, h) * w + x])
                .sum();
            let v = v + NOISE_SIGMA * r.gauss();
            pixels[y * w + x] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
    Scene {
        width: w,
        height: h,
        pixels,
        vertices,
    }
}

/// The accuracy of a detector on a scene: for every true vertex, the distance to the nearest
/// detection if it is within `gate` px, else a miss.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VertexErrors {
    /// Distances of the matched vertices, px.
    pub errors: Vec<f64>,
    /// Vertices with no detection within the gate.
    pub misses: usize,
}

impl VertexErrors {
    /// Scores `detections` against `vertices`.
    pub fn of(vertices: &[(f64, f64)], detections: &[(f64, f64)], gate: f64) -> Self {
        let mut out = VertexErrors::default();
        for v in vertices {
            let best = detections
                .iter()
                .map(|d| (d.0 - v.0).hypot(d.1 - v.1))
                .fold(f64::INFINITY, f64::min);
            if best <= gate {
                out.errors.push(best);
            } else {
                out.misses += 1;
            }
        }
        out
    }

    /// Adds another scene's figures.
    pub fn add(&mut self, o: &VertexErrors) {
        self.errors.extend_from_slice(&o.errors);
        self.misses += o.misses;
    }

    /// The mean absolute distance of the matched vertices (None when nothing matched).
    pub fn mean(&self) -> Option<f64> {
        (!self.errors.is_empty())
            .then(|| self.errors.iter().sum::<f64>() / self.errors.len() as f64)
    }
}

/// The gate of the accuracy bench, px.
pub const GATE: f64 = 3.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_are_deterministic_and_in_range() {
        let a = scene(3, 2, 2);
        let b = scene(3, 2, 2);
        assert_eq!(a.pixels, b.pixels);
        assert_eq!(a.vertices, b.vertices);
        assert_ne!(scene(4, 2, 2).pixels, a.pixels);
        assert!(a.vertices.len() >= 4 * 3);
        for &(x, y) in &a.vertices {
            assert!(x > 8.0 && y > 8.0 && x < a.width as f64 - 8.0 && y < a.height as f64 - 8.0);
        }
    }

    #[test]
    fn errors_gate_and_mean() {
        let v = [(10.0, 10.0), (50.0, 50.0)];
        let e = VertexErrors::of(&v, &[(10.0, 10.5), (40.0, 50.0)], 3.0);
        assert_eq!(e.errors, vec![0.5]);
        assert_eq!(e.misses, 1);
        assert_eq!(e.mean(), Some(0.5));
    }
}
