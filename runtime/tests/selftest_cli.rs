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
