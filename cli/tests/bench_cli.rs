//! `harrier bench` through the binary: the quick mode's JSON contract (field names and
//! their sense, no timing bounds), the report's files, the labelled projection, bad input,
//! and the runtime-cost mode kept.

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

fn harrier(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_harrier"))
        .args(args)
        .output()
        .expect("run harrier")
}

fn image(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../data/images")
        .join(name)
        .display()
        .to_string()
}

#[test]
fn quick_writes_the_json_of_the_issue_and_a_report() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("bench.json");
    let report = dir.path().join("report");
    let out = harrier(&[
        "bench",
        "--quick",
        "--input",
        &image("skimage_camera.png"),
        "--input",
        &image("sporco_sail.png"),
        "--backends",
        "sim,cpu,opencv-style,fpga",
        "--device-model",
        "--threads",
        "2",
        "--json",
        json.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    // The corner-accuracy section (issue 20): sample counts, one row per detector, forstner
    // nearer the true vertices than the fit (whose peak is 1.5-2.3 px inside the corner).
    let a = &v["corner_accuracy"];
    assert_eq!(a["scenes"], 2);
    assert!(a["vertices"].as_u64().unwrap() > 50);
    assert_eq!(a["gate_px"], 3.0);
    let row = |name: &str, locator: &str| {
        a["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == name && r["locator"] == locator)
            .unwrap_or_else(|| panic!("no {name} {locator} row"))
            .clone()
    };
    let (fit, fo) = (row("sim", "fit"), row("sim", "forstner"));
    // The issue's goal; measured 0.089 px on these 2 scenes (the fit 1.76).
    assert!(fo["mean_abs_error_px"].as_f64().unwrap() <= 0.15);
    assert!(fit["mean_abs_error_px"].as_f64().unwrap() > 1.0);
    for r in [
        &fit,
        &fo,
        &row("cpu", "fit"),
        &row("opencv-style", "cornerSubPix"),
    ] {
        assert_eq!(
            r["matched"].as_u64().unwrap() + r["misses"].as_u64().unwrap(),
            a["vertices"].as_u64().unwrap()
        );
    }
    assert!(a["forstner_shift_matches"].as_u64().unwrap() > 0);
    assert!(a["forstner_shift_error_px"].is_f64());
    for f in ["cpu", "threads", "arch", "commit", "simd"] {
        assert!(
            v["machine"][f].is_string() || v["machine"][f].is_u64(),
            "machine.{f}"
        );
    }
    assert_eq!(
        v["machine"]["load_average"].as_array().map(Vec::len),
        Some(3)
    );
    // The per-image CSV beside the JSON: a header and a line per frame and backend.
    let csv = std::fs::read_to_string(json.with_extension("csv")).unwrap();
    assert!(csv.starts_with("image,backend,width,height,corners,"));
    let images = v["images"].as_array().unwrap();
    assert_eq!(csv.lines().count(), 1 + images.len());
    assert!(images.len() >= 2 * 4);
    let rows = v["backends"].as_array().unwrap();
    let names: Vec<(&str, u64)> = rows
        .iter()
        .map(|r| (r["name"].as_str().unwrap(), r["threads"].as_u64().unwrap()))
        .collect();
    for b in ["sim", "cpu", "opencv-style", "fpga"] {
        assert!(
            names.contains(&(b, 1)) && names.contains(&(b, 2)),
            "{b} at 1 and 2 threads: {names:?}"
        );
    }
    for r in rows {
        let name = r["name"].as_str().unwrap();
        assert_eq!(r["frames"], 2, "{name}: two quick frames");
        assert_eq!(r["repeats"], 3, "{name}: --quick's three timed passes");
        for f in ["fps", "mpix_s", "latency_ms_p50", "compute_ms_p50"] {
            assert!(r[f].as_f64().unwrap() > 0.0, "{name}.{f}");
        }
        let fps = |f: &str| r[f].as_f64().unwrap();
        assert!(
            fps("fps_min") <= fps("fps") && fps("fps") <= fps("fps_max"),
            "{r}"
        );
        // Six samples: no p99 (it would be the maximum).
        if name != "opencv" {
            assert_eq!(r["latency_samples"], 6, "{name}");
            assert!(r["queue_ms_p50"].as_f64().unwrap() >= 0.0, "{name}");
        }
        assert!(
            r["latency_ms_p99"].is_null() && r["compute_ms_p99"].is_null(),
            "{name}"
        );
        assert_eq!(
            r["repeatability_frames"],
            if name == "opencv" { 0 } else { 2 }
        );
        for f in ["precision", "recall"] {
            let x = r[f].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&x), "{name}.{f} = {x}");
        }
        if name == "opencv" {
            // Real OpenCV against its Rust recipe: the same corners (but for a few
            // cornerSubPix end points, sim-backend/tests/opencv_style.rs).
            continue;
        }
        let rep = r["repeatability"].as_object().unwrap();
        for k in [
            "shift_0.5",
            "rotate_10",
            "scale_0.9",
            "affine_0.1",
            "brightness_1.3",
            "noise_5",
            "mean",
        ] {
            let x = rep[k].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&x), "{name}.repeatability.{k} = {x}");
        }
        let (rms, shift) = (
            r["subpixel_rms"].as_f64().unwrap(),
            r["shift_error_px"].as_f64().unwrap(),
        );
        assert!(
            (0.0..1.0).contains(&rms) && (0.0..1.5).contains(&shift),
            "{name}: {rms} {shift}"
        );
        match name {
            // The float reference against itself; the model and the device model (the same
            // arithmetic) against it: SPEC §7's agreement.
            "cpu" => assert_eq!(
                (r["precision"].as_f64(), r["subpixel_rms"].as_f64()),
                (Some(1.0), Some(0.0))
            ),
            "sim" | "fpga" => {
                assert!(
                    r["recall"].as_f64().unwrap() > 0.99 && rms < 0.05,
                    "{name}: {r}"
                );
                // The same integer maximum, including fits clamped at +0.5 px.
                assert!(
                    r["recall_same_pixel"].as_f64().unwrap() > 0.99,
                    "{name}: {r}"
                );
                assert!(
                    r["cycles_per_frame"].as_f64().unwrap() > 256.0 * 192.0,
                    "{name}: cycles"
                );
            }
            _ => assert!(r["cycles_per_frame"].is_null(), "{name}: no cycles"),
        }
    }
    // Real OpenCV as a row when python3 has it (else a note), and every row's agreement.
    if names.iter().any(|n| n.0 == "opencv") {
        let style = rows.iter().find(|r| r["name"] == "opencv-style").unwrap();
        let a = &style["opencv_agreement"];
        let (common, missed, extra) = (
            a["common"].as_u64().unwrap(),
            a["missed"].as_u64().unwrap(),
            a["extra"].as_u64().unwrap(),
        );
        assert!(common > 20 && missed + extra <= common / 100, "{a}");
    } else {
        assert!(v["notes"][0].as_str().unwrap().contains("opencv"), "{v}");
    }
    // The projections are apart from the measured rows, labelled, and their arithmetic holds.
    let proj = v["projections"].as_array().unwrap();
    assert!(!proj.is_empty());
    for p in proj {
        assert_eq!(p["projected"], true);
        assert!(p["name"].as_str().unwrap().starts_with("PROJECTION"));
        // The manifests' PL clock (bitstreams/manifest*.toml: 166,666,666 Hz).
        assert_eq!(p["clock_hz"], 166_666_666.0);
        let pl = 5.0 * 166_666_666.0 / p["cycles_per_frame"].as_f64().unwrap();
        assert!((p["limits"]["pl"]["fps"].as_f64().unwrap() - pl).abs() < 1e-6 * pl);
        // The projection is the least limit counted; the host's is not counted here.
        assert_projection_is_the_minimum(p);
        assert!(p["limits"]["host"]["fps"].is_null(), "{p}");
        assert_eq!(p["limits"]["host"]["reason"], "not counted");
        assert_eq!(p["board"], "pynq-z2");
    }
    for f in [
        "README.md",
        "throughput.svg",
        "pr_threshold.svg",
        "repeatability.svg",
        "subpixel_hist.svg",
        "corners_sim.jpg",
        "corners_opencv-style.jpg",
    ] {
        assert!(report.join(f).is_file(), "report/{f}");
    }
    assert!(report.join("images.csv").is_file());
    let md = std::fs::read_to_string(report.join("README.md")).unwrap();
    assert!(md.contains("PROJECTION (not measured)") && md.contains("harrier bench --quick"));

    // The vo section (issue 20): --quick renders 6 frames of the held-out corridor, textured
    // with the inputs; every detector through both front ends and every pair solved (how
    // well: `the_vo_section_recovers_the_corridor_motion`; these crops are too smooth).
    let vo = &v["vo"];
    assert_eq!(
        (vo["frames"].as_u64(), vo["width"].as_u64()),
        (Some(6), Some(256))
    );
    assert_eq!(vo["textures"].as_array().unwrap().len(), 2);
    assert_eq!(vo["front_end"]["backward_px"], 0.25);
    let rows = vo["rows"].as_array().unwrap();
    let with_opencv = !v["notes"].to_string().contains("no opencv rows");
    assert_eq!(rows.len(), if with_opencv { 24 } else { 20 }, "{vo}");
    for r in rows {
        assert_eq!(
            (r["frame_pairs"].as_u64(), r["solved"].as_u64()),
            (Some(5), Some(5)),
            "{r}"
        );
        assert!(
            ["klt", "redetect"].contains(&r["front_end"].as_str().unwrap()),
            "{r}"
        );
        assert!(r["mean_corners"].as_f64().unwrap() > 20.0, "{r}");
        // 5 pairs: too few for the medians' intervals and the paired ratios (20 and up).
        for f in [
            "direction_deg_ci95",
            "rotation_deg_ci95",
            "direction_ratio",
            "direction_ratio_ci95",
        ] {
            assert!(r[f].is_null(), "{f}: {r}");
        }
    }
    let references = vo["ratio_reference"].as_object().unwrap();
    if with_opencv {
        assert!(references["klt"]
            .as_str()
            .unwrap()
            .contains("goodFeaturesToTrack"));
        assert!(references["redetect"]
            .as_str()
            .unwrap()
            .contains("cornerSubPix"));
    } else {
        assert!(references.is_empty());
    }
    for d in [
        "sim",
        "sim cells 8x6/4",
        "sim cells 8x6/8",
        "sim forstner",
        "sim cells 8x6/4 forstner",
        "sim cells 16x9/6",
        "sim cells 16x9/6 forstner",
        "opencv-style",
    ] {
        assert!(rows.iter().any(|r| r["detector"] == d), "{d}");
    }
    assert!(md.contains("## A VO front end on it"));
}

/// The vo section on a textured corridor (gravel and brick, 8 frames of 320x180): the
/// model's corners give the motion through both front ends (sanity bounds, several times the
/// measured medians; smooth textures give tens of degrees).
#[test]
fn the_vo_section_recovers_the_corridor_motion() {
    let out = harrier(&[
        "bench",
        "--quick",
        "--no-opencv",
        "--backends",
        "sim",
        "--vo-frames",
        "8",
        "--vo-size",
        "320x180",
        "--json",
        "-",
        "--input",
        &image("skimage_gravel.png"),
        &image("skimage_brick.png"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = v["vo"]["rows"].as_array().unwrap();
    for d in ["sim", "sim cells 8x6/4"] {
        for r in rows.iter().filter(|r| r["detector"] == d) {
            assert_eq!(r["solved"], 7, "{r}");
            assert!(r["direction_deg_median"].as_f64().unwrap() < 15.0, "{r}");
            assert!(r["rotation_deg_median"].as_f64().unwrap() < 0.3, "{r}");
        }
    }
}

#[test]
fn bad_input_is_one_line_and_exit_1() {
    for args in [
        &["bench", "--quick", "--backends", "sim,bogus"][..],
        &["bench", "--quick", "--backends", ""],
        &["bench", "--input", "/nonexistent/x.png"],
        &["bench", "--quick", "--threads", "0"],
        &["bench", "--quick", "--threads", "257"],
        &["bench", "--quick", "--opencv-quality", "2"],
        &["bench", "--quick", "--vo-frames", "1"],
        &["bench", "--quick", "--vo-size", "10x10"],
        &["bench", "--quick", "--vo-frames", "5000"],
    ] {
        let out = harrier(args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
    }
}

/// A flat frame has no corners: its quality figures are null, not a perfect score.
#[test]
fn nothing_counted_is_null() {
    let dir = tempfile::tempdir().unwrap();
    let flat = dir.path().join("flat.png");
    image::GrayImage::from_pixel(256, 192, image::Luma([128]))
        .save(&flat)
        .unwrap();
    let out = harrier(&[
        "bench",
        "--quick",
        "--no-opencv",
        "--backends",
        "sim,opencv-style",
        "--json",
        "-",
        "--input",
        flat.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    for r in v["backends"].as_array().unwrap() {
        for f in [
            "precision",
            "recall",
            "precision_same_pixel",
            "recall_same_pixel",
            "subpixel_rms",
        ] {
            assert!(r[f].is_null(), "{}.{f}: {}", r["name"], r[f]);
        }
        assert_eq!(r["corners"], 0);
        assert!(r["repeatability"]["mean"].is_null(), "{r}");
        assert!(r["repeatability"]["rotate_10"].is_null(), "{r}");
    }
    // A corridor papered with a flat frame: no corners, no pose, null medians.
    for r in v["vo"]["rows"].as_array().unwrap() {
        assert_eq!(
            (r["solved"].as_u64(), r["mean_corners"].as_f64()),
            (Some(0), Some(0.0)),
            "{r}"
        );
        assert!(
            r["rotation_deg_median"].is_null() && r["direction_deg_median"].is_null(),
            "{r}"
        );
    }
}

/// `--input a.png b.png` (a shell glob) takes both, and `--input` stays repeatable.
#[test]
fn input_takes_several_values_and_repeats() {
    let (a, b, c) = (
        image("skimage_camera.png"),
        image("sporco_sail.png"),
        image("skimage_coins.png"),
    );
    for args in [
        &["--input", &a, &b][..],
        &["--input", &a, &b, "--input", &c],
        &["--input", &a, "--input", &b],
    ] {
        let mut cmd = vec!["bench", "--quick", "--backends", "cpu", "--json", "-"];
        cmd.extend_from_slice(args);
        let out = harrier(&cmd);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        // --quick keeps the first two frames: the second comes from the second path.
        assert_eq!(v["backends"][0]["frames"], 2, "{args:?}");
    }
}

/// `harrier --help` says what bench is: the harness first, the runtime's cost as a mode.
#[test]
fn help_describes_both_bench_modes() {
    let out = harrier(&["--help"]);
    let text = String::from_utf8(out.stdout).unwrap();
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("bench"))
        .unwrap();
    assert!(
        line.contains("Benchmark backends") && line.contains("OpenCV"),
        "{line}"
    );
}

/// The harness and the runtime-cost mode refuse each other's flags (a usage error).
#[test]
fn the_two_modes_refuse_each_others_flags() {
    let img = image("skimage_camera.png");
    for args in [
        &["bench", "--backend", "sim", "--input", &img][..],
        &["bench", "--runtime-cost", "--quick"],
        &["bench", "--cores", "2", "--json", "x.json"],
        &["bench", "--frames", "10", "--backends", "sim"],
    ] {
        let out = harrier(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("cannot be used with"), "{args:?}: {err}");
    }
}

#[test]
fn the_runtime_cost_mode_stays() {
    let out = harrier(&[
        "bench",
        "--runtime-cost",
        "--frames",
        "300",
        "--size",
        "64x48",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.starts_with("300 frames of 64x48 from 1 camera(s) on null x5"),
        "{text}"
    );
}

/// The rtl row: the Verilated core's own cycle count (no stalls: W·H + W + PIPE_LATENCY, SPEC §6) and
/// the model's corners, bit for bit, so the same quality figures.
#[cfg(feature = "rtl")]
#[test]
fn rtl_reports_its_simulated_cycles() {
    let out = harrier(&[
        "bench",
        "--quick",
        "--input",
        &image("skimage_camera.png"),
        "--backends",
        "sim,rtl",
        "--threads",
        "1",
        "--json",
        "-",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = v["backends"].as_array().unwrap();
    let (sim, rtl) = (&rows[0], &rows[1]);
    assert_eq!(rtl["name"], "rtl");
    let ideal = 256 * 192 + harrier_sim::spec::tail_cycles(256);
    assert_eq!(rtl["cycles_per_frame"], ideal as f64);
    for f in [
        "precision",
        "recall",
        "subpixel_rms",
        "repeatability",
        "shift_error_px",
    ] {
        assert_eq!(sim[f], rtl[f], "{f}");
    }
    let p = v["projections"].as_array().unwrap();
    assert!(p
        .iter()
        .any(|p| p["from"] == "rtl" && p["projected"] == true));
}

/// `fps` is the minimum of the non-null limits, and `bound_by` names it.
fn assert_projection_is_the_minimum(p: &Value) {
    let mut least = (String::new(), f64::INFINITY);
    for k in ["pl", "ddr", "host"] {
        let l = &p["limits"][k];
        assert!(l["arithmetic"].is_string(), "{k}: {l}");
        if let Some(f) = l["fps"].as_f64() {
            if f < least.1 {
                least = (k.to_string(), f);
            }
        } else {
            assert!(l["reason"].is_string(), "{k}: {l}");
        }
    }
    assert_eq!(p["fps"].as_f64().unwrap(), least.1, "{p}");
    assert_eq!(p["bound_by"], least.0.as_str(), "{p}");
    assert!(p["corners_per_frame"].as_f64().unwrap() >= 0.0);
}

/// With the host's counts (docs/bench/host-arm.json's schema) the host limit is their
/// arithmetic, on the board asked for; the projection is still the minimum.
#[test]
fn the_projection_is_the_least_of_pl_ddr_and_host() {
    let dir = tempfile::tempdir().unwrap();
    let counts = dir.path().join("host-arm.json");
    std::fs::write(
        &counts,
        r#"{"frame":"1241x376","user_instructions_per_frame":90000000,"outside_model_instructions_per_frame":2000000,"lines_cleaned_per_frame":14582,"lines_invalidated_per_frame":18,"user_copy_bytes_per_frame":466616,"command":"test"}"#,
    )
    .unwrap();
    let run = |board: &str| {
        let out = harrier(&[
            "bench",
            "--quick",
            "--no-opencv",
            "--backends",
            "sim",
            "--json",
            "-",
            "--input",
            &image("skimage_camera.png"),
            "--projection-board",
            board,
            "--host-counts",
            counts.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        v["projections"][0].clone()
    };
    let p = run("zedboard");
    assert_eq!(p["board"], "zedboard");
    // 2 A9 x 666,666,667 Hz / (2,000,000 + 14,600 lines x 50 cycles) = 488.4 frames/s;
    // syscalls not counted in this file: left out, and said so.
    let host = 2.0 * 666_666_667.0 / (2_000_000.0 + 14_600.0 * 50.0);
    assert!(
        (p["limits"]["host"]["fps"].as_f64().unwrap() - host).abs() < 1e-6 * host,
        "{p}"
    );
    assert!(p["limits"]["host"]["reason"]
        .as_str()
        .unwrap()
        .contains("syscalls not counted"));
    assert_eq!(p["bound_by"], "host");
    assert_projection_is_the_minimum(&p);
    // The DDR limit: the zedboard's 32-bit DDR3-1066 peak over the bytes a 256x192 frame
    // moves: MM2S's pixels, S2MM's records, and the host's share on the counted path
    // (copied in: the pixels read and written; the records read once where S2MM wrote them).
    let corners = p["corners_per_frame"].as_f64().unwrap();
    let (pixels, records) = (256.0 * 192.0, 16.0 * (corners + 1.0));
    let bytes = pixels + records + 2.0 * pixels + records;
    let ddr = 4.0 * 1_066_666_666.0 / bytes;
    assert!(
        (p["limits"]["ddr"]["fps"].as_f64().unwrap() - ddr).abs() < 1e-6 * ddr,
        "{p}"
    );
    // An unknown board is refused.
    let out = harrier(&[
        "bench",
        "--quick",
        "--projection-board",
        "zynq",
        "--backends",
        "sim",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown --projection-board"));
}
