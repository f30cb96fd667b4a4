//! Steps 2 to 5: the clock (rate, source, the kernel's rounding), the overlay's devices and
//! their permissions, each DMA's soft reset, the built-in frame through every core.

use super::*;

pub(super) fn step_clock(env: &Env, m: &Manifest) -> Step {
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

pub(super) fn step_devices(env: &Env, m: &Manifest) -> Step {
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

pub(super) fn step_dma_reset(env: &Env, m: &Manifest, platform: &dyn Platform) -> Step {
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

pub(super) fn fmt_duration(d: Duration) -> String {
    if d < Duration::from_millis(1) {
        format!("{} us", d.as_micros())
    } else {
        format!("{:.1} ms", d.as_secs_f64() * 1e3)
    }
}

pub(super) fn step_frame(env: &Env, m: &Manifest, platform: &dyn Platform) -> Step {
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

pub(super) fn skip(mut s: Step, steps: &[Step]) -> Step {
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
