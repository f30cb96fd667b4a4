//! `harrier probe`, `harrier load` and `harrier selftest`: the hardware helpers (the
//! driver does the work).

use std::path::PathBuf;

use anyhow::{anyhow, bail, Context, Result};

use harrier_driver::fpga::{FpgaPaths, OverlayPlan, RealFs};
use harrier_driver::os::{LinuxPlatform, PlPaths};
use harrier_driver::{first_board, selftest, Board, Manifest};
use harrier_runtime::backend::fpga;

/// Where the driver looks on a Zynq (the roots are options so that a fake tree can stand in).
#[derive(clap::Args, Debug)]
pub struct Roots {
    /// The sysfs root.
    #[arg(long, default_value = "/sys")]
    pub sysfs: PathBuf,
    /// The device root.
    #[arg(long, default_value = "/dev")]
    pub dev: PathBuf,
    /// The debugfs root: the root-only fallback for the PL clock's rate (`clk/fclk0/clk_rate`),
    /// after fclkcfg's `class/fclkcfg/fclk0` and linux-xlnx's `xlnx,fclk` under the sysfs root.
    #[arg(long, default_value = "/sys/kernel/debug")]
    pub debugfs: PathBuf,
    /// Where `class/fpga_manager` is looked up, if not under --sysfs (an emulated Zynq
    /// with no PL: a prepared tree stands in for the FPGA manager).
    #[arg(long)]
    pub fpga_sysfs: Option<PathBuf>,
}

impl Roots {
    fn pl(&self) -> PlPaths {
        PlPaths {
            debugfs_root: self.debugfs.clone(),
            ..PlPaths::under(self.fpga_sysfs.as_ref().unwrap_or(&self.sysfs))
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct ProbeArgs {
    /// The bitstream manifest to check the devices against.
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    #[command(flatten)]
    pub roots: Roots,
}

fn load_manifest(p: &std::path::Path) -> Result<Manifest> {
    // Bounded and type-checked first: /dev/zero or a FIFO is not a manifest.
    harrier_runtime::config::read_bounded(p, harrier_runtime::config::MAX_CONFIG_FILE)
        .map_err(anyhow::Error::from)
        .and_then(|text| Ok(Manifest::parse(&text)?))
        .with_context(|| format!("cannot use manifest {}", p.display()))
}

pub fn probe(args: &ProbeArgs) -> Result<()> {
    let manifest = args.manifest.as_deref().map(load_manifest).transpose()?;
    let report = harrier_driver::probe::probe_with(
        &args.roots.sysfs,
        &args.roots.dev,
        &args.roots.pl(),
        manifest.as_ref(),
    );
    println!("{report}");
    if !report.is_complete() {
        bail!(
            "the harrier devices are not all there or not usable ({} missing, {} problems); \
             is this a Zynq with the bitstream and its overlay loaded?",
            report.missing.len(),
            report.problems.len()
        );
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct LoadArgs {
    /// The bitstream: a Vivado `.bit` or a `.bin`.
    pub bitstream: PathBuf,
    /// The FPGA manager.
    #[arg(long, default_value = "fpga0")]
    pub manager: String,
    /// The sysfs root.
    #[arg(long, default_value = "/sys")]
    pub sysfs: PathBuf,
    /// The device root (to check that no core is open).
    #[arg(long, default_value = "/dev")]
    pub dev: PathBuf,
    /// Where the kernel's firmware loader looks.
    #[arg(long, default_value = "/lib/firmware")]
    pub firmware_dir: PathBuf,
    /// The compiled overlay to apply after loading (the old one is removed first).
    #[arg(long)]
    pub overlay: Option<PathBuf>,
    /// The configfs mount.
    #[arg(long, default_value = "/sys/kernel/config")]
    pub configfs: PathBuf,
    /// The overlay's configfs directory name.
    #[arg(long, default_value = "harrier")]
    pub overlay_name: String,
    /// The manifest whose devices must be closed before reprogramming (default: every
    /// `harrier*` device).
    #[arg(long)]
    pub manifest: Option<PathBuf>,
}

pub fn load(args: &LoadArgs) -> Result<()> {
    let paths = FpgaPaths {
        sysfs_root: args.sysfs.clone(),
        firmware_dir: args.firmware_dir.clone(),
        manager: args.manager.clone(),
    };
    let manifest = args.manifest.as_deref().map(load_manifest).transpose()?;
    let plan = OverlayPlan {
        configfs: args.configfs.clone(),
        name: args.overlay_name.clone(),
        dtbo: args.overlay.clone(),
    };
    // Without a manifest the engines' names are unknown: `--manifest` stops them first.
    if let Some(m) = &manifest {
        stop_engines(m, &args.sysfs, &args.dev)?;
    }
    let report = harrier_driver::fpga::reload(
        &RealFs,
        &paths,
        &args.dev,
        &plan,
        manifest.as_ref(),
        &args.bitstream,
    )
    .with_context(|| format!("cannot load {}", args.bitstream.display()))?;
    println!("{report}");
    if let Some(o) = &args.overlay {
        println!(
            "overlay:   {} applied as {}",
            o.display(),
            args.overlay_name
        );
    }
    Ok(())
}

/// Stops the engines a crashed run may have left armed, before the overlay's buffers go
/// (refused while a core is open: that run is alive).
fn stop_engines(m: &Manifest, sysfs: &std::path::Path, dev: &std::path::Path) -> Result<()> {
    harrier_driver::fpga::check_no_users(sysfs, dev, Some(m))?;
    let platform = LinuxPlatform::with_roots(sysfs, dev);
    let stops = harrier_driver::board::stop_engines(
        m,
        &platform,
        harrier_driver::CoreOptions::default().reset_timeout,
    )
    .context("cannot stop the DMA engines before unloading; nothing was unloaded")?;
    for s in stops {
        if let harrier_driver::board::EngineStop::Stopped {
            core,
            was_running: true,
            ..
        } = s
        {
            println!("{core}: its DMA was still running (a crashed run?): stopped");
        }
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct SelftestArgs {
    /// The bitstream manifest (default: $HARRIER_MANIFEST, else /etc/harrier/manifest.toml).
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// Run on the driver's device model (five cores) instead of the board; with --board,
    /// steps 4 and 5 run on a device model of the manifest's cores (steps 1 to 3 still
    /// read the roots).
    #[arg(long)]
    pub device_model: bool,
    /// The first-board checklist (docs/bringup.md): 1 the kernel config, 2 the PL clock,
    /// 3 the overlay's devices, 4 each DMA's soft reset, 5 the built-in frame; a report
    /// saved as JSON and text (--report).
    #[arg(long)]
    pub board: bool,
    /// Where --board saves its report (JSON; the text form beside it as .txt)
    /// [default: ./harrier-first-board-YYYY-MM-DDTHHMMSSZ.json, the UTC time].
    #[arg(long, requires = "board")]
    pub report: Option<PathBuf>,
    /// --board: a kernel .config to read instead of /proc/config.gz or
    /// /boot/config-$(uname -r).
    #[arg(long, requires = "board")]
    pub kernel_config: Option<PathBuf>,
    /// --board: the proc root (config.gz, meminfo, cmdline).
    #[arg(long, default_value = "/proc", requires = "board")]
    pub proc: PathBuf,
    /// --board: where config-$(uname -r) is looked for.
    #[arg(long, default_value = "/boot", requires = "board")]
    pub boot: PathBuf,
    /// --board: the configfs mount (device-tree/overlays).
    #[arg(long, default_value = "/sys/kernel/config", requires = "board")]
    pub configfs: PathBuf,
    #[command(flatten)]
    pub roots: Roots,
}

pub fn selftest(args: &SelftestArgs) -> Result<()> {
    if args.board {
        return board_check(args);
    }
    let named = fpga::named_manifest(args.manifest.as_deref());
    let mut board = if args.device_model {
        // the build a named manifest lists (its cores and CAPS), else five cores
        match named {
            Some(path) => {
                let manifest = Manifest::load(&path)
                    .map_err(|e| anyhow!("cannot use manifest {}: {e}", path.display()))?;
                Board::open_model_of(&manifest, Default::default())?.0
            }
            None => Board::open_model(5)?.0,
        }
    } else {
        let path = fpga::manifest_path(args.manifest.as_deref());
        // The driver's message names its cause: said once, with the way to run without a board.
        let hint =
            "(no board? `harrier selftest --device-model` runs on the driver's device model)";
        let manifest = Manifest::load(&path)
            .map_err(|e| anyhow!("cannot use manifest {}: {e} {hint}", path.display()))?;
        let mut platform = LinuxPlatform::with_roots(&args.roots.sysfs, &args.roots.dev);
        platform.pl = args.roots.pl();
        Board::open(&manifest, &platform)
            .map_err(|e| anyhow!("cannot open the board: {e} {hint}"))?
    };
    let report = selftest::run(&mut board);
    println!("{report}");
    if !report.passed() {
        bail!("selftest failed: a core's records differ from harrier-sim or it did not run");
    }
    Ok(())
}

/// `harrier selftest --board`: the five steps, the report saved, exit 1 on a failed step.
fn board_check(args: &SelftestArgs) -> Result<()> {
    let path = fpga::manifest_path(args.manifest.as_deref());
    let text =
        harrier_runtime::config::read_bounded(&path, harrier_runtime::config::MAX_CONFIG_FILE)
            .map_err(anyhow::Error::from)
            .with_context(|| {
                format!(
                    "cannot use manifest {} (--manifest, or $HARRIER_MANIFEST)",
                    path.display()
                )
            })?;
    let manifest = Manifest::parse(&text)
        .with_context(|| format!("cannot use manifest {}", path.display()))?;
    let (now, stamp) = utc_now();
    let out = args
        .report
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("harrier-first-board-{stamp}.json")));
    let txt = out.with_extension("txt");
    let env = first_board::Env {
        sysfs_root: args.roots.sysfs.clone(),
        dev_root: args.roots.dev.clone(),
        proc_root: args.proc.clone(),
        boot_dir: args.boot.clone(),
        kernel_config: args.kernel_config.clone(),
        pl: args.roots.pl(),
        configfs: args.configfs.clone(),
        ..first_board::Env::linux()
    };
    let path_s = path.display().to_string();
    let mut report = if args.device_model {
        let model = harrier_driver::DeviceModel::new(&manifest);
        first_board::run(&env, &manifest, &path_s, Some(text), &model, "device-model")
    } else {
        let mut platform = LinuxPlatform::with_roots(&args.roots.sysfs, &args.roots.dev);
        platform.pl = args.roots.pl();
        first_board::run(&env, &manifest, &path_s, Some(text), &platform, "linux")
    };
    report.harrier = format!("harrier {}", env!("CARGO_PKG_VERSION"));
    report.generated = now;
    let shown = report.to_string();
    println!("{shown}");
    let json = serde_json::to_string_pretty(&report)? + "\n";
    std::fs::write(&out, json)
        .with_context(|| format!("cannot write the report {}", out.display()))?;
    std::fs::write(&txt, shown + "\n")
        .with_context(|| format!("cannot write the report {}", txt.display()))?;
    println!(
        "report: {} and {} (attach both to the first-board issue)",
        out.display(),
        txt.display()
    );
    if !report.failed_steps.is_empty() {
        bail!(
            "selftest --board: step {} failed (each FAIL line above has its fix)",
            report
                .failed_steps
                .iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(", step ")
        );
    }
    Ok(())
}

/// Now in UTC: ISO 8601 (`2026-12-23T13:05:09Z`) and a file-name stamp (`2026-12-23T130509Z`).
fn utc_now() -> (String, String) {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (hh, mm, ss) = (rem / 3600, rem / 60 % 60, rem % 60);
    // Howard Hinnant's civil_from_days.
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    (
        format!("{y:04}-{m:02}-{d:02}T{hh:02}:{mm:02}:{ss:02}Z"),
        format!("{y:04}-{m:02}-{d:02}T{hh:02}{mm:02}{ss:02}Z"),
    )
}
