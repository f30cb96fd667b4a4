//! The OS layer: the only code that touches the kernel (sysfs, `/dev/uio*`, u-dma-buf,
//! `/proc`, the FPGA manager and overlays in [`fpga`]). Every path is under a configurable root, so
//! the tests run it against a fake sysfs tree and device files in a temporary folder.

pub mod fpga;
pub mod pl;
pub mod procfs;
pub mod sysfs;
pub mod udmabuf;
pub mod uio;

use std::path::{Path, PathBuf};

use crate::error::Result;
use crate::hal::{DmaMemory, Platform, UioHandle};
pub use pl::{PlPaths, PlStatus};
pub use udmabuf::{CacheMode, SyncPath, UdmaBuf, UdmaBufInfo};
pub use uio::{UioInfo, UioIrq, UioMap, UioWindow};

/// The real kernel, under configurable roots (`/sys` and `/dev` by default).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinuxPlatform {
    /// Where sysfs is (`/sys`).
    pub sysfs_root: PathBuf,
    /// Where the device files are (`/dev`).
    pub dev_root: PathBuf,
    /// How the DMA buffers are mapped.
    pub cache: CacheMode,
    /// Where the FPGA manager and the PL clock are (debugfs at `<sysfs_root>/kernel/debug`
    /// unless set otherwise).
    pub pl: PlPaths,
}

impl Default for LinuxPlatform {
    fn default() -> Self {
        LinuxPlatform::with_roots("/sys", "/dev")
    }
}

impl LinuxPlatform {
    /// A platform under other roots (tests: a temporary folder).
    pub fn with_roots(sysfs_root: impl Into<PathBuf>, dev_root: impl Into<PathBuf>) -> Self {
        let sysfs_root = sysfs_root.into();
        LinuxPlatform {
            pl: PlPaths::under(&sysfs_root),
            sysfs_root,
            dev_root: dev_root.into(),
            cache: CacheMode::Cached,
        }
    }
}

impl Platform for LinuxPlatform {
    fn check_pl(&self, expected_hz: u64) -> Result<()> {
        pl::check(&self.pl, expected_hz).map(|_| ())
    }

    fn open_uio(&self, name: &str) -> Result<UioHandle> {
        let info = uio::find(&self.sysfs_root, name)?;
        uio::open(&info, &self.dev_root)
    }

    fn open_buffer(&self, name: &str) -> Result<Box<dyn DmaMemory>> {
        let info = udmabuf::find(&self.sysfs_root, name)?;
        Ok(Box::new(UdmaBuf::open(info, &self.dev_root, self.cache)?))
    }
}

/// A path is there (a dangling symlink counts: it names what is missing).
pub fn exists(p: &Path) -> bool {
    p.symlink_metadata().is_ok()
}
