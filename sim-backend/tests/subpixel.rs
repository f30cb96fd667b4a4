//! What a visual-odometry user sees of the sub-pixel fit: one synthetic scene (polygons
//! with many corner angles, anti-aliased by 8x8 supersampling, lightly blurred) rendered at
//! known sub-pixel shifts; corners matched between the base frame and each shifted one; the
//! detected displacement against the true shift. Target (issue 2): mean error <= 0.08 px.

use harrier_sim::{model, reference, Config};

const W: usize = 240;
const H: usize = 200;

struct Poly {
    pts: Vec<(f64, f64)>,
    level: f64,
}

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64
}

/// Triangles, quadrilaterals and stars at random positions, sizes and rotations: corner
/// angles from acute to obtuse, light on dark and dark on light.
fn scene() -> Vec<Poly> {
    let mut seed = 0x5eed_1234_u64;
    let mut polys = Vec::new();
    for n in 0..18 {
        let cx = 25.0 + lcg(&mut seed) * (W as f64 - 50.0);
        let cy = 25.0 + lcg(&mut seed) * (H as f64 - 50.0);
        let r = 10.0 + lcg(&mut seed) * 14.0;
        let rot = lcg(&mut seed) * std::f64::consts::TAU;
        let sides = [3, 4, 5, 3, 4, 7][n % 6];
        let star = n % 6 >= 4;
        let verts = if star { 2 * sides } else { sides };
        let pts = (0..verts)
            .map(|i| {
                let a = rot
                    + i as f64 * std::f64::consts::TAU / verts as f64
                    + 0.3 * (lcg(&mut seed) - 0.5);
                let rr = if star && i % 2 == 1 {
                    r * 0.45
                } else {
                    r * (0.8 + 0.4 * lcg(&mut seed))
                };
                (cx + rr * a.cos(), cy + rr * a.sin())
            })
            .collect();
        let level = if n % 3 == 0 {
            30.0
        } else {
            150.0 + 90.0 * lcg(&mut seed)
        };
        polys.push(Poly { pts, level });
    }
    polys
}

fn inside(pts: &[(f64, f64)], x: f64, y: f64) -> bool {
    let mut c = false;
    let n = pts.len();
    for i in 0..n {
        let (xi, yi) = pts[i];
        let (xj, yj) = pts[(i + n - 1) % n];
        if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
            c = !c;
        }
    }
    c
}

/// Renders the scene shifted by (sx, sy) px: pixel (i, j) covers [i−½, i+½] × [j−½, j+½].
fn render(polys: &[Poly], sx: f64, sy: f64) -> Vec<u8> {
    const SS: usize = 8;
    let mut img = vec![90f64; W * H];
    for p in polys {
        let pts: Vec<_> = p.pts.iter().map(|&(x, y)| (x + sx, y + sy)).collect();
        let (x0, x1) = pts
            .iter()
            .fold((f64::MAX, f64::MIN), |a, q| (a.0.min(q.0), a.1.max(q.0)));
        let (y0, y1) = pts
            .iter()
            .fold((f64::MAX, f64::MIN), |a, q| (a.0.min(q.1), a.1.max(q.1)));
        for j in (y0.floor() as usize).saturating_sub(1)..((y1.ceil() as usize) + 2).min(H) {
            for i in (x0.floor() as usize).saturating_sub(1)..((x1.ceil() as usize) + 2).min(W) {
                let mut cover = 0;
                for v in 0..SS {
                    for u in 0..SS {
                        let x = i as f64 - 0.5 + (u as f64 + 0.5) / SS as f64;
                        let y = j as f64 - 0.5 + (v as f64 + 0.5) / SS as f64;
                        cover += inside(&pts, x, y) as usize;
                    }
                }
                let a = cover as f64 / (SS * SS) as f64;
                img[j * W + i] = img[j * W + i] * (1.0 - a) + p.level * a;
            }
        }
    }
    // Light blur: Gaussian, sigma 0.7 px, separable.
    let k: Vec<f64> = (-2..=2)
        .map(|d: i32| (-(d * d) as f64 / (2.0 * 0.49)).exp())
        .collect();
    let ks: f64 = k.iter().sum();
    let pass = |src: &[f64], horiz: bool| -> Vec<f64> {
        let mut out = vec![0f64; W * H];
        for y in 0..H {
            for x in 0..W {
                let mut acc = 0.0;
                for (t, kt) in k.iter().enumerate() {
                    let d = t as isize - 2;
                    let (xx, yy) = if horiz {
                        ((x as isize + d).clamp(0, W as isize - 1) as usize, y)
                    } else {
                        (x, (y as isize + d).clamp(0, H as isize - 1) as usize)
                    };
                    acc += kt * src[yy * W + xx];
                }
                out[y * W + x] = acc / ks;
            }
        }
        out
    };
    let img = pass(&pass(&img, true), false);
    img.iter()
        .map(|v| v.round().clamp(0.0, 255.0) as u8)
        .collect()
}

/// Mutual nearest matches within 1 px of the predicted position; returns displacement errors.
fn displacement_errors(base: &[(f64, f64)], moved: &[(f64, f64)], s: (f64, f64)) -> Vec<f64> {
    let nearest = |p: (f64, f64), set: &[(f64, f64)]| {
        set.iter()
            .enumerate()
            .map(|(i, q)| (i, (q.0 - p.0).hypot(q.1 - p.1)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let mut errs = Vec::new();
    for (bi, &b) in base.iter().enumerate() {
        let pred = (b.0 + s.0, b.1 + s.1);
        let Some((mi, d)) = nearest(pred, moved) else {
            continue;
        };
        if d > 1.0 {
            continue;
        }
        let back = (moved[mi].0 - s.0, moved[mi].1 - s.1);
        if nearest(back, base).map(|(i, _)| i) != Some(bi) {
            continue;
        }
        errs.push(d);
    }
    errs
}

#[test]
fn detected_displacement_follows_sub_pixel_shifts() {
    let polys = scene();
    let cfg = Config::new(W as u32, H as u32);
    let shifts = [
        (0.25, 0.0),
        (0.0, 0.4),
        (0.5, 0.5),
        (-0.3, 0.7),
        (0.8, -0.6),
        (0.1, 0.15),
    ];
    let fixed = |p: &[u8]| -> Vec<(f64, f64)> {
        model::run_frame(p, &cfg, 0)
            .corners
            .iter()
            .map(|c| (c.x_subpixel(), c.y_subpixel()))
            .collect()
    };
    let float = |p: &[u8]| -> Vec<(f64, f64)> {
        reference::detect(p, W, H, cfg.threshold as f64, 0.04)
            .iter()
            .map(|c| (c.x, c.y))
            .collect()
    };
    let base = render(&polys, 0.0, 0.0);
    let (b_fixed, b_float) = (fixed(&base), float(&base));
    assert!(
        b_fixed.len() >= 40,
        "the scene has {} corners",
        b_fixed.len()
    );
    let (mut e_fixed, mut e_float) = (Vec::new(), Vec::new());
    for s in shifts {
        let img = render(&polys, s.0, s.1);
        let ef = displacement_errors(&b_fixed, &fixed(&img), s);
        assert!(
            ef.len() * 10 >= b_fixed.len() * 7,
            "shift {s:?}: only {} of {} matched",
            ef.len(),
            b_fixed.len()
        );
        e_fixed.extend(ef);
        e_float.extend(displacement_errors(&b_float, &float(&img), s));
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (mf, mr) = (mean(&e_fixed), mean(&e_float));
    println!("matches {} (model), {} (float); mean displacement error {mf:.4} px (model), {mr:.4} px (float)", e_fixed.len(), e_float.len());
    assert!(mf <= 0.08, "model mean displacement error {mf:.4} px");
    // The fixed-point model is no worse than the float fit it implements, to within 1/256 px.
    assert!(mf <= mr + 1.0 / 256.0, "model {mf:.4} vs float {mr:.4}");
}
