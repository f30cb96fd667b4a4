//! The example VO consumer's accuracy: a real photo shifted by known sub-pixel amounts,
//! corners from the sim backend through the scheduler, motion within 0.05 px of the truth.

use harrier_runtime::backend::SoftwareBackend;
use harrier_runtime::frame::Frame;
use harrier_runtime::scheduler::{Job, Scheduler, SchedulerConfig};
use harrier_runtime::track::{estimate_motion, gaussian_blur, shifted_window};

use crate::data;

/// Per-frame steps of the content, px.
pub const STEPS: [(f64, f64); 8] = [
    (0.30, 0.10),
    (0.75, -0.40),
    (-0.55, 0.25),
    (1.20, 0.60),
    (0.05, -0.95),
    (-1.35, -0.20),
    (0.50, 0.50),
    (-0.15, 1.05),
];

#[test]
fn motion_from_harrier_corners_is_within_0_05_px() {
    // Blurred a little (sigma 1 px) so that a shift by interpolation is a true shift.
    let photo = gaussian_blur(
        &Frame::load(&data().join("images/scipy_ascent.png")).unwrap(),
        1.0,
    );
    let (mut tx, mut ty) = (0.0, 0.0);
    let mut frames = vec![shifted_window(&photo, 80.0, 100.0, 320, 240, 0.0, 0.0)];
    for (sx, sy) in STEPS {
        tx += sx;
        ty += sy;
        frames.push(shifted_window(&photo, 80.0, 100.0, 320, 240, tx, ty));
    }
    let mut cfg = SchedulerConfig::with_cores(2);
    cfg.settings.threshold = 2000;
    let (submit, results, handle) = Scheduler::start(&SoftwareBackend::sim(), cfg).unwrap();
    let fr = frames.clone();
    let feeder = std::thread::spawn(move || {
        for (i, f) in fr.into_iter().enumerate() {
            submit.submit(Job::new(0, i as u64, f)).unwrap();
        }
    });
    let corners: Vec<_> = results.map(|r| r.corners().to_vec()).collect();
    feeder.join().unwrap();
    handle.join();
    let mut predict = (0.0, 0.0);
    for k in 1..frames.len() {
        let m = estimate_motion(
            &frames[k - 1],
            &corners[k - 1],
            &frames[k],
            &corners[k],
            predict,
        )
        .unwrap_or_else(|| panic!("frame {k}: no motion"));
        let (ex, ey) = (m.dx - STEPS[k - 1].0, m.dy - STEPS[k - 1].1);
        eprintln!("frame {k}: klt ({:.4}, {:.4}) corners ({:.4}, {:.4}) truth {:?} err ({ex:.4}, {ey:.4})", m.dx, m.dy, m.corners_dx, m.corners_dy, STEPS[k - 1]);
        assert!(
            ex.abs() < 0.05 && ey.abs() < 0.05,
            "frame {k}: estimated ({:.3}, {:.3}), truth {:?}, {} matches",
            m.dx,
            m.dy,
            STEPS[k - 1],
            m.matches
        );
        predict = (m.dx, m.dy);
    }
}
