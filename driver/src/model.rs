//! The device model: a public fake of the board, like probe-rs's fake probe. It emulates
//! the AXI DMA (PG021 direct register mode) and the Harris core's registers
//! (`harrier_sim::regs`: reset values, RO/RW/W1C masks, unmapped offsets read 0, latched
//! configuration, FRAMES as the end-of-frame frame number), moves frames from emulated
//! DDR through a pluggable [`FrameEngine`] (by default `harrier_sim::model::run_stream`),
//! writes the records back, and raises UIO-style interrupts. Faults are injected with
//! [`DeviceModel::inject`].
//!
//! It implements [`Platform`], so everything above the OS layer runs on it unchanged:
//!
//! ```
//! use harrier_driver::{Board, Fault};
//! use harrier_sim::Config;
//!
//! let (mut board, model) = Board::open_model(1).unwrap();
//! let mut core = board.take_core(0).unwrap();
//! core.configure(&Config::new(64, 64)).unwrap();
//! let mut frame = vec![10u8; 64 * 64];
//! for y in 20..44 { for x in 20..44 { frame[y * 64 + x] = 200; } }
//! assert_eq!(core.run_frame(&frame).unwrap().corners.len(), 4);
//!
//! model.inject(0, Fault::CoreHang);
//! let mut opts = core.options();
//! opts.timeout = std::time::Duration::from_millis(20);
//! core.set_options(opts).unwrap();
//! assert!(core.run_frame(&frame).is_err()); // a timeout, and the core is reset
//! assert_eq!(core.run_frame(&frame).unwrap().corners.len(), 4);
//! ```

use std::collections::{HashSet, VecDeque};
use std::fmt;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use harrier_sim::model::FrameOutput;
use harrier_sim::record::flags;
use harrier_sim::regs::{self, bits as hbits, offset as hoff};
use harrier_sim::Config;

use crate::axi_dma::{bits as dbits, reg as dreg, Channel, DmaFault};
use crate::dmabuf::CACHE_LINE;
use crate::error::{DriverError, Result};
use crate::hal::{Direction, DmaMemory, Interrupt, Platform, RegisterWindow, UioHandle};
use crate::manifest::Manifest;

#[cfg(feature = "rtl")]
pub mod rtl;

pub mod cost {
    //! Markers around the device model's own work, for counting the host's instructions
    //! without the model's (`scripts/qemu-plugin/insncount.c` under qemu-arm: it counts
    //! the instructions executed between a call of [`harrier_model_enter`] and the
    //! matching [`harrier_model_leave`] apart). On a board there is no model: a register
    //! access is one load or store, a buffer sync one ioctl, an interrupt wait one
    //! `write` and one `read` of the UIO file. The pixels' copy into a buffer is the
    //! host's own work on a board too, so it stays outside.

    use std::sync::atomic::{AtomicU64, Ordering};

    static ENTERED: AtomicU64 = AtomicU64::new(0);
    static LEFT: AtomicU64 = AtomicU64::new(0);

    /// The model starts work for the host (a register access, a sync, a wait).
    #[no_mangle]
    #[inline(never)]
    pub extern "C" fn harrier_model_enter() {
        ENTERED.fetch_add(1, Ordering::Relaxed);
    }

    /// The model's work is done; the host's resumes.
    #[no_mangle]
    #[inline(never)]
    pub extern "C" fn harrier_model_leave() {
        LEFT.fetch_add(2, Ordering::Relaxed);
    }

    /// Times the model was entered (each one left again).
    pub fn entries() -> u64 {
        ENTERED.load(Ordering::Relaxed)
    }

    /// Enters the model until the guard drops.
    pub(crate) fn guard() -> Guard {
        harrier_model_enter();
        Guard
    }

    pub(crate) struct Guard;

    impl Drop for Guard {
        fn drop(&mut self) {
            harrier_model_leave();
        }
    }
}

/// What the PL did between frames, as the model counts it: whether each frame's input
/// was there when the core could take it, or the PL waited for the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlCounters {
    /// Frames whose input the core took.
    pub frames: u64,
    /// Frames whose input came after the core had finished the previous frame and sat
    /// idle: the PL waited for the host (the first frame after open or a DMA reset is
    /// not counted: there was no previous frame).
    pub input_waits: u64,
    /// The PL clock cycles the core sat idle in those waits (model time at the
    /// manifest's `pl_clock_hz`; zero when `input_waits` is).
    pub idle_cycles: u64,
    /// Frames whose records were ready with no S2MM transfer armed to take them (the
    /// core's output stream stalled for the host).
    pub output_waits: u64,
}

/// Computes one frame's records from what came on the input stream (SPEC.md §9: a
/// function of the stream up to TLAST, the latched registers and FRAMES).
pub trait FrameEngine: Send {
    /// Runs one frame.
    fn run(&mut self, stream: &[u8], cfg: &Config, frame: u32) -> FrameOutput;
}

/// The bit-exact software model, `harrier_sim::model::run_stream`.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimEngine;

impl FrameEngine for SimEngine {
    fn run(&mut self, stream: &[u8], cfg: &Config, frame: u32) -> FrameOutput {
        harrier_sim::model::run_stream(stream, cfg, frame)
    }
}

/// A fault that a core emulation may support.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoreFault {
    /// The next frame is accepted but never finishes (BUSY stays 1 until SOFT_RESET).
    Hang,
    /// The next frame ignores MAX_CORNERS.
    IgnoreMaxCorners,
}

/// The Harris core behind the model's register window: its registers and its streams.
/// [`SimCore`] is the register file of `harrier_sim::regs` around a [`FrameEngine`]; a
/// Verilated core can take its place.
pub trait CoreEmulator: Send {
    /// Reads a register (unmapped offsets read 0).
    fn read32(&mut self, offset: u32) -> u32;
    /// Writes a register (unmapped offsets and RO bits ignore writes).
    fn write32(&mut self, offset: u32, value: u32);
    /// True if the core accepts a frame now (CONTROL.ENABLE and not busy).
    fn ready(&mut self) -> bool;
    /// One whole input transfer (TLAST on its last byte). Returns the output stream up
    /// to its TLAST, or `None` if the core never finishes the frame.
    fn stream(&mut self, data: &[u8]) -> Option<Vec<u8>>;
    /// The level of the core's interrupt output.
    fn irq(&mut self) -> bool;
    /// Beats of an input transfer cut before its TLAST (an MM2S error): the frame stays in
    /// flight until more input or a SOFT_RESET.
    fn feed(&mut self, data: &[u8]) {
        let _ = data;
    }
    /// Output the core made outside [`CoreEmulator::stream`], up to its TLAST: the
    /// records of a frame a SOFT_RESET closed, ending with its ABORTED end-of-frame record.
    fn take_output(&mut self) -> Option<Vec<u8>> {
        None
    }
    /// Arms a fault for the next frame; false if this emulation cannot do it.
    fn inject(&mut self, fault: CoreFault) -> bool {
        let _ = fault;
        false
    }
}

/// The Harris core's register file as `harrier_sim::regs` defines it, around an engine.
#[derive(Debug, Clone)]
pub struct SimCore<E = SimEngine> {
    engine: E,
    regs: [u32; 16],
    hang_next: bool,
    overflow_next: bool,
    /// The frame in flight (BUSY): beats accepted, and whether its TLAST is still to come.
    in_flight: Option<(usize, bool)>,
    /// After a SOFT_RESET with ENABLE set, the rest of the input transfer is dropped up
    /// to its TLAST, then the ABORTED record goes out: the beats of the frame so far.
    drop_next: Option<usize>,
    out: Option<Vec<u8>>,
}

impl Default for SimCore<SimEngine> {
    fn default() -> Self {
        SimCore::new(SimEngine)
    }
}

impl<E: FrameEngine> SimCore<E> {
    /// A core in its reset state.
    pub fn new(engine: E) -> Self {
        let mut regs = [0u32; 16];
        for r in regs::REGISTERS {
            regs[(r.offset / 4) as usize] = r.reset;
        }
        SimCore {
            engine,
            regs,
            hang_next: false,
            overflow_next: false,
            in_flight: None,
            drop_next: None,
            out: None,
        }
    }

    fn get(&self, off: u32) -> u32 {
        self.regs[(off / 4) as usize]
    }

    fn set(&mut self, off: u32, v: u32) {
        self.regs[(off / 4) as usize] = v;
    }

    /// Closes the frame in flight with an ABORTED end-of-frame record (it made no corner
    /// records here) and returns its bytes.
    fn close_aborted(&mut self, beats: usize) -> Vec<u8> {
        let frame = self.get(hoff::FRAMES);
        let end = harrier_sim::record::EndOfFrame {
            frame,
            corners: 0,
            cycles: beats as u32,
            status: flags::ABORTED,
        };
        self.set(hoff::FRAMES, frame.wrapping_add(1));
        self.set(hoff::CORNERS, 0);
        self.set(hoff::DETECTED, 0);
        self.set(hoff::CYCLES, end.cycles);
        self.set(
            hoff::STATUS,
            hbits::STATUS_DONE | ((flags::ABORTED as u32) << hbits::STATUS_FLAGS_SHIFT),
        );
        end.encode().to_vec()
    }

    /// The configuration a frame starting now latches.
    pub fn latched_config(&self) -> Config {
        Config {
            width: self.get(hoff::WIDTH),
            height: self.get(hoff::HEIGHT),
            threshold: self.get(hoff::THRESHOLD),
            k: self.get(hoff::K),
            max_corners: self.get(hoff::MAX_CORNERS),
            // The core has no locator register: the RTL's fit.
            locator: harrier_sim::Locator::Fit,
        }
    }
}

impl<E: FrameEngine> CoreEmulator for SimCore<E> {
    fn read32(&mut self, offset: u32) -> u32 {
        match regs::by_offset(offset) {
            Some(r) => self.get(r.offset),
            None => 0,
        }
    }

    fn write32(&mut self, offset: u32, value: u32) {
        let Some(r) = regs::by_offset(offset) else {
            return;
        };
        if r.offset == hoff::CONTROL {
            if value & hbits::CONTROL_SOFT_RESET != 0 {
                self.hang_next = false;
                self.overflow_next = false;
                // Between frames nothing happens; a frame in flight is closed by an ABORTED
                // end-of-frame record (SPEC.md §6; it made no corner records here).
                if let Some((beats, open)) = self.in_flight.take() {
                    if open && value & hbits::CONTROL_ENABLE != 0 {
                        self.drop_next = Some(beats);
                    } else {
                        self.out = Some(self.close_aborted(beats));
                    }
                }
            }
            if value & hbits::CONTROL_CLEAR_COUNTERS != 0 {
                self.set(hoff::FRAMES, 0);
                self.set(hoff::SIZE_ERRORS, 0);
            }
            // SOFT_RESET and CLEAR_COUNTERS self-clear: they read 0.
            self.set(
                hoff::CONTROL,
                value & (hbits::CONTROL_ENABLE | hbits::CONTROL_IRQ_EN),
            );
            return;
        }
        let (wm, cm) = (r.write_mask(), r.clear_mask());
        let v = (self.get(r.offset) & !wm) | (value & wm);
        self.set(r.offset, v & !(value & cm));
    }

    fn ready(&mut self) -> bool {
        self.get(hoff::CONTROL) & hbits::CONTROL_ENABLE != 0
            && self.get(hoff::STATUS) & hbits::STATUS_BUSY == 0
    }

    fn stream(&mut self, data: &[u8]) -> Option<Vec<u8>> {
        if let Some(beats) = self.drop_next.take() {
            return Some(self.close_aborted(beats + data.len()));
        }
        let mut cfg = self.latched_config();
        let frame = self.get(hoff::FRAMES);
        if std::mem::take(&mut self.hang_next) {
            let st = self.get(hoff::STATUS) | hbits::STATUS_BUSY;
            self.set(hoff::STATUS, st);
            self.in_flight = Some((data.len(), false));
            return None;
        }
        if std::mem::take(&mut self.overflow_next) {
            cfg.max_corners = u32::MAX;
        }
        let out = self.engine.run(data, &cfg, frame);
        let status = out.end.status;
        self.set(hoff::FRAMES, frame.wrapping_add(1));
        self.set(hoff::CORNERS, out.end.corners);
        self.set(hoff::DETECTED, out.detected);
        self.set(hoff::CYCLES, out.end.cycles);
        if status & (flags::SHORT_FRAME | flags::LONG_FRAME) != 0 {
            let e = self.get(hoff::SIZE_ERRORS).wrapping_add(1);
            self.set(hoff::SIZE_ERRORS, e);
        }
        self.set(
            hoff::STATUS,
            hbits::STATUS_DONE | ((status as u32) << hbits::STATUS_FLAGS_SHIFT),
        );
        Some(out.bytes())
    }

    fn irq(&mut self) -> bool {
        self.get(hoff::STATUS) & hbits::STATUS_DONE != 0
            && self.get(hoff::CONTROL) & hbits::CONTROL_IRQ_EN != 0
    }

    fn feed(&mut self, data: &[u8]) {
        if let Some(beats) = &mut self.drop_next {
            *beats += data.len();
            return;
        }
        let st = self.get(hoff::STATUS) | hbits::STATUS_BUSY;
        self.set(hoff::STATUS, st);
        self.in_flight = Some((data.len(), true));
    }

    fn take_output(&mut self) -> Option<Vec<u8>> {
        self.out.take()
    }

    fn inject(&mut self, fault: CoreFault) -> bool {
        match fault {
            CoreFault::Hang => self.hang_next = true,
            CoreFault::IgnoreMaxCorners => self.overflow_next = true,
        }
        true
    }
}

/// A fault to inject into one core of the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The next transfer on `channel` ends with this DMASR error.
    DmaError {
        /// The channel that fails.
        channel: Channel,
        /// Which error bit.
        fault: DmaFault,
    },
    /// The core accepts the next frame and never finishes it.
    CoreHang,
    /// The next S2MM transfer ends `missing_bytes` early (S2MM_LENGTH says so).
    ShortS2mm {
        /// Bytes cut off the end of the record stream.
        missing_bytes: usize,
    },
    /// The core ignores MAX_CORNERS for the next frame (more records than the driver armed).
    CornerOverflow,
    /// An interrupt with no cause, the next time the DMA's interrupt is enabled.
    SpuriousInterrupt,
    /// The next DMA interrupt is lost (the level stays, the edge never reaches the CPU).
    MissedInterrupt,
    /// The DMA's soft reset never completes (DMACR.Reset reads 1) until
    /// [`DeviceModel::clear_faults`]: an AXI transaction the engine cannot finish.
    ResetStuck,
    /// ID and VERSION read these values until [`DeviceModel::clear_faults`].
    WrongIdentity {
        /// The ID register's value.
        id: u32,
        /// The VERSION register's value.
        version: u32,
    },
}

/// One register access the model saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Access {
    /// Which device.
    pub device: Device,
    /// True for a write.
    pub write: bool,
    /// The offset.
    pub offset: usize,
    /// The value read or written.
    pub value: u32,
}

/// The two register windows of a model core.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Device {
    /// The AXI DMA.
    Dma,
    /// The Harris core.
    Core,
}

#[derive(Debug, Default, Clone, Copy)]
struct Chan {
    cr: u32,
    sr: u32,
    addr: u32,
    addr_msb: u32,
    length: u32,
}

impl Chan {
    fn reset() -> Chan {
        Chan {
            cr: 0x0001_0000,
            sr: dbits::SR_HALTED,
            ..Chan::default()
        }
    }

    fn halted(&self) -> bool {
        self.sr & dbits::SR_HALTED != 0
    }

    fn error(&mut self, bit: u32) {
        self.sr |= bit | dbits::SR_ERR_IRQ | dbits::SR_HALTED;
        self.sr &= !dbits::SR_IDLE;
        self.cr &= !dbits::CR_RS;
    }

    fn complete(&mut self) {
        self.sr |= dbits::SR_IDLE | dbits::SR_IOC_IRQ;
    }

    fn line(&self) -> bool {
        self.sr & self.cr & dbits::SR_IRQ_ALL != 0
    }
}

#[derive(Debug, Default, Clone, Copy)]
struct Irq {
    enabled: bool,
    count: u32,
    spurious: bool,
    suppress: bool,
    swallowed: bool,
}

/// A buffer in the model's DDR, with what a cached, non-coherent CPU mapping of it would
/// hold, line by line ([`CACHE_LINE`]): a line the CPU wrote and did not clean could be
/// written back over what the device writes, or be missed by a device read; a line the
/// device wrote and the CPU did not invalidate may be a stale copy in the CPU's cache.
#[derive(Debug)]
struct Region {
    name: String,
    phys: u64,
    data: Vec<u8>,
    /// Per line: the CPU wrote it since the last sync for the device.
    cpu_dirty: Vec<bool>,
    /// Per line: the device wrote it since the last sync for the CPU.
    dev_dirty: Vec<bool>,
}

impl Region {
    fn new(name: String, phys: u64, size: usize) -> Region {
        let lines = size.div_ceil(CACHE_LINE);
        Region {
            name,
            phys,
            data: vec![0; size],
            cpu_dirty: vec![false; lines],
            dev_dirty: vec![false; lines],
        }
    }

    fn lines(off: usize, len: usize) -> Range<usize> {
        if len == 0 {
            return 0..0;
        }
        off / CACHE_LINE..(off + len).div_ceil(CACHE_LINE)
    }

    fn mark(flags: &mut [bool], off: usize, len: usize, value: bool) {
        flags[Self::lines(off, len)].fill(value);
    }

    fn any(flags: &[bool], off: usize, len: usize) -> bool {
        flags[Self::lines(off, len)].iter().any(|&f| f)
    }
}

#[derive(Debug, Default)]
struct Ddr {
    regions: Vec<Region>,
    violations: Vec<String>,
}

impl Ddr {
    fn find(&mut self, addr: u64, len: usize) -> Option<(&mut Region, usize)> {
        self.regions.iter_mut().find_map(|r| {
            let off = addr.checked_sub(r.phys)? as usize;
            (off.checked_add(len)? <= r.data.len()).then_some((r, off))
        })
    }
}

struct CoreState {
    mm2s: Chan,
    s2mm: Chan,
    s2mm_capacity: Option<usize>,
    /// The core's output not yet taken by S2MM, one transfer (up to TLAST) each: it
    /// stays in the core across a DMA reset.
    pending_out: VecDeque<Vec<u8>>,
    /// Output made by a register write (SOFT_RESET) is on the stream until then.
    out_due: Option<Instant>,
    stalled_in: Option<Vec<u8>>,
    scheduled: Option<(Instant, Channel)>,
    core: Box<dyn CoreEmulator>,
    irq: [Irq; 2],
    /// DMA errors to come, one transfer each, in the order injected.
    dma_faults: VecDeque<(Channel, DmaFault)>,
    short: Option<usize>,
    identity: Option<(u32, u32)>,
    reset_stuck: bool,
    log: VecDeque<Access>,
    length_mask: u32,
    latency: Duration,
    /// The core's time from its last input beat to its end-of-frame record.
    tail: Duration,
    /// The output of the frame in its tail, due then (the core is busy until then).
    held: Option<(Instant, Vec<u8>)>,
    /// The core finished a frame then and has had no input since.
    idle_since: Option<Instant>,
    pl: PlCounters,
    pl_hz: u64,
}

impl fmt::Debug for CoreState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("CoreState")
            .field("mm2s", &self.mm2s)
            .field("s2mm", &self.s2mm)
            .field("irq", &self.irq)
            .finish_non_exhaustive()
    }
}

const LOG_CAP: usize = 4096;

/// Model time for records a register write made to reach S2MM.
const OUT_LATENCY: Duration = Duration::from_micros(100);

impl CoreState {
    fn log(&mut self, device: Device, write: bool, offset: usize, value: u32) {
        if self.log.len() == LOG_CAP {
            self.log.pop_front();
        }
        self.log.push_back(Access {
            device,
            write,
            offset,
            value,
        });
    }

    fn dma_reset(&mut self) {
        if self.out_due.take().is_some() && self.s2mm_capacity.is_some() {
            // The reset terminates the stream S2MM is taking (PG021): the beats it took
            // are lost, the rest starts the next transfer.
            if let Some(out) = self.pending_out.front_mut() {
                let taken = (out.len() / 2) & !7;
                out.drain(..taken);
            }
        }
        self.mm2s = Chan::reset();
        self.s2mm = Chan::reset();
        self.s2mm_capacity = None;
        self.stalled_in = None;
        self.scheduled = None;
        self.idle_since = None;
    }

    /// The core takes input now: enabled, not busy, not in a frame's tail.
    fn core_ready(&mut self) -> bool {
        self.held.is_none() && self.core.ready()
    }

    /// The next instant the model has something to do by itself.
    fn next_event(&self) -> Option<Instant> {
        [
            self.scheduled.map(|s| s.0),
            self.held.as_ref().map(|h| h.0),
            self.out_due,
        ]
        .into_iter()
        .flatten()
        .min()
    }

    fn chan(&mut self, ch: Channel) -> &mut Chan {
        match ch {
            Channel::Mm2s => &mut self.mm2s,
            Channel::S2mm => &mut self.s2mm,
        }
    }

    fn read_dma(&mut self, off: usize) -> u32 {
        match off {
            dreg::MM2S_DMACR => self.mm2s.cr,
            dreg::MM2S_DMASR => self.mm2s.sr,
            dreg::MM2S_SA => self.mm2s.addr,
            dreg::MM2S_SA_MSB => self.mm2s.addr_msb,
            dreg::MM2S_LENGTH => self.mm2s.length,
            dreg::S2MM_DMACR => self.s2mm.cr,
            dreg::S2MM_DMASR => self.s2mm.sr,
            dreg::S2MM_DA => self.s2mm.addr,
            dreg::S2MM_DA_MSB => self.s2mm.addr_msb,
            dreg::S2MM_LENGTH => self.s2mm.length,
            _ => 0,
        }
    }

    fn write_dma(&mut self, off: usize, v: u32, ddr: &Mutex<Ddr>) {
        let ch = if off < dreg::S2MM_DMACR {
            Channel::Mm2s
        } else {
            Channel::S2mm
        };
        match off {
            dreg::MM2S_DMACR | dreg::S2MM_DMACR => {
                if v & dbits::CR_RESET != 0 {
                    if self.reset_stuck {
                        self.mm2s.cr |= dbits::CR_RESET;
                        self.s2mm.cr |= dbits::CR_RESET;
                    } else {
                        self.dma_reset();
                    }
                    return;
                }
                let c = self.chan(ch);
                c.cr = v & (dbits::CR_RS | dbits::SR_IRQ_ALL | 0xFFFF_0000);
                if v & dbits::CR_RS != 0 {
                    if c.sr & dbits::SR_ERR_ALL == 0 {
                        c.sr &= !dbits::SR_HALTED;
                    }
                } else {
                    c.sr |= dbits::SR_HALTED;
                }
            }
            dreg::MM2S_DMASR | dreg::S2MM_DMASR => {
                self.chan(ch).sr &= !(v & dbits::SR_IRQ_ALL);
            }
            dreg::MM2S_SA | dreg::S2MM_DA => self.chan(ch).addr = v,
            dreg::MM2S_SA_MSB | dreg::S2MM_DA_MSB => self.chan(ch).addr_msb = v,
            dreg::MM2S_LENGTH => {
                let len = v & self.length_mask;
                if self.mm2s.halted() || len == 0 {
                    return;
                }
                self.mm2s.length = len;
                self.mm2s.sr &= !dbits::SR_IDLE;
                self.scheduled = Some((Instant::now() + self.latency, Channel::Mm2s));
            }
            dreg::S2MM_LENGTH => {
                let len = v & self.length_mask;
                if self.s2mm.halted() || len == 0 {
                    return;
                }
                self.s2mm.length = len;
                self.s2mm.sr &= !dbits::SR_IDLE;
                self.s2mm_capacity = Some(len as usize);
                self.deliver(ddr);
            }
            _ => {}
        }
    }

    fn read_core(&mut self, off: usize) -> u32 {
        if let Some((id, version)) = self.identity {
            match off as u32 {
                hoff::ID => return id,
                hoff::VERSION => return version,
                _ => {}
            }
        }
        if off % 4 != 0 || off >= regs::WINDOW_BYTES as usize {
            return 0;
        }
        self.core.read32(off as u32)
    }

    /// Lets model time pass: a scheduled MM2S transfer happens once it is due, a stalled
    /// one once the core is ready.
    fn advance(&mut self, ddr: &Mutex<Ddr>) {
        if self.out_due.is_some_and(|at| Instant::now() >= at) {
            self.out_due = None;
            self.deliver(ddr);
        }
        if let Some((at, _)) = self.scheduled {
            if Instant::now() >= at {
                self.scheduled = None;
                self.run_mm2s(ddr);
            }
        }
        if self.held.as_ref().is_some_and(|h| Instant::now() >= h.0) {
            let (due, out) = self.held.take().expect("checked");
            self.queue_output(out, ddr);
            if self.stalled_in.is_none() && self.scheduled.is_none() {
                self.idle_since = Some(due);
            }
        }
        if self.stalled_in.is_some() && self.core_ready() {
            let data = self.stalled_in.take().expect("checked");
            self.feed(&data, ddr);
        }
    }

    fn run_mm2s(&mut self, ddr: &Mutex<Ddr>) {
        let addr = self.mm2s.addr as u64 | (self.mm2s.addr_msb as u64) << 32;
        let len = self.mm2s.length as usize;
        let data = {
            let mut d = lock(ddr);
            match d.find(addr, len) {
                None => None,
                Some((r, off)) => {
                    let stale = Region::any(&r.cpu_dirty, off, len).then(|| r.name.clone());
                    let data = r.data[off..off + len].to_vec();
                    if let Some(name) = stale {
                        d.violations
                            .push(format!("MM2S read {name} before sync_for_device"));
                    }
                    Some(data)
                }
            }
        };
        if let Some(&(Channel::Mm2s, fault)) = self.dma_faults.front() {
            // The error comes mid-transfer: the core has taken the first beats (fewer than
            // the rows any corner needs) and its frame stays in flight, with no TLAST.
            self.dma_faults.pop_front();
            if let Some(data) = data.filter(|_| self.core_ready()) {
                self.core.feed(&data[..(data.len() / 2).min(64)]);
            }
            self.mm2s.error(fault.bit());
            return;
        }
        match data {
            None => self.mm2s.error(dbits::SR_DMA_DEC_ERR),
            Some(data) if self.core_ready() => self.feed(&data, ddr),
            Some(data) => self.stalled_in = Some(data),
        }
    }

    fn feed(&mut self, data: &[u8], ddr: &Mutex<Ddr>) {
        let now = Instant::now();
        self.mm2s.complete();
        self.pl.frames += 1;
        if let Some(t) = self.idle_since.take() {
            self.pl.input_waits += 1;
            let ns = now.saturating_duration_since(t).as_nanos() as u64;
            self.pl.idle_cycles += (ns as u128 * self.pl_hz as u128 / 1_000_000_000) as u64;
        }
        if let Some(out) = self.core.stream(data) {
            if self.tail.is_zero() {
                self.queue_output(out, ddr);
                self.idle_since = Some(now);
            } else {
                self.held = Some((now + self.tail, out));
            }
        }
    }

    fn queue_output(&mut self, out: Vec<u8>, ddr: &Mutex<Ddr>) {
        if !out.is_empty() {
            if self.s2mm_capacity.is_none() {
                self.pl.output_waits += 1;
            }
            self.pending_out.push_back(out);
            self.deliver(ddr);
        }
    }

    fn write_core(&mut self, off: usize, value: u32, ddr: &Mutex<Ddr>) {
        self.core.write32(off as u32, value);
        if let Some(out) = self.core.take_output() {
            self.out_due = Some(Instant::now() + OUT_LATENCY);
            self.queue_output(out, ddr);
        }
    }

    fn deliver(&mut self, ddr: &Mutex<Ddr>) {
        let Some(cap) = self.s2mm_capacity.filter(|_| self.out_due.is_none()) else {
            return;
        };
        if let Some(&(Channel::S2mm, fault)) = self.dma_faults.front() {
            // S2MM halts on the error without taking the stream: it stays in the core.
            if !self.pending_out.is_empty() {
                self.s2mm_capacity = None;
                self.dma_faults.pop_front();
                self.s2mm.error(fault.bit());
            }
            return;
        }
        let Some(mut out) = self.pending_out.pop_front() else {
            return;
        };
        self.s2mm_capacity = None;
        if let Some(missing) = self.short.take() {
            out.truncate(out.len().saturating_sub(missing));
        }
        let n = out.len().min(cap);
        let addr = self.s2mm.addr as u64 | (self.s2mm.addr_msb as u64) << 32;
        {
            let mut d = lock(ddr);
            match d.find(addr, n) {
                None => {
                    drop(d);
                    self.s2mm.error(dbits::SR_DMA_DEC_ERR);
                    return;
                }
                Some((r, off)) => {
                    r.data[off..off + n].copy_from_slice(&out[..n]);
                    Region::mark(&mut r.dev_dirty, off, n, true);
                    if Region::any(&r.cpu_dirty, off, n) {
                        let name = r.name.clone();
                        d.violations.push(format!(
                            "S2MM wrote over lines of {name} the CPU dirtied (no sync for the device)"
                        ));
                    }
                }
            }
        }
        self.s2mm.length = n as u32;
        if out.len() > cap {
            // A packet longer than S2MM_LENGTH.
            self.s2mm.error(dbits::SR_DMA_INT_ERR);
        } else {
            self.s2mm.complete();
        }
    }

    /// Evaluates the interrupt lines as `uio_pdrv_genirq` sees them; true if one fired.
    fn update_irqs(&mut self) -> bool {
        let lines = [self.mm2s.line() || self.s2mm.line(), self.core.irq()];
        let mut fired = false;
        for (irq, line) in self.irq.iter_mut().zip(lines) {
            if !line {
                irq.swallowed = false;
            }
            if !irq.enabled {
                continue;
            }
            if irq.spurious {
                irq.spurious = false;
            } else if !line || irq.swallowed {
                continue;
            } else if irq.suppress {
                irq.suppress = false;
                irq.swallowed = true;
                continue;
            }
            irq.count = irq.count.wrapping_add(1);
            irq.enabled = false;
            fired = true;
        }
        fired
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The PL as the FPGA manager and the clock framework report it.
#[derive(Debug, Clone)]
struct PlState {
    state: String,
    clock_hz: u64,
}

impl PlState {
    /// A register access completes (on a board: does not hang the CPU).
    fn alive(&self) -> bool {
        self.state == "operating" && self.clock_hz > 0
    }
}

#[derive(Debug)]
struct Slot {
    state: Mutex<CoreState>,
    cond: Condvar,
    ddr: Arc<Mutex<Ddr>>,
    pl: Arc<Mutex<PlState>>,
    dma_uio: String,
    core_uio: String,
}

impl Slot {
    /// False, with a violation recorded, if the PL is down: on a board the access would
    /// hang the CPU.
    fn pl_alive(&self, name: &str, offset: usize) -> bool {
        if lock(&self.pl).alive() {
            return true;
        }
        lock(&self.ddr).violations.push(format!(
            "{name}: register {offset:#x} accessed with the PL unprogrammed or unclocked (a hang on a board)"
        ));
        false
    }

    fn with<R>(&self, f: impl FnOnce(&mut CoreState, &Mutex<Ddr>) -> R) -> R {
        let mut st = lock(&self.state);
        st.advance(&self.ddr);
        let r = f(&mut st, &self.ddr);
        st.advance(&self.ddr);
        if st.update_irqs() {
            self.cond.notify_all();
        }
        r
    }
}

#[derive(Debug)]
struct Shared {
    slots: Vec<Arc<Slot>>,
    ddr: Arc<Mutex<Ddr>>,
    open: Arc<Mutex<HashSet<String>>>,
    pl: Arc<Mutex<PlState>>,
}

/// The emulated board. Cheap to clone: clones share the same devices, so a test keeps
/// one to inject faults while the driver owns the cores.
#[derive(Debug, Clone)]
pub struct DeviceModel {
    shared: Arc<Shared>,
}

/// Physical address of the model's first DMA buffer.
pub const DDR_BASE: u64 = 0x1000_0000;

impl DeviceModel {
    /// A model of the manifest's cores, each a [`SimCore`] (harrier-sim's bit-exact model).
    pub fn new(manifest: &Manifest) -> DeviceModel {
        Self::with_cores(manifest, |_| Box::new(SimCore::default()))
    }

    /// A model whose cores come from `make` (called with the core index), e.g. a
    /// Verilated core behind the same register window.
    pub fn with_cores(
        manifest: &Manifest,
        mut make: impl FnMut(usize) -> Box<dyn CoreEmulator>,
    ) -> DeviceModel {
        let ddr = Arc::new(Mutex::new(Ddr::default()));
        let pl = Arc::new(Mutex::new(PlState {
            state: "operating".into(),
            clock_hz: manifest.pl_clock_hz,
        }));
        let mut phys = DDR_BASE;
        let slots = manifest
            .cores
            .iter()
            .enumerate()
            .map(|(i, e)| {
                for (name, size) in [
                    (&e.input_buffer, e.input_bytes),
                    (&e.output_buffer, e.output_bytes),
                ] {
                    lock(&ddr)
                        .regions
                        .push(Region::new(name.clone(), phys, size));
                    phys += (size as u64).div_ceil(0x1000) * 0x1000;
                }
                Arc::new(Slot {
                    state: Mutex::new(CoreState {
                        mm2s: Chan::reset(),
                        s2mm: Chan::reset(),
                        s2mm_capacity: None,
                        pending_out: VecDeque::new(),
                        out_due: None,
                        stalled_in: None,
                        scheduled: None,
                        core: make(i),
                        irq: [Irq::default(); 2],
                        dma_faults: VecDeque::new(),
                        short: None,
                        identity: None,
                        reset_stuck: false,
                        log: VecDeque::new(),
                        length_mask: ((1u64 << e.dma_length_bits) - 1) as u32,
                        latency: Duration::from_micros(200),
                        tail: Duration::ZERO,
                        held: None,
                        idle_since: None,
                        pl: PlCounters::default(),
                        pl_hz: manifest.pl_clock_hz,
                    }),
                    cond: Condvar::new(),
                    ddr: ddr.clone(),
                    pl: pl.clone(),
                    dma_uio: e.dma_uio.clone(),
                    core_uio: e.core_uio.clone(),
                })
            })
            .collect();
        DeviceModel {
            shared: Arc::new(Shared {
                slots,
                ddr,
                open: Arc::new(Mutex::new(HashSet::new())),
                pl,
            }),
        }
    }

    fn slot(&self, core: usize) -> &Arc<Slot> {
        &self.shared.slots[core]
    }

    /// Injects a fault into core `core` (one-shot, except [`Fault::WrongIdentity`]; DMA
    /// errors queue: injected twice, the next two transfers on their channels fail).
    ///
    /// # Panics
    /// If `core` is out of range.
    pub fn inject(&self, core: usize, fault: Fault) {
        self.slot(core).with(|st, _| match fault {
            Fault::DmaError { channel, fault } => st.dma_faults.push_back((channel, fault)),
            Fault::CoreHang => {
                st.core.inject(CoreFault::Hang);
            }
            Fault::CornerOverflow => {
                st.core.inject(CoreFault::IgnoreMaxCorners);
            }
            Fault::ShortS2mm { missing_bytes } => st.short = Some(missing_bytes),
            Fault::SpuriousInterrupt => st.irq[0].spurious = true,
            Fault::MissedInterrupt => st.irq[0].suppress = true,
            Fault::WrongIdentity { id, version } => st.identity = Some((id, version)),
            Fault::ResetStuck => st.reset_stuck = true,
        });
    }

    /// Removes every fault not yet triggered, and a wrong identity.
    pub fn clear_faults(&self, core: usize) {
        self.slot(core).with(|st, _| {
            st.dma_faults.clear();
            st.short = None;
            st.identity = None;
            if st.reset_stuck {
                st.reset_stuck = false;
                st.dma_reset();
            }
            st.irq[0].spurious = false;
            st.irq[0].suppress = false;
        });
    }

    /// Sets what the FPGA manager's `state` and FCLK0's rate read (default `operating`
    /// and the manifest's `pl_clock_hz`). With the PL down, a register access records a
    /// violation and reads 0: on a board it would hang the CPU.
    pub fn set_pl(&self, state: &str, clock_hz: u64) {
        *lock(&self.shared.pl) = PlState {
            state: state.into(),
            clock_hz,
        };
    }

    /// How long the DMA takes to move a frame (model time; default 200 µs).
    pub fn set_latency(&self, core: usize, latency: Duration) {
        self.slot(core).with(|st, _| st.latency = latency);
    }

    /// How long the core takes from a frame's last input beat to its end-of-frame record
    /// (model time; default 0: the records come with the last beat). While a frame is in
    /// its tail the core takes no input: a transfer armed then waits, as on the board,
    /// where the core is BUSY until the frame's records are out.
    pub fn set_tail(&self, core: usize, tail: Duration) {
        self.slot(core).with(|st, _| st.tail = tail);
    }

    /// What the PL of core `core` did between frames ([`PlCounters`]).
    pub fn pl_counters(&self, core: usize) -> PlCounters {
        self.slot(core).with(|st, _| st.pl)
    }

    /// Writes `data` into a buffer at `offset` as a device would (a camera's DMA): no CPU
    /// cache line is involved, so nothing needs cleaning before the harrier DMA reads it
    /// (for [`crate::Core::submit_in_place`]).
    pub fn device_write(&self, buffer: &str, offset: usize, data: &[u8]) -> Result<()> {
        let _model = cost::guard();
        let mut d = lock(&self.shared.ddr);
        let r = d
            .regions
            .iter_mut()
            .find(|r| r.name == buffer)
            .ok_or_else(|| not_found("u-dma-buf buffer", buffer))?;
        let end = offset
            .checked_add(data.len())
            .filter(|&e| e <= r.data.len())
            .ok_or_else(|| DriverError::BufferTooSmall {
                buffer: buffer.into(),
                needed: offset.saturating_add(data.len()),
                size: r.data.len(),
            })?;
        r.data[offset..end].copy_from_slice(data);
        Ok(())
    }

    /// The register accesses of core `core` so far (the last 4096), and clears the log.
    pub fn take_log(&self, core: usize) -> Vec<Access> {
        self.slot(core).with(|st, _| st.log.drain(..).collect())
    }

    /// Reads a register of a model core directly (bypassing the driver, not logged).
    pub fn peek(&self, core: usize, device: Device, offset: usize) -> u32 {
        self.slot(core).with(|st, _| match device {
            Device::Dma => st.read_dma(offset),
            Device::Core => st.read_core(offset),
        })
    }

    /// Cache-maintenance mistakes the model saw (a DMA read of memory the CPU wrote
    /// without a sync for the device, a CPU read of memory the DMA wrote without a sync
    /// for the CPU). A correct driver leaves this empty.
    pub fn violations(&self) -> Vec<String> {
        lock(&self.shared.ddr).violations.clone()
    }

    /// The devices and buffers open now (a dropped `Core` leaves nothing open).
    pub fn open_devices(&self) -> Vec<String> {
        let mut v: Vec<_> = lock(&self.shared.open).iter().cloned().collect();
        v.sort();
        v
    }

    fn claim(&self, name: &str) -> Result<Arc<Claim>> {
        let mut open = lock(&self.shared.open);
        if !open.insert(name.to_string()) {
            return Err(DriverError::Busy { name: name.into() });
        }
        Ok(Arc::new(Claim {
            open: self.shared.open.clone(),
            name: name.into(),
        }))
    }
}

/// Ownership of one model device; released on drop.
#[derive(Debug)]
struct Claim {
    open: Arc<Mutex<HashSet<String>>>,
    name: String,
}

impl Drop for Claim {
    fn drop(&mut self) {
        lock(&self.open).remove(&self.name);
    }
}

fn not_found(kind: &'static str, name: &str) -> DriverError {
    DriverError::NotFound {
        kind,
        name: name.into(),
        root: PathBuf::from("<device model>"),
    }
}

impl Platform for DeviceModel {
    fn check_pl(&self, expected_hz: u64) -> Result<()> {
        let pl = lock(&self.shared.pl).clone();
        if pl.state != "operating" {
            return Err(DriverError::PlNotReady {
                what: format!("FPGA manager fpga0 is in state {:?}", pl.state),
                fix: "load the bitstream first (`harrier load`)",
            });
        }
        if !crate::os::pl::rate_matches(pl.clock_hz, expected_hz) {
            return Err(DriverError::PlNotReady {
                what: format!(
                    "fclk0 runs at {} Hz, the manifest's pl_clock_hz is {expected_hz}",
                    pl.clock_hz
                ),
                fix: "set FCLK0's rate (overlay `assigned-clock-rates`)",
            });
        }
        Ok(())
    }

    fn open_uio(&self, name: &str) -> Result<UioHandle> {
        let (slot, device, line) = self
            .shared
            .slots
            .iter()
            .find_map(|s| {
                if s.dma_uio == name {
                    Some((s, Device::Dma, 0))
                } else if s.core_uio == name {
                    Some((s, Device::Core, 1))
                } else {
                    None
                }
            })
            .ok_or_else(|| not_found("UIO device", name))?;
        let claim = self.claim(name)?;
        let seen = slot.with(|st, _| st.irq[line].count);
        Ok(UioHandle {
            regs: Box::new(ModelWindow {
                slot: slot.clone(),
                device,
                name: name.into(),
                _claim: claim.clone(),
            }),
            irq: Box::new(ModelIrq {
                slot: slot.clone(),
                line,
                seen,
                _claim: claim,
            }),
        })
    }

    fn open_buffer(&self, name: &str) -> Result<Box<dyn DmaMemory>> {
        let (phys, size) = lock(&self.shared.ddr)
            .regions
            .iter()
            .find(|r| r.name == name)
            .map(|r| (r.phys, r.data.len()))
            .ok_or_else(|| not_found("u-dma-buf buffer", name))?;
        let claim = self.claim(name)?;
        Ok(Box::new(ModelBuffer {
            ddr: self.shared.ddr.clone(),
            name: name.into(),
            phys,
            size,
            _claim: claim,
        }))
    }
}

/// A model core's register window.
#[derive(Debug)]
struct ModelWindow {
    slot: Arc<Slot>,
    device: Device,
    name: String,
    _claim: Arc<Claim>,
}

impl RegisterWindow for ModelWindow {
    fn name(&self) -> &str {
        &self.name
    }

    fn size(&self) -> usize {
        match self.device {
            Device::Dma => 0x1_0000,
            Device::Core => regs::WINDOW_BYTES as usize,
        }
    }

    fn read32(&self, offset: usize) -> u32 {
        let _model = cost::guard();
        assert!(
            offset % 4 == 0 && offset < self.size(),
            "{}: offset {offset:#x}",
            self.name
        );
        if !self.slot.pl_alive(&self.name, offset) {
            return 0;
        }
        self.slot.with(|st, _| {
            let v = match self.device {
                Device::Dma => st.read_dma(offset),
                Device::Core => st.read_core(offset),
            };
            st.log(self.device, false, offset, v);
            v
        })
    }

    fn write32(&self, offset: usize, value: u32) {
        let _model = cost::guard();
        assert!(
            offset % 4 == 0 && offset < self.size(),
            "{}: offset {offset:#x}",
            self.name
        );
        if !self.slot.pl_alive(&self.name, offset) {
            return;
        }
        self.slot.with(|st, ddr| {
            st.log(self.device, true, offset, value);
            match self.device {
                Device::Dma => st.write_dma(offset, value, ddr),
                Device::Core => st.write_core(offset, value, ddr),
            }
        })
    }
}

/// A model core's interrupt, as `uio_pdrv_genirq` gives it.
#[derive(Debug)]
struct ModelIrq {
    slot: Arc<Slot>,
    line: usize,
    seen: u32,
    _claim: Arc<Claim>,
}

impl Interrupt for ModelIrq {
    fn enable(&mut self) -> Result<()> {
        let _model = cost::guard();
        self.slot.with(|st, _| st.irq[self.line].enabled = true);
        Ok(())
    }

    fn wait(&mut self, timeout: Duration) -> Result<Option<u32>> {
        let _model = cost::guard();
        let deadline = Instant::now() + timeout;
        let slot = &*self.slot;
        let mut st = lock(&slot.state);
        loop {
            st.advance(&slot.ddr);
            if st.update_irqs() {
                slot.cond.notify_all();
            }
            let count = st.irq[self.line].count;
            if count != self.seen {
                self.seen = count;
                return Ok(Some(count));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            let until = match st.next_event() {
                Some(at) if at > now => at.min(deadline),
                Some(_) => now + Duration::from_micros(10),
                None => deadline,
            };
            st = slot
                .cond
                .wait_timeout(st, until.saturating_duration_since(now))
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }
}

/// A region of the model's DDR.
#[derive(Debug)]
struct ModelBuffer {
    ddr: Arc<Mutex<Ddr>>,
    name: String,
    phys: u64,
    size: usize,
    _claim: Arc<Claim>,
}

impl ModelBuffer {
    fn region<'a>(&self, d: &'a mut Ddr) -> &'a mut Region {
        d.regions
            .iter_mut()
            .find(|r| r.phys == self.phys)
            .expect("regions are never removed")
    }
}

impl DmaMemory for ModelBuffer {
    fn name(&self) -> &str {
        &self.name
    }

    fn phys_addr(&self) -> u64 {
        self.phys
    }

    fn size(&self) -> usize {
        self.size
    }

    fn read(&self, offset: usize, out: &mut [u8]) -> Result<()> {
        // The copy is the host's (a memcpy from the mapping on a board); the checks are
        // the model's.
        let model = cost::guard();
        let mut d = lock(&self.ddr);
        let r = self.region(&mut d);
        let stale = Region::any(&r.dev_dirty, offset, out.len());
        drop(model);
        out.copy_from_slice(&r.data[offset..offset + out.len()]);
        let _model = cost::guard();
        if stale {
            d.violations
                .push(format!("CPU read {} before sync_for_cpu", self.name));
        }
        drop(d);
        Ok(())
    }

    fn read_in_place(&self, offset: usize, len: usize, f: &mut dyn FnMut(&[u8])) -> Result<usize> {
        // As `read`, but `f` reads the region where it is (the mapping's bytes on a
        // board); the lock and the checks are the model's.
        let model = cost::guard();
        let mut d = lock(&self.ddr);
        let r = self.region(&mut d);
        let stale = Region::any(&r.dev_dirty, offset, len);
        drop(model);
        f(&r.data[offset..offset + len]);
        let _model = cost::guard();
        if stale {
            d.violations
                .push(format!("CPU read {} before sync_for_cpu", self.name));
        }
        drop(d);
        Ok(0)
    }

    fn write(&mut self, offset: usize, data: &[u8]) -> Result<()> {
        let model = cost::guard();
        let mut d = lock(&self.ddr);
        let r = self.region(&mut d);
        drop(model);
        r.data[offset..offset + data.len()].copy_from_slice(data);
        let _model = cost::guard();
        Region::mark(&mut r.cpu_dirty, offset, data.len(), true);
        drop(d);
        Ok(())
    }

    fn sync_for_device(&mut self, offset: usize, len: usize, _dir: Direction) -> Result<()> {
        let _model = cost::guard();
        let mut d = lock(&self.ddr);
        let r = self.region(&mut d);
        // A clean (to the device) or an invalidate (before it writes): no dirty line left.
        Region::mark(&mut r.cpu_dirty, offset, len, false);
        Ok(())
    }

    fn sync_for_cpu(&mut self, offset: usize, len: usize) -> Result<()> {
        let _model = cost::guard();
        let mut d = lock(&self.ddr);
        let r = self.region(&mut d);
        Region::mark(&mut r.dev_dirty, offset, len, false);
        Ok(())
    }
}
