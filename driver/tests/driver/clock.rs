//! Where the PL clock is read (fclkcfg, linux-xlnx's xlnx,fclk, debugfs), what each
//! refusal says, and the same as an unprivileged user; the probe's check for another
//! kernel driver bound at a manifest's DMA base.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use harrier_driver::os::pl::{self, ClockSource, PlPaths};
use harrier_driver::probe::probe;
use harrier_driver::Manifest;

use crate::helpers::*;

fn write(path: &Path, s: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, s).unwrap();
}

/// fclkcfg's device for FCLK0 (`/sys/class/fclkcfg/fclk0`).
fn add_fclkcfg(sys: &Path, rate: u64, enable: u32) -> PathBuf {
    let d = sys.join("class/fclkcfg/fclk0");
    write(&d.join("rate"), &format!("{rate}\n"));
    write(&d.join("enable"), &format!("{enable}\n"));
    d
}

/// linux-xlnx's xlnx,fclk device for the overlay's node.
fn add_xlnx_fclk(sys: &Path, rate: u64) -> PathBuf {
    let d = sys.join("bus/platform/drivers/xlnx_fclk/amba:harrier-fclk0");
    write(&d.join("set_rate"), &format!("{rate}\n"));
    d
}

fn operating(fs: &FakeSys) {
    fs.add_fpga_manager("operating");
}

#[test]
fn the_clock_is_read_from_fclkcfg_then_xlnx_fclk_then_debugfs() {
    let fs = FakeSys::new();
    operating(&fs);
    let paths = PlPaths::under(&fs.sys());
    fs.set_clock(166_666_665, 1);
    let fclkcfg = add_fclkcfg(&fs.sys(), 166_666_667, 1);
    let xlnx = add_xlnx_fclk(&fs.sys(), 166_666_666);
    let s = pl::check(&paths, 166_666_666).unwrap();
    assert_eq!((s.source, s.clock_hz), (ClockSource::Fclkcfg, 166_666_667));
    std::fs::remove_dir_all(&fclkcfg).unwrap();
    let s = pl::check(&paths, 166_666_666).unwrap();
    assert_eq!((s.source, s.clock_hz), (ClockSource::XlnxFclk, 166_666_666));
    std::fs::remove_dir_all(&xlnx).unwrap();
    let s = pl::check(&paths, 166_666_666).unwrap();
    assert_eq!((s.source, s.clock_hz), (ClockSource::Debugfs, 166_666_665));
    // fclkcfg says the clock is off.
    add_fclkcfg(&fs.sys(), 166_666_667, 0);
    let e = pl::check(&paths, 166_666_666).unwrap_err().to_string();
    assert!(e.contains("fclkcfg enable 0"), "{e}");
    // Nothing at all: what to install.
    std::fs::remove_dir_all(fs.sys().join("class/fclkcfg")).unwrap();
    std::fs::remove_dir_all(fs.sys().join("kernel/debug")).unwrap();
    let e = pl::check(&paths, 166_666_666).unwrap_err().to_string();
    assert!(e.contains("install fclkcfg"), "{e}");
    assert!(e.contains("CONFIG_XILINX_FCLK"), "{e}");
}

#[test]
fn a_rate_the_kernel_rounded_down_is_explained() {
    // PYNQ-Z2's 1 GHz IO PLL asked for 166,666,666 Hz: /7.
    let fs = FakeSys::new();
    operating(&fs);
    add_fclkcfg(&fs.sys(), 142_857_143, 1);
    let e = pl::check(&PlPaths::under(&fs.sys()), 166_666_666)
        .unwrap_err()
        .to_string();
    assert!(e.contains("1000000000 Hz / 7"), "{e}");
    assert!(e.contains("at least 166666667 Hz"), "{e}");
}

/// This process's effective user ID (/proc/self/status: real, effective, saved, fs).
fn euid() -> u32 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let uids = status.lines().find_map(|l| l.strip_prefix("Uid:")).unwrap();
    uids.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// The trees the unprivileged half of the next test reads, `:`-separated.
const TREES: &str = "HARRIER_TEST_CLOCK_TREES";

/// Opens `dir` and its ancestors below the temporary folder to everyone (tempdir makes
/// them 0700).
fn open_to_all(fs: &FakeSys) {
    for e in walk(fs.dir.path()) {
        let mode = if e.is_dir() { 0o755 } else { 0o644 };
        std::fs::set_permissions(&e, std::fs::Permissions::from_mode(mode)).unwrap();
    }
}

fn walk(p: &Path) -> Vec<PathBuf> {
    let mut v = vec![p.to_path_buf()];
    if p.is_dir() {
        for e in std::fs::read_dir(p).unwrap() {
            v.extend(walk(&e.unwrap().path()));
        }
    }
    v
}

#[test]
// qemu-user cannot exec the test binary again (no binfmt_misc here): the armv7 run leaves
// it to the QEMU guest, which runs the same check as a user on the real kernel.
#[cfg_attr(target_arch = "arm", ignore = "re-executes itself as another user")]
fn an_unprivileged_user_is_told_permission_denied_and_reads_fclkcfg() {
    if let Ok(trees) = std::env::var(TREES) {
        // The child, as nobody: debugfs only (root's), then fclkcfg too.
        assert_ne!(euid(), 0, "the child runs as nobody");
        let (debugfs_only, with_fclkcfg) = trees.split_once(':').unwrap();
        let e = pl::check(&PlPaths::under(Path::new(debugfs_only)), 166_666_666)
            .unwrap_err()
            .to_string();
        assert!(e.contains("permission denied"), "{e}");
        assert!(!e.contains("missing"), "{e}");
        assert!(e.contains("install fclkcfg"), "{e}");
        let s = pl::check(&PlPaths::under(Path::new(with_fclkcfg)), 166_666_666).unwrap();
        assert_eq!(s.source, ClockSource::Fclkcfg);
        return;
    }
    let trees: Vec<FakeSys> = (0..2).map(|_| FakeSys::new()).collect();
    for (i, fs) in trees.iter().enumerate() {
        operating(fs);
        fs.set_clock(166_666_665, 1);
        if i == 1 {
            add_fclkcfg(&fs.sys(), 166_666_665, 1);
        }
        open_to_all(fs);
        // debugfs is mode 0700, root's.
        std::fs::set_permissions(
            fs.sys().join("kernel/debug"),
            std::fs::Permissions::from_mode(0o700),
        )
        .unwrap();
    }
    let arg = format!("{}:{}", trees[0].sys().display(), trees[1].sys().display());
    if euid() != 0 {
        // Not root: this process is the unprivileged user.
        std::env::set_var(TREES, &arg);
        an_unprivileged_user_is_told_permission_denied_and_reads_fclkcfg();
        return;
    }
    use std::os::unix::process::CommandExt;
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "clock::an_unprivileged_user_is_told_permission_denied_and_reads_fclkcfg",
            "--include-ignored",
        ])
        .env(TREES, &arg)
        .uid(65534)
        .gid(65534)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("1 passed"),
        "as nobody: {text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn probe_names_another_driver_bound_at_a_dma_base() {
    let m = Manifest::model(2);
    let fs = FakeSys::new();
    fs.add_manifest(&m);
    fs.set_clock(m.pl_clock_hz, 1);
    let devices = fs.sys().join("bus/platform/devices");
    let drivers = fs.sys().join("bus/platform/drivers");
    let bind = |dev: &str, driver: &str| {
        std::fs::create_dir_all(drivers.join(driver)).unwrap();
        std::fs::create_dir_all(devices.join(dev)).unwrap();
        let link = devices.join(dev).join("driver");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(drivers.join(driver), link).unwrap();
    };
    // The UIO driver at every base is what the overlay makes: no problem.
    for c in &m.cores {
        bind(
            &format!("{:x}.{}", c.dma_base, c.dma_uio),
            "uio_pdrv_genirq",
        );
        bind(
            &format!("{:x}.{}", c.core_base, c.core_uio),
            "uio_pdrv_genirq",
        );
    }
    let r = probe(&fs.sys(), &fs.dev(), Some(&m));
    assert!(r.is_complete(), "{r}");
    // PetaLinux's node for core1's DMA, bound by xilinx_dma.
    let dma1 = m.cores[1].dma_base;
    bind(&format!("{dma1:x}.dma"), "xilinx-vdma");
    let r = probe(&fs.sys(), &fs.dev(), Some(&m));
    assert_eq!(r.exit_code(), 3, "{r}");
    let text = r.to_string();
    assert!(
        text.contains(&format!(
            "core1: DMA at {dma1:#x}: {dma1:x}.dma is bound to the kernel driver xilinx-vdma"
        )),
        "{text}"
    );
    assert!(text.contains("docs/bringup.md"), "{text}");
    assert_eq!(r.problems.len(), 1, "{text}");
}
