//! A rendered 3-D sequence with known camera poses, for measuring a VO front end against
//! the truth (issue 20, part 4): a corridor of textured planes (floor, ceiling, two walls and
//! an end wall, each a photo of the repository tiled by mirroring) seen by a pinhole camera
//! that moves forward with yaw, pitch and sway.
//!
//! Each pixel is the mean of `n x n` rays through it (box-filtered coverage, so an edge lands
//! where its 3-D line projects, to ~1/(2n²) px), then the frame is blurred by a Gaussian of
//! `sigma` px (the optics) and rounded to 8 bits. Conventions: the camera looks along its +z,
//! x right, y down; pixel (i, j)'s centre is at image point (i, j) (OpenCV's).

use crate::frame::Frame;

/// A 3-vector.
pub type Vec3 = [f64; 3];
/// A 3x3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `m · v`.
pub fn mul(m: &Mat3, v: Vec3) -> Vec3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// `mᵀ · v`.
pub fn mul_t(m: &Mat3, v: Vec3) -> Vec3 {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

/// `a · b`.
pub fn matmul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// The rotation of `yaw` about y, then `pitch` about x, then `roll` about z (radians), as
/// world-from-camera: `R = Ry(yaw) · Rx(pitch) · Rz(roll)`.
pub fn rotation(yaw: f64, pitch: f64, roll: f64) -> Mat3 {
    let (sy, cy) = yaw.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sr, cr) = roll.sin_cos();
    let ry = [[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]];
    let rx = [[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]];
    let rz = [[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]];
    matmul(&matmul(&ry, &rx), &rz)
}

/// The angle of a rotation matrix, in radians.
pub fn rotation_angle(r: &Mat3) -> f64 {
    let tr = r[0][0] + r[1][1] + r[2][2];
    ((tr - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
}

/// The photos (in the repository's `data/images/`) on the floor, ceiling, left, right and
/// end walls of the corridor the VO front end was tuned on (`examples/vo_corridor.rs`).
pub const TEXTURES: [&str; 5] = [
    "skimage_gravel.png",
    "skimage_brick.png",
    "sporco_barbara.png",
    "sporco_monarch.png",
    "skimage_rocket.png",
];

/// A pinhole camera: focal length and principal point in pixels, and the image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Focal length (px).
    pub f: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
}

impl Camera {
    /// A camera of `width x height` with a horizontal field of view of `fov_deg`, centred.
    pub fn with_fov(width: u32, height: u32, fov_deg: f64) -> Camera {
        let f = width as f64 / 2.0 / (fov_deg.to_radians() / 2.0).tan();
        Camera {
            f,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
            width,
            height,
        }
    }
}

/// Where the camera is: `x_world = r · x_camera + c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// World-from-camera rotation.
    pub r: Mat3,
    /// The camera centre in the world.
    pub c: Vec3,
}

impl Pose {
    /// The motion from `self` to `next` in `self`'s camera frame: `(R, t)` with
    /// `x_next = R · x_self + t` (what an essential matrix between the two frames holds).
    pub fn relative(&self, next: &Pose) -> (Mat3, Vec3) {
        // x_w = R1 x1 + c1 = R2 x2 + c2  ⇒  x2 = R2ᵀ R1 x1 + R2ᵀ (c1 − c2)
        let r2t_r1: Mat3 = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..3).map(|k| next.r[k][i] * self.r[k][j]).sum())
        });
        (r2t_r1, mul_t(&next.r, sub(self.c, next.c)))
    }
}

impl Pose {
    /// The pose as a line of KITTI's `poses.txt`: the 3x4 `[R | c]`, row-major.
    pub fn kitti_line(&self) -> String {
        let (r, c) = (self.r, self.c);
        (0..3)
            .flat_map(|i| [r[i][0], r[i][1], r[i][2], c[i]])
            .map(|v| format!("{v:e}"))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// The poses of a KITTI `poses.txt` (blank lines skipped); the error names the line.
    pub fn parse_kitti(text: &str) -> Result<Vec<Pose>, String> {
        text.lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| {
                let v = l
                    .split_whitespace()
                    .map(str::parse::<f64>)
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| format!("line {}: {e}", i + 1))?;
                if v.len() != 12 || v.iter().any(|x| !x.is_finite()) {
                    return Err(format!("line {}: expected 12 finite numbers", i + 1));
                }
                Ok(Pose {
                    r: std::array::from_fn(|r| std::array::from_fn(|c| v[r * 4 + c])),
                    c: [v[3], v[7], v[11]],
                })
            })
            .collect()
    }
}

/// A textured plane: the points `origin + s·u + q·v`, its texture's texel `(s, q) / texel`.
#[derive(Debug, Clone)]
pub struct Plane {
    origin: Vec3,
    u: Vec3,
    v: Vec3,
    normal: Vec3,
    texel: f64,
    texture: Frame,
}

impl Plane {
    /// A plane through `origin` spanned by the unit, orthogonal `u` and `v`, textured with
    /// `texture` at `texel` metres a texel (tiled by mirroring).
    pub fn new(origin: Vec3, u: Vec3, v: Vec3, texel: f64, texture: Frame) -> Plane {
        let normal = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        Plane {
            origin,
            u,
            v,
            normal,
            texel,
            texture,
        }
    }

    /// The ray's parameter where it meets the plane, if ahead of it.
    fn hit(&self, from: Vec3, dir: Vec3) -> Option<f64> {
        let den = dot(self.normal, dir);
        if den.abs() < 1e-12 {
            return None;
        }
        let t = dot(self.normal, sub(self.origin, from)) / den;
        (t > 1e-9).then_some(t)
    }

    /// The texture's value at world point `p` on the plane (bilinear, mirrored tiling).
    fn shade(&self, p: Vec3) -> f64 {
        let d = sub(p, self.origin);
        let (s, q) = (dot(d, self.u) / self.texel, dot(d, self.v) / self.texel);
        let t = &self.texture;
        let (w, h) = (t.width as i64, t.height as i64);
        let mirror = |i: i64, n: i64| {
            let m = i.rem_euclid(2 * n);
            if m < n {
                m
            } else {
                2 * n - 1 - m
            }
        };
        let (x0, y0) = (s.floor(), q.floor());
        let (ax, ay) = (s - x0, q - y0);
        let at = |x: i64, y: i64| t.pixels[(mirror(y, h) * w + mirror(x, w)) as usize] as f64;
        let (xi, yi) = (x0 as i64, y0 as i64);
        let top = at(xi, yi) * (1.0 - ax) + at(xi + 1, yi) * ax;
        let bot = at(xi, yi + 1) * (1.0 - ax) + at(xi + 1, yi + 1) * ax;
        top * (1.0 - ay) + bot * ay
    }
}

/// A scene of planes and the camera that films it.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The camera.
    pub camera: Camera,
    /// The planes; a ray sees the nearest.
    pub planes: Vec<Plane>,
    /// Rays a pixel, per axis.
    pub samples: u32,
    /// The blur after sampling (px), 0 for none.
    pub sigma: f64,
}

impl Scene {
    /// A corridor `2·half_width` wide, `2·half_height` high, along +z up to `length`, its
    /// floor, ceiling, left and right walls and end wall textured with `textures[0..5]`
    /// (repeated if fewer) at `texel` metres a texel.
    pub fn corridor(
        camera: Camera,
        half_width: f64,
        half_height: f64,
        length: f64,
        texel: f64,
        textures: &[Frame],
    ) -> Scene {
        assert!(!textures.is_empty(), "at least one texture");
        let tex = |i: usize| textures[i % textures.len()].clone();
        let (x, y, z) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
        let planes = vec![
            Plane::new([0.0, half_height, 0.0], x, z, texel, tex(0)), // floor (y down)
            Plane::new([0.0, -half_height, 0.0], x, z, texel, tex(1)), // ceiling
            Plane::new([-half_width, 0.0, 0.0], z, y, texel, tex(2)), // left wall
            Plane::new([half_width, 0.0, 0.0], z, y, texel, tex(3)),  // right wall
            Plane::new([0.0, 0.0, length], x, y, texel, tex(4)),      // end wall
        ];
        Scene {
            camera,
            planes,
            samples: 3,
            sigma: 0.7,
        }
    }

    /// The corridor of the VO measurements (`examples/vo_corridor.rs`, `harrier bench`'s `vo`
    /// section): 4 m wide, 3 m high, 60 m long, `textures[0..5]` on floor, ceiling, walls and
    /// end wall, at a texel that keeps the texture's scale on the image the same at any frame
    /// size (8 mm a texel at 640 px wide).
    pub fn photo_corridor(camera: Camera, textures: &[Frame]) -> Scene {
        Scene::corridor(camera, 2.0, 1.5, 60.0, 5.12 / camera.width as f64, textures)
    }

    /// The frame the camera sees from `pose`.
    pub fn render(&self, pose: &Pose) -> Frame {
        let cam = self.camera;
        let n = self.samples.max(1);
        let (w, h) = (cam.width as usize, cam.height as usize);
        let mut pixels = vec![0u8; w * h];
        let mut acc = vec![0f64; w * h];
        for (j, row) in acc.chunks_mut(w).enumerate() {
            for (i, v) in row.iter_mut().enumerate() {
                let mut sum = 0.0;
                for sj in 0..n {
                    for si in 0..n {
                        // Sample points spread evenly over the pixel's square.
                        let u = i as f64 - 0.5 + (si as f64 + 0.5) / n as f64;
                        let q = j as f64 - 0.5 + (sj as f64 + 0.5) / n as f64;
                        sum += self.trace(pose, u, q);
                    }
                }
                *v = sum / (n * n) as f64;
            }
        }
        let sharp = blur(&acc, w, h, self.sigma);
        for (p, v) in pixels.iter_mut().zip(sharp) {
            *p = v.round().clamp(0.0, 255.0) as u8;
        }
        Frame {
            width: cam.width,
            height: cam.height,
            pixels,
        }
    }

    /// The shade of the nearest plane along the ray through image point `(u, v)`.
    fn trace(&self, pose: &Pose, u: f64, v: f64) -> f64 {
        let cam = self.camera;
        let dir = mul(&pose.r, [(u - cam.cx) / cam.f, (v - cam.cy) / cam.f, 1.0]);
        let mut best: Option<(f64, &Plane)> = None;
        for p in &self.planes {
            if let Some(t) = p.hit(pose.c, dir) {
                if best.is_none_or(|(b, _)| t < b) {
                    best = Some((t, p));
                }
            }
        }
        best.map_or(0.0, |(t, p)| p.shade(add(pose.c, scale(dir, t))))
    }

    /// Where world point `x` appears from `pose`, if in front of the camera.
    pub fn project(&self, pose: &Pose, x: Vec3) -> Option<(f64, f64)> {
        let p = mul_t(&pose.r, sub(x, pose.c));
        let cam = self.camera;
        (p[2] > 1e-9).then(|| (cam.f * p[0] / p[2] + cam.cx, cam.f * p[1] / p[2] + cam.cy))
    }

    /// The world point seen at image point `(u, v)` from `pose` (on the nearest plane).
    pub fn unproject(&self, pose: &Pose, u: f64, v: f64) -> Option<Vec3> {
        let cam = self.camera;
        let dir = mul(&pose.r, [(u - cam.cx) / cam.f, (v - cam.cy) / cam.f, 1.0]);
        self.planes
            .iter()
            .filter_map(|p| p.hit(pose.c, dir))
            .min_by(f64::total_cmp)
            .map(|t| add(pose.c, scale(dir, t)))
    }
}

/// A separable Gaussian blur of `sigma` px on a float image (edges clamped).
fn blur(img: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    if sigma <= 0.0 {
        return img.to_vec();
    }
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    let pass = |src: &[f64], step: isize, n: isize| -> Vec<f64> {
        let mut out = vec![0.0; w * h];
        for y in 0..h as isize {
            for x in 0..w as isize {
                let (pos, base) = if step == 1 {
                    (x, y * w as isize)
                } else {
                    (y, x)
                };
                out[(y * w as isize + x) as usize] = (-r..=r)
                    .map(|i| {
                        let p = (pos + i).clamp(0, n - 1);
                        k[(i + r) as usize] * src[(base + p * step) as usize]
                    })
                    .sum::<f64>()
                    / sum;
            }
        }
        out
    };
    let horizontal = pass(img, 1, w as isize);
    pass(&horizontal, w as isize, h as isize)
}

/// A camera path of `frames` poses down the corridor: `step` metres a frame forward, with
/// yaw (±`yaw_deg`), pitch (±yaw/3) and sideways sway (±0.15 m) on slow sines, so that
/// consecutive frames differ in rotation as well as translation.
pub fn forward_path(frames: usize, step: f64, yaw_deg: f64) -> Vec<Pose> {
    (0..frames)
        .map(|i| {
            let t = i as f64;
            let yaw = yaw_deg.to_radians() * (t / 23.0).sin();
            let pitch = yaw_deg.to_radians() / 3.0 * (t / 37.0).sin();
            let roll = yaw_deg.to_radians() / 4.0 * (t / 29.0).sin();
            Pose {
                r: rotation(yaw, pitch, roll),
                c: [0.15 * (t / 31.0).sin(), 0.05 * (t / 19.0).sin(), step * t],
            }
        })
        .collect()
}

/// The held-out path: another walk down the corridor, for figures measured on a sequence the
/// front end's settings were not tuned on (those used [`forward_path`]`(_, 0.1, 6.0)`): 8 cm
/// a frame, yaw ±8°, pitch ±2°, roll ±2.5° and sway on other periods, starting 2 m in.
pub fn held_out_path(frames: usize) -> Vec<Pose> {
    (0..frames)
        .map(|i| {
            let t = i as f64;
            let d = |deg: f64| deg.to_radians();
            Pose {
                r: rotation(
                    d(8.0) * (t / 17.0 + 0.5).sin(),
                    d(2.0) * (t / 43.0).sin(),
                    d(2.5) * (t / 13.0).sin(),
                ),
                c: [
                    0.3 * (t / 41.0).sin(),
                    0.1 * (t / 27.0).sin(),
                    2.0 + 0.08 * t,
                ],
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A path written as KITTI's `poses.txt` reads back the same (to the last bit: `{:e}` is
    /// the shortest exact form); a short or non-numeric line is refused, naming it.
    #[test]
    fn kitti_poses_round_trip() {
        let path = held_out_path(30);
        let text: String = path.iter().map(|p| p.kitti_line() + "\n").collect();
        assert_eq!(Pose::parse_kitti(&text).unwrap(), path);
        assert_eq!(
            Pose::parse_kitti("1 2 3\n").unwrap_err(),
            "line 1: expected 12 finite numbers"
        );
        assert!(Pose::parse_kitti("\n1 0 0 0 0 1 0 0 0 0 1 x\n")
            .unwrap_err()
            .starts_with("line 2:"));
    }

    fn checker(n: u32, side: u32) -> Frame {
        let pixels = (0..n * n)
            .map(|i| {
                let (x, y) = (i % n / side, i / n / side);
                if (x + y) % 2 == 0 {
                    40
                } else {
                    210
                }
            })
            .collect();
        Frame {
            width: n,
            height: n,
            pixels,
        }
    }

    #[test]
    fn rotations_and_relative_motion() {
        let r = rotation(0.3, -0.2, 0.1);
        let rt_r = matmul(
            &std::array::from_fn(|i| std::array::from_fn(|j| r[j][i])),
            &r,
        );
        for (i, row) in rt_r.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                assert!((v - (i == j) as u8 as f64).abs() < 1e-12);
            }
        }
        assert!((rotation_angle(&rotation(0.25, 0.0, 0.0)) - 0.25).abs() < 1e-12);
        // A point seen from two poses: x2 = R x1 + t.
        let a = Pose {
            r: rotation(0.1, 0.05, 0.0),
            c: [0.2, -0.1, 1.0],
        };
        let b = Pose {
            r: rotation(-0.2, 0.0, 0.03),
            c: [0.0, 0.1, 1.5],
        };
        let xw = [0.7, -0.3, 6.0];
        let x1 = mul_t(&a.r, sub(xw, a.c));
        let x2 = mul_t(&b.r, sub(xw, b.c));
        let (rr, t) = a.relative(&b);
        let got = add(mul(&rr, x1), t);
        for k in 0..3 {
            assert!((got[k] - x2[k]).abs() < 1e-12);
        }
    }

    /// An edge of the end wall's checkerboard lands where its 3-D line projects: along each
    /// row crossing it, the mid-grey crossing of the rendered pixels is within 0.05 px.
    #[test]
    fn edges_land_where_their_3d_lines_project() {
        let cam = Camera::with_fov(160, 120, 60.0);
        let tex = checker(64, 16);
        let mut scene = Scene::corridor(cam, 20.0, 20.0, 5.0, 0.05, &[tex]);
        scene.samples = 8;
        let pose = Pose {
            r: rotation(0.08, -0.04, 0.02),
            c: [0.13, -0.07, 0.0],
        };
        let f = scene.render(&pose);
        // The end wall's edge between texel columns 15 and 16 (bilinear: at s = 15.5, x =
        // 15.5 · 0.05 = 0.775 m).
        let (mut checked, mut worst) = (0, 0.0f64);
        for yw in [-0.5, -0.3, 0.1, 0.3] {
            let (u, v) = scene.project(&pose, [0.775, yw, 5.0]).unwrap();
            let row = v.round() as usize;
            // The edge's x at this row's centre: intersect the projected line with v = row.
            let (u2, v2) = scene.project(&pose, [0.775, yw + 0.01, 5.0]).unwrap();
            let ue = u + (u2 - u) * (row as f64 - v) / (v2 - v);
            let at = |x: usize| f.pixels[row * 160 + x] as f64;
            let x0 = ue.floor() as usize;
            // A square's texels above and below the row must be one colour across the edge.
            let (lo, hi) = (at(x0 - 3), at(x0 + 4));
            if (lo - hi).abs() < 100.0 {
                continue; // a checker corner row: no single edge here
            }
            let mid = (lo + hi) / 2.0;
            let cross = (x0 - 2..x0 + 3)
                .find(|&x| (at(x) - mid) * (at(x + 1) - mid) <= 0.0)
                .map(|x| x as f64 + (mid - at(x)) / (at(x + 1) - at(x)))
                .expect("a crossing");
            worst = worst.max((cross - ue).abs());
            checked += 1;
        }
        assert!(checked >= 2, "{checked} rows checked");
        assert!(worst < 0.05, "edge {worst:.3} px from its projection");
    }

    #[test]
    fn unproject_inverts_project_and_the_path_moves_forward() {
        let cam = Camera::with_fov(320, 180, 70.0);
        let scene = Scene::corridor(cam, 1.5, 1.2, 40.0, 0.01, &[checker(64, 8)]);
        let path = forward_path(200, 0.1, 6.0);
        assert_eq!(path.len(), 200);
        for pose in path.iter().step_by(20) {
            for (u, v) in [(10.5, 20.25), (160.0, 90.0), (300.0, 170.0)] {
                let x = scene.unproject(pose, u, v).unwrap();
                let (pu, pv) = scene.project(pose, x).unwrap();
                assert!((pu - u).abs() < 1e-9 && (pv - v).abs() < 1e-9);
            }
        }
        let (_, t) = path[10].relative(&path[11]);
        assert!(
            t[2] < -0.09,
            "the world moves back past a camera going forward: {t:?}"
        );
    }
}
