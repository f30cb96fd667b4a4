//! The Rust OpenCV-style baseline against real OpenCV (opencv-python-headless, through
//! scripts/opencv-harris.py): on every photo in data/images, the response map equals
//! `cv2.cornerHarris`'s within float rounding (OpenCV works in f32, the baseline in f64),
//! the 5x5-dilation NMS finds the same corners, and cornerSubPix refines them to the same
//! points (but for a few ill-conditioned windows, counted, and bounded in how far they
//! land), at more than one (k, quality). Without opencv-python the test is skipped with a
//! message (CI installs it and sets CI, where a missing OpenCV fails). Not the `opencv` crate: it needs libclang and a bindgen build of OpenCV's
//! headers (minutes on this machine, and Debian's libopencv-dev), for a test that only
//! needs OpenCV's numbers.

use std::path::{Path, PathBuf};
use std::process::Command;

use harrier_sim::opencv_style;

/// (k, quality): OpenCV's usual pair, and a larger k with a stricter threshold.
const PARAMETERS: [(f64, f64); 2] = [(0.04, 0.01), (0.06, 0.05)];
/// cornerSubPix end points further apart than this count as refined differently.
const NEAR_PX: f64 = 1e-2;
/// ... and even those end within this of each other (cornerSubPix keeps a point within its
/// 5 px half window of the start; measured: 6.49 px at the first pair, on 19 corners)...
const FAR_PX: f64 = 8.0;
/// ... and the mean distance over every corner stays below this (measured: 3e-3 px).
const MEAN_PX: f64 = 1e-2;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn have_opencv() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import cv2, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI runs this test: scripts/setup.sh installs opencv-python-headless"
        );
        eprintln!("skipped: python3 with opencv-python-headless (scripts/setup.sh) is missing");
    }
    ok
}

#[test]
fn the_baseline_computes_what_opencv_computes() {
    if !have_opencv() {
        return;
    }
    for (k, quality) in PARAMETERS {
        against_opencv(k, quality);
    }
}

fn against_opencv(k: f64, quality: f64) {
    let mut photos: Vec<PathBuf> = std::fs::read_dir(root().join("data/images"))
        .expect("data/images")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    photos.sort();
    assert!(photos.len() >= 20, "the photo set is in data/images");
    let dir = std::env::temp_dir().join(format!("harrier-opencv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (mut corners, mut worst_r, mut worst_px, mut far) = (0usize, 0f64, 0f64, 0usize);
    let (mut worst_far, mut sum_px) = (0f64, 0f64);
    for photo in &photos {
        let img = image::open(photo).expect("photo").to_luma8();
        let (w, h) = (img.width() as usize, img.height() as usize);
        let pgm = dir.join("in.pgm");
        img.save(&pgm).expect("write pgm");
        let out = dir.join("cv");
        let st = Command::new("python3")
            .arg(root().join("scripts/opencv-harris.py"))
            .args([
                pgm.as_os_str(),
                k.to_string().as_ref(),
                quality.to_string().as_ref(),
            ])
            .arg(&out)
            .status()
            .expect("python3 runs (scripts/setup.sh installs opencv-python-headless)");
        assert!(
            st.success(),
            "opencv-harris.py failed on {}",
            photo.display()
        );

        let cv: Vec<f64> = std::fs::read(out.with_extension("f32"))
            .expect("response")
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()) as f64)
            .collect();
        let ours = opencv_style::response(img.as_raw(), w, h, k);
        assert_eq!(cv.len(), ours.len(), "{}", photo.display());
        // Float rounding: OpenCV's f32 sums against f64, relative to the map's scale.
        let scale = cv.iter().fold(0f64, |m, v| m.max(v.abs()));
        let err = cv
            .iter()
            .zip(&ours)
            .fold(0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            err <= 1e-5 * scale,
            "{}: response differs by {err:e} (scale {scale:e})",
            photo.display()
        );
        worst_r = worst_r.max(err / scale);

        let text = std::fs::read_to_string(out.with_extension("txt")).expect("corners");
        let theirs: Vec<(usize, usize, f64, f64)> = text
            .lines()
            .map(|l| {
                let v: Vec<&str> = l.split(' ').collect();
                (
                    v[0].parse().unwrap(),
                    v[1].parse().unwrap(),
                    v[2].parse().unwrap(),
                    v[3].parse().unwrap(),
                )
            })
            .collect();
        let mine = opencv_style::detect(img.as_raw(), w, h, k, quality);
        let ip = |v: &[(usize, usize)]| v.to_vec();
        assert_eq!(
            ip(&mine.iter().map(|c| (c.xi, c.yi)).collect::<Vec<_>>()),
            ip(&theirs.iter().map(|c| (c.0, c.1)).collect::<Vec<_>>()),
            "{}: the corners differ",
            photo.display()
        );
        for (m, t) in mine.iter().zip(&theirs) {
            let d = (m.x - t.2).hypot(m.y - t.3);
            sum_px += d;
            if d > NEAR_PX {
                far += 1;
                worst_far = worst_far.max(d);
            } else {
                worst_px = worst_px.max(d);
            }
        }
        corners += mine.len();
    }
    std::fs::remove_dir_all(&dir).ok();
    eprintln!(
        "k {k}, quality {quality}: {} photos, {corners} corners, the same: response within \
         {worst_r:.1e} of its scale; cornerSubPix within {worst_px:.1e} px but for {far}, \
         those within {worst_far:.2} px; mean {:.1e} px",
        photos.len(),
        sum_px / corners as f64
    );
    // cornerSubPix iterates up to 40 times on a 2x2 solve: on a few ill-conditioned windows
    // (flat or one-edged) f32 against f64 rounding grows into a different end point, or
    // one of the two falls back to the start. Measured: 19 of 16497 (0.12%).
    assert!(
        far * 200 <= corners,
        "k {k}, quality {quality}: {far} of {corners} corners refined differently"
    );
    assert!(
        sum_px <= MEAN_PX * corners as f64,
        "k {k}, quality {quality}: cornerSubPix ends {:.2e} px from OpenCV's on average",
        sum_px / corners as f64
    );
    assert!(
        worst_far <= FAR_PX,
        "k {k}, quality {quality}: a corner refined {worst_far:.3} px away from OpenCV's"
    );
    assert!(corners > 1000, "the photos have corners");
}
