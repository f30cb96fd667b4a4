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
    // With a manifest named, the model is that build: the Z-7020 grid build's four cores.
    let manifest = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../bitstreams/manifest-z7020-grid.toml"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_harrier"))
        .args(["selftest", "--device-model", "--manifest", manifest])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert_eq!(
        text.lines().last(),
        Some("4/4 cores bit-exact with harrier-sim"),
        "{text}"
    );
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

/// A board as sysfs shows it with the manifest's devices (plain files for /dev), FCLK0 at
/// the manifest's rate, the kernel config of harrier.cfg and the boot arguments.
fn fake_board(root: &std::path::Path, fpga_state: &str) {
    let manifest = harrier_driver::Manifest::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../bitstreams/manifest.toml"
    ))
    .unwrap();
    let w = |rel: &str, text: &str| {
        let p = root.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    };
    let dev = |name: &str, len: u64| {
        std::fs::create_dir_all(root.join("dev")).unwrap();
        let f = std::fs::File::create(root.join("dev").join(name)).unwrap();
        f.set_len(len).unwrap();
    };
    for (i, c) in manifest.cores.iter().enumerate() {
        for (n, name, base, size) in [
            (2 * i, &c.core_uio, c.core_base, 0x1000u64),
            (2 * i + 1, &c.dma_uio, c.dma_base, 0x1_0000),
        ] {
            let d = format!("sys/class/uio/uio{n}");
            w(&format!("{d}/name"), &format!("{name}\n"));
            w(&format!("{d}/maps/map0/addr"), &format!("{base:#x}\n"));
            w(&format!("{d}/maps/map0/size"), &format!("{size:#x}\n"));
            w(&format!("{d}/maps/map0/offset"), "0x0\n");
            dev(&format!("uio{n}"), size);
        }
        for (j, (name, size)) in [
            (&c.input_buffer, c.input_bytes),
            (&c.output_buffer, c.output_bytes),
        ]
        .into_iter()
        .enumerate()
        {
            let d = format!("sys/class/u-dma-buf/{name}");
            w(
                &format!("{d}/phys_addr"),
                &format!("{:#x}\n", 0x1000_0000 + (2 * i + j) * 0x50_0000),
            );
            w(&format!("{d}/size"), &format!("{size}\n"));
            w(&format!("{d}/dma_coherent"), "0\n");
            dev(name, 4096);
        }
    }
    w(
        "sys/class/fpga_manager/fpga0/state",
        &format!("{fpga_state}\n"),
    );
    w(
        "sys/class/fclkcfg/fclk0/rate",
        &format!("{}\n", manifest.pl_clock_hz),
    );
    w("sys/class/fclkcfg/fclk0/enable", "1\n");
    w(
        "proc/cmdline",
        "console=ttyPS0,115200 uio_pdrv_genirq.of_id=generic-uio cma=64M\n",
    );
    w("proc/meminfo", "MemTotal: 505264 kB\nCmaTotal: 65536 kB\n");
    w("config", harrier_driver::first_board::HARRIER_CFG);
}

fn board_check(root: &std::path::Path, report: &std::path::Path) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_harrier"));
    c.args(["selftest", "--board"]);
    board_args(&mut c, root)
        .arg("--report")
        .arg(report)
        .output()
        .unwrap()
}

/// Steps 1 to 3 on the fake tree, 4 and 5 on the device model.
fn board_args<'a>(c: &'a mut Command, root: &std::path::Path) -> &'a mut Command {
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../bitstreams/manifest.toml");
    c.args(["--device-model", "--manifest", manifest])
        .arg("--sysfs")
        .arg(root.join("sys"))
        .arg("--dev")
        .arg(root.join("dev"))
        .arg("--debugfs")
        .arg(root.join("debug"))
        .arg("--proc")
        .arg(root.join("proc"))
        .arg("--kernel-config")
        .arg(root.join("config"))
        .arg("--configfs")
        .arg(root.join("configfs"))
}

#[test]
fn selftest_board_passes_on_a_good_board_and_saves_its_report() {
    let dir = tempfile::tempdir().unwrap();
    fake_board(dir.path(), "operating");
    let report = dir.path().join("out/first.json");
    std::fs::create_dir_all(report.parent().unwrap()).unwrap();
    let out = board_check(dir.path(), &report);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("all steps passed"), "{text}");
    for n in 1..=5 {
        assert!(text.contains(&format!("step {n} ")), "{text}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(v["schema"], "harrier-first-board/1");
    assert_eq!(v["platform"], "device-model");
    assert_eq!(v["passed"], true);
    assert_eq!(v["failed_steps"], serde_json::json!([]));
    assert!(v["harrier"].as_str().unwrap().starts_with("harrier "));
    assert!(v["generated"].as_str().unwrap().ends_with('Z'));
    assert!(!v["uname"]["release"].as_str().unwrap().is_empty());
    assert_eq!(v["kernel_config"]["hits"]["CONFIG_OF_OVERLAY"], "y");
    assert!(v["manifest"]["text"]
        .as_str()
        .unwrap()
        .contains("pl_clock_hz"));
    assert_eq!(v["manifest"]["pl_clock_hz"], 166_666_666);
    let steps = v["steps"].as_array().unwrap();
    let names: Vec<&str> = steps.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["kernel-config", "clock", "devices", "dma-reset", "frame"]
    );
    for s in steps {
        assert_eq!(s["status"], "pass", "{s}");
        for i in s["items"].as_array().unwrap() {
            for f in ["check", "status", "found", "fix"] {
                assert!(i.get(f).is_some(), "{f} in {i}");
            }
        }
    }
    assert!(steps[1]["items"].to_string().contains("read from fclkcfg"));
    let txt = std::fs::read_to_string(dir.path().join("out/first.txt")).unwrap();
    assert!(txt.contains("all steps passed"), "{txt}");
}

#[test]
fn selftest_board_exits_1_and_skips_what_needs_a_failed_step() {
    let dir = tempfile::tempdir().unwrap();
    fake_board(dir.path(), "unknown");
    let report = dir.path().join("r.json");
    let out = board_check(dir.path(), &report);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("step 2 failed"), "{err}");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("skipped: needs step 2"), "{text}");
    assert!(
        text.contains("fix: load the bitstream: `harrier load"),
        "{text}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(v["passed"], false);
    assert_eq!(v["failed_steps"], serde_json::json!([2]));
    assert_eq!(v["steps"][3]["status"], "skipped");
    assert_eq!(v["steps"][3]["skipped"], "skipped: needs step 2");
    assert_eq!(v["steps"][4]["skipped"], "skipped: needs step 4");
    assert!(dir.path().join("r.txt").is_file());
}

#[test]
fn selftest_report_needs_board() {
    let out = Command::new(env!("CARGO_BIN_EXE_harrier"))
        .args(["selftest", "--device-model", "--report", "x.json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn first_board_sh_saves_the_report_and_the_kernel_log_and_passes_the_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    fake_board(dir.path(), "operating");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/first-board.sh");
    let run = || {
        let mut c = Command::new("sh");
        c.arg(script)
            .env("HARRIER", env!("CARGO_BIN_EXE_harrier"))
            .current_dir(dir.path());
        board_args(&mut c, dir.path()).output().unwrap()
    };
    let out = run();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("harrier-first-board-"))
        .collect();
    for ext in [".json", ".txt", ".dmesg.txt"] {
        assert_eq!(
            names.iter().filter(|n| n.ends_with(ext)).count(),
            if ext == ".txt" { 2 } else { 1 },
            "{ext}: {names:?}"
        );
    }
    assert!(text.contains("attach harrier-first-board-"), "{text}");
    std::fs::write(
        dir.path().join("sys/class/fpga_manager/fpga0/state"),
        "unknown\n",
    )
    .unwrap();
    assert_eq!(run().status.code(), Some(1));
}
