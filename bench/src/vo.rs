//! `harrier bench`'s `vo` section (issue 20, part 4): the two front ends of
//! [`harrier_runtime::frontend`] (KLT + RANSAC, and re-detection associated through the KLT
//! predictions) on a rendered corridor with known poses, fed by harrier's model and by
//! OpenCV's detectors side by side: the medians over the frame pairs of the rotation error
//! (degrees per frame) and of the translation-direction error (degrees).
//!
//! The sequence is the held-out one ([`corridor::held_out_path`], textured with the bench's
//! first five inputs): the front end's settings were chosen on `examples/vo_corridor.rs`'s
//! path and textures, not on this one.

use std::collections::BTreeMap;

use anyhow::{Context, Result};
use serde::Serialize;

use crate::cv2::{self, PerFrame};
use harrier_runtime::corridor::{self, Camera, Scene};
use harrier_runtime::frame::Frame;
use harrier_runtime::frontend::{
    self, min_distance, model_corners, opencv_style_corners, strongest, Params,
};
use harrier_sim::{Config, Grid, Locator};

/// The score threshold the front ends run the model at (score units; the bench's own
/// `--threshold` is for photos, and leaves the corridor's far walls nearly empty).
pub const THRESHOLD: u32 = 2000;
/// Corners a frame each detector hands the front end (the strongest, or spaced).
pub const KEEP: usize = 300;
/// goodFeaturesToTrack's minimum distance (px) for the spaced rows.
pub const MIN_DISTANCE: f64 = 10.0;
/// OpenCV's quality level (a share of the frame's largest response).
pub const QUALITY: f64 = 0.01;
/// The cell grids of the core's rows: `(cells, per cell)`. The first two are the issue's
/// 8x6 spread; the last is the shape the tuning corridor chose (`examples/vo_corridor.rs`'s
/// sweep: of 13 shapes, 16x9/6 with the Förstner locator gave its lowest KLT direction error).
pub const GRIDS: [(&str, u32); 3] = [("8x6", 4), ("8x6", 8), ("16x9", 6)];
/// The grids of the Förstner rows (indices into [`GRIDS`]).
pub const FORSTNER_GRIDS: [usize; 2] = [0, 2];

/// The section.
#[derive(Debug, Clone, Serialize)]
pub struct Vo {
    /// Which sequence.
    pub sequence: String,
    /// Frames rendered (frame pairs: one fewer).
    pub frames: usize,
    /// Frame size.
    pub width: u32,
    /// Frame size.
    pub height: u32,
    /// The horizontal field of view, degrees.
    pub fov_deg: f64,
    /// The inputs on the floor, ceiling, left, right and end walls.
    pub textures: Vec<String>,
    /// The model's score threshold.
    pub threshold: u32,
    /// The front end's settings: `backward_px` (the forward-backward check, null: none),
    /// `min_eigen` (the KLT's flat-window gate, grey levels² a pixel), `ransac_px` (the
    /// inlier threshold), `gate_px` (re-detection's association gate), `levels`, `window`.
    pub front_end: BTreeMap<String, Option<f64>>,
    /// Per front end, the row its `direction_ratio` is to (the OpenCV detector its goal
    /// names: `goodFeaturesToTrack` for `klt`, `cornerSubPix` for `redetect`); empty
    /// without OpenCV.
    pub ratio_reference: BTreeMap<String, String>,
    /// One detector with one front end a row.
    pub rows: Vec<VoRow>,
}

/// One detector through one front end.
#[derive(Debug, Clone, Serialize)]
pub struct VoRow {
    /// `sim` (the bit-exact model), `sim cells CxR/K`, `sim forstner` and
    /// `sim cells CxR/K forstner` (the model's Förstner locator), `opencv-style`, `opencv`
    /// (real).
    pub detector: String,
    /// How the detector's corners were chosen.
    pub selection: String,
    /// `klt` or `redetect`.
    pub front_end: String,
    /// Frame pairs.
    pub frame_pairs: usize,
    /// Pairs with a pose: the medians are over these.
    pub solved: usize,
    /// Median rotation error, degrees per frame (null: none solved).
    pub rotation_deg_median: Option<f64>,
    /// Median translation-direction error, degrees (null: none solved).
    pub direction_deg_median: Option<f64>,
    /// The medians' 95% intervals, `[low, high]`: a moving-block bootstrap over the solved
    /// pairs (`harrier_runtime::frontend::median_interval`; null below 20 pairs).
    pub rotation_deg_ci95: Option<[f64; 2]>,
    /// See `rotation_deg_ci95`.
    pub direction_deg_ci95: Option<[f64; 2]>,
    /// The median direction error over the `ratio_reference` row's, on the pairs both
    /// solved (`harrier_runtime::frontend::direction_ratio`; null: no reference, or fewer than
    /// 20 common pairs).
    pub direction_ratio: Option<f64>,
    /// Its 95% interval, both rows resampled by the same blocks of pairs.
    pub direction_ratio_ci95: Option<[f64; 2]>,
    /// Mean corners a frame handed to the front end.
    pub mean_corners: f64,
    /// Mean point pairs a frame pair handed to RANSAC.
    pub mean_point_pairs: f64,
}

/// A detector's rows: its strongest [`KEEP`], and its strongest spaced [`MIN_DISTANCE`] apart
/// (goodFeaturesToTrack's rule).
fn top_and_spaced(
    name: &str,
    scored: Vec<Vec<(f64, f64, f64)>>,
) -> [(String, String, PerFrame); 2] {
    let strong = scored.iter().map(|c| strongest(c.clone(), KEEP)).collect();
    let apart = scored
        .into_iter()
        .map(|c| min_distance(c, KEEP, MIN_DISTANCE))
        .collect();
    [
        (name.into(), format!("strongest {KEEP}"), strong),
        (
            name.into(),
            format!("strongest {KEEP}, {MIN_DISTANCE} px apart"),
            apart,
        ),
    ]
}

/// Renders `frames` frames of `width x height` of the held-out corridor textured with
/// `textures` (named by `names`) and runs every detector through both front ends; real
/// OpenCV's rows when `opencv` (a note in `notes` when python3 has none).
pub fn run(
    textures: &[Frame],
    names: &[String],
    frames: usize,
    (width, height): (u32, u32),
    opencv: bool,
    notes: &mut Vec<String>,
) -> Result<Vo> {
    anyhow::ensure!(frames >= 2, "the vo section needs at least 2 frames");
    let fov_deg = 70.0;
    let camera = Camera::with_fov(width, height, fov_deg);
    let textures: Vec<Frame> = textures.iter().take(5).cloned().collect();
    let scene = Scene::photo_corridor(camera, &textures);
    let poses = corridor::held_out_path(frames);
    let images: Vec<Frame> = poses.iter().map(|p| scene.render(p)).collect();
    let base = Config::new(width, height).with_threshold(THRESHOLD);
    let top = format!("strongest {KEEP}");
    let mut detectors: Vec<(String, String, PerFrame)> = Vec::new();
    detectors.extend(top_and_spaced("sim", model_corners(&images, &base)));
    for (cells, k) in GRIDS {
        let grid = Grid::parse(cells, k).context("the vo grid")?;
        let got = model_corners(&images, &base.with_grid(Some(grid)));
        detectors.push((
            format!("sim cells {cells}/{k}"),
            format!("the core's grid, strongest {KEEP}"),
            got.into_iter().map(|c| strongest(c, KEEP)).collect(),
        ));
    }
    // The Förstner locator: with the strongest and with the grids.
    let forstner = base.with_locator(Locator::Forstner);
    let mut located = vec![("sim forstner".to_string(), forstner)];
    for i in FORSTNER_GRIDS {
        let (cells, k) = GRIDS[i];
        let grid = Grid::parse(cells, k).context("the vo grid")?;
        located.push((
            format!("sim cells {cells}/{k} forstner"),
            forstner.with_grid(Some(grid)),
        ));
    }
    for (name, cfg) in located {
        let selection = if cfg.grid.is_some() {
            format!("the core's grid, strongest {KEEP}")
        } else {
            top.clone()
        };
        let got = model_corners(&images, &cfg);
        detectors.push((
            name,
            selection,
            got.into_iter().map(|c| strongest(c, KEEP)).collect(),
        ));
    }
    detectors.extend(top_and_spaced(
        "opencv-style",
        opencv_style_corners(&images, QUALITY),
    ));
    if opencv {
        let real = cv2::run(&images, 0.04, QUALITY, &[1], 0, 1).and_then(|h| {
            let g = cv2::good_features(&images, KEEP, QUALITY, MIN_DISTANCE)?;
            Ok((h, g))
        });
        match real {
            Ok((harris, (version, gftt))) => {
                detectors.push((
                    "opencv".into(),
                    format!("cornerHarris + cornerSubPix {version}, {top}"),
                    harris
                        .corners
                        .into_iter()
                        .map(|c| strongest(c, KEEP))
                        .collect(),
                ));
                detectors.push((
                    "opencv".into(),
                    format!("goodFeaturesToTrack {version} ({KEEP}, {QUALITY}, {MIN_DISTANCE})"),
                    gftt,
                ));
            }
            Err(e) => notes.push(format!("no opencv rows in the vo section: {e:#}")),
        }
    }
    let p = Params::default();
    let runs: Vec<[frontend::Sequence; 2]> = detectors
        .iter()
        .map(|(_, _, corners)| frontend::run(&camera, &images, &poses, corners, &p))
        .collect();
    // The ratios' references: the OpenCV detector each front end's goal names.
    let find = |prefix: &str| {
        detectors
            .iter()
            .position(|(d, sel, _)| d == "opencv" && sel.starts_with(prefix))
    };
    let references = [find("goodFeaturesToTrack"), find("cornerHarris")];
    let mut rows = Vec::new();
    for ((detector, selection, corners), run) in detectors.iter().zip(&runs) {
        let mean_corners =
            corners.iter().map(Vec::len).sum::<usize>() as f64 / corners.len().max(1) as f64;
        for (m, front_end) in ["klt", "redetect"].into_iter().enumerate() {
            let s = run[m].summary();
            let ratio = references[m].and_then(|r| frontend::direction_ratio(&run[m], &runs[r][m]));
            rows.push(VoRow {
                detector: detector.clone(),
                selection: selection.clone(),
                front_end: front_end.into(),
                frame_pairs: s.pairs,
                solved: s.solved,
                rotation_deg_median: s.rotation_deg,
                direction_deg_median: s.direction_deg,
                rotation_deg_ci95: s.rotation_interval.map(|(lo, hi)| [lo, hi]),
                direction_deg_ci95: s.direction_interval.map(|(lo, hi)| [lo, hi]),
                direction_ratio: ratio.map(|r| r.ratio),
                direction_ratio_ci95: ratio.map(|r| [r.interval.0, r.interval.1]),
                mean_corners,
                mean_point_pairs: s.mean_pairs,
            });
        }
    }
    let ratio_reference = ["klt", "redetect"]
        .into_iter()
        .zip(references)
        .filter_map(|(f, r)| {
            let (d, sel, _) = &detectors[r?];
            Some((f.to_string(), format!("{d} {sel}")))
        })
        .collect();
    Ok(Vo {
        sequence: "held-out corridor (harrier_runtime::corridor::held_out_path)".into(),
        frames,
        width,
        height,
        fov_deg,
        textures: names.iter().take(5).cloned().collect(),
        threshold: THRESHOLD,
        front_end: BTreeMap::from([
            ("backward_px".into(), p.backward_px),
            ("min_eigen".into(), Some(p.klt.min_eigen)),
            ("ransac_px".into(), Some(p.threshold_px)),
            ("gate_px".into(), Some(p.gate_px)),
            ("levels".into(), Some(p.levels as f64)),
            ("window".into(), Some((2 * p.klt.radius + 1) as f64)),
        ]),
        ratio_reference,
        rows,
    })
}
