//! `harrier selftest --board`: the first-board checklist, in order, each step saying what
//! it found and, on failure, what to do (the file or option to change):
//!
//! 1. the kernel's configuration (`/proc/config.gz`, `/boot/config-$(uname -r)` or a given
//!    `.config`) against `bitstreams/linux/harrier.cfg`, the boot arguments, CMA for the
//!    manifest's buffers, and no other kernel driver (PetaLinux's `xilinx-vdma`) at the
//!    manifest's register bases;
//! 2. the PL: the FPGA manager's state, FCLK0's rate, where it was read (fclkcfg,
//!    `xlnx,fclk`, debugfs) and whether it is enabled, against the manifest's
//!    `pl_clock_hz` with the kernel's divider rounding ([`crate::fclk`]);
//! 3. the overlay's devices: each core's and each DMA's UIO device, the u-dma-buf buffers
//!    and their sizes, and this user's access to them;
//! 4. each AXI DMA's soft reset, through each channel's DMACR, completes and leaves the
//!    engine halted (needs 2 and 3: a register access with the PL down hangs the CPU);
//! 5. the built-in frame through every core, byte for byte against harrier-sim
//!    ([`crate::selftest`]; needs 4).
//!
//! A step whose prerequisite did not pass is `skipped: needs step N`, and touches nothing.
//! The [`Report`] serialises to JSON with a stable schema ([`SCHEMA`]) and prints as text.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Serialize;

use crate::axi_dma::{bits, AxiDma, Channel};
use crate::board::Board;
use crate::core::CoreOptions;
use crate::error::DriverError;
use crate::fclk;
use crate::hal::Platform;
use crate::manifest::Manifest;
use crate::os::pl::{self, PlPaths};
use crate::os::procfs;
use crate::os::sysfs::read_attr;
use crate::probe::{self, foreign_driver_at};
use crate::selftest;

/// The report's schema name: fields are added under it, never renamed or removed.
pub const SCHEMA: &str = "harrier-first-board/1";

/// The kernel config fragment every board's kernel needs (the options checked in step 1).
pub const HARRIER_CFG: &str = include_str!("../../../bitstreams/linux/harrier.cfg");
/// What linux-xlnx adds (run-time overlays through configfs, `xlnx,fclk`).
pub const HARRIER_XLNX_CFG: &str = include_str!("../../../bitstreams/linux/harrier-xlnx.cfg");

/// Step 4's title.
const T4: &str =
    "each AXI DMA's soft reset, through MM2S_DMACR and S2MM_DMACR, completes and halts it";
/// Step 5's title.
const T5: &str = "the built-in 160x120 frame through every core, byte for byte against harrier-sim";

mod kernel;
mod steps;

pub use kernel::{parse_config, required_options};
use kernel::{step_kernel, CFG_FIX};
use steps::*;

/// An item's or a step's result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Checked and right.
    Pass,
    /// Checked and wrong: the item's `fix` says what to do.
    Fail,
    /// A step not run: a step it needs did not pass.
    Skipped,
    /// Could not be checked here (no kernel config to read); not a failure.
    Unknown,
    /// Worth knowing, not a failure.
    Note,
    /// A step with nothing failed but something it could not check.
    Incomplete,
}

impl Status {
    fn word(self) -> &'static str {
        match self {
            Status::Pass => "ok",
            Status::Fail => "FAIL",
            Status::Skipped => "skipped",
            Status::Unknown => "unknown",
            Status::Note => "note",
            Status::Incomplete => "incomplete",
        }
    }
}

/// One thing a step looked at.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Item {
    /// What was checked (`CONFIG_UIO_PDRV_GENIRQ`, `core0 devices`, `FCLK0 rate`).
    pub check: String,
    /// Its result.
    pub status: Status,
    /// What was found.
    pub found: String,
    /// What to do, when it failed (or a note's advice).
    pub fix: Option<String>,
}

impl Item {
    fn pass(check: impl Into<String>, found: impl Into<String>) -> Item {
        Item {
            check: check.into(),
            status: Status::Pass,
            found: found.into(),
            fix: None,
        }
    }
    fn fail(check: impl Into<String>, found: impl Into<String>, fix: impl Into<String>) -> Item {
        Item {
            check: check.into(),
            status: Status::Fail,
            found: found.into(),
            fix: Some(fix.into()),
        }
    }
    fn with(mut self, status: Status, fix: impl Into<String>) -> Item {
        self.status = status;
        self.fix = Some(fix.into());
        self
    }
}

/// One step of the checklist.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Step {
    /// 1 to 5.
    pub step: u32,
    /// A stable short name (`kernel-config`, `clock`, `devices`, `dma-reset`, `frame`).
    pub name: &'static str,
    /// What the step checks.
    pub title: &'static str,
    /// The steps it needs.
    pub needs: Vec<u32>,
    /// Fail if any item failed; skipped if a needed step did not pass.
    pub status: Status,
    /// `skipped: needs step N`, when skipped.
    pub skipped: Option<String>,
    /// What it looked at.
    pub items: Vec<Item>,
}

impl Step {
    fn new(step: u32, name: &'static str, title: &'static str, needs: &[u32]) -> Step {
        Step {
            step,
            name,
            title,
            needs: needs.to_vec(),
            status: Status::Pass,
            skipped: None,
            items: Vec::new(),
        }
    }

    fn finish(mut self) -> Step {
        self.status = if self.items.iter().any(|i| i.status == Status::Fail) {
            Status::Fail
        } else if self.items.iter().any(|i| i.status == Status::Unknown) {
            Status::Incomplete
        } else {
            Status::Pass
        };
        self
    }
}

/// `uname -a`'s fields.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Uname {
    /// `Linux`.
    pub sysname: String,
    /// The host name.
    pub nodename: String,
    /// `6.1.0-xilinx`: names `/boot/config-<release>`.
    pub release: String,
    /// The build string.
    pub version: String,
    /// `armv7l`.
    pub machine: String,
}

impl Uname {
    /// This machine's.
    pub fn here() -> Uname {
        let u = nix::sys::utsname::uname().ok();
        let f = |g: fn(&nix::sys::utsname::UtsName) -> &std::ffi::OsStr| {
            u.as_ref()
                .map(|u| g(u).to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        Uname {
            sysname: f(|u| u.sysname()),
            nodename: f(|u| u.nodename()),
            release: f(|u| u.release()),
            version: f(|u| u.version()),
            machine: f(|u| u.machine()),
        }
    }
}

/// The kernel config as read.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct KernelConfig {
    /// Where it was read (null: nowhere).
    pub source: Option<String>,
    /// Where it was looked for, in order.
    pub tried: Vec<String>,
    /// Every option step 1 looked at and its value (`y`, `m`, a number; null: not set).
    pub hits: BTreeMap<String, Option<String>>,
}

/// The manifest the board was checked against.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ManifestInfo {
    /// Its path.
    pub path: String,
    /// `design`.
    pub design: String,
    /// `part`.
    pub part: String,
    /// `pl_clock_hz`.
    pub pl_clock_hz: u64,
    /// The cores' names.
    pub cores: Vec<String>,
    /// The whole file, as read (null for the device model's).
    pub text: Option<String>,
}

/// Everything `harrier selftest --board` found: what a first-board issue needs attached.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Report {
    /// [`SCHEMA`].
    pub schema: &'static str,
    /// The `harrier` that ran it (set by the caller).
    pub harrier: String,
    /// When (UTC, ISO 8601; set by the caller).
    pub generated: String,
    /// Where steps 4 and 5 ran: `linux` (the board's /dev) or `device-model`.
    pub platform: String,
    /// `uname`.
    pub uname: Uname,
    /// The real and effective user ids.
    pub uid: u32,
    /// Effective user id.
    pub euid: u32,
    /// `/proc/cmdline`.
    pub cmdline: Option<String>,
    /// The manifest.
    pub manifest: ManifestInfo,
    /// The kernel config's hits.
    pub kernel_config: KernelConfig,
    /// Steps 1 to 5.
    pub steps: Vec<Step>,
    /// The steps that failed.
    pub failed_steps: Vec<u32>,
    /// True if no step failed (and none was skipped).
    pub passed: bool,
}

/// Where to look (every root an option, so that a fake tree can stand in).
#[derive(Debug, Clone)]
pub struct Env {
    /// `/sys`.
    pub sysfs_root: PathBuf,
    /// `/dev`.
    pub dev_root: PathBuf,
    /// `/proc` (`config.gz`, `meminfo`, `cmdline`).
    pub proc_root: PathBuf,
    /// `/boot` (`config-<release>`).
    pub boot_dir: PathBuf,
    /// A kernel `.config` to read instead of the two above.
    pub kernel_config: Option<PathBuf>,
    /// The FPGA manager and the PL clock.
    pub pl: PlPaths,
    /// The configfs mount (`/sys/kernel/config`).
    pub configfs: PathBuf,
    /// Timeouts for steps 4 and 5.
    pub options: CoreOptions,
    /// The uname to report (its release names `/boot/config-<release>`).
    pub uname: Uname,
}

impl Env {
    /// A Linux system's roots.
    pub fn linux() -> Env {
        Env {
            sysfs_root: "/sys".into(),
            dev_root: "/dev".into(),
            proc_root: "/proc".into(),
            boot_dir: "/boot".into(),
            kernel_config: None,
            pl: PlPaths::default(),
            configfs: "/sys/kernel/config".into(),
            options: CoreOptions::default(),
            uname: Uname::here(),
        }
    }
}

fn exists(p: &Path) -> bool {
    crate::os::exists(p)
}

/// Runs the five steps: 1 to 3 on `env`'s trees, 4 and 5 on `platform` (the board's
/// [`crate::LinuxPlatform`], or the device model standing in), in order.
pub fn run(
    env: &Env,
    manifest: &Manifest,
    manifest_path: &str,
    manifest_text: Option<String>,
    platform: &dyn Platform,
    platform_name: &str,
) -> Report {
    let cmdline = procfs::cmdline(&env.proc_root);
    let (s1, kc) = step_kernel(env, manifest, cmdline.as_deref());
    let mut steps = vec![s1, step_clock(env, manifest), step_devices(env, manifest)];
    let s4 = skip(Step::new(4, "dma-reset", T4, &[2, 3]), &steps);
    let s4 = if s4.status == Status::Skipped {
        s4
    } else {
        step_dma_reset(env, manifest, platform)
    };
    steps.push(s4);
    let s5 = skip(Step::new(5, "frame", T5, &[4]), &steps);
    let s5 = if s5.status == Status::Skipped {
        s5
    } else {
        step_frame(env, manifest, platform)
    };
    steps.push(s5);
    let failed_steps: Vec<u32> = steps
        .iter()
        .filter(|s| s.status == Status::Fail)
        .map(|s| s.step)
        .collect();
    let passed = steps
        .iter()
        .all(|s| matches!(s.status, Status::Pass | Status::Incomplete));
    Report {
        schema: SCHEMA,
        harrier: String::new(),
        generated: String::new(),
        platform: platform_name.into(),
        uname: env.uname.clone(),
        uid: nix::unistd::getuid().as_raw(),
        euid: nix::unistd::geteuid().as_raw(),
        cmdline,
        manifest: ManifestInfo {
            path: manifest_path.into(),
            design: manifest.design.clone(),
            part: manifest.part.clone(),
            pl_clock_hz: manifest.pl_clock_hz,
            cores: manifest.cores.iter().map(|c| c.name.clone()).collect(),
            text: manifest_text,
        },
        kernel_config: kc,
        steps,
        failed_steps,
        passed,
    }
}

impl Report {
    /// A step by number.
    pub fn step(&self, n: u32) -> &Step {
        &self.steps[n as usize - 1]
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "harrier first-board check ({}; {} {} {}; uid {}; manifest {}; steps 4-5 on {})",
            self.generated,
            self.uname.sysname,
            self.uname.release,
            self.uname.machine,
            self.euid,
            self.manifest.path,
            self.platform
        )?;
        for s in &self.steps {
            writeln!(
                f,
                "step {} {}: {}: {}",
                s.step,
                s.name,
                s.title,
                s.status.word()
            )?;
            if let Some(why) = &s.skipped {
                writeln!(f, "  {why}")?;
            }
            for i in &s.items {
                writeln!(f, "  {:<10} {}: {}", i.status.word(), i.check, i.found)?;
                if let Some(fix) = &i.fix {
                    let word = if i.status == Status::Fail {
                        "fix"
                    } else {
                        "hint"
                    };
                    writeln!(f, "             {word}: {fix}")?;
                }
            }
        }
        if self.failed_steps.is_empty() && self.passed {
            write!(f, "all steps passed")
        } else if self.failed_steps.is_empty() {
            write!(f, "no step failed, but not every step ran")
        } else {
            write!(
                f,
                "FAILED: step {}",
                self.failed_steps
                    .iter()
                    .map(u32::to_string)
                    .collect::<Vec<_>>()
                    .join(", step ")
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fragment_s_options_are_read() {
        let req = required_options(HARRIER_CFG);
        for k in [
            "CONFIG_UIO_PDRV_GENIRQ",
            "CONFIG_OF_OVERLAY",
            "CONFIG_CMA",
            "CONFIG_DMA_CMA",
            "CONFIG_FPGA",
            "CONFIG_FPGA_MGR_ZYNQ_FPGA",
            "CONFIG_OF_FPGA_REGION",
        ] {
            assert!(req.iter().any(|r| r == k), "{k} not in {req:?}");
        }
        assert!(required_options(HARRIER_XLNX_CFG).contains(&"CONFIG_OF_CONFIGFS".to_string()));
        let c = parse_config("CONFIG_A=y\n# CONFIG_B is not set\nCONFIG_C=\"x y\"\nCONFIG_D=64\n");
        assert_eq!(c.get("CONFIG_A").map(String::as_str), Some("y"));
        assert_eq!(c.get("CONFIG_B"), None);
        assert_eq!(c.get("CONFIG_C").map(String::as_str), Some("x y"));
        assert_eq!(c.get("CONFIG_D").map(String::as_str), Some("64"));
    }
}
