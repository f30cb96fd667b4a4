//! The Harris core's emulation: the register file of `harrier_sim::regs` around a
//! pluggable [`FrameEngine`] that computes a frame's records, with its injectable faults.

use super::*;

/// Computes one frame's records from what came on the input stream (SPEC.md §9: a
/// function of the stream up to TLAST, the latched registers and FRAMES).
pub trait FrameEngine: Send {
    /// Runs one frame.
    fn run(&mut self, stream: &[u8], cfg: &Config, frame: u32) -> FrameOutput;

    /// Runs one frame with the core's per-cell thresholds in `grid`, adapted for the next
    /// (hw/SPEC.md §5b). An engine without the grid's adaptation runs [`FrameEngine::run`].
    fn run_adaptive(
        &mut self,
        grid: &mut harrier_sim::GridState,
        stream: &[u8],
        cfg: &Config,
        frame: u32,
    ) -> FrameOutput {
        let _ = grid;
        self.run(stream, cfg, frame)
    }
}

/// The bit-exact software model, `harrier_sim::model::run_stream`.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimEngine;

impl FrameEngine for SimEngine {
    fn run(&mut self, stream: &[u8], cfg: &Config, frame: u32) -> FrameOutput {
        harrier_sim::model::run_stream(stream, cfg, frame)
    }

    fn run_adaptive(
        &mut self,
        grid: &mut harrier_sim::GridState,
        stream: &[u8],
        cfg: &Config,
        frame: u32,
    ) -> FrameOutput {
        harrier_sim::model::run_stream_adaptive(grid, stream, cfg, frame)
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

/// Words of the register file: every offset of `harrier_sim::regs` (0x00..=0x40).
pub(super) const REGISTER_SLOTS: usize = 17;
const _: () =
    assert!(regs::REGISTERS[regs::REGISTERS.len() - 1].offset as usize / 4 < REGISTER_SLOTS);

/// The Harris core's register file as `harrier_sim::regs` defines it, around an engine.
#[derive(Debug, Clone)]
pub struct SimCore<E = SimEngine> {
    pub(super) engine: E,
    pub(super) regs: [u32; REGISTER_SLOTS],
    /// The per-cell thresholds, carried from frame to frame as the core's are.
    pub(super) grid: harrier_sim::GridState,
    pub(super) hang_next: bool,
    pub(super) overflow_next: bool,
    /// The frame in flight (BUSY): beats accepted, and whether its TLAST is still to come.
    pub(super) in_flight: Option<(usize, bool)>,
    /// After a SOFT_RESET with ENABLE set, the rest of the input transfer is dropped up
    /// to its TLAST, then the ABORTED record goes out: the beats of the frame so far.
    pub(super) drop_next: Option<usize>,
    pub(super) out: Option<Vec<u8>>,
}

impl Default for SimCore<SimEngine> {
    fn default() -> Self {
        SimCore::new(SimEngine)
    }
}

impl<E: FrameEngine> SimCore<E> {
    /// A core in its reset state, built with the per-cell grid (CAPS.GRID set).
    pub fn new(engine: E) -> Self {
        Self::with_caps(engine, regs::CAPS_VALUE | regs::CAPS_GRID)
    }

    /// A core in its reset state whose CAPS reads `caps`, the build a manifest lists:
    /// CAPS.GRID says whether it has the GRID register.
    pub fn with_caps(engine: E, caps: u32) -> Self {
        let mut regs = [0u32; REGISTER_SLOTS];
        for r in regs::REGISTERS {
            regs[(r.offset / 4) as usize] = r.reset;
        }
        regs[(hoff::CAPS / 4) as usize] = caps;
        SimCore {
            engine,
            regs,
            grid: harrier_sim::GridState::default(),
            hang_next: false,
            overflow_next: false,
            in_flight: None,
            drop_next: None,
            out: None,
        }
    }

    /// CAPS.GRID (CAPS is read-only): the build has the GRID register. Without it GRID
    /// ignores writes and reads 0, as `harris_core #(.GRID(0))`'s does.
    fn grid_built(&self) -> bool {
        self.get(hoff::CAPS) & regs::CAPS_GRID != 0
    }

    pub(super) fn get(&self, off: u32) -> u32 {
        self.regs[(off / 4) as usize]
    }

    pub(super) fn set(&mut self, off: u32, v: u32) {
        self.regs[(off / 4) as usize] = v;
    }

    /// Closes the frame in flight with an ABORTED end-of-frame record (it made no corner
    /// records here) and returns its bytes.
    pub(super) fn close_aborted(&mut self, beats: usize) -> Vec<u8> {
        // the RTL's grid unit starts its thresholds again after an aborted frame
        self.grid = harrier_sim::GridState::default();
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
            grid: harrier_sim::grid::from_register(self.get(hoff::GRID)),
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
        if r.offset == hoff::GRID && !self.grid_built() {
            return;
        }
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
        let out = self.engine.run_adaptive(&mut self.grid, data, &cfg, frame);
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
