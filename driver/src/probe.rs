//! `harrier probe`: what the kernel shows (UIO devices, u-dma-buf buffers, FPGA
//! managers), what the manifest's cores need, and what is missing. It never fails: a
//! machine that is not a Zynq gives a report that says so, and a non-zero
//! [`ProbeReport::exit_code`].

use std::fmt;
use std::path::{Path, PathBuf};

use nix::unistd::{access, AccessFlags};

use crate::manifest::Manifest;
use crate::os::pl::{self, PlPaths, PlStatus};
use crate::os::sysfs;
use crate::os::{udmabuf, uio, UdmaBufInfo, UioInfo};

/// What one core of the manifest found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CoreProbe {
    /// The core's name.
    pub name: String,
    /// `uioN` of the core's registers, if present.
    pub core_uio: Option<u32>,
    /// `uioN` of the DMA, if present.
    pub dma_uio: Option<u32>,
    /// The input buffer's size, if present.
    pub input_bytes: Option<usize>,
    /// The output buffer's size, if present.
    pub output_bytes: Option<usize>,
}

impl CoreProbe {
    /// True if every device of the core is there.
    pub fn complete(&self) -> bool {
        self.core_uio.is_some()
            && self.dma_uio.is_some()
            && self.input_bytes.is_some()
            && self.output_bytes.is_some()
    }
}

/// The result of [`probe`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProbeReport {
    /// The sysfs root looked at.
    pub sysfs_root: PathBuf,
    /// The device root looked at.
    pub dev_root: PathBuf,
    /// UIO devices.
    pub uio: Vec<UioInfo>,
    /// u-dma-buf buffers.
    pub buffers: Vec<UdmaBufInfo>,
    /// FPGA managers and their states.
    pub fpga_managers: Vec<(String, String)>,
    /// The manifest's cores, if a manifest was given.
    pub cores: Vec<CoreProbe>,
    /// What the manifest needs and is not there.
    pub missing: Vec<String>,
    /// What is there but unusable (permissions, unreadable attributes, the PL down).
    pub problems: Vec<String>,
    /// UIO devices left out because their attributes could not be read (another
    /// driver's devices; never a reason to fail).
    pub skipped: Vec<String>,
    /// The PL's state and clock, if a manifest was given and the check passed.
    pub pl: Option<PlStatus>,
}

impl ProbeReport {
    /// True if everything the manifest needs is there and usable (without a manifest:
    /// if there is any UIO device at all).
    pub fn is_complete(&self) -> bool {
        self.missing.is_empty() && self.problems.is_empty()
    }

    /// 0 if complete, 2 if something is missing, 3 if something is there but unusable
    /// (e.g. permissions).
    pub fn exit_code(&self) -> i32 {
        if !self.problems.is_empty() {
            3
        } else if !self.missing.is_empty() {
            2
        } else {
            0
        }
    }
}

/// Looks at `<sysfs_root>/class/{uio,u-dma-buf,fpga_manager}` and `<dev_root>`, and
/// checks the manifest's cores against them (and that no other kernel driver holds their
/// registers); the PL clock is read from fclkcfg, linux-xlnx's `xlnx,fclk` or debugfs at
/// `<sysfs_root>/kernel/debug` ([`probe_with`] to put it elsewhere).
pub fn probe(sysfs_root: &Path, dev_root: &Path, manifest: Option<&Manifest>) -> ProbeReport {
    probe_with(sysfs_root, dev_root, &PlPaths::under(sysfs_root), manifest)
}

/// [`probe`] with the FPGA manager's and the PL clock's paths given.
pub fn probe_with(
    sysfs_root: &Path,
    dev_root: &Path,
    pl_paths: &PlPaths,
    manifest: Option<&Manifest>,
) -> ProbeReport {
    probe_impl(sysfs_root, dev_root, pl_paths, manifest, true)
}

/// The devices only: UIO, u-dma-buf, their sizes and this user's access to them, and the
/// manifest's cores against them; no PL check, no FPGA manager required, no other kernel
/// driver looked for (`harrier selftest --board` checks those in steps of their own).
pub fn probe_devices(
    sysfs_root: &Path,
    dev_root: &Path,
    manifest: Option<&Manifest>,
) -> ProbeReport {
    probe_impl(
        sysfs_root,
        dev_root,
        &PlPaths::under(sysfs_root),
        manifest,
        false,
    )
}

fn probe_impl(
    sysfs_root: &Path,
    dev_root: &Path,
    pl_paths: &PlPaths,
    manifest: Option<&Manifest>,
    pl_and_drivers: bool,
) -> ProbeReport {
    let mut r = ProbeReport {
        sysfs_root: sysfs_root.into(),
        dev_root: dev_root.into(),
        uio: Vec::new(),
        buffers: Vec::new(),
        fpga_managers: Vec::new(),
        cores: Vec::new(),
        missing: Vec::new(),
        problems: Vec::new(),
        skipped: Vec::new(),
        pl: None,
    };
    let uio_dir = sysfs_root.join("class/uio");
    if uio_dir.is_dir() {
        match uio::list_all(sysfs_root) {
            Ok(v) => {
                for u in v {
                    match u {
                        Ok(u) => r.uio.push(u),
                        Err(e) => r.skipped.push(e.to_string()),
                    }
                }
            }
            Err(e) => r.problems.push(e.to_string()),
        }
    } else {
        r.missing.push(format!(
            "{}: no UIO class (not a Zynq, or uio_pdrv_genirq not loaded: boot with uio_pdrv_genirq.of_id=generic-uio)",
            uio_dir.display()
        ));
    }
    match udmabuf::list(sysfs_root) {
        Ok(v) => r.buffers = v,
        Err(e) => r.problems.push(e.to_string()),
    }
    r.fpga_managers = sysfs::fpga_managers(&pl_paths.sysfs_root);
    // Access is checked on the devices the manifest needs (without one: the harrier
    // ones); another driver's root-only /dev/uio* is none of our business.
    let wanted = |name: &str| crate::manifest::names_device(manifest, name);
    for u in r.uio.iter().filter(|u| wanted(&u.name)) {
        check_access(&u.dev_path(dev_root), &mut r.problems);
    }
    for b in r.buffers.iter().filter(|b| wanted(&b.name)) {
        check_access(&dev_root.join(&b.name), &mut r.problems);
    }
    if let Some(m) = manifest {
        if pl_and_drivers && !r.fpga_managers.is_empty() {
            match pl::check(pl_paths, m.pl_clock_hz) {
                Ok(s) => r.pl = Some(s),
                Err(e) => r.problems.push(e.to_string()),
            }
        }
        if pl_and_drivers && r.fpga_managers.is_empty() {
            r.missing.push(format!(
                "{}: no FPGA manager (cannot load {})",
                pl_paths.sysfs_root.join("class/fpga_manager").display(),
                m.bitstream
            ));
        }
        for c in &m.cores {
            for (what, base) in [("DMA", c.dma_base), ("core", c.core_base)] {
                if !pl_and_drivers {
                    break;
                }
                if let Some(conflict) = foreign_driver_at(sysfs_root, base) {
                    r.problems
                        .push(format!("{}: {what} at {base:#x}: {conflict}", c.name));
                }
            }
            let find_uio = |name: &str| {
                r.uio
                    .iter()
                    .find(|u| uio::name_matches(&u.name, name))
                    .map(|u| u.number)
            };
            let find_buf = |name: &str| r.buffers.iter().find(|b| b.name == name).map(|b| b.size);
            let p = CoreProbe {
                name: c.name.clone(),
                core_uio: find_uio(&c.core_uio),
                dma_uio: find_uio(&c.dma_uio),
                input_bytes: find_buf(&c.input_buffer),
                output_bytes: find_buf(&c.output_buffer),
            };
            let mut need = |what: &str, name: &str, ok: bool| {
                if !ok {
                    r.missing.push(format!("{}: {what} {name:?}", c.name));
                }
            };
            need("UIO device", &c.core_uio, p.core_uio.is_some());
            need("UIO device", &c.dma_uio, p.dma_uio.is_some());
            need("u-dma-buf buffer", &c.input_buffer, p.input_bytes.is_some());
            need(
                "u-dma-buf buffer",
                &c.output_buffer,
                p.output_bytes.is_some(),
            );
            for (name, have, want) in [
                (&c.input_buffer, p.input_bytes, c.input_bytes),
                (&c.output_buffer, p.output_bytes, c.output_bytes),
            ] {
                if let Some(have) = have.filter(|&h| h < want) {
                    r.problems.push(format!(
                        "{}: buffer {name} has {have} bytes, the manifest needs {want}",
                        c.name
                    ));
                }
            }
            r.cores.push(p);
        }
    }
    r
}

/// The driver UIO's owns a harrier device with.
pub const UIO_DRIVER: &str = "uio_pdrv_genirq";

/// A kernel driver other than [`UIO_DRIVER`] bound to the platform device at `base`
/// (`<sysfs>/bus/platform/devices/<base in hex>.<node>/driver`), described with the fix.
/// PetaLinux's device-tree generator puts `xlnx,axi-dma` nodes for the design's DMAs in
/// the base tree and linux-xlnx builds CONFIG_XILINX_DMA=y: `xilinx-vdma` then resets
/// the engines and takes their interrupts, and the UIO node for the same registers never
/// binds (its `request_mem_region`/`request_irq` fail).
pub fn foreign_driver_at(sysfs_root: &Path, base: u64) -> Option<String> {
    let (dev, driver) = sysfs::platform_drivers(sysfs_root, &format!("{base:x}."))
        .into_iter()
        .find(|(_, driver)| driver != UIO_DRIVER)?;
    Some(format!(
        "{dev} is bound to the kernel driver {driver}, not {UIO_DRIVER}: it owns the registers and the interrupt, so the UIO device cannot have them (remove the node from the base tree: PetaLinux's system-user.dtsi `/delete-node/`, docs/bringup.md)"
    ))
}

fn check_access(path: &Path, problems: &mut Vec<String>) {
    if let Err(e) = access(path, AccessFlags::R_OK | AccessFlags::W_OK) {
        let hint = if e == nix::errno::Errno::EACCES {
            " (run as root or add the udev rule in driver/README.md)"
        } else {
            ""
        };
        problems.push(format!("{}: {e}{hint}", path.display()));
    }
}

impl fmt::Display for ProbeReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "UIO devices ({}/class/uio):", self.sysfs_root.display())?;
        if self.uio.is_empty() {
            writeln!(f, "  none")?;
        }
        for u in &self.uio {
            let map = u
                .maps
                .first()
                .map(|m| format!("{:#010x} +{:#x}", m.addr, m.size))
                .unwrap_or_else(|| "no maps".into());
            writeln!(f, "  uio{:<3} {:<20} {map}", u.number, u.name)?;
        }
        writeln!(f, "u-dma-buf buffers:")?;
        if self.buffers.is_empty() {
            writeln!(f, "  none")?;
        }
        for b in &self.buffers {
            writeln!(
                f,
                "  {:<24} phys {:#010x} size {:#x}{}",
                b.name,
                b.phys_addr,
                b.size,
                if b.coherent { " coherent" } else { "" }
            )?;
        }
        writeln!(f, "FPGA managers:")?;
        if self.fpga_managers.is_empty() {
            writeln!(f, "  none")?;
        }
        for (n, s) in &self.fpga_managers {
            writeln!(f, "  {n:<8} {s}")?;
        }
        if let Some(pl) = &self.pl {
            writeln!(
                f,
                "PL clock: {} Hz (enable count {}), read from {}",
                pl.clock_hz,
                pl.enable_count,
                pl.source.name()
            )?;
        }
        for s in &self.skipped {
            writeln!(f, "skipped: {s}")?;
        }
        if !self.cores.is_empty() {
            writeln!(f, "cores of the manifest:")?;
            let n = |v: Option<u32>| {
                v.map(|n| format!("uio{n}"))
                    .unwrap_or_else(|| "MISSING".into())
            };
            let b = |v: Option<usize>| {
                v.map(|s| format!("{s:#x}"))
                    .unwrap_or_else(|| "MISSING".into())
            };
            for c in &self.cores {
                writeln!(
                    f,
                    "  {:<8} core {:<8} dma {:<8} in {:<10} out {:<10} {}",
                    c.name,
                    n(c.core_uio),
                    n(c.dma_uio),
                    b(c.input_bytes),
                    b(c.output_bytes),
                    if c.complete() { "ok" } else { "INCOMPLETE" }
                )?;
            }
        }
        for m in &self.missing {
            writeln!(f, "missing: {m}")?;
        }
        for p in &self.problems {
            writeln!(f, "problem: {p}")?;
        }
        write!(
            f,
            "{}",
            if self.is_complete() {
                "everything the manifest needs is present"
            } else {
                "incomplete"
            }
        )
    }
}
