//! `harrier selftest`: the built-in frame through the device model's five cores; off a
//! Zynq a clear error and a non-zero exit.

use std::process::Command;

#[test]
fn selftest_on_the_device_model_prints_one_line_per_core_and_exits_0() {
    let out = Command::new(env!("CARGO_BIN_EXE_harrier"))
        .args(["selftest", "--device-model"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 6, "{text}");
    for (i, l) in lines[..5].iter().enumerate() {
        assert!(
            l.starts_with(&format!("core{i}")) && l.contains(" ok "),
            "{l}"
        );
    }
    assert_eq!(lines[5], "5/5 cores bit-exact with harrier-sim");
}

#[test]
fn selftest_off_a_zynq_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../bitstreams/manifest.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_harrier"))
        .args(["selftest", "--manifest", manifest, "--sysfs"])
        .arg(dir.path())
        .arg("--dev")
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("FPGA manager"), "{err}");
}

/// Without a board (no manifest, or no FPGA manager): one line that says the cause once and
/// names `--device-model`.
#[test]
fn selftest_without_a_board_points_to_the_device_model() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("manifest.toml");
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../bitstreams/manifest.toml");
    for args in [
        vec!["selftest".to_string()],
        vec![
            "selftest".into(),
            "--manifest".into(),
            manifest.into(),
            "--sysfs".into(),
            dir.path().display().to_string(),
        ],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_harrier"))
            .args(&args)
            .env("HARRIER_MANIFEST", &missing)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains("--device-model"), "{args:?}: {err}");
        assert!(err.matches("No such file").count() <= 1, "{err}");
    }
}

#[test]
fn probe_reads_the_pl_from_the_roots_it_is_given() {
    let dir = tempfile::tempdir().unwrap();
    let (sys, fpga, debug) = (
        dir.path().join("sys"),
        dir.path().join("fpga"),
        dir.path().join("debug"),
    );
    let mgr = fpga.join("class/fpga_manager/fpga0");
    let clk = debug.join("clk/fclk0");
    for d in [&sys, &mgr, &clk] {
        std::fs::create_dir_all(d).unwrap();
    }
    std::fs::write(mgr.join("state"), "operating\n").unwrap();
    std::fs::write(clk.join("clk_rate"), "166666665\n").unwrap();
    std::fs::write(clk.join("clk_enable_count"), "1\n").unwrap();
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../bitstreams/manifest.toml");
    let run = || {
        Command::new(env!("CARGO_BIN_EXE_harrier"))
            .args(["probe", "--manifest", manifest, "--sysfs"])
            .arg(&sys)
            .arg("--dev")
            .arg(&sys)
            .arg("--fpga-sysfs")
            .arg(&fpga)
            .arg("--debugfs")
            .arg(&debug)
            .output()
            .unwrap()
    };
    let out = run();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("PL clock: 166666665 Hz (enable count 1)"),
        "{text}"
    );
    assert_eq!(
        out.status.code(),
        Some(1),
        "the UIO devices are missing: {text}"
    );
    // FCLK0 at a boot image's 100 MHz: a problem named with its fix.
    std::fs::write(clk.join("clk_rate"), "100000000\n").unwrap();
    let text = String::from_utf8_lossy(&run().stdout).into_owned();
    assert!(
        text.contains("problem: the PL is not ready: fclk0 runs at 100000000 Hz"),
        "{text}"
    );
}
