//! `harrier detect` end to end, through the binary: every shared image on both backends,
//! the JSON and CSV contracts, the overlay, and one-line errors for bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn harrier(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_harrier"))
        .args(args)
        .output()
        .expect("run harrier")
}

fn shared_images() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/images");
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .expect("shared images")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    v.sort();
    v
}

fn shared_image(name: &str) -> PathBuf {
    shared_images()
        .into_iter()
        .find(|p| p.ends_with(name))
        .unwrap()
}

fn one_error_line(out: &Output) -> String {
    assert!(!out.status.success(), "expected failure");
    let err = String::from_utf8(out.stderr.clone()).unwrap();
    assert_eq!(err.lines().count(), 1, "one line on stderr: {err:?}");
    assert!(out.stdout.is_empty());
    err
}

#[test]
fn every_shared_image_on_both_backends() {
    let images = shared_images();
    assert!(images.len() >= 20);
    for img in &images {
        let path = img.to_str().unwrap();
        let (w, h) = image::image_dimensions(img).unwrap();
        let mut counts = Vec::new();
        for backend in ["sim", "cpu"] {
            let out = harrier(&["detect", path, "--backend", backend]);
            assert!(
                out.status.success(),
                "{path} {backend}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(v["backend"], backend);
            assert_eq!(v["width"].as_u64(), Some(w as u64));
            assert_eq!(v["height"].as_u64(), Some(h as u64));
            let corners = v["corners"].as_array().unwrap();
            assert!(!corners.is_empty(), "{path} {backend}: no corners");
            for c in corners {
                let (x, y) = (c["x"].as_f64().unwrap(), c["y"].as_f64().unwrap());
                // Corners stand 6 px inside the frame, up to half a pixel of sub-pixel offset.
                assert!(x >= 5.5 && x <= w as f64 - 6.5, "{path}: x = {x}");
                assert!(y >= 5.5 && y <= h as f64 - 6.5, "{path}: y = {y}");
                assert!(c["score"].as_f64().unwrap() > 5000.0);
            }
            assert_eq!(v["overflow"], false);
            assert_eq!(v["frame"]["corners"].as_u64(), Some(corners.len() as u64));
            counts.push(corners.len() as f64);
        }
        // The model keeps >= 99% of the float corners (hw/SPEC.md §7).
        let (s, c) = (counts[0], counts[1]);
        assert!(
            (s - c).abs() <= 0.01 * c.max(s),
            "{path}: sim {s} vs cpu {c}"
        );
    }
}

#[test]
fn json_matches_the_model_and_csv_matches_json() {
    let img = shared_image("wide_sail_1241x376.png");
    let path = img.to_str().unwrap();
    let args = [
        "detect",
        path,
        "--threshold",
        "20000",
        "--max-corners",
        "100",
    ];
    let out = harrier(&args);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let luma = image::open(&img).unwrap().to_luma8();
    let cfg = harrier_sim::Config::new(1241, 376)
        .with_threshold(20000)
        .with_max_corners(100);
    let model = harrier_sim::model::run_frame(luma.as_raw(), &cfg, 0);
    let corners = v["corners"].as_array().unwrap();
    assert_eq!(corners.len(), 100);
    assert_eq!(v["overflow"], true);
    assert_eq!(v["frame"]["overflow"], true);
    assert_eq!(
        v["frame"]["aborted"], false,
        "the field is there, and false"
    );
    assert_eq!(v["frame"]["detected"].as_u64(), Some(model.detected as u64));
    for (c, m) in corners.iter().zip(&model.corners) {
        assert_eq!(c["x"].as_f64().unwrap(), m.x_subpixel());
        assert_eq!(c["y"].as_f64().unwrap(), m.y_subpixel());
        assert_eq!(c["score"].as_f64().unwrap(), m.score as f64);
    }
    let mut csv_args = args.to_vec();
    csv_args.extend(["--format", "csv"]);
    let text = String::from_utf8(harrier(&csv_args).stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("x,y,score"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|t| t.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), corners.len());
    for (row, c) in rows.iter().zip(corners) {
        let want = ["x", "y", "score"].map(|k| c[k].as_f64().unwrap());
        assert_eq!(row[..], want[..]);
    }
}

/// Whether python3 has OpenCV (scripts/setup.sh installs opencv-python-headless; CI has it).
fn have_cv2() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import cv2"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI has opencv-python-headless"
        );
        eprintln!("skipped: python3 with opencv-python-headless (scripts/setup.sh) is missing");
    }
    ok
}

/// Colour photos: the shared photos are grey, so colour ones are made from them (the
/// photo in each channel, shifted and mixed, so that every weight and rounding shows) and
/// written as PNG (one decoder, zlib, on both sides); harrier's grey of each must be OpenCV's
/// `cvtColor(imread(..., IMREAD_COLOR), COLOR_BGR2GRAY)` byte for byte, and so its corners.
#[test]
fn colour_is_converted_to_grey_as_opencv_does() {
    if !have_cv2() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for name in [
        "sporco_sail.png",
        "skimage_chelsea.png",
        "sporco_kodim23.png",
    ] {
        let g = image::open(shared_image(name)).unwrap().to_luma8();
        let (w, h) = g.dimensions();
        let at = |x: u32, y: u32| g.get_pixel(x.min(w - 1), y.min(h - 1)).0[0];
        let rgb = image::RgbImage::from_fn(w, h, |x, y| {
            let v = at(x, y);
            image::Rgb([v, at(x + 7, y + 3), v.wrapping_mul(37) ^ at(x, y + 11)])
        });
        let p = dir.path().join(format!("{name}.colour.png"));
        rgb.save(&p).unwrap();
        files.push(p);
    }
    let script = r#"
import sys, cv2
for src in sys.argv[1:]:
    grey = cv2.cvtColor(cv2.imread(src, cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY)
    assert cv2.imwrite(src + ".cv.pgm", grey)
"#;
    let st = Command::new("python3")
        .args(["-c", script])
        .args(&files)
        .status()
        .unwrap();
    assert!(st.success(), "OpenCV's conversion ran");
    for f in &files {
        let ours = harrier_runtime::frame::Frame::load(f).unwrap();
        let cv = image::open(format!("{}.cv.pgm", f.display()))
            .unwrap()
            .to_luma8();
        assert_eq!((ours.width, ours.height), cv.dimensions());
        let differ = ours
            .pixels
            .iter()
            .zip(cv.as_raw())
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(
            differ,
            0,
            "{}: {differ} pixels differ from OpenCV's grey",
            f.display()
        );
        let cv_pgm = format!("{}.cv.pgm", f.display());
        let a = harrier(&["detect", f.to_str().unwrap()]);
        let b = harrier(&["detect", &cv_pgm]);
        assert!(a.status.success() && b.status.success());
        assert_eq!(
            a.stdout,
            b.stdout,
            "{}: the corners of OpenCV's grey",
            f.display()
        );
    }
}

#[test]
fn overlay_is_a_png_of_the_frame_size() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("overlay.png");
    let img = shared_image("skimage_checkerboard.png");
    let out = harrier(&[
        "detect",
        img.to_str().unwrap(),
        "--overlay",
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let ov = image::open(&png).unwrap().to_rgb8();
    assert_eq!(ov.dimensions(), (200, 200));
    // A red ring around each of the 196 corners.
    let red = ov.pixels().filter(|p| p.0 == [255, 32, 32]).count();
    assert!(red > 196 * 10, "{red} red pixels");
}

#[test]
fn bad_input_gets_one_line_and_a_nonzero_exit() {
    let dir = tempfile::tempdir().unwrap();
    let e = one_error_line(&harrier(&["detect", "/no/such/image.png"]));
    assert!(e.contains("cannot read /no/such/image.png"), "{e}");

    let not_image = dir.path().join("notes.png");
    std::fs::write(&not_image, b"this is not a picture").unwrap();
    let e = one_error_line(&harrier(&["detect", not_image.to_str().unwrap()]));
    assert!(e.contains("not a readable image"), "{e}");

    let small = dir.path().join("small.png");
    image::GrayImage::new(8, 40).save(&small).unwrap();
    let e = one_error_line(&harrier(&["detect", small.to_str().unwrap()]));
    assert!(e.contains("8x40") && e.contains("16x16"), "{e}");

    let large = dir.path().join("large.png");
    image::GrayImage::new(2049, 16).save(&large).unwrap();
    let e = one_error_line(&harrier(&["detect", large.to_str().unwrap()]));
    assert!(e.contains("2049x16"), "{e}");

    let ok = shared_image("skimage_coins.png");
    let ok = ok.to_str().unwrap();
    for t in ["-5", "1.5", "abc", "4294967296"] {
        let out = harrier(&["detect", ok, "--threshold", t]);
        let e = one_error_line(&out);
        assert!(e.contains("invalid threshold"), "{t}: {e}");
        assert_eq!(out.status.code(), Some(1));
    }
    let e = one_error_line(&harrier(&["detect", ok, "--k", "0.3"]));
    assert!(e.contains("invalid k"), "{e}");
}

/// A command line that does not parse gets clap's whole message (what is missing, "did you
/// mean", the valid values, the usage line) and exit 2.
#[test]
fn usage_errors_print_the_whole_message() {
    let usage = |args: &[&str]| {
        let out = harrier(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(out.stdout.is_empty());
        String::from_utf8(out.stderr).unwrap()
    };
    let e = usage(&["detect"]);
    assert!(
        e.contains("<IMAGE>") && e.contains("Usage: harrier detect"),
        "{e}"
    );
    let ok = shared_image("skimage_coins.png");
    let ok = ok.to_str().unwrap();
    let e = usage(&["detect", ok, "--treshold", "5"]);
    assert!(
        e.contains("tip: a similar argument exists: '--threshold'"),
        "{e}"
    );
    let e = usage(&["detect", ok, "--backend", "gpu"]);
    assert!(e.contains("[possible values: ") && e.contains("sim"), "{e}");
}

/// `--overlay x.jpg` is a JPEG; an extension that names no format this writes is refused
/// before anything runs.
#[test]
fn overlay_format_follows_the_extension() {
    let dir = tempfile::tempdir().unwrap();
    let img = shared_image("skimage_checkerboard.png");
    for name in ["o.jpg", "o.JPEG"] {
        let p = dir.path().join(name);
        let out = harrier(&[
            "detect",
            img.to_str().unwrap(),
            "--overlay",
            p.to_str().unwrap(),
        ]);
        assert!(out.status.success());
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[..3], &[0xFF, 0xD8, 0xFF], "{name}: a JPEG");
        assert_eq!(image::load_from_memory(&bytes).unwrap().width(), 200);
    }
    let p = dir.path().join("o.gif");
    let e = one_error_line(&harrier(&[
        "detect",
        img.to_str().unwrap(),
        "--overlay",
        p.to_str().unwrap(),
    ]));
    assert!(e.contains(".png, .jpg or .jpeg"), "{e}");
    assert!(!p.exists());
}

/// `harrier detect ... | head`: the reader closes the pipe; harrier stops quietly.
#[test]
fn a_closed_stdout_is_not_an_error() {
    let img = shared_image("wide_sail_1241x376.png");
    let mut child = Command::new(env!("CARGO_BIN_EXE_harrier"))
        .args(["detect", img.to_str().unwrap(), "--format", "csv"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Closed before harrier has loaded the photo, so its first write meets EPIPE.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.is_empty(), "{err}");
    assert!(out.status.success());
}

/// `--backend rtl` (built with `--features rtl`) prints the sim's JSON but for the backend
/// name: the Verilated core is bit-exact, and with no stalls its cycle count is the model's.
#[cfg(feature = "rtl")]
#[test]
fn rtl_backend_prints_the_same_json_as_sim() {
    for name in ["skimage_coins.png", "wide_sail_1241x376.png"] {
        let img = shared_image(name);
        let path = img.to_str().unwrap();
        let sim = harrier(&["detect", path, "--backend", "sim"]);
        let rtl = harrier(&["detect", path, "--backend", "rtl"]);
        assert!(
            rtl.status.success(),
            "{}",
            String::from_utf8_lossy(&rtl.stderr)
        );
        let mut s: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
        let r: serde_json::Value = serde_json::from_slice(&rtl.stdout).unwrap();
        assert_eq!(r["backend"], "rtl");
        s["backend"] = "rtl".into();
        assert_eq!(r, s, "{name}");
    }
    // Förstner: the Verilated core runs the fit and the host locates its records.
    let n = same_corners_as_sim(
        "skimage_coins.png",
        &["--backend", "rtl"],
        &["--locator", "forstner"],
    );
    assert!(n > 0);
    // The core's per-cell grid (GRID = 1, hw/rtl/harris_grid.v): the same corners as the
    // model's grid, through the binary (the cycles may differ: the grid's FIFO fills).
    let grid = ["--cells", "8x6", "--per-cell", "4"];
    let n = same_corners_as_sim("wide_sail_1241x376.png", &["--backend", "rtl"], &grid);
    assert!(n > 150);
    // Both: the core's grid keeps the fit's corners and the host locates what it kept.
    let both = [&grid[..], &["--locator", "forstner"]].concat();
    let n = same_corners_as_sim("wide_sail_1241x376.png", &["--backend", "rtl"], &both);
    assert!(n > 150);
}

/// `harrier detect IMAGE` with `args` on a backend (`backend`) and on sim: the backend ran,
/// and its corners, corner count, DETECTED and status are the sim's. Returns the corners.
fn same_corners_as_sim(image: &str, backend: &[&str], args: &[&str]) -> usize {
    let img = shared_image(image);
    let path = img.to_str().unwrap();
    let sim = harrier(&[&["detect", path, "--backend", "sim"][..], args].concat());
    let got = harrier(&[&["detect", path][..], backend, args].concat());
    assert!(
        got.status.success(),
        "{backend:?} {args:?}: {}",
        String::from_utf8_lossy(&got.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    let g: serde_json::Value = serde_json::from_slice(&got.stdout).unwrap();
    assert_eq!(g["corners"], s["corners"], "{backend:?} {args:?}");
    for field in ["corners", "detected", "status"] {
        assert_eq!(
            g["frame"][field], s["frame"][field],
            "{backend:?} {args:?}: {field}"
        );
    }
    s["corners"].as_array().unwrap().len()
}

/// `--locator forstner` runs on sim; on the fpga backend (the device model here) the core
/// runs the fit and the host locates its records: the same corners through the binary. The
/// same holds with the core's grid. The cpu backend (the float reference) refuses it.
#[test]
fn forstner_runs_on_sim_and_fpga_and_the_cpu_backend_refuses_it() {
    let img = shared_image("skimage_camera.png");
    let img = img.to_str().unwrap();
    let out = harrier(&["detect", img, "--locator", "forstner"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fit = harrier(&["detect", img]);
    assert_ne!(out.stdout, fit.stdout);
    let fo = ["--locator", "forstner"];
    let fpga = ["--backend", "fpga", "--device-model"];
    assert!(same_corners_as_sim("skimage_camera.png", &fpga, &fo) > 20);
    let cells = ["--locator", "forstner", "--cells", "8x6"];
    assert!(same_corners_as_sim("skimage_camera.png", &fpga, &cells) > 20);
    let out = harrier(&["detect", img, "--locator", "forstner", "--backend", "cpu"]);
    assert_eq!(out.status.code(), Some(1));
    let line = one_error_line(&out);
    assert!(line.contains("locator = forstner"), "{line}");
    let out = harrier(&["detect", img, "--locator", "paraboloid"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn the_grid_spreads_the_corners_the_core_keeps_the_same_and_cpu_refuses_it() {
    let img = shared_image("wide_sail_1241x376.png");
    let img = img.to_str().unwrap();
    let cells = |v: &serde_json::Value| {
        let mut n = std::collections::HashMap::new();
        for c in v["corners"].as_array().unwrap() {
            let (x, y) = (c["x"].as_f64().unwrap(), c["y"].as_f64().unwrap());
            // 1241x376 in 8x6 cells of 156x63 px. The record's pixel is the one nearest the
            // located point: a point half a pixel before a cell's edge may be either side.
            let edge = |v: f64, size: f64| ((v + 0.5) / size).fract() * size < 1e-9;
            if edge(x, 156.0) || edge(y, 63.0) {
                continue;
            }
            *n.entry(((x.round() as u32) / 156, (y.round() as u32) / 63))
                .or_insert(0) += 1;
        }
        n
    };
    let out = harrier(&["detect", img, "--cells", "8x6", "--per-cell", "4"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let per = cells(&v);
    assert!(per.values().all(|&n| n <= 4), "{per:?}");
    assert!(per.len() >= 40, "{} cells have corners", per.len());
    assert_eq!(v["frame"]["overflow"], false);
    // Without the grid the first 192 cover the top rows only.
    let plain = harrier(&["detect", img, "--max-corners", "192"]);
    let p: serde_json::Value = serde_json::from_slice(&plain.stdout).unwrap();
    assert!(cells(&p).keys().all(|&(_, row)| row == 0));
    // --cells alone keeps 4 a cell.
    let four = harrier(&["detect", img, "--cells", "8x6"]);
    assert_eq!(four.stdout, out.stdout);
    // The core's grid (the driver writes GRID; the device model runs the bit-exact model,
    // which the RTL co-simulation holds to the Verilated core) keeps the same corners.
    let core = harrier(&[
        "detect",
        img,
        "--cells",
        "8x6",
        "--backend",
        "fpga",
        "--device-model",
    ]);
    assert!(
        core.status.success(),
        "{}",
        String::from_utf8_lossy(&core.stderr)
    );
    let c: serde_json::Value = serde_json::from_slice(&core.stdout).unwrap();
    assert_eq!(c["corners"], v["corners"]);
    // The device model of a named manifest is that build: the grid build's four Z-7020
    // cores keep the same corners; the plain build (no CAPS.GRID) refuses the grid.
    let on_build = |manifest: &str| {
        Command::new(env!("CARGO_BIN_EXE_harrier"))
            .args(["detect", img, "--cells", "8x6", "--backend", "fpga"])
            .arg("--device-model")
            .env(
                "HARRIER_MANIFEST",
                Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../bitstreams")
                    .join(manifest),
            )
            .output()
            .unwrap()
    };
    let grid = on_build("manifest-z7020-grid.toml");
    assert!(
        grid.status.success(),
        "{}",
        String::from_utf8_lossy(&grid.stderr)
    );
    let g: serde_json::Value = serde_json::from_slice(&grid.stdout).unwrap();
    assert_eq!(g["corners"], v["corners"]);
    let plain = on_build("manifest-z7020.toml");
    assert!(!plain.status.success());
    let err = String::from_utf8_lossy(&plain.stderr);
    assert!(err.contains("CAPS.GRID is 0"), "{err}");
    // a named manifest that is not there is an error that names it, not five default cores
    let missing = on_build("no-such-manifest.toml");
    assert_eq!(missing.status.code(), Some(1));
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(err.contains("no-such-manifest.toml"), "{err}");

    for (args, want) in [
        (
            vec!["--backend", "cpu", "--cells", "8x6"],
            "--cells is in the bit-exact model only",
        ),
        (vec!["--per-cell", "3"], "needs cells"),
        (vec!["--cells", "17x2"], "cells must be 1..=16"),
        (vec!["--cells", "8x6", "--per-cell", "9"], "per_cell 1..=8"),
        (vec!["--cells", "eight"], "expected CxR"),
    ] {
        let mut a = vec!["detect", img];
        a.extend(&args);
        let out = harrier(&a);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let line = one_error_line(&out);
        assert!(line.contains(want), "{args:?}: {line}");
    }
}
