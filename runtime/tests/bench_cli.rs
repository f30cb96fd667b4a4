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
    for f in ["cpu", "threads", "arch"] {
        assert!(
            v["machine"][f].is_string() || v["machine"][f].is_u64(),
            "machine.{f}"
        );
    }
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
        for f in ["fps", "mpix_s", "latency_ms_p50", "latency_ms_p99"] {
            assert!(r[f].as_f64().unwrap() > 0.0, "{name}.{f}");
        }
        assert!(r["latency_ms_p50"].as_f64() <= r["latency_ms_p99"].as_f64());
        for f in ["precision", "recall"] {
            let x = r[f].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&x), "{name}.{f} = {x}");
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
    // The projections are apart from the measured rows, labelled, and their arithmetic holds.
    let proj = v["projections"].as_array().unwrap();
    assert!(!proj.is_empty());
    for p in proj {
        assert_eq!(p["projected"], true);
        assert!(p["name"].as_str().unwrap().starts_with("PROJECTION"));
        let fps = 5.0 * 166e6 / p["cycles_per_frame"].as_f64().unwrap();
        assert!((p["fps"].as_f64().unwrap() - fps).abs() < 1e-6 * fps);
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
    let md = std::fs::read_to_string(report.join("README.md")).unwrap();
    assert!(md.contains("PROJECTION (not measured)") && md.contains("harrier bench --quick"));
}

#[test]
fn bad_input_is_one_line_and_exit_1() {
    for args in [
        &["bench", "--quick", "--backends", "sim,bogus"][..],
        &["bench", "--quick", "--backends", ""],
        &["bench", "--input", "/nonexistent/x.png"],
        &["bench", "--quick", "--threads", "0"],
        &["bench", "--quick", "--opencv-quality", "2"],
    ] {
        let out = harrier(args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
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
