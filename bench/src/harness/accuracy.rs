//! The accuracy section: absolute corner error against the analytic vertices of rendered
//! polygon scenes, for each detector and locator.

use super::*;

/// A detector of the accuracy section: a scene (and it as a frame) to its corners.
pub(super) type SceneDetector<'a> =
    dyn Fn(&polygons::Scene, &Frame) -> Result<Vec<(f64, f64)>> + 'a;

/// Scenes of the accuracy section (4x3 cells each).
pub(super) fn accuracy_scenes(quick: bool) -> u64 {
    if quick {
        2
    } else {
        12
    }
}

pub(super) fn accuracy_row(name: &str, locator: &str, e: &polygons::VertexErrors) -> AccuracyRow {
    let mut sorted = e.errors.clone();
    sorted.sort_by(f64::total_cmp);
    AccuracyRow {
        name: name.into(),
        locator: locator.into(),
        matched: e.errors.len(),
        misses: e.misses,
        mean_abs_error_px: e.mean(),
        p95_error_px: (!sorted.is_empty()).then(|| pct(&sorted, 0.95)),
    }
}

/// Runs the accuracy section: sim (fit, forstner), the float reference, the OpenCV-style
/// baseline and, when python3 has it, real OpenCV's cornerSubPix on its Harris peaks.
pub(super) fn corner_accuracy(o: &Options, report: &mut Report) -> Result<CornerAccuracy> {
    let s = o.settings;
    let k = s.k as f64 / 65536.0;
    let scenes: Vec<polygons::Scene> = (1..=accuracy_scenes(o.quick))
        .map(|seed| polygons::scene(1000 + seed, 4, 3))
        .collect();
    let frames: Vec<Frame> = scenes
        .iter()
        .map(|sc| Frame::new(sc.width as u32, sc.height as u32, sc.pixels.clone()))
        .collect::<Result<_, _>>()?;
    let score = |dets: &SceneDetector| -> Result<polygons::VertexErrors> {
        let mut all = polygons::VertexErrors::default();
        for (sc, f) in scenes.iter().zip(&frames) {
            all.add(&polygons::VertexErrors::of(
                &sc.vertices,
                &dets(sc, f)?,
                polygons::GATE,
            ));
        }
        Ok(all)
    };
    let sim = |locator: Locator| {
        move |_: &polygons::Scene, f: &Frame| -> Result<Vec<(f64, f64)>> {
            let cfg = config(f, &s, s.threshold).with_locator(locator);
            Ok(points(&backend::detect_sim(f, &cfg, 0)))
        }
    };
    let mut rows =
        vec![
            accuracy_row("sim", "fit", &score(&sim(Locator::Fit))?),
            accuracy_row("sim", "forstner", &score(&sim(Locator::Forstner))?),
            accuracy_row(
                "cpu",
                "fit",
                &score(&|_, f: &Frame| {
                    Ok(points(&backend::detect_cpu(
                        f,
                        &config(f, &s, s.threshold),
                        0,
                    )))
                })?,
            ),
            accuracy_row(
                "opencv-style",
                "cornerSubPix",
                &score(&|sc: &polygons::Scene, _| {
                    Ok(harrier_sim::opencv_style::detect(
                        &sc.pixels, sc.width, sc.height, k, o.quality,
                    )
                    .iter()
                    .map(|c| (c.x, c.y))
                    .collect())
                })?,
            ),
        ];
    if o.opencv {
        match cv2::run(&frames, k, o.quality, &[1], 0, 1) {
            Ok(cv) => {
                let mut all = polygons::VertexErrors::default();
                for (sc, c) in scenes.iter().zip(&cv.corners) {
                    let pts: Vec<(f64, f64)> = c.iter().map(|p| (p.0, p.1)).collect();
                    all.add(&polygons::VertexErrors::of(
                        &sc.vertices,
                        &pts,
                        polygons::GATE,
                    ));
                }
                rows.push(accuracy_row(cv2::NAME, "cornerSubPix", &all));
            }
            Err(e) => report
                .notes
                .push(format!("no opencv row in the corner accuracy: {e:#}")),
        }
    }
    // The shift error of the forstner locator on the backends' shift scene.
    let (sw, sh, n) = shift_scene(o.quick);
    let det = |f: &Frame| {
        let cfg = config(f, &s, s.threshold).with_locator(Locator::Forstner);
        points(&backend::detect_sim(f, &cfg, 0))
    };
    let d0 = det(&warp::scene(sw, sh, (0.0, 0.0)));
    let mut errs = Vec::new();
    for &sh_ in shifts(o.quick) {
        let d1 = det(&warp::scene(sw, sh, sh_));
        let moved: Vec<(f64, f64)> = d0.iter().map(|p| (p.0 + sh_.0, p.1 + sh_.1)).collect();
        errs.extend(match_points(&moved, &d1, REPEAT_RADIUS).iter().map(|m| m.2));
    }
    let (w0, h0) = (scenes[0].width, scenes[0].height);
    Ok(CornerAccuracy {
        scene: format!(
            "{} polygon scenes {w0}x{h0} (harrier_sim::polygons, seeds 1001..): 8x8 supersampled, blur sigma {} px, noise sigma {}; shift error on the synthetic {sw}x{sh}, {n} shifts",
            scenes.len(),
            polygons::BLUR_SIGMA,
            polygons::NOISE_SIGMA
        ),
        scenes: scenes.len(),
        vertices: scenes.iter().map(|s| s.vertices.len()).sum(),
        gate_px: polygons::GATE,
        rows,
        forstner_shift_error_px: (!errs.is_empty())
            .then(|| errs.iter().sum::<f64>() / errs.len() as f64),
        forstner_shift_matches: errs.len(),
    })
}
