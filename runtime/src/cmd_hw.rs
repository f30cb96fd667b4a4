//! `harrier probe` and `harrier load`: the hardware helpers (the driver does the work).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};

use harrier_driver::fpga::FpgaPaths;
use harrier_driver::Manifest;

#[derive(clap::Args, Debug)]
pub struct ProbeArgs {
    /// The bitstream manifest to check the devices against.
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// The sysfs root.
    #[arg(long, default_value = "/sys")]
    pub sysfs: PathBuf,
    /// The device root.
    #[arg(long, default_value = "/dev")]
    pub dev: PathBuf,
}

pub fn probe(args: &ProbeArgs) -> Result<()> {
    let manifest = match &args.manifest {
        Some(p) => Some(
            Manifest::load(p).with_context(|| format!("cannot use manifest {}", p.display()))?,
        ),
        None => None,
    };
    let report = harrier_driver::probe::probe(&args.sysfs, &args.dev, manifest.as_ref());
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
    /// Where the kernel's firmware loader looks.
    #[arg(long, default_value = "/lib/firmware")]
    pub firmware_dir: PathBuf,
}

pub fn load(args: &LoadArgs) -> Result<()> {
    let paths = FpgaPaths {
        sysfs_root: args.sysfs.clone(),
        firmware_dir: args.firmware_dir.clone(),
        manager: args.manager.clone(),
    };
    let report = harrier_driver::fpga::load(&paths, &args.bitstream)
        .with_context(|| format!("cannot load {}", args.bitstream.display()))?;
    println!("{report}");
    Ok(())
}
