//! The VO front ends (`harrier_runtime::frontend`) on the rendered corridor
//! (`harrier_runtime::corridor`), fed by several detectors: the medians of the rotation
//! error (degrees per frame) and of the translation-direction error (degrees) over the
//! frame pairs, against the known poses.
//!
//! ```text
//! cargo run -p harrier-runtime --release --example vo_corridor [FRAMES] [WxH]
//! ```

use harrier_runtime::corridor::{forward_path, Camera, Scene};
use harrier_runtime::frame::Frame;
use harrier_runtime::frontend::{self, median, Method, Params};
use harrier_sim::{model, opencv_style, Config, Grid, Locator};

type Detector = Box<dyn Fn(&Frame) -> Vec<(f64, f64)>>;

/// The strongest `n` of `(x, y, score)`.
fn strongest(mut v: Vec<(f64, f64, f64)>, n: usize) -> Vec<(f64, f64)> {
    v.sort_by(|a, b| b.2.total_cmp(&a.2));
    v.truncate(n);
    v.into_iter().map(|(x, y, _)| (x, y)).collect()
}

/// The strongest first, none within `d` px of one kept before (goodFeaturesToTrack's rule).
fn min_distance(mut v: Vec<(f64, f64, f64)>, n: usize, d: f64) -> Vec<(f64, f64)> {
    v.sort_by(|a, b| b.2.total_cmp(&a.2));
    let mut kept: Vec<(f64, f64)> = Vec::new();
    for (x, y, _) in v {
        if kept.len() == n {
            break;
        }
        if kept.iter().all(|k| (k.0 - x).hypot(k.1 - y) >= d) {
            kept.push((x, y));
        }
    }
    kept
}

fn harrier(f: &Frame, cfg: Config) -> Vec<(f64, f64, f64)> {
    let cfg = Config {
        width: f.width,
        height: f.height,
        ..cfg
    };
    model::run_stream(&f.pixels, &cfg, 0)
        .corners
        .iter()
        .map(|c| (c.x_subpixel(), c.y_subpixel(), c.score as f64))
        .collect()
}

fn opencv(f: &Frame) -> Vec<(f64, f64, f64)> {
    opencv_style::detect(&f.pixels, f.width as usize, f.height as usize, 0.04, 0.01)
        .iter()
        .map(|c| (c.x, c.y, c.response))
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let frames: usize = args.next().map_or(Ok(40), |a| a.parse())?;
    let (w, h): (u32, u32) = match args.next() {
        Some(s) => {
            let (w, h) = s.split_once('x').ok_or("size: WxH")?;
            (w.parse()?, h.parse()?)
        }
        None => (640, 360),
    };
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/images/");
    let textures = [
        "skimage_gravel.png",
        "skimage_brick.png",
        "sporco_barbara.png",
        "sporco_monarch.png",
        "skimage_rocket.png",
    ]
    .iter()
    .map(|n| Frame::load(std::path::Path::new(&format!("{data}{n}"))))
    .collect::<Result<Vec<_>, _>>()?;
    let camera = Camera::with_fov(w, h, 70.0);
    let scene = Scene::corridor(camera, 2.0, 1.5, 60.0, 0.008, &textures);
    let path = forward_path(frames, 0.1, 6.0);
    let images: Vec<Frame> = path.iter().map(|p| scene.render(p)).collect();
    let base = Config::new(w, h).with_threshold(2000);
    let grid = Some(Grid::parse("8x6", 4)?);
    let detectors: Vec<(&str, Detector)> = vec![
        (
            "harrier top-300",
            Box::new(move |f| strongest(harrier(f, base), 300)),
        ),
        (
            "harrier 8x6/4",
            Box::new(move |f| strongest(harrier(f, base.with_grid(grid)), 300)),
        ),
        (
            "harrier 8x6/4 forstner",
            Box::new(move |f| {
                strongest(
                    harrier(f, base.with_grid(grid).with_locator(Locator::Forstner)),
                    300,
                )
            }),
        ),
        (
            "opencv-style top-300",
            Box::new(|f| strongest(opencv(f), 300)),
        ),
        (
            "opencv-style min-distance 10",
            Box::new(|f| min_distance(opencv(f), 300, 10.0)),
        ),
    ];
    let p = Params::default();
    println!(
        "{} frames of {w}x{h} ({} pairs): medians of the rotation error (deg/frame) and the \
         translation-direction error (deg)",
        frames,
        frames - 1
    );
    println!(
        "| detector | KLT rotation | KLT direction | re-detection rotation | re-detection direction | corners |"
    );
    println!("|---|---|---|---|---|---|");
    for (name, detect) in &detectors {
        let corners: Vec<_> = images.iter().map(detect).collect();
        let mut row = Vec::new();
        for method in [Method::Klt, Method::Redetect] {
            let (mut rot, mut dir) = (Vec::new(), Vec::new());
            for i in 0..images.len() - 1 {
                let pairs = frontend::pairs(
                    method,
                    &images[i],
                    &images[i + 1],
                    &corners[i],
                    &corners[i + 1],
                    &p,
                );
                if let Some(s) = frontend::solve(&camera, &pairs, &path[i], &path[i + 1], &p) {
                    rot.push(s.rotation_deg);
                    dir.push(s.direction_deg);
                }
            }
            let fmt = |v: Option<f64>, n: usize| match v {
                Some(m) => format!("{m:.4} ({n})"),
                None => "null".into(),
            };
            row.push(fmt(median(&rot), rot.len()));
            row.push(fmt(median(&dir), dir.len()));
        }
        let mean_corners =
            corners.iter().map(|c| c.len()).sum::<usize>() as f64 / corners.len() as f64;
        println!("| {name} | {} | {mean_corners:.0} |", row.join(" | "));
    }
    Ok(())
}
