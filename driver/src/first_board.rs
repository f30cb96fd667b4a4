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
use std::io::Read;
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
use crate::os::sysfs::read_attr;
use crate::probe::{self, foreign_driver_at};
use crate::selftest;

/// The report's schema name: fields are added under it, never renamed or removed.
pub const SCHEMA: &str = "harrier-first-board/1";

/// The kernel config fragment every board's kernel needs (the options checked in step 1).
pub const HARRIER_CFG: &str = include_str!("../../bitstreams/linux/harrier.cfg");
/// What linux-xlnx adds (run-time overlays through configfs, `xlnx,fclk`).
pub const HARRIER_XLNX_CFG: &str = include_str!("../../bitstreams/linux/harrier-xlnx.cfg");

/// Step 4's title.
const T4: &str =
    "each AXI DMA's soft reset, through MM2S_DMACR and S2MM_DMACR, completes and halts it";
/// Step 5's title.
const T5: &str = "the built-in 160x120 frame through every core, byte for byte against harrier-sim";

/// A kernel config larger than this is not a kernel config.
const MAX_CONFIG_BYTES: u64 = 8 << 20;

/// What the fix for a missing option says.
const CFG_FIX: &str = "add bitstreams/linux/harrier.cfg to the kernel build (PetaLinux: project-spec/meta-user/recipes-kernel/linux/linux-xlnx/harrier.cfg with SRC_URI += \"file://harrier.cfg\"; docs/bringup.md section 2)";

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

fn read_small(path: &Path) -> std::io::Result<Vec<u8>> {
    let f = std::fs::File::open(path)?;
    let mut v = Vec::new();
    f.take(MAX_CONFIG_BYTES).read_to_end(&mut v)?;
    Ok(v)
}

/// Reads a kernel config (`.gz` by its name or its magic), as `name -> value`.
fn read_config(path: &Path) -> std::io::Result<BTreeMap<String, String>> {
    let raw = read_small(path)?;
    let text = if raw.starts_with(&[0x1f, 0x8b]) {
        let mut s = String::new();
        flate2::read::GzDecoder::new(&raw[..])
            .take(MAX_CONFIG_BYTES)
            .read_to_string(&mut s)?;
        s
    } else {
        String::from_utf8_lossy(&raw).into_owned()
    };
    Ok(parse_config(&text))
}

/// `CONFIG_X=v` lines (values unquoted); `# CONFIG_X is not set` and comments left out.
pub fn parse_config(text: &str) -> BTreeMap<String, String> {
    text.lines()
        .filter_map(|l| {
            let l = l.trim();
            let (k, v) = l.split_once('=')?;
            k.starts_with("CONFIG_")
                .then(|| (k.to_string(), v.trim_matches('"').to_string()))
        })
        .collect()
}

/// The options a fragment sets to `y`, in its order.
pub fn required_options(fragment: &str) -> Vec<String> {
    fragment
        .lines()
        .filter_map(|l| l.trim().strip_suffix("=y"))
        .filter(|k| k.starts_with("CONFIG_"))
        .map(str::to_string)
        .collect()
}

fn exists(p: &Path) -> bool {
    p.symlink_metadata().is_ok()
}

/// `/proc/meminfo`'s CmaTotal in bytes.
fn cma_total(proc_root: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(proc_root.join("meminfo")).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix("CmaTotal:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok())
        .map(|kb| kb * 1024)
}

fn step_kernel(env: &Env, m: &Manifest, cmdline: Option<&str>) -> (Step, KernelConfig) {
    let mut s = Step::new(
        1,
        "kernel-config",
        "the kernel: harrier.cfg's options, boot arguments, CMA, no other driver at the bases",
        &[],
    );
    let tried: Vec<PathBuf> = match &env.kernel_config {
        Some(p) => vec![p.clone()],
        None => vec![
            env.proc_root.join("config.gz"),
            env.boot_dir.join(format!("config-{}", env.uname.release)),
        ],
    };
    let mut config = None;
    let mut errors = Vec::new();
    for p in &tried {
        match read_config(p) {
            Ok(c) => {
                config = Some((p.clone(), c));
                break;
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => errors.push(format!("{}: {e}", p.display())),
        }
    }
    let required = required_options(HARRIER_CFG);
    let mut looked: Vec<String> = required.clone();
    looked.extend(required_options(HARRIER_XLNX_CFG));
    for o in [
        "CONFIG_UIO_DMEM_GENIRQ",
        "CONFIG_XILINX_DMA",
        "CONFIG_CMA_SIZE_MBYTES",
        "CONFIG_IKCONFIG_PROC",
        "CONFIG_DEBUG_FS",
    ] {
        looked.push(o.into());
    }
    let mut kc = KernelConfig {
        source: config.as_ref().map(|(p, _)| p.display().to_string()),
        tried: tried.iter().map(|p| p.display().to_string()).collect(),
        hits: BTreeMap::new(),
    };
    let get = |k: &str| config.as_ref().and_then(|(_, c)| c.get(k).cloned());
    for k in &looked {
        kc.hits.insert(k.clone(), get(k));
    }
    let is_set = |k: &str| matches!(get(k).as_deref(), Some("y") | Some("m"));
    match &config {
        Some((p, c)) => {
            s.items.push(Item::pass(
                "kernel config",
                format!("read {} ({} options set)", p.display(), c.len()),
            ));
            for k in &required {
                match get(k).as_deref() {
                    Some("y") => s.items.push(Item::pass(k.as_str(), format!("{k}=y"))),
                    Some("m") => s.items.push(Item::pass(
                        k.as_str(),
                        format!("{k}=m (a module: it must be loaded, modprobe)"),
                    )),
                    other => {
                        let found = match other {
                            Some(v) => format!("{k}={v}"),
                            None => format!("{k} is not set"),
                        };
                        let mut fix = format!("{k}=y: {CFG_FIX}");
                        if k == "CONFIG_UIO_PDRV_GENIRQ" && is_set("CONFIG_UIO_DMEM_GENIRQ") {
                            fix.push_str(&format!("; CONFIG_UIO_DMEM_GENIRQ is set, but the overlay's generic-uio nodes are bound by {} (its of_id parameter), which is what the driver checks for", probe::UIO_DRIVER));
                        }
                        s.items.push(Item::fail(k.as_str(), found, fix));
                    }
                }
            }
        }
        None => {
            let mut found = format!("no kernel config at {}", kc.tried.join(" or "));
            for e in &errors {
                found.push_str(&format!("; {e}"));
            }
            s.items.push(Item {
                check: "kernel config".into(),
                status: Status::Unknown,
                found,
                fix: Some("to check the options: CONFIG_IKCONFIG=y and CONFIG_IKCONFIG_PROC=y (/proc/config.gz), install the build's .config as /boot/config-$(uname -r), or pass --kernel-config PATH".into()),
            });
            // What the running kernel shows instead.
            let uio = env
                .sysfs_root
                .join("bus/platform/drivers")
                .join(probe::UIO_DRIVER);
            s.items.push(if exists(&uio) {
                Item::pass(
                    "uio_pdrv_genirq",
                    format!("{} is registered", uio.display()),
                )
            } else {
                Item::fail(
                    "uio_pdrv_genirq",
                    format!("no {}", uio.display()),
                    format!("CONFIG_UIO_PDRV_GENIRQ=y: {CFG_FIX}"),
                )
            });
            let fm = env.pl.sysfs_root.join("class/fpga_manager");
            s.items.push(if exists(&fm) {
                Item::pass("FPGA manager", format!("{} exists", fm.display()))
            } else {
                Item::fail(
                    "FPGA manager",
                    format!("no {}", fm.display()),
                    format!("CONFIG_FPGA=y and CONFIG_FPGA_MGR_ZYNQ_FPGA=y: {CFG_FIX}"),
                )
            });
        }
    }
    // The boot argument that makes generic-uio nodes UIO devices.
    const OF_ID: &str = "uio_pdrv_genirq.of_id=generic-uio";
    let has_of_id = cmdline.is_some_and(|c| c.split_whitespace().any(|w| w == OF_ID));
    s.items.push(if has_of_id {
        Item::pass("boot arguments", format!("{OF_ID} on /proc/cmdline"))
    } else if get("CONFIG_UIO_PDRV_GENIRQ").as_deref() == Some("m") {
        Item::pass(
            "boot arguments",
            format!("no {OF_ID} on /proc/cmdline; uio_pdrv_genirq is a module"),
        )
        .with(
            Status::Note,
            "as a module it needs `options uio_pdrv_genirq of_id=generic-uio` in /etc/modprobe.d",
        )
    } else {
        Item::fail(
            "boot arguments",
            format!(
                "no {OF_ID} on /proc/cmdline ({})",
                cmdline.map_or("unreadable".into(), |c| format!("{c:?}"))
            ),
            format!("add {OF_ID} to the boot arguments (U-Boot bootargs or PetaLinux CONFIG_SUBSYSTEM_USER_CMDLINE; docs/bringup.md section 2): without it the overlay's generic-uio nodes bind to nothing"),
        )
    });
    // CMA for the buffers (the run-time overlay's come from the default area, the boot
    // overlay's from its reusable pool: both are in CmaTotal).
    let need: u64 = m
        .cores
        .iter()
        .map(|c| (c.input_bytes + c.output_bytes) as u64)
        .sum();
    let bufs = crate::os::udmabuf::list(&env.sysfs_root).unwrap_or_default();
    let all_there = m.cores.iter().all(|c| {
        [
            (&c.input_buffer, c.input_bytes),
            (&c.output_buffer, c.output_bytes),
        ]
        .iter()
        .all(|(n, size)| bufs.iter().any(|b| &&b.name == n && b.size >= *size))
    });
    let cma_cfg = get("CONFIG_CMA_SIZE_MBYTES")
        .map(|v| format!(", CONFIG_CMA_SIZE_MBYTES={v}"))
        .unwrap_or_default();
    let cma_arg = cmdline
        .and_then(|c| c.split_whitespace().find(|w| w.starts_with("cma=")))
        .map(|w| format!(", {w} on the command line"))
        .unwrap_or_default();
    let cma_fix = "boot with cma=64M (docs/bringup.md section 2; CONFIG_CMA=y and CONFIG_DMA_CMA=y from harrier.cfg), or use the boot-time overlay's pool (bitstreams/harrier-boot-overlay.dtso)";
    s.items.push(match cma_total(&env.proc_root) {
        _ if all_there => Item::pass(
            "CMA",
            format!("the manifest's {} buffers are allocated already ({need} bytes)", 2 * m.cores.len()),
        ),
        Some(total) if total >= need => Item::pass(
            "CMA",
            format!("CmaTotal {total} bytes{cma_cfg}{cma_arg}; the manifest's buffers need {need}"),
        ),
        Some(total) => Item::fail(
            "CMA",
            format!("CmaTotal {total} bytes{cma_cfg}{cma_arg}: less than the {need} bytes the manifest's buffers need"),
            cma_fix,
        ),
        None => Item::fail(
            "CMA",
            format!("no CmaTotal in {} (no CMA in this kernel)", env.proc_root.join("meminfo").display()),
            cma_fix,
        ),
    });
    // The run-time overlay's interface (not needed with the boot-time overlay).
    let dtbocfg = env.sysfs_root.join("module/dtbocfg");
    let overlays = env.configfs.join("device-tree/overlays");
    s.items.push(if is_set("CONFIG_OF_CONFIGFS") {
        Item::pass("run-time overlays", "CONFIG_OF_CONFIGFS (linux-xlnx's configfs overlays)")
    } else if exists(&dtbocfg) || exists(&overlays) {
        Item::pass(
            "run-time overlays",
            format!("dtbocfg: {}", if exists(&overlays) { overlays.display().to_string() } else { dtbocfg.display().to_string() }),
        )
    } else {
        Item::pass(
            "run-time overlays",
            format!("no CONFIG_OF_CONFIGFS, no dtbocfg module, no {}", overlays.display()),
        )
        .with(
            Status::Note,
            "`harrier load --overlay` cannot apply the run-time overlay (fine with the boot-time overlay): load dtbocfg.ko (bitstreams/linux/modules/dtbocfg) on mainline, or add bitstreams/linux/harrier-xlnx.cfg on linux-xlnx, and mount configfs on /sys/kernel/config",
        )
    });
    // Another kernel driver (PetaLinux's xilinx-vdma) at a manifest base.
    let mut conflicts = Vec::new();
    for c in &m.cores {
        for (what, base) in [("DMA", c.dma_base), ("core", c.core_base)] {
            if let Some(x) = foreign_driver_at(&env.sysfs_root, base) {
                conflicts.push(format!("{}: {what} at {base:#x}: {x}", c.name));
            }
        }
    }
    let xdma = get("CONFIG_XILINX_DMA")
        .map(|v| format!("CONFIG_XILINX_DMA={v}"))
        .unwrap_or_else(|| "CONFIG_XILINX_DMA not set".into());
    s.items.push(if conflicts.is_empty() {
        Item::pass(
            "kernel drivers at the manifest's bases",
            format!("{xdma}; no driver but {} at any DMA or core base", probe::UIO_DRIVER),
        )
    } else {
        Item::fail(
            "kernel drivers at the manifest's bases",
            format!("{xdma}; {}", conflicts.join("; ")),
            "delete PetaLinux's PL nodes from the base tree (system-user.dtsi: /delete-node/ &dma0; ... /delete-node/ &core4;, docs/bringup.md section 2) so that the overlay's UIO nodes own the registers",
        )
    });
    (s.finish(), kc)
}

fn step_clock(env: &Env, m: &Manifest) -> Step {
    let mut s = Step::new(
        2,
        "clock",
        "the PL: FPGA manager state, FCLK0's rate, source and enable against the manifest",
        &[],
    );
    let state_path = env
        .pl
        .sysfs_root
        .join("class/fpga_manager")
        .join(&env.pl.manager)
        .join("state");
    s.items.push(match read_attr(&state_path) {
        Ok(st) if st == "operating" => Item::pass(
            "FPGA manager",
            format!("{} is \"operating\" (a bitstream is loaded)", env.pl.manager),
        ),
        Ok(st) => Item::fail(
            "FPGA manager",
            format!("{} is in state {st:?}, not \"operating\": no bitstream loaded", env.pl.manager),
            format!("load the bitstream: `harrier load {} --overlay harrier-overlay.dtbo --manifest MANIFEST` (docs/bringup.md section 3)", m.bitstream),
        ),
        Err(e) => Item::fail(
            "FPGA manager",
            format!("cannot read {}: {e}", state_path.display()),
            format!("CONFIG_FPGA=y and CONFIG_FPGA_MGR_ZYNQ_FPGA=y ({CFG_FIX})"),
        ),
    });
    match pl::read_clock(&env.pl) {
        Err(e) => {
            let (found, fix) = match &e {
                DriverError::PlNotReady { what, fix } => (what.clone(), fix.to_string()),
                _ => (e.to_string(), "see the error".into()),
            };
            s.items.push(Item::fail("FCLK0 source", found, fix));
        }
        Ok((hz, count, source)) => {
            s.items.push(Item::pass(
                "FCLK0 source",
                format!(
                    "read from {} ({hz} Hz, enable count {count})",
                    source.name()
                ),
            ));
            s.items.push(if count >= 1 {
                Item::pass("FCLK0 enabled", format!("enable count {count}"))
            } else {
                Item::fail(
                    "FCLK0 enabled",
                    format!("{} is not enabled (count 0): the kernel gated it at boot (clk: Disabling unused clocks)", env.pl.clock),
                    "give it a consumer: the harrier overlay's clock node (bound by fclkcfg or linux-xlnx's xlnx,fclk), or `fclk-enable = <0x1>` on the base tree's clkc",
                )
            });
            let model = match fclk::board_division(hz) {
                Some((pll, d)) => format!(
                    "; {hz} Hz is an IO PLL of {pll} Hz / {d}, where the overlays' request of {} Hz gets {} Hz (the kernel's rounding, driver/src/fclk.rs)",
                    fclk::OVERLAY_REQUEST_HZ,
                    fclk::kernel_rate(pll, fclk::OVERLAY_REQUEST_HZ)
                ),
                None => "; not a known board's IO PLL divided (driver/src/fclk.rs BOARD_IO_PLLS_HZ)".into(),
            };
            let want = m.pl_clock_hz;
            s.items.push(if pl::rate_matches(hz, want) {
                Item::pass(
                    "FCLK0 rate",
                    format!("{hz} Hz, the manifest's pl_clock_hz {want} Hz (within {} ppm){model}", pl::CLOCK_TOLERANCE_PPM),
                )
            } else {
                let why = fclk::explain(hz, want).map(|w| format!("; {w}")).unwrap_or_default();
                Item::fail(
                    "FCLK0 rate",
                    format!("{hz} Hz, the manifest's pl_clock_hz is {want} Hz{why}"),
                    "set the rate in the overlay (`assigned-clock-rates`, at least the PLL's rate / divisor rounded up: the shipped overlays ask 166666667) or the boot image's FCLK0 (the FSBL from this XSA), or use the manifest of the bitstream built for this rate",
                )
            });
        }
    }
    s.finish()
}

fn step_devices(env: &Env, m: &Manifest) -> Step {
    let mut s = Step::new(
        3,
        "devices",
        "the overlay's devices: UIO per core and DMA, u-dma-buf buffers, this user's access",
        &[],
    );
    let r = probe::probe_devices(&env.sysfs_root, &env.dev_root, Some(m));
    let uio_fix = "apply the overlay (`harrier load BITSTREAM --overlay harrier-overlay.dtbo`, or the boot-time overlay), with uio_pdrv_genirq.of_id=generic-uio on the boot arguments (step 1); a node held by another driver is in step 1";
    let buf_fix = "load u-dma-buf before the overlay (`insmod u-dma-buf.ko`, bitstreams/linux/modules/u-dma-buf; PetaLinux KERNEL_MODULE_AUTOLOAD += \"u-dma-buf\"), then apply the overlay";
    if r.uio.is_empty() && !env.sysfs_root.join("class/uio").is_dir() {
        s.items.push(Item::fail(
            "UIO",
            format!("no {}", env.sysfs_root.join("class/uio").display()),
            format!("CONFIG_UIO=y and CONFIG_UIO_PDRV_GENIRQ=y (step 1), then {uio_fix}"),
        ));
    }
    for c in &r.cores {
        let entry = m.cores.iter().find(|e| e.name == c.name);
        let n = |v: Option<u32>| v.map_or("MISSING".into(), |n| format!("uio{n}"));
        let b = |v: Option<usize>| v.map_or("MISSING".into(), |s| format!("{s} bytes"));
        let found = format!(
            "core {} dma {} in {} out {}",
            n(c.core_uio),
            n(c.dma_uio),
            b(c.input_bytes),
            b(c.output_bytes)
        );
        let check = format!("{} devices", c.name);
        s.items.push(if c.complete() {
            Item::pass(check, found)
        } else {
            let e = entry.expect("probe's cores are the manifest's");
            let mut missing = Vec::new();
            let mut fix = Vec::new();
            if c.core_uio.is_none() || c.dma_uio.is_none() {
                for (have, name) in [(c.core_uio, &e.core_uio), (c.dma_uio, &e.dma_uio)] {
                    if have.is_none() {
                        missing.push(format!("UIO device {name:?}"));
                    }
                }
                fix.push(uio_fix);
            }
            if c.input_bytes.is_none() || c.output_bytes.is_none() {
                for (have, name) in [
                    (c.input_bytes, &e.input_buffer),
                    (c.output_bytes, &e.output_buffer),
                ] {
                    if have.is_none() {
                        missing.push(format!("u-dma-buf buffer {name:?}"));
                    }
                }
                fix.push(buf_fix);
            }
            Item::fail(
                check,
                format!("{found}: no {}", missing.join(", no ")),
                fix.join("; "),
            )
        });
    }
    for p in &r.problems {
        let fix = if p.contains("has ") && p.contains("the manifest needs") {
            "the overlay and the manifest are of different builds: use the overlay of this bitstream (its u-dma-buf `size`)"
        } else if p.contains("Permission denied")
            || p.contains("EACCES")
            || p.contains("run as root")
        {
            "run as root, or install the udev rule in driver/README.md (group harrier, mode 0660) and add the user to its group"
        } else if p.contains("ENOENT") {
            "the /dev node is missing: devtmpfs (CONFIG_DEVTMPFS, mounted on /dev) or udev creates it when the device appears"
        } else {
            "see the message"
        };
        s.items.push(Item::fail("access", p.clone(), fix));
    }
    if r.problems.is_empty() && r.cores.iter().all(|c| c.complete()) {
        s.items.push(Item::pass(
            "access",
            format!(
                "uid {} may read and write every device of the manifest",
                nix::unistd::geteuid()
            ),
        ));
    }
    for sk in &r.skipped {
        s.items.push(
            Item::pass("other UIO devices", sk.clone())
                .with(Status::Note, "another driver's device, left alone"),
        );
    }
    s.finish()
}

fn step_dma_reset(env: &Env, m: &Manifest, platform: &dyn Platform) -> Step {
    let mut s = Step::new(4, "dma-reset", T4, &[2, 3]);
    if let Err(e) = platform.check_pl(m.pl_clock_hz) {
        s.items
            .push(Item::fail("PL", e.to_string(), "steps 2 and 3"));
        return s.finish();
    }
    let t = env.options.reset_timeout;
    let reset_fix = "a reset that never finishes is an AXI transaction never answered: check the block design's HP port address map and the DMA's clocks (FCLK0, step 2); `harrier load` reprograms the PL";
    for c in &m.cores {
        let check = format!("{} DMA {}", c.name, c.dma_uio);
        let dev = match platform.open_uio(&c.dma_uio) {
            Ok(d) => d,
            Err(e) => {
                s.items.push(Item::fail(
                    check,
                    e.to_string(),
                    "step 3's devices; a running harrier holds them: stop it",
                ));
                continue;
            }
        };
        let mut dma = match AxiDma::new(c.name.clone(), dev.regs, c.dma_length_bits) {
            Ok(d) => d,
            Err(e) => {
                s.items.push(Item::fail(
                    check,
                    e.to_string(),
                    "the overlay's reg for the DMA must cover 0x10000 bytes",
                ));
                continue;
            }
        };
        let mut found = Vec::new();
        let mut failed = None;
        for ch in [Channel::Mm2s, Channel::S2mm] {
            match dma.reset_channel(ch, t) {
                Ok(took) => found.push(format!(
                    "reset through {ch}_DMACR in {}",
                    fmt_duration(took)
                )),
                Err(e) => {
                    failed = Some(Item::fail(check.clone(), e.to_string(), reset_fix));
                    break;
                }
            }
        }
        if let Some(item) = failed {
            s.items.push(item);
            continue;
        }
        let (mm2s, s2mm) = (dma.status(Channel::Mm2s), dma.status(Channel::S2mm));
        let sr = format!("MM2S_DMASR {:#010x}, S2MM_DMASR {:#010x}", mm2s.0, s2mm.0);
        s.items.push(if !mm2s.halted() || !s2mm.halted() {
            Item::fail(
                check,
                format!("{}; {sr}: Halted is clear after a reset, which an AXI DMA never is (PG021)", found.join(", ")),
                format!("the window of {} is not an AXI DMA: the overlay's reg and the manifest's dma_base ({:#x}) must be the block design's address", c.dma_uio, c.dma_base),
            )
        } else if (mm2s.0 | s2mm.0) & bits::SR_SG_INCLD != 0 {
            Item::fail(
                check,
                format!("{}; {sr}: SGIncld is set", found.join(", ")),
                "the DMA was built with scatter-gather; the driver uses direct register mode (bitstreams/build_bd.tcl: c_include_sg 0)",
            )
        } else {
            Item::pass(check, format!("{}; both halted ({sr})", found.join(", ")))
        });
        dma.halt();
    }
    s.finish()
}

fn fmt_duration(d: Duration) -> String {
    if d < Duration::from_millis(1) {
        format!("{} us", d.as_micros())
    } else {
        format!("{:.1} ms", d.as_secs_f64() * 1e3)
    }
}

fn step_frame(env: &Env, m: &Manifest, platform: &dyn Platform) -> Step {
    let mut s = Step::new(5, "frame", T5, &[4]);
    let mut board = match Board::open_with(m, platform, env.options) {
        Ok(b) => b,
        Err(e) => {
            s.items.push(Item::fail("open", e.to_string(), "the error names its fix (identity: a bitstream from other RTL; the manifest of this bitstream)"));
            return s.finish();
        }
    };
    let r = selftest::run(&mut board);
    for c in &r.cores {
        s.items.push(if c.ok {
            Item::pass(c.name.as_str(), c.detail.clone())
        } else {
            Item::fail(
                c.name.as_str(),
                c.detail.clone(),
                "records that differ: a bitstream from other RTL, or timing not met (rebuild and check the timing report); an error: its message names the fix",
            )
        });
    }
    s.finish()
}

fn skip(mut s: Step, steps: &[Step]) -> Step {
    let not_passed: Vec<u32> = s
        .needs
        .iter()
        .copied()
        .filter(|n| {
            steps
                .iter()
                .find(|x| x.step == *n)
                .is_none_or(|x| x.status != Status::Pass)
        })
        .collect();
    if !not_passed.is_empty() {
        s.status = Status::Skipped;
        s.skipped = Some(format!(
            "skipped: needs step {}",
            not_passed
                .iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(" and step ")
        ));
    }
    s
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
    let cmdline = std::fs::read_to_string(env.proc_root.join("cmdline"))
        .ok()
        .map(|c| c.trim().to_string());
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
