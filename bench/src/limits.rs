//! The projection's three limits: frames/s is the least of what the PL, the board's DDR and
//! the A9 host allow. Each is arithmetic on counted quantities, written out; a limit with
//! nothing counted is null with its reason, never a made-up number.
//!
//! - **PL**: cores x clock / cycles per frame (the backend's cycle count).
//! - **DDR**: the board's peak DDR bandwidth (bus width x transfer rate, [`BOARDS`]) x
//!   [`DDR_EFFICIENCY`] / the bytes a frame moves: the input MM2S reads (width x height),
//!   the records S2MM writes (16 x (corners + 1), the corners the backend found), and the
//!   host's share: the pixels it copies into the u-dma-buf input buffer (read once and
//!   written once) and the records it decodes where S2MM wrote them (read once). The host
//!   path is the one the host counts were made on: the share of the frame they copy
//!   (`user_copy_bytes_per_frame` over the counted frame's pixels: 0 in place, 1 copied in);
//!   without counts, the copy `harrier run`/`serve` make today. The source's own write of
//!   the frame (a camera's DMA, a decoder) is left out: it is the same on either path.
//! - **host**: the A9's cycles per frame from counted work in `docs/bench/host-arm.json`
//!   (user-space instructions outside the model, cache lines cleaned and invalidated, and
//!   syscalls when the file counts them), each turned into cycles by a named assumption
//!   ([`ASSUMED_A9_IPC`], [`ASSUMED_CYCLES_PER_LINE`], [`ASSUMED_CYCLES_PER_SYSCALL`]), on
//!   the board's two A9 cores at its CPU clock. Without the file: null, "not counted".

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use harrier_sim::record::RECORD_BYTES;

/// A board's DDR and CPU, and where the figures come from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BoardDdr {
    /// The name `--projection-board` takes (the manifests' board names).
    pub name: &'static str,
    /// The PS DDR's data bus, bits.
    pub bus_bits: u32,
    /// Transfers per second (DDR3 at 533.33 MHz: 1,066.67 MT/s).
    pub transfers_per_s: f64,
    /// The A9's clock, Hz.
    pub cpu_hz: f64,
    /// Where the figures come from.
    pub source: &'static str,
}

impl BoardDdr {
    /// Peak bytes a second: bus width x transfer rate.
    pub fn peak_bytes_per_s(&self) -> f64 {
        self.bus_bits as f64 / 8.0 * self.transfers_per_s
    }
}

/// DDR3 at 533.33 MHz, two transfers a clock.
const DDR3_1066: f64 = 1_066_666_666.0;

/// The boards of bitstreams/build_bd.tcl. Peak only; "(check)" where the figure is not from
/// a primary source here.
pub const BOARDS: [BoardDdr; 5] = [
    BoardDdr {
        name: "pynq-z2",
        bus_bits: 16,
        transfers_per_s: DDR3_1066,
        cpu_hz: 650_000_000.0,
        source: "16-bit DDR3 (HARDWARE.md: ~2.1 GB/s peak); DDR3-1066 and the 650 MHz A9 from the PYNQ-Z2 reference manual (check)",
    },
    BoardDdr {
        name: "zedboard",
        bus_bits: 32,
        transfers_per_s: DDR3_1066,
        cpu_hz: 666_666_667.0,
        source: "32-bit DDR3 (HARDWARE.md: ~4.2 GB/s peak); DDR3-1066 and the 667 MHz A9 (check the board's manual)",
    },
    BoardDdr {
        name: "zybo-z7-20",
        bus_bits: 32,
        transfers_per_s: DDR3_1066,
        cpu_hz: 666_666_667.0,
        source: "32-bit DDR3L (HARDWARE.md: ~4.2 GB/s peak); DDR3-1066 and the 667 MHz A9 (check the board's manual)",
    },
    BoardDdr {
        name: "zc706",
        bus_bits: 32,
        transfers_per_s: DDR3_1066,
        cpu_hz: 800_000_000.0,
        source: "the PS's 32-bit DDR3 component memory, DDR3-1066, the -2 part's 800 MHz A9 (check: UG954; not in HARDWARE.md)",
    },
    BoardDdr {
        name: "mini-itx",
        bus_bits: 32,
        transfers_per_s: DDR3_1066,
        cpu_hz: 800_000_000.0,
        source: "the PS's 32-bit DDR3, DDR3-1066, the -2 part's 800 MHz A9 (check: Avnet's Mini-ITX 7Z100 manual; not in HARDWARE.md)",
    },
];

/// The board `--projection-board` names.
pub fn board(name: &str) -> Result<&'static BoardDdr> {
    match BOARDS.iter().find(|b| b.name == name) {
        Some(b) => Ok(b),
        None => bail!(
            "unknown --projection-board {name:?}: one of {}",
            BOARDS.iter().map(|b| b.name).collect::<Vec<_>>().join(", ")
        ),
    }
}

/// The share of peak DDR bandwidth assumed available: 1.0, i.e. peak (an upper bound; the
/// controller's refresh, bank conflicts and the A9's own traffic take part of it).
pub const DDR_EFFICIENCY: f64 = 1.0;
/// Instructions per A9 cycle assumed for the host's counted instructions.
pub const ASSUMED_A9_IPC: f64 = 1.0;
/// A9 cycles assumed per 32-byte cache line cleaned or invalidated (the L1 operation by MVA
/// and the L2C-310's by PA, inside u-dma-buf's sync ioctl).
pub const ASSUMED_CYCLES_PER_LINE: f64 = 50.0;
/// A9 cycles assumed per syscall (entry, exit, the UIO or ioctl work).
pub const ASSUMED_CYCLES_PER_SYSCALL: f64 = 1_000.0;
/// The A9 cores that feed the PL.
pub const HOST_CORES: f64 = 2.0;

/// `docs/bench/host-arm.json`: the host's counted work per frame on the A9 (made by
/// another command, named in its `command`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostCounts {
    /// `1241x376`.
    pub frame: String,
    /// Every user-space instruction per frame (the model included).
    pub user_instructions_per_frame: f64,
    /// The instructions outside the model: what the host still runs when the PL computes.
    pub outside_model_instructions_per_frame: f64,
    /// Cache lines cleaned per frame (the driver's `FrameReport::lines`).
    pub lines_cleaned_per_frame: f64,
    /// Cache lines invalidated per frame.
    pub lines_invalidated_per_frame: f64,
    /// Bytes user space copies per frame.
    pub user_copy_bytes_per_frame: f64,
    /// Syscalls per frame, if counted.
    #[serde(default)]
    pub syscalls_per_frame: Option<f64>,
    /// How it was measured.
    pub command: String,
}

impl HostCounts {
    /// The share of the frame's pixels the counted host path copies (0: in place, 1: the
    /// whole frame copied in), from the counted frame's size (`frame`, `WxH`).
    pub fn copied_share(&self) -> Result<f64> {
        let (w, h) = self
            .frame
            .split_once('x')
            .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
            .filter(|&(w, h)| w > 0 && h > 0)
            .with_context(|| format!("host counts: frame {:?} is not WxH", self.frame))?;
        let share = self.user_copy_bytes_per_frame / (w as f64 * h as f64);
        if !(0.0..=1.0).contains(&share) {
            bail!(
                "host counts: {} bytes copied of a {w}x{h} frame",
                self.user_copy_bytes_per_frame
            );
        }
        Ok(share)
    }

    /// Reads the file; `Ok(None)` if it is not there.
    pub fn load(path: &Path) -> Result<Option<HostCounts>> {
        match std::fs::read_to_string(path) {
            Ok(text) => {
                let h: HostCounts = serde_json::from_str(&text)
                    .with_context(|| format!("cannot use the host counts {}", path.display()))?;
                h.copied_share()
                    .with_context(|| format!("cannot use the host counts {}", path.display()))?;
                Ok(Some(h))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("cannot read {}", path.display())),
        }
    }
}

/// One limit: frames/s or null with the reason, and the arithmetic.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Limit {
    /// Frames/s this limit allows (null: not counted).
    pub fps: Option<f64>,
    /// The arithmetic, written out (or why there is none).
    pub arithmetic: String,
    /// Why `fps` is null.
    pub reason: Option<String>,
}

/// The three limits.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Limits {
    /// Cores x clock / cycles.
    pub pl: Limit,
    /// The board's DDR over the bytes a frame moves.
    pub ddr: Limit,
    /// The A9's counted work.
    pub host: Limit,
}

/// Bytes one frame moves through DDR.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DdrBytes {
    /// MM2S reads the input.
    pub mm2s_read: f64,
    /// S2MM writes the records.
    pub s2mm_write: f64,
    /// The host's share: the pixels it copies in (read once, written once) and the records
    /// it decodes where S2MM wrote them (read once).
    pub host_copy: f64,
    /// The sum.
    pub total: f64,
}

/// The bytes a frame of `pixels` with `corners` corners moves (mean values allowed) when
/// the host copies `copied_share` of its pixels in (0: in place, 1: copied).
pub fn ddr_bytes(pixels: f64, corners: f64, copied_share: f64) -> DdrBytes {
    let records = RECORD_BYTES as f64 * (corners + 1.0);
    let host_copy = 2.0 * copied_share * pixels + records;
    DdrBytes {
        mm2s_read: pixels,
        s2mm_write: records,
        host_copy,
        total: pixels + records + host_copy,
    }
}

/// The projection: the three limits, frames/s (their minimum over the counted ones) and
/// which binds.
pub fn project(
    cores: usize,
    clock_hz: f64,
    cycles: f64,
    pixels: f64,
    corners: f64,
    board: &BoardDdr,
    host: Option<&HostCounts>,
) -> (Limits, f64, &'static str) {
    let pl_fps = cores as f64 * clock_hz / cycles;
    let pl = Limit {
        fps: Some(pl_fps),
        arithmetic: format!(
            "{cores} x {clock_hz:.0} Hz / {cycles:.0} cycles = {pl_fps:.1} frames/s"
        ),
        reason: None,
    };
    // The host path of the counts (checked when they were loaded), else the copy path.
    let (share, path) = match host.map(|h| h.copied_share().unwrap_or(1.0)) {
        Some(0.0) => (0.0, "in place, as counted"),
        Some(s) if s < 1.0 => (s, "partly copied, as counted"),
        Some(s) => (s, "copied in, as counted"),
        None => (1.0, "copied in: no host counts"),
    };
    let b = ddr_bytes(pixels, corners, share);
    let bw = board.peak_bytes_per_s() * DDR_EFFICIENCY;
    let ddr_fps = bw / b.total;
    let ddr = Limit {
        fps: Some(ddr_fps),
        arithmetic: format!(
            "{}: {} bits x {:.2} MT/s = {:.1} MB/s peak x efficiency {DDR_EFFICIENCY} / ({:.0} MM2S + {:.0} S2MM + {:.0} host ({path}) = {:.0} bytes a frame) = {ddr_fps:.1} frames/s",
            board.name,
            board.bus_bits,
            board.transfers_per_s / 1e6,
            board.peak_bytes_per_s() / 1e6,
            b.mm2s_read,
            b.s2mm_write,
            b.host_copy,
            b.total
        ),
        reason: None,
    };
    let host = match host {
        None => Limit {
            fps: None,
            arithmetic: "not counted (no docs/bench/host-arm.json)".into(),
            reason: Some("not counted".into()),
        },
        Some(h) => {
            let lines = h.lines_cleaned_per_frame + h.lines_invalidated_per_frame;
            let sys = h.syscalls_per_frame.unwrap_or(0.0);
            let cyc = h.outside_model_instructions_per_frame / ASSUMED_A9_IPC
                + lines * ASSUMED_CYCLES_PER_LINE
                + sys * ASSUMED_CYCLES_PER_SYSCALL;
            let fps = HOST_CORES * board.cpu_hz / cyc;
            Limit {
                fps: Some(fps),
                arithmetic: format!(
                    "{HOST_CORES} A9 x {:.0} Hz / ({:.0} instructions / IPC {ASSUMED_A9_IPC} + {lines:.0} lines x {ASSUMED_CYCLES_PER_LINE} + {} syscalls x {ASSUMED_CYCLES_PER_SYSCALL} = {cyc:.0} cycles a frame, counted on {} by `{}`) = {fps:.1} frames/s",
                    board.cpu_hz,
                    h.outside_model_instructions_per_frame,
                    h.syscalls_per_frame.map_or("0 (not counted)".into(), |s| format!("{s:.0}")),
                    h.frame,
                    h.command
                ),
                reason: h
                    .syscalls_per_frame
                    .is_none()
                    .then(|| "syscalls not counted: left out (the limit is an upper bound)".into()),
            }
        }
    };
    let mut best = ("pl", pl_fps);
    for (name, l) in [("ddr", &ddr), ("host", &host)] {
        if let Some(f) = l.fps {
            if f < best.1 {
                best = (name, f);
            }
        }
    }
    (Limits { pl, ddr, host }, best.1, best.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pynq() -> &'static BoardDdr {
        board("pynq-z2").unwrap()
    }

    #[test]
    fn peak_bandwidths_are_bus_width_times_rate() {
        // 2 bytes x 1,066,666,666 T/s.
        assert_eq!(pynq().peak_bytes_per_s(), 2_133_333_332.0);
        assert_eq!(
            board("zedboard").unwrap().peak_bytes_per_s(),
            4_266_666_664.0
        );
        assert!(board("zynq").is_err());
    }

    #[test]
    fn a_kitti_frame_by_hand() {
        // 1241x376 = 466,616 pixels, 1,119 corners: records 16 x 1,120 = 17,920 bytes;
        // copied in, the host's share 2 x 466,616 + 17,920 = 951,152; total 1,435,688
        // bytes a frame. In place: 17,920, total 502,456.
        let b = ddr_bytes(466_616.0, 1119.0, 1.0);
        assert_eq!(
            (b.mm2s_read, b.s2mm_write, b.host_copy, b.total),
            (466_616.0, 17_920.0, 951_152.0, 1_435_688.0)
        );
        let b = ddr_bytes(466_616.0, 1119.0, 0.0);
        assert_eq!((b.host_copy, b.total), (17_920.0, 502_456.0));
        // PL: 5 x 166,666,666 / 467,926 = 1,780.91 frames/s; DDR on a PYNQ-Z2, no host
        // counts (the copy path): 2,133,333,332 / 1,435,688 = 1,485.93 frames/s: the DDR binds.
        let (l, fps, by) = project(5, 166_666_666.0, 467_926.0, 466_616.0, 1119.0, pynq(), None);
        assert!((l.pl.fps.unwrap() - 1780.9084).abs() < 1e-3, "{:?}", l.pl);
        assert!((l.ddr.fps.unwrap() - 1485.9310).abs() < 1e-3, "{:?}", l.ddr);
        assert!(l.ddr.arithmetic.contains("copied in: no host counts"));
        assert_eq!(l.host.fps, None);
        assert_eq!(l.host.reason.as_deref(), Some("not counted"));
        assert_eq!((fps, by), (l.ddr.fps.unwrap(), "ddr"));
        // On a ZedBoard (twice the bus): 2,971.9 frames/s of DDR; the PL binds.
        let (l, fps, by) = project(
            5,
            166_666_666.0,
            467_926.0,
            466_616.0,
            1119.0,
            board("zedboard").unwrap(),
            None,
        );
        assert!((l.ddr.fps.unwrap() - 2971.8620).abs() < 1e-3);
        assert_eq!((fps, by), (l.pl.fps.unwrap(), "pl"));
    }

    #[test]
    fn the_host_limit_from_counted_work() {
        let h = HostCounts {
            frame: "1241x376".into(),
            user_instructions_per_frame: 9e7,
            outside_model_instructions_per_frame: 1_000_000.0,
            lines_cleaned_per_frame: 14_582.0,
            lines_invalidated_per_frame: 18.0,
            user_copy_bytes_per_frame: 466_616.0,
            syscalls_per_frame: Some(10.0),
            command: "test".into(),
        };
        // 1,000,000 + 14,600 x 50 + 10 x 1,000 = 1,740,000 cycles; 2 x 650 MHz / that
        // = 747.13 frames/s: the host binds.
        let (l, fps, by) = project(
            5,
            166_666_666.0,
            467_926.0,
            466_616.0,
            1119.0,
            pynq(),
            Some(&h),
        );
        assert!(
            (l.host.fps.unwrap() - 747.1264).abs() < 1e-3,
            "{:?}",
            l.host
        );
        assert_eq!(l.host.reason, None);
        assert_eq!((fps, by), (l.host.fps.unwrap(), "host"));
        // Syscalls not counted: left out, and said so.
        let h = HostCounts {
            syscalls_per_frame: None,
            ..h
        };
        let (l, _, _) = project(
            5,
            166_666_666.0,
            467_926.0,
            466_616.0,
            1119.0,
            pynq(),
            Some(&h),
        );
        assert!((l.host.fps.unwrap() - 2.0 * 650e6 / 1_730_000.0).abs() < 1e-9);
        assert!(l.host.reason.unwrap().contains("syscalls not counted"));
        // The DDR limit follows the counted path: copied in (the whole frame), or in place,
        // where the PYNQ-Z2's DDR allows 2,133,333,332 / 502,456 = 4,245.8 frames/s.
        assert!((l.ddr.fps.unwrap() - 1485.9310).abs() < 1e-3, "{:?}", l.ddr);
        let h = HostCounts {
            user_copy_bytes_per_frame: 0.0,
            ..h
        };
        let (l, _, _) = project(
            5,
            166_666_666.0,
            467_926.0,
            466_616.0,
            1119.0,
            pynq(),
            Some(&h),
        );
        assert!((l.ddr.fps.unwrap() - 4245.8112).abs() < 1e-3, "{:?}", l.ddr);
        assert!(l.ddr.arithmetic.contains("in place, as counted"));
        // Counts that copy more than their frame, or name no frame size, are refused.
        let bad = HostCounts {
            user_copy_bytes_per_frame: 1e6,
            ..h.clone()
        };
        assert!(bad.copied_share().is_err());
        let bad = HostCounts {
            frame: "kitti".into(),
            ..h
        };
        assert!(bad.copied_share().is_err());
    }
}
