//! How the Förstner locator's window was chosen (docs/history.md): variants of the
//! estimator in float, on the corners the model's NMS emits, scored as `harrier bench`
//! scores the model's locator: the mean distance to the true vertices of the polygon scenes
//! (seeds 1001.., gate 3 px) and the shift error on the bench's synthetic shift scene.
//!
//! `cargo run --release -p harrier-bench --example locator_study [SCENES] [SHIFT_WxH]`
//! (12 scenes and 320x240 are the bench's; another size is another scene, for holding out).
use harrier_bench::{
    harness::{self, match_points},
    warp,
};
use harrier_sim::{locator, model, polygons, Config, Locator};

/// A window weight, `(u, v)` from its centre, and its radius.
type Weight = fn(f64, f64, f64) -> f64;

/// Where the window sits.
#[derive(Clone, Copy, PartialEq)]
enum Anchor {
    /// On the NMS pixel (`iters` > 1: re-centred on each estimate, as cornerSubPix).
    Nms { iters: usize },
    /// Sums of the 3x3 pixels around the NMS pixel blended with the quadratic B-spline at the
    /// fit's peak (the model's), with its offset rounded to 1/16 px.
    Blend,
}

struct Variant {
    name: &'static str,
    radius: i32,
    weight: Weight,
    anchor: Anchor,
}

/// Sums a, b, c, r1, r2 over the window at `(ax, ay)` (weights at integer offsets, or about
/// `centre` when given), `r` about `origin`.
fn sums(
    p: &[u8],
    w: usize,
    h: usize,
    (ax, ay): (i32, i32),
    centre: Option<(f64, f64)>,
    origin: (f64, f64),
    v: &Variant,
) -> Option<[f64; 5]> {
    let mut s = [0.0; 5];
    for dv in -v.radius..=v.radius {
        for du in -v.radius..=v.radius {
            let (px, py) = (ax + du, ay + dv);
            if px < 1 || py < 1 || px >= w as i32 - 1 || py >= h as i32 - 1 {
                return None;
            }
            let (fu, fv) = centre.map_or((du as f64, dv as f64), |c| {
                (px as f64 - c.0, py as f64 - c.1)
            });
            let wt = (v.weight)(fu, fv, v.radius as f64);
            let (gx, gy) = locator::sobel3(p, w, py as usize * w + px as usize);
            let (gx, gy) = (gx as f64, gy as f64);
            let (xx, xy, yy) = (wt * gx * gx, wt * gx * gy, wt * gy * gy);
            let (ru, rv) = (px as f64 - origin.0, py as f64 - origin.1);
            s[0] += xx;
            s[1] += xy;
            s[2] += yy;
            s[3] += xx * ru + xy * rv;
            s[4] += xy * ru + yy * rv;
        }
    }
    Some(s)
}

/// The least-squares point of the sums, about their origin.
fn solve([a, b, c, r1, r2]: [f64; 5]) -> Option<(f64, f64)> {
    let den = a * c - b * b;
    (den > 1e-9 * (a + c) * (a + c)).then(|| ((c * r1 - b * r2) / den, (a * r2 - b * r1) / den))
}

fn locate(
    p: &[u8],
    w: usize,
    h: usize,
    nms: (i32, i32),
    fit: (f64, f64),
    v: &Variant,
) -> Option<(f64, f64)> {
    let r = v.radius as f64;
    let q = match v.anchor {
        Anchor::Nms { iters } => {
            let mut q = (nms.0 as f64, nms.1 as f64);
            for _ in 0..iters {
                let a = (q.0.round() as i32, q.1.round() as i32);
                let o = solve(sums(p, w, h, a, Some(q), q, v)?)?;
                q = (q.0 + o.0, q.1 + o.1);
            }
            q
        }
        Anchor::Blend => {
            let t = |f: f64, n: i32| ((f - n as f64) * 16.0).round() / 16.0;
            let taps = |t: f64| {
                [
                    (0.5 - t).powi(2) / 2.0,
                    0.75 - t * t,
                    (0.5 + t).powi(2) / 2.0,
                ]
            };
            let (bx, by) = (taps(t(fit.0, nms.0)), taps(t(fit.1, nms.1)));
            let origin = (nms.0 as f64, nms.1 as f64);
            let mut s = [0.0; 5];
            for (j, byj) in (-1..=1).zip(by) {
                for (i, bxi) in (-1..=1).zip(bx) {
                    let t = sums(p, w, h, (nms.0 + i, nms.1 + j), None, origin, v)?;
                    for (sk, tk) in s.iter_mut().zip(t) {
                        *sk += bxi * byj * tk;
                    }
                }
            }
            let o = solve(s)?;
            (origin.0 + o.0, origin.1 + o.1)
        }
    };
    ((q.0 - nms.0 as f64).abs() <= r && (q.1 - nms.1 as f64).abs() <= r).then_some(q)
}

/// The corners of a frame: the model's NMS and fit, then the variant (the fit's position
/// where it has none), with the model's X-corner dedupe. `None` is the model's own locator.
fn detect(p: &[u8], w: usize, h: usize, v: Option<&Variant>) -> Vec<(f64, f64)> {
    let cfg = Config::new(w as u32, h as u32);
    let pos = |c: &harrier_sim::CornerRecord| {
        (
            c.x as f64 + c.dx as f64 / 256.0,
            c.y as f64 + c.dy as f64 / 256.0,
        )
    };
    let Some(v) = v else {
        let out = model::run_stream(p, &cfg.with_locator(Locator::Forstner), 0);
        return out.corners.iter().map(pos).collect();
    };
    let out = model::run_stream(p, &cfg, 0);
    let mut kept: Vec<(i32, i32, f64, f64)> = Vec::new();
    for c in &out.corners {
        let (x, y) = (c.x as i32, c.y as i32);
        let q = locate(p, w, h, (x, y), pos(c), v).unwrap_or(pos(c));
        let dup = kept.iter().any(|&(kx, ky, lx, ly)| {
            (x - kx).abs() <= 4
                && (y - ky).abs() <= 4
                && (q.0 - lx).abs() <= 1.0
                && (q.1 - ly).abs() <= 1.0
        });
        if !dup {
            kept.push((x, y, q.0, q.1));
        }
    }
    kept.iter().map(|k| (k.2, k.3)).collect()
}

/// The first version's separable weights, `(4 + |u|)(4 + |v|)`.
fn separable(u: f64, v: f64, _: f64) -> f64 {
    (4.0 + u.abs()) * (4.0 + v.abs())
}
/// The distance from the centre, cut at `r + 0.5` (the float ring).
fn ring(u: f64, v: f64, r: f64) -> f64 {
    let d = u.hypot(v);
    d * (r + 0.5 - d).clamp(0.0, 1.0)
}
/// The model's integer ring, `p(u)p(v) − q(u)q(v)` (radius 4).
fn ring_int(u: f64, v: f64, _: f64) -> f64 {
    locator::weight(u.round() as isize, v.round() as isize) as f64
}
fn flat(_: f64, _: f64, _: f64) -> f64 {
    1.0
}
/// cornerSubPix's weights, a Gaussian of the window's half-width.
fn gauss(u: f64, v: f64, r: f64) -> f64 {
    (-(u * u + v * v) / (2.0 * (r / 2.0).powi(2))).exp()
}
/// The distance times a Gaussian of σ 2, 2.5 and 3 px: smoother than the ring.
fn ring_gauss_2(u: f64, v: f64, _: f64) -> f64 {
    u.hypot(v) * (-(u * u + v * v) / 8.0).exp()
}
fn ring_gauss_25(u: f64, v: f64, _: f64) -> f64 {
    u.hypot(v) * (-(u * u + v * v) / 12.5).exp()
}
fn ring_gauss_3(u: f64, v: f64, _: f64) -> f64 {
    u.hypot(v) * (-(u * u + v * v) / 18.0).exp()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args.get(1).map_or(12, |s| s.parse().expect("SCENES"));
    let (sw, sh) = args.get(2).map_or((320u32, 240u32), |s| {
        let (a, b) = s.split_once('x').expect("WxH");
        (a.parse().expect("W"), b.parse().expect("H"))
    });
    let scenes: Vec<polygons::Scene> = (1..=n)
        .map(|seed| polygons::scene(1000 + seed, 4, 3))
        .collect();
    let shifts = harness::shifts(false);
    let base = warp::scene(sw, sh, (0.0, 0.0));
    let moved: Vec<_> = shifts.iter().map(|&s| warp::scene(sw, sh, s)).collect();
    let nms = |iters| Anchor::Nms { iters };
    let variants = [
        Variant {
            name: "separable (4 + abs u)(4 + abs v), NMS pixel",
            radius: 4,
            weight: separable,
            anchor: nms(1),
        },
        Variant {
            name: "flat, NMS pixel",
            radius: 4,
            weight: flat,
            anchor: nms(1),
        },
        Variant {
            name: "ring, NMS pixel",
            radius: 4,
            weight: ring,
            anchor: nms(1),
        },
        Variant {
            name: "ring r5, NMS pixel",
            radius: 5,
            weight: ring,
            anchor: nms(1),
        },
        Variant {
            name: "ring, re-centred twice more",
            radius: 4,
            weight: ring,
            anchor: nms(3),
        },
        Variant {
            name: "cornerSubPix-like: gauss r5, 5 steps",
            radius: 5,
            weight: gauss,
            anchor: nms(5),
        },
        Variant {
            name: "integer ring, NMS pixel",
            radius: 4,
            weight: ring_int,
            anchor: nms(1),
        },
        Variant {
            name: "integer ring, blend (the model)",
            radius: 4,
            weight: ring_int,
            anchor: Anchor::Blend,
        },
        Variant {
            name: "separable, blend",
            radius: 4,
            weight: separable,
            anchor: Anchor::Blend,
        },
        Variant {
            name: "flat, blend",
            radius: 4,
            weight: flat,
            anchor: Anchor::Blend,
        },
        Variant {
            name: "ring x gauss 3, blend",
            radius: 4,
            weight: ring_gauss_3,
            anchor: Anchor::Blend,
        },
        Variant {
            name: "ring x gauss 2.5, blend",
            radius: 4,
            weight: ring_gauss_25,
            anchor: Anchor::Blend,
        },
        Variant {
            name: "ring x gauss 2, blend",
            radius: 4,
            weight: ring_gauss_2,
            anchor: Anchor::Blend,
        },
    ];
    println!(
        "{n} polygon scenes, shift scene {sw}x{sh} at {} shifts",
        shifts.len()
    );
    println!(
        "| window | vertex error px (matched, missed) | shift error px (matches) |\n|---|---|---|"
    );
    for v in std::iter::once(None).chain(variants.iter().map(Some)) {
        let mut all = polygons::VertexErrors::default();
        for sc in &scenes {
            let d = detect(&sc.pixels, sc.width, sc.height, v);
            all.add(&polygons::VertexErrors::of(
                &sc.vertices,
                &d,
                polygons::GATE,
            ));
        }
        let d0 = detect(&base.pixels, sw as usize, sh as usize, v);
        let mut errs = Vec::new();
        for (s, f) in shifts.iter().zip(&moved) {
            let d1 = detect(&f.pixels, sw as usize, sh as usize, v);
            let want: Vec<(f64, f64)> = d0.iter().map(|p| (p.0 + s.0, p.1 + s.1)).collect();
            errs.extend(match_points(&want, &d1, 1.5).iter().map(|m| m.2));
        }
        println!(
            "| {} | {:.3} ({}, {}) | {:.3} ({}) |",
            v.map_or("the model's locator (fixed point)", |v| v.name),
            all.mean().unwrap_or(f64::NAN),
            all.errors.len(),
            all.misses,
            errs.iter().sum::<f64>() / errs.len().max(1) as f64,
            errs.len()
        );
    }
}
