//! Is the PL alive? A register read on GP0 with the PL unprogrammed or unclocked never
//! completes and hangs the CPU, so this is checked before the first register access.
//!
//! - The FPGA manager's `state` (`/sys/class/fpga_manager/fpga0/state`) must be
//!   `operating`: the Zynq manager (drivers/fpga/zynq-fpga.c) says so when the devcfg's
//!   PCFG_DONE is set, i.e. a bitstream is loaded.
//! - FCLK0, the cores' clock, must run at the manifest's rate and be enabled (the kernel
//!   gates a clock nobody holds, `clk: Disabling unused clocks` at the end of boot,
//!   whatever the boot image set up). Its rate is read from the first of, in order:
//!   1. ikwzm's fclkcfg (`/sys/class/fclkcfg/fclk0/{rate,enable}`, world-readable; the
//!      module is in bitstreams/linux/modules/fclkcfg, and the harrier overlays' clock node
//!      is its device, which also holds the clock enabled);
//!   2. linux-xlnx's `xlnx,fclk` driver (drivers/staging/fclk, CONFIG_XILINX_FCLK), which
//!      binds the same node, holds the clock and shows the rate in its `set_rate`
//!      attribute (`/sys/bus/platform/drivers/xlnx_fclk/*/set_rate`, world-readable);
//!   3. the common clock framework's debugfs (`/sys/kernel/debug/clk/fclk0/{clk_rate,
//!      clk_enable_count}`), root only: the fallback.
//!
//!   Reading the SLCR's FPGA0_CLK_CTRL through `/dev/mem` was the alternative; it needs
//!   root and the PS reference clock, and says nothing about who holds the gate.
//!   A rate that does not match is explained with the kernel's rounding
//!   ([`crate::fclk`]) where a known board's PLL gives it.

use std::io::ErrorKind;
use std::path::{Path, PathBuf};

use super::sysfs::{parse_int, read_attr, read_int};
use crate::error::{DriverError, Result};
use crate::fclk;

/// How far the measured rate may be from the manifest's: the clock framework rounds to
/// what the PLL and two 6-bit dividers give (IO PLL / 6 from a 33.33 MHz PS_CLK is
/// 166,666,665 Hz against the manifest's 166,666,666).
pub const CLOCK_TOLERANCE_PPM: u64 = 5_000;

/// fclkcfg's sysfs class (`/sys/class/fclkcfg/<clock>/rate`).
pub const FCLKCFG_CLASS: &str = "class/fclkcfg";
/// linux-xlnx's `xlnx,fclk` driver (`/sys/bus/platform/drivers/xlnx_fclk/<dev>/set_rate`).
pub const XLNX_FCLK_DRIVER: &str = "bus/platform/drivers/xlnx_fclk";

/// Where to look.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlPaths {
    /// sysfs root (`/sys`): `class/fpga_manager/<manager>/state`, `class/fclkcfg/<clock>`,
    /// `bus/platform/drivers/xlnx_fclk`.
    pub sysfs_root: PathBuf,
    /// debugfs root (`/sys/kernel/debug`): `clk/<clock>/clk_rate`.
    pub debugfs_root: PathBuf,
    /// The FPGA manager (`fpga0`).
    pub manager: String,
    /// The PL clock (`fclk0`: the clock controller's name, and the overlays' fclkcfg
    /// `device-name`).
    pub clock: String,
}

impl Default for PlPaths {
    fn default() -> Self {
        PlPaths::under(Path::new("/sys"))
    }
}

impl PlPaths {
    /// `fpga0` and `fclk0` under a sysfs root, with debugfs at `<sysfs_root>/kernel/debug`
    /// (where it is mounted on Linux; a fake tree in tests).
    pub fn under(sysfs_root: &Path) -> PlPaths {
        PlPaths {
            sysfs_root: sysfs_root.to_path_buf(),
            debugfs_root: sysfs_root.join("kernel/debug"),
            manager: "fpga0".into(),
            clock: "fclk0".into(),
        }
    }

    fn state_path(&self) -> PathBuf {
        self.sysfs_root
            .join("class/fpga_manager")
            .join(&self.manager)
            .join("state")
    }
}

/// Where the rate was read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockSource {
    /// fclkcfg's `rate` and `enable`.
    Fclkcfg,
    /// linux-xlnx's `xlnx,fclk` `set_rate` (that driver holds the clock enabled).
    XlnxFclk,
    /// debugfs's `clk_rate` and `clk_enable_count` (root only).
    Debugfs,
}

impl ClockSource {
    /// The attribute that says whether the clock is enabled.
    fn enable_attr(self) -> &'static str {
        match self {
            ClockSource::Fclkcfg => "enable",
            ClockSource::XlnxFclk => "(held by xlnx,fclk)",
            ClockSource::Debugfs => "clk_enable_count",
        }
    }

    /// A short name for reports.
    pub fn name(self) -> &'static str {
        match self {
            ClockSource::Fclkcfg => "fclkcfg",
            ClockSource::XlnxFclk => "xlnx,fclk",
            ClockSource::Debugfs => "debugfs",
        }
    }
}

/// What the PL looked like.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlStatus {
    /// The FPGA manager's state.
    pub state: String,
    /// FCLK0's rate in Hz.
    pub clock_hz: u64,
    /// FCLK0's enable count (fclkcfg says only enabled or not: 1 or 0; `xlnx,fclk` holds
    /// it: 1).
    pub enable_count: u64,
    /// Where the rate was read.
    pub source: ClockSource,
}

/// True if `measured` is within [`CLOCK_TOLERANCE_PPM`] of `expected`.
pub fn rate_matches(measured: u64, expected: u64) -> bool {
    let diff = measured.abs_diff(expected) as u128;
    diff * 1_000_000 <= expected as u128 * CLOCK_TOLERANCE_PPM as u128
}

/// One source's answer.
enum Reading {
    /// Not there (module not loaded, debugfs not mounted).
    Absent,
    /// There, but this user may not read it (EACCES).
    Denied(PathBuf),
    /// The rate in Hz and the enable count.
    Read(u64, u64),
}

fn read_source(rate_path: &Path, enable_path: Option<&Path>) -> Result<Reading> {
    let text = match std::fs::read_to_string(rate_path) {
        Ok(s) => s,
        Err(e) if e.kind() == ErrorKind::PermissionDenied => {
            return Ok(Reading::Denied(rate_path.into()))
        }
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(Reading::Absent),
        Err(e) => return Err(DriverError::io(rate_path, e)),
    };
    let rate = parse_int(&text).ok_or_else(|| DriverError::Parse {
        path: rate_path.into(),
        what: "a clock rate",
        value: text.trim().into(),
    })?;
    let enable = match enable_path {
        Some(p) => read_int(p, "an enable count")?,
        None => 1,
    };
    Ok(Reading::Read(rate, enable))
}

/// linux-xlnx's `xlnx,fclk` device for `clock` (its node's name ends with it:
/// `harrier-fclk0`), if that driver is there.
fn xlnx_fclk_rate_path(paths: &PlPaths) -> Option<PathBuf> {
    let dir = paths.sysfs_root.join(XLNX_FCLK_DRIVER);
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(&paths.clock))
        .map(|e| e.path().join("set_rate"))
        .collect();
    found.sort();
    found.into_iter().next()
}

/// Reads FCLK0's rate and enable count from the first source there (fclkcfg, then
/// `xlnx,fclk`, then debugfs); a source this user may not read is said so, with the fix.
pub fn read_clock(paths: &PlPaths) -> Result<(u64, u64, ClockSource)> {
    let fclkcfg = paths.sysfs_root.join(FCLKCFG_CLASS).join(&paths.clock);
    let debugfs = paths.debugfs_root.join("clk").join(&paths.clock);
    let xlnx = xlnx_fclk_rate_path(paths);
    let sources = [
        (
            ClockSource::Fclkcfg,
            Some(fclkcfg.join("rate")),
            Some(fclkcfg.join("enable")),
        ),
        (ClockSource::XlnxFclk, xlnx, None),
        (
            ClockSource::Debugfs,
            Some(debugfs.join("clk_rate")),
            Some(debugfs.join("clk_enable_count")),
        ),
    ];
    let mut denied = Vec::new();
    for (source, rate, enable) in sources {
        let Some(rate) = rate else { continue };
        match read_source(&rate, enable.as_deref())? {
            Reading::Read(hz, count) => return Ok((hz, count, source)),
            Reading::Denied(p) => denied.push(p.display().to_string()),
            Reading::Absent => {}
        }
    }
    Err(if denied.is_empty() {
        DriverError::PlNotReady {
            what: format!(
                "cannot read the PL clock: no {} (fclkcfg), no {} device, no {} (debugfs)",
                fclkcfg.display(),
                paths.sysfs_root.join(XLNX_FCLK_DRIVER).display(),
                debugfs.join("clk_rate").display()
            ),
            fix: INSTALL_FCLKCFG,
        }
    } else {
        DriverError::PlNotReady {
            what: format!(
                "cannot read the PL clock: permission denied on {} (debugfs is root only)",
                denied.join(", ")
            ),
            fix: INSTALL_FCLKCFG,
        }
    })
}

/// What gives an unprivileged user FCLK0's rate.
const INSTALL_FCLKCFG: &str = "install fclkcfg (bitstreams/linux/modules/fclkcfg: `insmod fclkcfg.ko` before the harrier overlay is applied; its fclk0 node makes /sys/class/fclkcfg/fclk0/rate, world-readable), or on linux-xlnx build CONFIG_XILINX_FCLK; only root can read debugfs (`mount -t debugfs none /sys/kernel/debug`)";

/// Checks that the PL is programmed and clocked at `expected_hz` (the manifest's
/// `pl_clock_hz`); every refusal says what to do.
pub fn check(paths: &PlPaths, expected_hz: u64) -> Result<PlStatus> {
    let state_path = paths.state_path();
    let state = read_attr(&state_path).map_err(|e| match e {
        DriverError::Io { .. } => DriverError::NotFound {
            kind: "FPGA manager",
            name: paths.manager.clone(),
            root: paths.sysfs_root.join("class/fpga_manager"),
        },
        e => e,
    })?;
    if state != "operating" {
        return Err(DriverError::PlNotReady {
            what: format!("FPGA manager {} is in state {state:?}", paths.manager),
            fix: "load the bitstream first (`harrier load`)",
        });
    }
    let (clock_hz, enable_count, source) = read_clock(paths)?;
    if enable_count == 0 {
        return Err(DriverError::PlNotReady {
            what: format!(
                "{} is not enabled ({} {} 0): the kernel gates unused clocks at boot",
                paths.clock,
                source.name(),
                source.enable_attr()
            ),
            fix: "give it a consumer: the harrier overlay's clock node (bound by fclkcfg, insert-enable = <1>, or linux-xlnx's xlnx,fclk), or `fclk-enable = <0x1>` on the base tree's clock controller",
        });
    }
    if !rate_matches(clock_hz, expected_hz) {
        let why = fclk::explain(clock_hz, expected_hz)
            .map(|w| format!("; {w}"))
            .unwrap_or_default();
        return Err(DriverError::PlNotReady {
            what: format!(
                "{} runs at {clock_hz} Hz ({}), the manifest's pl_clock_hz is {expected_hz}{why}",
                paths.clock,
                source.name()
            ),
            fix: "set the rate in the overlay (`assigned-clock-rates`, at least the PLL's rate / divisor rounded up) or the boot image's FCLK0, or load the manifest of the bitstream built for this rate",
        });
    }
    Ok(PlStatus {
        state,
        clock_hz,
        enable_count,
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_within_the_divider_rounding_match() {
        assert!(rate_matches(166_666_665, 166_666_666));
        assert!(rate_matches(166_666_667, 166_666_666));
        assert!(!rate_matches(100_000_000, 166_666_666));
        assert!(!rate_matches(200_000_000, 166_666_666));
        assert!(!rate_matches(0, 166_666_666));
    }
}
