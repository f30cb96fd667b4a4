//! The VO front ends (`harrier_runtime::frontend`) on the rendered corridor they were tuned
//! on (`harrier_runtime::corridor`: `forward_path` and `TEXTURES`; `harrier bench
//! --vo-frames` measures a held-out one), fed by several detectors: the medians of the rotation
//! error (degrees per frame) and of the translation-direction error (degrees) over the
//! frame pairs, against the known poses.
//!
//! ```text
//! cargo run -p harrier-runtime --release --example vo_corridor [FRAMES] [WxH] [CxR/K ...]
//! ```
//!
//! Grids given after the size (`16x9/2`) replace the harrier rows with the strongest 300 and
//! the core's grid of each shape, with the fit and with the Förstner locator: the sweep a
//! grid's shape is chosen by.

use harrier_runtime::corridor::{self, forward_path, Camera, Scene};
use harrier_runtime::frame::Frame;
use harrier_runtime::frontend::{
    self, min_distance, model_corners, opencv_style_corners, strongest, Params,
};
use harrier_sim::{Config, Grid, Locator};

/// Each frame's points.
type PerFrame = Vec<Vec<(f64, f64)>>;

/// Each frame's strongest `n`.
fn top(v: Vec<Vec<(f64, f64, f64)>>, n: usize) -> PerFrame {
    v.into_iter().map(|c| strongest(c, n)).collect()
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
    let textures = corridor::TEXTURES
        .iter()
        .map(|n| Frame::load(std::path::Path::new(&format!("{data}{n}"))))
        .collect::<Result<Vec<_>, _>>()?;
    let camera = Camera::with_fov(w, h, 70.0);
    let scene = Scene::photo_corridor(camera, &textures);
    let path = forward_path(frames, 0.1, 6.0);
    let images: Vec<Frame> = path.iter().map(|p| scene.render(p)).collect();
    let base = Config::new(w, h).with_threshold(2000);
    let sweep = args
        .map(|a| {
            let (cells, k) = a.split_once('/').ok_or("grid: CxR/K")?;
            Ok(Grid::parse(cells, k.parse()?)?)
        })
        .collect::<Result<Vec<Grid>, Box<dyn std::error::Error>>>()?;
    let grids = if sweep.is_empty() {
        vec![Grid::parse("8x6", 4)?, Grid::parse("8x6", 8)?]
    } else {
        sweep
    };
    let forstner = base.with_locator(Locator::Forstner);
    let mut detectors: Vec<(String, PerFrame)> = vec![
        (
            "harrier top-300".into(),
            top(model_corners(&images, &base), 300),
        ),
        (
            "harrier top-300 forstner".into(),
            top(model_corners(&images, &forstner), 300),
        ),
    ];
    for g in grids {
        let name = format!("harrier {}x{}/{}", g.cols, g.rows, g.per_cell);
        for (cfg, suffix) in [(base, ""), (forstner, " forstner")] {
            let corners = top(model_corners(&images, &cfg.with_grid(Some(g))), 300);
            detectors.push((format!("{name}{suffix}"), corners));
        }
    }
    let ocv = opencv_style_corners(&images, 0.01);
    detectors.extend([
        ("opencv-style top-300".into(), top(ocv.clone(), 300)),
        (
            "opencv-style min-distance 10".into(),
            ocv.into_iter()
                .map(|c| min_distance(c, 300, 10.0))
                .collect(),
        ),
    ]);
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
    for (name, corners) in &detectors {
        let fmt = |v: Option<f64>, n: usize| match v {
            Some(m) => format!("{m:.4} ({n})"),
            None => "null".into(),
        };
        let row: Vec<String> = frontend::evaluate(&camera, &images, &path, corners, &p)
            .iter()
            .flat_map(|s| {
                [
                    fmt(s.rotation_deg, s.solved),
                    fmt(s.direction_deg, s.solved),
                ]
            })
            .collect();
        let mean_corners =
            corners.iter().map(|c| c.len()).sum::<usize>() as f64 / corners.len() as f64;
        println!("| {name} | {} | {mean_corners:.0} |", row.join(" | "));
    }
    Ok(())
}
