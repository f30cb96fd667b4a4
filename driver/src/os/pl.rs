//! Is the PL alive? A register read on GP0 with the PL unprogrammed or unclocked never
//! completes and hangs the CPU, so this is checked before the first register access.
//!
//! - The FPGA manager's `state` (`/sys/class/fpga_manager/fpga0/state`) must be
//!   `operating`: the Zynq manager (drivers/fpga/zynq-fpga.c) says so when the devcfg's
//!   PCFG_DONE is set, i.e. a bitstream is loaded.
//! - FCLK0, the cores' clock, must run at the manifest's rate. Userspace reads it from the
//!   common clock framework's debugfs (`/sys/kernel/debug/clk/fclk0/clk_rate`, the Zynq
//!   clock controller's name for FCLK_CLK0 in mainline and linux-xlnx), and
//!   `clk_enable_count` must be at least 1: the kernel gates a clock nobody holds
//!   (`clk: Disabling unused clocks` at the end of boot), whatever the boot image set up.
//!   A consumer holds it: the overlay's `clocks = <&clkc 15>` node, or the clock
//!   controller's `fclk-enable = <0x1>` in the base tree. Reading the SLCR's
//!   FPGA0_CLK_CTRL through `/dev/mem` was the alternative; it needs the PS reference
//!   clock (a board constant) and says nothing about the gate's reference count.
//!
//! Needs debugfs mounted (`mount -t debugfs none /sys/kernel/debug`, CONFIG_DEBUG_FS).

use std::path::{Path, PathBuf};

use super::sysfs::{read_attr, read_int};
use crate::error::{DriverError, Result};

/// How far the measured rate may be from the manifest's: the clock framework rounds to
/// what the PLL and two 6-bit dividers give (IO PLL / 6 from a 33.33 MHz PS_CLK is
/// 166,666,665 Hz against the manifest's 166,666,666).
pub const CLOCK_TOLERANCE_PPM: u64 = 5_000;

/// Where to look.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlPaths {
    /// sysfs root (`/sys`): `class/fpga_manager/<manager>/state`.
    pub sysfs_root: PathBuf,
    /// debugfs root (`/sys/kernel/debug`): `clk/<clock>/clk_rate`.
    pub debugfs_root: PathBuf,
    /// The FPGA manager (`fpga0`).
    pub manager: String,
    /// The PL clock (`fclk0`).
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

    fn clock_dir(&self) -> PathBuf {
        self.debugfs_root.join("clk").join(&self.clock)
    }

    fn state_path(&self) -> PathBuf {
        self.sysfs_root
            .join("class/fpga_manager")
            .join(&self.manager)
            .join("state")
    }
}

/// What the PL looked like.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlStatus {
    /// The FPGA manager's state.
    pub state: String,
    /// FCLK0's rate in Hz.
    pub clock_hz: u64,
    /// FCLK0's enable count.
    pub enable_count: u64,
}

/// True if `measured` is within [`CLOCK_TOLERANCE_PPM`] of `expected`.
pub fn rate_matches(measured: u64, expected: u64) -> bool {
    let diff = measured.abs_diff(expected) as u128;
    diff * 1_000_000 <= expected as u128 * CLOCK_TOLERANCE_PPM as u128
}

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
    let dir = paths.clock_dir();
    let rate_path = dir.join("clk_rate");
    if !rate_path.exists() {
        return Err(DriverError::PlNotReady {
            what: format!("cannot read the PL clock: {} is missing", rate_path.display()),
            fix: "mount debugfs (`mount -t debugfs none /sys/kernel/debug`, kernel with CONFIG_DEBUG_FS) and run as root",
        });
    }
    let clock_hz = read_int(&rate_path, "a clock rate")?;
    let enable_count = read_int(&dir.join("clk_enable_count"), "an enable count")?;
    if enable_count == 0 {
        return Err(DriverError::PlNotReady {
            what: format!(
                "{} is not enabled (clk_enable_count 0): the kernel gates unused clocks at boot",
                paths.clock
            ),
            fix: "give it a consumer: the harrier overlay's clock node (`clocks = <&clkc 15>`), or `fclk-enable = <0x1>` on the base tree's clock controller",
        });
    }
    if !rate_matches(clock_hz, expected_hz) {
        return Err(DriverError::PlNotReady {
            what: format!(
                "{} runs at {clock_hz} Hz, the manifest's pl_clock_hz is {expected_hz}",
                paths.clock
            ),
            fix: "set the rate in the overlay (`assigned-clock-rates`) or the boot image's FCLK0, or load the manifest of the bitstream built for this rate",
        });
    }
    Ok(PlStatus {
        state,
        clock_hz,
        enable_count,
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
