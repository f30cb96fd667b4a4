//! Step 1: the kernel's configuration (harrier.cfg's options, linux-xlnx's, CMA, the boot
//! arguments, a foreign DMA driver).

use super::*;

/// What the fix for a missing option says.
pub(super) const CFG_FIX: &str = "add bitstreams/linux/harrier.cfg to the kernel build (PetaLinux: project-spec/meta-user/recipes-kernel/linux/linux-xlnx/harrier.cfg with SRC_URI += \"file://harrier.cfg\"; docs/bringup.md section 2)";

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

/// Reads a kernel config (`.gz` by its magic), as `name -> value`.
fn read_config(path: &Path) -> std::io::Result<BTreeMap<String, String>> {
    Ok(parse_config(&procfs::read_kernel_config(path)?))
}

pub(super) fn step_kernel(env: &Env, m: &Manifest, cmdline: Option<&str>) -> (Step, KernelConfig) {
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
    s.items.push(match procfs::cma_total(&env.proc_root) {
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
