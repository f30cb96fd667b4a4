//! An example VO consumer: corners from the harrier runtime (the async consumer API, on
//! the bit-exact sim backend), tracked from frame to frame (nearest neighbour with a patch
//! check, then a KLT refinement on the pixels), and the image motion between frames.
//!
//! The sequence is a real photo shifted by known sub-pixel amounts, so the estimate is
//! checked against the truth (the example fails if any frame is off by 0.05 px or more).
//!
//! ```text
//! cargo run -p harrier-runtime --release --example vo_track [PHOTO.png]
//! ```

use futures::StreamExt;

use harrier_runtime::backend::SoftwareBackend;
use harrier_runtime::frame::Frame;
use harrier_runtime::scheduler::{Job, Scheduler, SchedulerConfig};
use harrier_runtime::track::{estimate_motion, gaussian_blur, shifted_window};
use harrier_runtime::vo::{Bucket, Selection};

const STEPS: [(f64, f64); 10] = [
    (0.30, 0.10),
    (0.75, -0.40),
    (-0.55, 0.25),
    (1.20, 0.60),
    (0.05, -0.95),
    (-1.35, -0.20),
    (0.50, 0.50),
    (-0.15, 1.05),
    (0.875, 0.125),
    (-0.62, -0.33),
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../data/images/scipy_ascent.png"
        )
        .into()
    });
    let photo = gaussian_blur(&Frame::load(std::path::Path::new(&path))?, 1.0);
    let (w, h) = (320u32, 240u32);
    let (x0, y0) = (
        (photo.width as f64 - w as f64) / 2.0,
        (photo.height as f64 - h as f64) / 2.0,
    );
    let mut truth = vec![(0.0, 0.0)];
    for (sx, sy) in STEPS {
        let (tx, ty) = *truth.last().unwrap();
        truth.push((tx + sx, ty + sy));
    }
    let frames: Vec<Frame> = truth
        .iter()
        .map(|&(tx, ty)| shifted_window(&photo, x0, y0, w, h, tx, ty))
        .collect();

    // The runtime: 2 sim cores; corners capped per 40x40 bucket, as a VO front end wants.
    let mut cfg = SchedulerConfig::with_cores(2);
    cfg.settings.threshold = 2000;
    cfg.keep_frames = true; // the pixels come back with the corners (moved, not copied)
    cfg.selection = Selection {
        max_corners: Some(400),
        bucket: Some(Bucket {
            width: 40,
            height: 40,
            per_bucket: 4,
        }),
    };
    let (submit, results, handle) = Scheduler::start(&SoftwareBackend::sim(), cfg)?;
    let feeder = std::thread::spawn(move || {
        for (i, f) in frames.into_iter().enumerate() {
            submit.submit(Job::new(0, i as u64, f)).expect("scheduler");
        }
    });

    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let worst = rt.block_on(async {
        let mut stream = results.into_stream();
        type Prev = (
            usize,
            Vec<harrier_runtime::detection::Corner>,
            std::sync::Arc<Frame>,
        );
        let mut prev: Option<Prev> = None;
        let mut predict = (0.0, 0.0);
        let mut worst = 0.0f64;
        println!("frame  corners  matches   truth (dx, dy)      estimate (dx, dy)     error px");
        while let Some(r) = stream.next().await {
            let k = r.seq as usize;
            let corners = r.corners().to_vec();
            let frame = r.frame.clone().expect("keep_frames");
            if let Some((pk, pc, pf)) = &prev {
                let t = (truth[k].0 - truth[*pk].0, truth[k].1 - truth[*pk].1);
                match estimate_motion(pf, pc, &frame, &corners, predict) {
                    Some(m) => {
                        let err = ((m.dx - t.0).powi(2) + (m.dy - t.1).powi(2)).sqrt();
                        worst = worst.max(err);
                        println!(
                            "{k:5}  {:7}  {:7}   ({:+.3}, {:+.3})    ({:+.4}, {:+.4})    {err:.4}",
                            corners.len(),
                            m.matches,
                            t.0,
                            t.1,
                            m.dx,
                            m.dy
                        );
                        predict = (m.dx, m.dy);
                    }
                    None => {
                        println!("{k:5}  {:7}  lost track", corners.len());
                        worst = f64::INFINITY;
                    }
                }
            }
            prev = Some((k, corners, frame));
        }
        worst
    });
    feeder.join().expect("feeder");
    let stats = handle.join();
    println!(
        "{} frames, {} corners; worst motion error {worst:.4} px (goal < 0.05)",
        stats.completed, stats.corners
    );
    if worst >= 0.05 {
        return Err(format!("motion error {worst:.4} px is not below 0.05 px").into());
    }
    Ok(())
}
