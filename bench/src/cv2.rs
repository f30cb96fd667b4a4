//! Real OpenCV as a row of the bench: `cv2.cornerHarris(5, 7, k)`, a 5x5-dilation NMS at
//! `quality · max R` and `cv2.cornerSubPix`, timed in python3 (scripts/opencv-harris.py,
//! built in) on the bench's frames. Its corners are what every backend's common / missed /
//! extra figures count against.

use std::io::Write;
use std::process::{Command, Stdio};

use anyhow::{bail, Context, Result};
use serde::Deserialize;

use crate::harness::Timed;
use harrier_runtime::detection::{Corner, Detection, FrameInfo};
use harrier_runtime::frame::Frame;

/// The row's name.
pub const NAME: &str = "opencv";

/// The script, built in so that an installed `harrier` needs only python3 and OpenCV.
const SCRIPT: &str = include_str!("../../scripts/opencv-harris.py");

/// What OpenCV gave: per thread count the timings, per frame the corners `(x, y, R)`.
#[derive(Debug)]
pub(super) struct Cv2 {
    pub version: String,
    pub timed: Vec<(usize, Timed)>,
    pub corners: Vec<Vec<(f64, f64, f64)>>,
}

#[derive(Deserialize)]
struct Out {
    version: String,
    timed: std::collections::BTreeMap<String, Runs>,
    corners: Vec<Vec<(f64, f64, f64)>>,
}

#[derive(Deserialize)]
struct Runs {
    run_s: Vec<f64>,
    frame_s: Vec<f64>,
}

/// Runs OpenCV on `frames` at each of `threads`; an error when python3 or OpenCV is missing.
pub(super) fn run(
    frames: &[Frame],
    k: f64,
    quality: f64,
    threads: &[usize],
    warmup: usize,
    repeats: usize,
) -> Result<Cv2> {
    let list = threads
        .iter()
        .map(|t| t.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let args = [
        "--bench".to_string(),
        k.to_string(),
        quality.to_string(),
        list,
        warmup.to_string(),
        repeats.max(1).to_string(),
    ];
    let out = python(&args, frames)?;
    let o: Out = serde_json::from_slice(&out).context("OpenCV's output")?;
    if o.corners.len() != frames.len() {
        bail!(
            "OpenCV answered {} frames of {}",
            o.corners.len(),
            frames.len()
        );
    }
    let mpix =
        frames.iter().map(|f| f.pixels.len()).sum::<usize>() as f64 / frames.len() as f64 / 1e6;
    let mut timed = Vec::new();
    for &t in threads {
        let runs = o.timed.get(&t.to_string()).context("OpenCV's timings")?;
        let mut ms: Vec<f64> = runs.frame_s.iter().map(|s| s * 1e3).collect();
        ms.sort_by(f64::total_cmp);
        timed.push((
            t,
            Timed {
                fps_runs: runs
                    .run_s
                    .iter()
                    .map(|s| frames.len() as f64 / s.max(1e-9))
                    .collect(),
                mpix_per_frame: mpix,
                total: ms.clone(),
                compute: ms,
                queue: None,
                cycles: None,
            },
        ));
    }
    Ok(Cv2 {
        version: o.version,
        timed,
        corners: o.corners,
    })
}

/// The script with `args`, `frames` on its stdin: its stdout, or why it failed.
fn python(args: &[String], frames: &[Frame]) -> Result<Vec<u8>> {
    let mut child = Command::new("python3")
        .args(["-c", SCRIPT])
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .context("cannot run python3")?;
    let mut stdin = child.stdin.take().expect("piped");
    let owned = frames.to_vec();
    // Written from a thread: python3 reads it all before it writes, but a failure must not
    // leave this side blocked on a full pipe.
    let writer = std::thread::spawn(move || -> std::io::Result<()> {
        for f in &owned {
            stdin.write_all(&f.width.to_le_bytes())?;
            stdin.write_all(&f.height.to_le_bytes())?;
            stdin.write_all(&f.pixels)?;
        }
        Ok(())
    });
    let out = child.wait_with_output().context("python3")?;
    let _ = writer.join();
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("").trim();
        if last.contains("No module named 'cv2'") || last.contains("No module named 'numpy'") {
            bail!("python3 has no OpenCV (pip install opencv-python-headless)");
        }
        bail!("OpenCV's run failed: {last}");
    }
    Ok(out.stdout)
}

/// Each frame's points.
pub(super) type PerFrame = Vec<Vec<(f64, f64)>>;

/// Real `cv2.goodFeaturesToTrack(img, max, quality, min_distance)` on each of `frames`:
/// OpenCV's version and each frame's corners.
pub(super) fn good_features(
    frames: &[Frame],
    max: usize,
    quality: f64,
    min_distance: f64,
) -> Result<(String, PerFrame)> {
    #[derive(Deserialize)]
    struct Gftt {
        version: String,
        corners: PerFrame,
    }
    let args = [
        "--gftt".to_string(),
        max.to_string(),
        quality.to_string(),
        min_distance.to_string(),
    ];
    let o: Gftt = serde_json::from_slice(&python(&args, frames)?).context("OpenCV's output")?;
    if o.corners.len() != frames.len() {
        bail!(
            "OpenCV answered {} frames of {}",
            o.corners.len(),
            frames.len()
        );
    }
    Ok((o.version, o.corners))
}

/// OpenCV's corners on `f` as a detection (its score is OpenCV's response R).
pub(super) fn detection(f: &Frame, corners: &[(f64, f64, f64)]) -> Detection {
    let n = corners.len() as u32;
    Detection {
        width: f.width,
        height: f.height,
        backend: NAME.into(),
        corners: corners
            .iter()
            .map(|&(x, y, score)| Corner { x, y, score })
            .collect(),
        overflow: false,
        frame: FrameInfo::software(0, n, n),
    }
}
