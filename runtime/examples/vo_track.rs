//! A small VO front end on the harrier runtime: corners from the bit-exact sim backend
//! through the scheduler (the async consumer API, the frames handed back with their
//! corners), the core's 8x6 cell grid spreading them, each frame's corners tracked into the
//! next by pyramidal KLT, and the relative pose by RANSAC on the essential matrix; beside
//! it, the re-detection front end (the next frame's own corners, associated through the KLT
//! predictions). Each pose is checked against the known one.
//!
//! The sequence is a folder as `examples/corridor.rs` writes it (`NNNNNN.png` and KITTI
//! `poses.txt`; the camera is that example's: 70° across, centred), or, without one, 60
//! frames of the rendered corridor; on that one it checks itself, failing when a pair has no
//! pose or the KLT front end's median translation-direction error is 2° or more (it measures
//! 0.49°).
//!
//! ```text
//! cargo run -p harrier-runtime --release --example vo_track [DIR]
//! ```

use std::path::Path;
use std::sync::Arc;

use futures::StreamExt;

use harrier_runtime::backend::SoftwareBackend;
use harrier_runtime::corridor::{self, forward_path, Camera, Pose, Scene};
use harrier_runtime::frame::Frame;
use harrier_runtime::frontend::{self, median, Params};
use harrier_runtime::klt::Pyramid;
use harrier_runtime::scheduler::{Job, Scheduler, SchedulerConfig};
use harrier_sim::Grid;

type Error = Box<dyn std::error::Error>;

/// The frames and their poses: from `dir`, or rendered.
fn sequence(dir: Option<String>) -> Result<(Vec<Frame>, Vec<Pose>), Error> {
    if let Some(dir) = dir {
        let dir = Path::new(&dir);
        let poses = Pose::parse_kitti(&std::fs::read_to_string(dir.join("poses.txt"))?)
            .map_err(|e| format!("{}/poses.txt: {e}", dir.display()))?;
        let frames = (0..poses.len())
            .map(|i| Frame::load(&dir.join(format!("{i:06}.png"))))
            .collect::<Result<Vec<_>, _>>()?;
        return Ok((frames, poses));
    }
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/images");
    let textures = corridor::TEXTURES
        .iter()
        .map(|n| Frame::load(&data.join(n)))
        .collect::<Result<Vec<_>, _>>()?;
    let scene = Scene::photo_corridor(Camera::with_fov(640, 360, 70.0), &textures);
    let poses = forward_path(60, 0.1, 6.0);
    Ok((poses.iter().map(|p| scene.render(p)).collect(), poses))
}

fn main() -> Result<(), Error> {
    let dir = std::env::args().nth(1);
    let built_in = dir.is_none();
    let (frames, poses) = sequence(dir)?;
    let (w, h) = (frames[0].width, frames[0].height);
    let camera = Camera::with_fov(w, h, 70.0);

    // One sim core, so that the cell thresholds adapt from each frame to the next.
    let mut cfg = SchedulerConfig::with_cores(1);
    cfg.settings.threshold = 2000;
    cfg.settings.grid = Some(Grid::parse("8x6", 4)?);
    cfg.keep_frames = true; // the pixels come back with the corners (moved, not copied)
    let (submit, results, handle) = Scheduler::start(&SoftwareBackend::sim(), cfg)?;
    let feeder = std::thread::spawn(move || {
        for (i, f) in frames.into_iter().enumerate() {
            submit.submit(Job::new(0, i as u64, f)).expect("scheduler");
        }
    });

    let p = Params::default();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let (klt, redetect) = rt.block_on(async {
        let mut stream = results.into_stream();
        // The previous frame: its number, corners and pyramid.
        type Prev = (usize, Vec<(f64, f64)>, Pyramid);
        let mut prev: Option<Prev> = None;
        let (mut klt, mut redetect) = (Vec::new(), Vec::new());
        println!("frame  corners  KLT pairs inliers  rot err  dir err   re-detected inliers  rot err  dir err");
        while let Some(r) = stream.next().await {
            let k = r.seq as usize;
            let corners: Vec<(f64, f64)> = r.corners().iter().map(|c| (c.x, c.y)).collect();
            let frame: Arc<Frame> = r.frame.clone().expect("keep_frames");
            let pyramid = Pyramid::new(&frame, p.levels);
            if let Some((pk, pc, pp)) = &prev {
                let mut line = format!("{k:5}  {:7}", corners.len());
                // The KLT runs once: re-detection associates its tracks.
                let tracked = frontend::tracks(pp, &pyramid, pc, &p);
                let detected = frontend::associate(&tracked, &corners, &p);
                for (pairs, errs) in [(tracked, &mut klt), (detected, &mut redetect)] {
                    match frontend::solve(&camera, &pairs, &poses[*pk], &poses[k], &p) {
                        Some(s) => {
                            line += &format!(
                                "  {:9} {:7}  {:7.4}  {:7.3}",
                                s.pairs, s.inliers, s.rotation_deg, s.direction_deg
                            );
                            errs.push((s.rotation_deg, s.direction_deg));
                        }
                        None => line += &format!("  {:9}  no pose", pairs.len()),
                    }
                }
                println!("{line}");
            }
            prev = Some((k, corners, pyramid));
        }
        (klt, redetect)
    });
    feeder.join().expect("feeder");
    let stats = handle.join();
    let pairs = stats.completed.saturating_sub(1) as usize;
    let med = |v: &[(f64, f64)], dir: bool| {
        let x: Vec<f64> = v.iter().map(|e| if dir { e.1 } else { e.0 }).collect();
        median(&x).map_or("null".to_string(), |m| format!("{m:.4}"))
    };
    for (name, v) in [("KLT", &klt), ("re-detection", &redetect)] {
        println!(
            "{name}: {} of {pairs} pairs with a pose; median rotation error {} deg/frame, \
             translation direction {} deg",
            v.len(),
            med(v, false),
            med(v, true)
        );
    }
    let dirs: Vec<f64> = klt.iter().map(|e| e.1).collect();
    match median(&dirs) {
        _ if !built_in => Ok(()), // a sequence of the user's: the figures are the answer
        Some(m) if m < 2.0 && klt.len() == pairs => Ok(()),
        _ => Err("the KLT front end lost the pose (a pair without one, or a median direction error of 2° or more)".into()),
    }
}
