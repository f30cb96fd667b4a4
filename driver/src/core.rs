//! A [`Core`]: one AXI DMA, one Harris core, their interrupts and their two DMA buffers.
//! It runs a frame end to end and recovers from faults by a soft reset of both.

use std::time::{Duration, Instant};

use harrier_sim::record::RECORD_BYTES;
use harrier_sim::{decode_frame, Config, FrameRecords};

use crate::axi_dma::{AxiDma, Channel};
use crate::dmabuf::{CacheLines, DmaBuffer, LentRange, CACHE_LINE};
use crate::error::{DriverError, Result};
use crate::hal::Direction;
use crate::hal::{Interrupt, Platform};
use crate::harris::{Counters, HarrisCore};
use crate::manifest::CoreEntry;

/// How the driver waits for a transfer to finish.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitMode {
    /// Sleep on the UIO interrupts (the DMA's, then the core's), re-enabling before each wait.
    Interrupt,
    /// Poll the status registers.
    Poll,
}

/// Tunables of a [`Core`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CoreOptions {
    /// Longest time a frame may take, from arming the DMA to the end-of-frame record.
    pub timeout: Duration,
    /// Longest time a DMA soft reset or start may take.
    pub reset_timeout: Duration,
    /// Interrupts or polling.
    pub wait: WaitMode,
}

impl Default for CoreOptions {
    fn default() -> Self {
        CoreOptions {
            timeout: Duration::from_millis(500),
            reset_timeout: Duration::from_millis(50),
            wait: WaitMode::Interrupt,
        }
    }
}

/// What a [`Core`] has seen since it was opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CoreStats {
    /// Frames that returned records.
    pub frames_ok: u64,
    /// Frames that returned an error.
    pub frames_failed: u64,
    /// Soft resets of the DMA and the core after a fault.
    pub recoveries: u64,
    /// Interrupts that came with nothing to do.
    pub spurious_interrupts: u64,
    /// Completions found by the final status check after an interrupt never came.
    pub missed_interrupts: u64,
    /// Transfers the core still held after a recovery (the abandoned frame up to its
    /// ABORTED end-of-frame record), drained and discarded before the next frame.
    pub stale_transfers: u64,
    /// Cache lines the frames' DMA buffers had maintained (input and output).
    pub lines: CacheLines,
    /// Bytes the CPU copied into and out of the DMA buffers: the frames' pixels in (none
    /// for a frame submitted in place, [`Core::submit_in_place`]). The records are decoded
    /// where S2MM wrote them ([`DmaBuffer::read_with`]): not copied, unless the memory
    /// cannot be read in place.
    pub copied_bytes: u64,
}

/// One frame's result with the details.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameReport {
    /// The decoded records.
    pub records: FrameRecords,
    /// The core's counters after the frame.
    pub counters: Counters,
    /// Bytes the S2MM channel wrote (S2MM_LENGTH).
    pub s2mm_bytes: usize,
    /// Wall time from arming the DMA to the records.
    pub elapsed: Duration,
    /// The frame was closed early by a SOFT_RESET (status ABORTED): its corners are a prefix.
    pub aborted: bool,
    /// Cache lines maintained for this frame: the input cleaned, the output invalidated
    /// (the bytes S2MM wrote). Zero where the mapping needs no maintenance.
    pub lines: CacheLines,
    /// The ticket [`Core::submit`] gave the frame (0 for [`Core::run_frame_report`]).
    pub ticket: u64,
}

/// A frame submitted with [`Core::submit`]: [`Core::complete`] returns the reports in
/// the order of their tickets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Ticket(pub u64);

/// One Harris core with its DMA: owned once (a second opener of its devices gets
/// [`DriverError::Busy`]). `Core` is `Send`: move it to the thread that drives it.
#[derive(Debug)]
pub struct Core {
    name: String,
    hw: Hw,
    input: DmaBuffer,
    output: DmaBuffer,
    config: Option<Config>,
    needs_recovery: bool,
    /// A DMA reset failed (its error): the engine may still write the buffers.
    poisoned: Option<String>,
    /// The two-frame queue ([`Core::submit`]): oldest first.
    flights: std::collections::VecDeque<Flight>,
    next_ticket: u64,
    /// When the last frame left the queue: the frame behind it is timed from then at the
    /// earliest, so it is not charged for the time its predecessor's drain took.
    front_since: Option<Instant>,
}

/// Where a channel's transfer for a queued frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    Pending,
    Running,
    Done,
}

/// A frame in the two-frame queue: its slot (half of each buffer), the ranges lent to
/// the DMA, and where each channel is.
#[derive(Debug)]
struct Flight {
    ticket: u64,
    slot: usize,
    input: Option<LentRange>,
    output: Option<LentRange>,
    mm2s: Stage,
    s2mm: Stage,
    /// FRAMES the end-of-frame record must carry (known when MM2S starts).
    frame_no: Option<u32>,
    /// S2MM_LENGTH after its transfer.
    bytes: usize,
    /// Where its records are, once S2MM took them (the range is the CPU's again, and
    /// the ring keeps the next transfer off it until they are read).
    records_at: Option<usize>,
    started: Option<Instant>,
    lines: CacheLines,
    copied: u64,
    /// The frame's report is already decided: an error (a fault was its, or it was
    /// abandoned).
    failed: Option<DriverError>,
    /// Run again after a recovery: the core may still hold records of frames from
    /// before it (the frame behind the failed one may have run), which its S2MM would
    /// take first; their end-of-frame number gives them away.
    rerun: bool,
}

/// The registers and interrupts of a core, apart from its buffers (so that a buffer can
/// be lent to the device while the driver works the registers).
#[derive(Debug)]
struct Hw {
    dma: AxiDma,
    harris: HarrisCore,
    dma_irq: Box<dyn Interrupt>,
    core_irq: Box<dyn Interrupt>,
    options: CoreOptions,
    stats: CoreStats,
    /// The core may hold records S2MM has not taken (up to an end-of-frame record).
    owed: bool,
    /// FRAMES when S2MM had taken every end-of-frame record made.
    mark: u32,
}

/// The result of one status check while waiting.
enum Progress {
    Done,
    Moved,
    Nothing,
}

impl Core {
    /// Opens a core's devices from its manifest entry, checks its identity, resets the
    /// DMA and the core and starts the DMA.
    ///
    /// The PL is checked first (programmed, FCLK0 at the manifest's `pl_clock_hz`): a
    /// register access to an unclocked PL hangs the CPU.
    pub fn open(entry: &CoreEntry, platform: &dyn Platform, options: CoreOptions) -> Result<Core> {
        if entry.pl_clock_hz == 0 {
            return Err(DriverError::PlNotReady {
                what: format!("{}: the core entry carries no pl_clock_hz", entry.name),
                fix: "take the entry from Manifest::load, Manifest::parse or Manifest::model",
            });
        }
        platform.check_pl(entry.pl_clock_hz)?;
        let dma_dev = platform.open_uio(&entry.dma_uio)?;
        let core_dev = platform.open_uio(&entry.core_uio)?;
        let input = DmaBuffer::new(platform.open_buffer(&entry.input_buffer)?);
        let output = DmaBuffer::new(platform.open_buffer(&entry.output_buffer)?);
        let harris = HarrisCore::new(
            entry.name.clone(),
            core_dev.regs,
            entry.id,
            entry.version,
            entry.caps,
        )?;
        let dma = AxiDma::new(entry.name.clone(), dma_dev.regs, entry.dma_length_bits)?;
        let mut core = Core {
            name: entry.name.clone(),
            hw: Hw {
                dma,
                harris,
                dma_irq: dma_dev.irq,
                core_irq: core_dev.irq,
                options,
                stats: CoreStats::default(),
                owed: false,
                mark: 0,
            },
            input,
            output,
            config: None,
            needs_recovery: false,
            poisoned: None,
            flights: std::collections::VecDeque::new(),
            next_ticket: 1,
            front_since: None,
        };
        core.hw.mark = core.hw.harris.counters().frames;
        core.reset()?;
        Ok(core)
    }

    /// The core's name (from the manifest).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The Harris core's registers and identity.
    pub fn harris(&self) -> &HarrisCore {
        &self.hw.harris
    }

    /// The DMA.
    pub fn dma(&self) -> &AxiDma {
        &self.hw.dma
    }

    /// The options.
    pub fn options(&self) -> CoreOptions {
        self.hw.options
    }

    /// Changes the options (takes effect at the next frame; a change of wait mode at the
    /// next reset).
    pub fn set_options(&mut self, options: CoreOptions) -> Result<()> {
        let mode_changed = options.wait != self.hw.options.wait;
        self.hw.options = options;
        if mode_changed {
            self.recover()?;
        }
        Ok(())
    }

    /// What the core has seen.
    pub fn stats(&self) -> CoreStats {
        self.hw.stats
    }

    /// The configuration of the frames to come.
    pub fn config(&self) -> Option<&Config> {
        self.config.as_ref()
    }

    /// The largest frame (bytes) the input buffer and the DMA's LENGTH allow.
    pub fn max_frame_bytes(&self) -> usize {
        self.input.size().min(self.hw.dma.max_transfer())
    }

    /// Sets WIDTH, HEIGHT, THRESHOLD, K and MAX_CORNERS for the frames to come, after
    /// checking them against the spec, MAX_SIZE and the buffers.
    pub fn configure(&mut self, cfg: &Config) -> Result<()> {
        self.check_idle("configure with frames in flight")?;
        self.hw.harris.check_config(cfg)?;
        let pixels = cfg.pixels();
        if pixels > self.max_frame_bytes() {
            return Err(if pixels > self.input.size() {
                DriverError::BufferTooSmall {
                    buffer: self.input.name().to_string(),
                    needed: pixels,
                    size: self.input.size(),
                }
            } else {
                DriverError::TransferLength {
                    core: self.name.clone(),
                    bytes: pixels,
                    bits: self.hw.dma.length_bits(),
                }
            });
        }
        let out = Self::output_bytes(cfg);
        let cap = self.output.size().min(self.hw.dma.max_transfer());
        if out > cap {
            return Err(DriverError::BufferTooSmall {
                buffer: self.output.name().to_string(),
                needed: out,
                size: cap,
            });
        }
        self.hw.harris.configure(cfg)?;
        self.config = Some(*cfg);
        Ok(())
    }

    /// Bytes of records a frame can produce at most: MAX_CORNERS records and the end.
    fn output_bytes(cfg: &Config) -> usize {
        (cfg.max_corners as usize)
            .saturating_add(1)
            .saturating_mul(RECORD_BYTES)
    }

    /// The core's counters now.
    pub fn counters(&self) -> Counters {
        self.hw.harris.counters()
    }

    /// Resets the DMA and the core, zeroes the counters and restores the configuration.
    pub fn reset(&mut self) -> Result<()> {
        self.check_poison()?;
        self.quiesce()?;
        self.hw.harris.clear_counters();
        self.hw.mark = 0;
        self.restart()
    }

    /// True if a DMA reset failed: every call refuses with [`DriverError::Poisoned`]
    /// until the PL is reset (reload the bitstream) and the core reopened.
    pub fn is_poisoned(&self) -> bool {
        self.poisoned.is_some()
    }

    /// Recovers after a fault: soft reset of the DMA and the core, then the DMA restarted,
    /// the core re-enabled and the configuration written again. The counters are kept.
    pub fn recover(&mut self) -> Result<()> {
        self.check_poison()?;
        self.hw.stats.recoveries += 1;
        self.quiesce()?;
        self.restart()
    }

    fn quiesce(&mut self) -> Result<()> {
        self.needs_recovery = true;
        let armed = self.flights.iter().any(|f| f.s2mm == Stage::Running);
        let r = self.hw.quiesce(armed).map_err(|e| self.poison(e));
        if !self.flights.is_empty() {
            self.reclaim_all();
            self.abandon_all_with("the core was reset or recovered with the frame in flight");
        }
        r
    }

    /// After a failed DMA reset: the buffers stay poisoned for the life of this `Core`.
    fn poison(&mut self, cause: DriverError) -> DriverError {
        self.poisoned = Some(cause.to_string());
        self.poison_error()
    }

    fn poison_error(&self) -> DriverError {
        let e = DriverError::Poisoned {
            core: self.name.clone(),
            cause: self.poisoned.clone().unwrap_or_default(),
        };
        log::error!("{e}");
        e
    }

    fn check_poison(&self) -> Result<()> {
        match self.poisoned {
            Some(_) => Err(self.poison_error()),
            None => Ok(()),
        }
    }

    fn restart(&mut self) -> Result<()> {
        let irq = self.hw.options.wait == WaitMode::Interrupt;
        self.hw.dma.start(irq, self.hw.options.reset_timeout)?;
        if self.hw.owed {
            self.drain()?;
        }
        if let Some(cfg) = self.config {
            self.hw.harris.configure(&cfg)?;
        }
        self.hw.harris.clear_done();
        self.hw.harris.enable(irq);
        self.hw.drain_interrupts()?;
        self.needs_recovery = false;
        Ok(())
    }

    /// Takes what the core still holds for S2MM into the output buffer and drops it, so
    /// that the next frame's transfer starts with the next frame: at most one transfer,
    /// closed by the ABORTED end-of-frame record of the frame a SOFT_RESET abandoned. A
    /// core with nothing queued sends nothing: after `reset_timeout` the armed S2MM is
    /// reset with no stream in flight, and started again.
    fn drain(&mut self) -> Result<()> {
        let cap = self.output.size().min(self.hw.dma.max_transfer());
        let lease = self.output.lend_for_write(0, cap)?;
        let mut took = self.hw.dma.arm_s2mm(&lease).map(|_| false);
        if took.is_ok() {
            let deadline = Instant::now() + self.hw.options.reset_timeout;
            took = wait_until(None, deadline, &mut self.hw.stats, &mut self.hw.dma, |d| {
                d.check_errors()?;
                Ok(if d.status(Channel::S2mm).done() {
                    Progress::Done
                } else {
                    Progress::Nothing
                })
            });
        }
        let bytes = match took {
            Ok(true) => self.hw.dma.s2mm_bytes().min(cap),
            _ => 0,
        };
        if bytes == 0 {
            let irq = self.hw.options.wait == WaitMode::Interrupt;
            let t = self.hw.options.reset_timeout;
            if let Err(e) = self.hw.dma.reset(t) {
                drop(lease);
                return Err(self.poison(e));
            }
            self.hw.dma.start(irq, t)?;
        }
        lease.reclaim(bytes)?;
        self.hw.dma.ack(Channel::S2mm);
        if bytes > 0 {
            self.hw.stats.stale_transfers += 1;
            match self.output.read_with(0, bytes, decode_frame)? {
                Ok(r) => log::info!(
                    "{}: dropped the {} records of abandoned frame {} (status {:#x})",
                    self.name,
                    r.corners.len() + 1,
                    r.end.frame,
                    r.end.status
                ),
                Err(e) => log::warn!("{}: dropped {bytes} stale bytes: {e}", self.name),
            }
        }
        self.hw.owed = false;
        self.hw.mark = self.hw.harris.counters().frames;
        self.hw.harris.clear_done();
        Ok(())
    }

    /// Runs one frame: the pixels go out through MM2S, the records come back through
    /// S2MM and are decoded by `harrier_sim::decode_frame`. A frame of another length than
    /// WIDTH x HEIGHT is allowed: the core flags it (SHORT_FRAME / LONG_FRAME).
    ///
    /// On a DMA error, a timeout or bad records the DMA and the core are reset before
    /// the error returns, so the next frame starts clean.
    pub fn run_frame(&mut self, pixels: &[u8]) -> Result<FrameRecords> {
        self.run_frame_report(pixels).map(|r| r.records)
    }

    /// [`Core::run_frame`] with the counters, the byte count and the time.
    pub fn run_frame_report(&mut self, pixels: &[u8]) -> Result<FrameReport> {
        self.check_poison()?;
        self.check_idle("run_frame with frames in flight (complete them first)")?;
        let cfg = self.config.ok_or_else(|| DriverError::NotConfigured {
            core: self.name.clone(),
        })?;
        if self.needs_recovery {
            self.recover()?;
        }
        let before = self.lines();
        let copied = self.copied();
        let result = self.try_frame(pixels, &cfg);
        let lines = self.lines().since(before);
        self.hw.stats.lines += lines;
        self.hw.stats.copied_bytes += self.copied() - copied;
        match result {
            Ok(mut r) => {
                self.hw.stats.frames_ok += 1;
                r.lines = lines;
                Ok(r)
            }
            Err(e) => {
                self.hw.stats.frames_failed += 1;
                if e.is_frame_fault() && self.poisoned.is_none() {
                    log::warn!("{}: {e}; recovering", self.name);
                    if let Err(re) = self.recover() {
                        log::error!("{}: recovery failed: {re}", self.name);
                        self.needs_recovery = true;
                    }
                }
                Err(e)
            }
        }
    }

    /// The lines both buffers have had maintained since the core was opened.
    fn lines(&self) -> CacheLines {
        let mut l = self.input.lines();
        l += self.output.lines();
        l
    }

    fn copied(&self) -> u64 {
        self.input.copied() + self.output.copied()
    }

    fn try_frame(&mut self, pixels: &[u8], cfg: &Config) -> Result<FrameReport> {
        let n = pixels.len();
        if n == 0 || n > self.hw.dma.max_transfer() {
            return Err(DriverError::TransferLength {
                core: self.name.clone(),
                bytes: n,
                bits: self.hw.dma.length_bits(),
            });
        }
        let out_len = Self::output_bytes(cfg);
        // S2MM gets the whole buffer (PG021 leaves a packet longer than LENGTH undefined);
        // what came is S2MM_LENGTH, checked against MAX_CORNERS + 1 records below.
        let out_cap = self.output.size().min(self.hw.dma.max_transfer());
        self.input.write(0, pixels)?;
        self.hw.drain_interrupts()?;
        self.hw.harris.clear_done();
        let frame_no = self.hw.harris.counters().frames;
        self.hw.mark = frame_no;
        let t0 = Instant::now();
        let deadline = t0 + self.hw.options.timeout;

        let in_lease = self.input.lend(0, n)?;
        let out_lease = self.output.lend_for_write(0, out_cap)?;
        // S2MM first, so that the records have somewhere to go; LENGTH last on each.
        let mut waited = self.hw.dma.arm_s2mm(&out_lease);
        let armed = waited.is_ok();
        if waited.is_ok() {
            waited = self.hw.dma.start_mm2s(&in_lease);
        }
        if waited.is_ok() {
            waited = self.hw.wait_dma(deadline);
        }
        if waited.is_ok() {
            waited = self.hw.wait_core(deadline);
        }
        if waited.is_err() {
            // Stop the DMA before the CPU takes the buffers back.
            self.needs_recovery = true;
            if let Err(e) = self.hw.quiesce(armed) {
                self.poisoned = Some(e.to_string());
                let e = DriverError::Poisoned {
                    core: self.name.clone(),
                    cause: e.to_string(),
                };
                log::error!("{e}");
                return Err(e);
            }
        }
        let bytes = self.hw.dma.s2mm_bytes().min(out_cap);
        out_lease.reclaim(bytes)?;
        in_lease.reclaim(0)?;
        waited?;

        if bytes > out_len {
            return Err(DriverError::Mismatch {
                core: self.name.clone(),
                what: "S2MM bytes above MAX_CORNERS + 1 records",
                expected: out_len as u64,
                found: bytes as u64,
            });
        }
        // Decoded where S2MM put them (no copy).
        let records = self
            .output
            .read_with(0, bytes, decode_frame)?
            .map_err(|source| DriverError::Records {
                core: self.name.clone(),
                bytes,
                source,
            })?;
        let counters = self.hw.harris.counters();
        let status = self.hw.harris.status();
        self.hw.harris.clear_done();
        self.hw.dma.ack(Channel::Mm2s);
        self.hw.dma.ack(Channel::S2mm);
        let mismatch = |what, expected: u64, found: u64| {
            (expected != found).then(|| DriverError::Mismatch {
                core: self.name.clone(),
                what,
                expected,
                found,
            })
        };
        let checks = [
            mismatch(
                "end-of-frame frame number vs FRAMES at start",
                frame_no as u64,
                records.end.frame as u64,
            ),
            mismatch(
                "FRAMES after the frame",
                frame_no.wrapping_add(1) as u64,
                counters.frames as u64,
            ),
            mismatch(
                "CORNERS vs corner records",
                records.corners.len() as u64,
                counters.corners as u64,
            ),
            mismatch(
                "STATUS flags vs end-of-frame status",
                records.end.status as u64,
                status.flags() as u64,
            ),
        ];
        if let Some(e) = checks.into_iter().flatten().next() {
            return Err(e);
        }
        Ok(FrameReport {
            aborted: records.end.aborted(),
            records,
            counters,
            s2mm_bytes: bytes,
            elapsed: t0.elapsed(),
            lines: CacheLines::default(),
            ticket: 0,
        })
    }
}

/// The two-frame queue: ping-pong halves of the input and output buffers, so that the
/// next frame's input is copied and cleaned while the core computes the current one, its
/// MM2S starts the moment the current one's MM2S completes (PG021 simple mode: one
/// transfer per channel at a time, LENGTH starts it), and its S2MM is armed the moment
/// the current one's S2MM has taken the end-of-frame record.
impl Core {
    /// Frames the queue holds at once for the configuration: 2 where a frame's pixels
    /// fit half the input buffer, else 1 (then [`Core::submit`] is
    /// [`Core::run_frame_report`] in two calls). 0 before [`Core::configure`].
    ///
    /// The output buffer is a ring, not two halves: a frame's S2MM is armed (once the one
    /// ahead has taken its end-of-frame record, so its length is known) on the free space
    /// after the records not yet read, or before them, whichever holds MAX_CORNERS + 1
    /// records; where neither does (the rare frame with nearly MAX_CORNERS corners) it
    /// is armed once those records are read.
    pub fn depth(&self) -> usize {
        self.config.map_or(0, |cfg| self.depth_for(&cfg))
    }

    /// Frames the queue would hold at once for frames of `cfg` (its [`Core::depth`] once
    /// configured so): [`Core::MAX_DEPTH`] where a frame fits half the input buffer, else 1.
    pub fn depth_for(&self, cfg: &Config) -> usize {
        if cfg.pixels() <= self.half_input() {
            Self::MAX_DEPTH
        } else {
            1
        }
    }

    /// The most frames the queue holds: one in each half of the input buffer.
    pub const MAX_DEPTH: usize = 2;

    /// Frames submitted and not yet completed.
    pub fn in_flight(&self) -> usize {
        self.flights.len()
    }

    /// Bytes of one input half (line-aligned, so 8-byte aligned).
    fn half_input(&self) -> usize {
        (self.input.size() / 2 / CACHE_LINE * CACHE_LINE).min(self.hw.dma.max_transfer())
    }

    /// A slot's input range: offset and capacity.
    fn slot_input(&self, slot: usize) -> (usize, usize) {
        if self.depth() < 2 {
            (0, self.max_frame_bytes())
        } else {
            let h = self.half_input();
            (slot * h, h)
        }
    }

    /// Where flight `i`'s S2MM goes in the output ring: offset and capacity, or `None`
    /// while the unread records of the frame ahead leave no room for MAX_CORNERS + 1.
    fn place_output(&self, i: usize) -> Option<(usize, usize)> {
        let size = self.output.size().min(self.hw.dma.max_transfer());
        let need = self.config.map_or(size, |c| Self::output_bytes(&c));
        let ahead = self.flights.iter().take(i).rev().find_map(|f| {
            f.records_at
                .map(|o| (o, f.bytes.div_ceil(CACHE_LINE) * CACHE_LINE))
        });
        let (off, cap) = match ahead {
            None => (0, size),
            Some((o, b)) if size.saturating_sub(o + b) >= need => (o + b, size - (o + b)),
            Some((o, _)) => (0, o),
        };
        (cap >= need && cap > 0).then_some((off, cap))
    }

    fn check_idle(&self, what: &'static str) -> Result<()> {
        if self.flights.is_empty() {
            Ok(())
        } else {
            Err(DriverError::Queue {
                core: self.name.clone(),
                what,
            })
        }
    }

    /// Submits a frame: its pixels are copied into the free half of the input buffer and
    /// cleaned, and its transfers start as soon as the DMA's channels are free (at once
    /// if nothing is in flight). At most [`Core::depth`] frames are in flight; each
    /// [`Core::complete`] returns the oldest one's report. A frame's records are never
    /// overwritten before its report is made: its output half is armed again only for the
    /// frame after next.
    pub fn submit(&mut self, pixels: &[u8]) -> Result<Ticket> {
        self.submit_with(Some(pixels), pixels.len())
    }

    /// Submits a frame that already lives in the next input slot ([`Core::next_input`]),
    /// written there by a device (a camera's DMA), not by the CPU: no copy and no cache
    /// clean. The CPU must not have written those bytes through a cached mapping.
    pub fn submit_in_place(&mut self, len: usize) -> Result<Ticket> {
        self.submit_with(None, len)
    }

    /// Where the next submitted frame goes: the input buffer's name, the offset and bus
    /// address of its slot, and the slot's capacity in bytes (for a device that writes
    /// frames straight into it; see [`Core::submit_in_place`]).
    pub fn next_input(&self) -> Result<(String, usize, u64, usize)> {
        let slot = self.free_slot()?;
        let (off, cap) = self.slot_input(slot);
        Ok((
            self.input.name().to_string(),
            off,
            self.input.phys_addr() + off as u64,
            cap,
        ))
    }

    fn free_slot(&self) -> Result<usize> {
        if self.config.is_none() {
            return Err(DriverError::NotConfigured {
                core: self.name.clone(),
            });
        }
        if self.flights.len() >= self.depth() {
            return Err(DriverError::Queue {
                core: self.name.clone(),
                what: "submit with the queue full (complete a frame first)",
            });
        }
        Ok(match self.flights.back() {
            Some(f) => 1 - f.slot,
            None => 0,
        })
    }

    fn submit_with(&mut self, pixels: Option<&[u8]>, n: usize) -> Result<Ticket> {
        self.check_poison()?;
        if self.flights.is_empty() && self.needs_recovery {
            self.recover()?;
        }
        let slot = self.free_slot()?;
        let (off, cap) = self.slot_input(slot);
        if n == 0 || n > self.hw.dma.max_transfer() {
            return Err(DriverError::TransferLength {
                core: self.name.clone(),
                bytes: n,
                bits: self.hw.dma.length_bits(),
            });
        }
        if n > cap {
            return Err(DriverError::BufferTooSmall {
                buffer: format!("{} (half {slot})", self.input.name()),
                needed: n,
                size: cap,
            });
        }
        let (lines0, copied0) = (self.lines(), self.copied());
        if let Some(p) = pixels {
            self.input.write(off, p)?;
        }
        let input = self.input.lend_range(off, n, Direction::ToDevice)?;
        let ticket = self.next_ticket;
        self.next_ticket += 1;
        self.flights.push_back(Flight {
            ticket,
            slot,
            input: Some(input),
            output: None,
            mm2s: Stage::Pending,
            s2mm: Stage::Pending,
            frame_no: None,
            bytes: 0,
            records_at: None,
            started: None,
            lines: self.lines().since(lines0),
            copied: self.copied() - copied0,
            failed: None,
            rerun: false,
        });
        if let Err(e) = self.pump() {
            self.fault(e);
        }
        Ok(Ticket(ticket))
    }

    /// Starts what can start and notes what finished: MM2S completion first (the next
    /// frame's MM2S starts at once), then S2MM (the next frame's S2MM is armed once this
    /// one's has taken its end-of-frame record, after S2MM_LENGTH is read).
    fn pump(&mut self) -> Result<()> {
        loop {
            let mut moved = false;
            self.hw.dma.check_errors()?;
            // MM2S: the running one finished?
            if let Some(i) = self.flights.iter().position(|f| f.mm2s == Stage::Running) {
                if self.hw.dma.status(Channel::Mm2s).done() {
                    self.hw.dma.ack(Channel::Mm2s);
                    self.flights[i].mm2s = Stage::Done;
                    moved = true;
                }
            }
            // S2MM: the running one took its TLAST?
            if let Some(i) = self.flights.iter().position(|f| f.s2mm == Stage::Running) {
                if self.hw.dma.status(Channel::S2mm).done() {
                    let cap = self.flights[i].output.as_ref().map_or(0, |o| o.len());
                    let bytes = self.hw.dma.s2mm_bytes().min(cap);
                    self.hw.dma.ack(Channel::S2mm);
                    // The records are the CPU's now: invalidated, the rest of the range
                    // free for the next transfer.
                    let l0 = self.lines();
                    let f = &mut self.flights[i];
                    f.bytes = bytes;
                    f.s2mm = Stage::Done;
                    if let Some(o) = f.output.take() {
                        f.records_at = Some(o.offset());
                        self.output.reclaim_range(o, bytes)?;
                    }
                    let l = self.lines().since(l0);
                    self.flights[i].lines += l;
                    if self.flights[i].rerun && self.stale(i)? {
                        self.hw.stats.stale_transfers += 1;
                        let f = &mut self.flights[i];
                        f.s2mm = Stage::Pending;
                        f.records_at = None;
                        f.bytes = 0;
                    }
                    if let (Stage::Done, Some(no)) =
                        (self.flights[i].s2mm, self.flights[i].frame_no)
                    {
                        self.hw.mark = no.wrapping_add(1);
                    }
                    moved = true;
                }
            }
            // S2MM first for a frame (its records need somewhere to go), then MM2S.
            let s2mm_busy = self.flights.iter().any(|f| f.s2mm == Stage::Running);
            if !s2mm_busy {
                if let Some(i) = self
                    .flights
                    .iter()
                    .position(|f| f.s2mm == Stage::Pending && f.failed.is_none())
                {
                    let Some((off, cap)) = self.place_output(i) else {
                        // Armed once the records ahead are read (Core::complete pumps).
                        return Ok(());
                    };
                    let l0 = self.lines();
                    let lent = self.output.lend_range(off, cap, Direction::FromDevice)?;
                    let armed = self.hw.dma.arm_s2mm_range(&lent);
                    let f = &mut self.flights[i];
                    f.output = Some(lent);
                    armed?;
                    f.s2mm = Stage::Running;
                    let l = self.lines().since(l0);
                    self.flights[i].lines += l;
                    moved = true;
                }
            }
            let mm2s_busy = self.flights.iter().any(|f| f.mm2s == Stage::Running);
            if !mm2s_busy {
                if let Some(i) = self
                    .flights
                    .iter()
                    .position(|f| f.mm2s == Stage::Pending && f.failed.is_none())
                {
                    if self.flights[i].s2mm != Stage::Pending || i > 0 {
                        let prev = self.flights.iter().take(i).rev().find_map(|f| f.frame_no);
                        let no = match prev {
                            Some(p) => p.wrapping_add(1),
                            None => {
                                let no = self.hw.harris.counters().frames;
                                self.hw.mark = no;
                                no
                            }
                        };
                        let f = &mut self.flights[i];
                        f.frame_no = Some(no);
                        f.started = Some(Instant::now());
                        let lent = f.input.as_ref().expect("a queued frame's input is lent");
                        self.hw.dma.start_mm2s_range(lent)?;
                        self.flights[i].mm2s = Stage::Running;
                        moved = true;
                    }
                }
            }
            if !moved {
                return Ok(());
            }
        }
    }

    /// Waits for the oldest submitted frame and returns its report (or its error: a
    /// frame's fault is its own report; the frame behind it is run again from its input
    /// half after the recovery, so it loses nothing).
    pub fn complete(&mut self) -> Result<FrameReport> {
        if self.flights.is_empty() {
            return Err(DriverError::Queue {
                core: self.name.clone(),
                what: "complete with no frame in flight",
            });
        }
        // A fault re-runs the frames it does not belong to: wait again for the oldest,
        // until it is done or its own report is an error.
        while self.flights[0].failed.is_none() {
            match self.wait_front() {
                Ok(()) => break,
                Err(e) => self.fault(e),
            }
        }
        let mut f = self.flights.pop_front().expect("checked");
        self.front_since = Some(Instant::now());
        if let Some(e) = f.failed.take() {
            self.release(&mut f);
            self.hw.stats.frames_failed += 1;
            self.hw.stats.lines += f.lines;
            self.hw.stats.copied_bytes += f.copied;
            if let Err(re) = self.pump() {
                self.fault(re);
            }
            return Err(e);
        }
        let result = self.finish(&mut f);
        self.hw.stats.lines += f.lines;
        self.hw.stats.copied_bytes += f.copied;
        match result {
            Ok(mut r) => {
                self.hw.stats.frames_ok += 1;
                r.lines = f.lines;
                if let Err(e) = self.pump() {
                    self.fault(e);
                }
                Ok(r)
            }
            Err(e) => {
                self.hw.stats.frames_failed += 1;
                if e.is_frame_fault() && self.poisoned.is_none() {
                    log::warn!("{}: {e}; recovering", self.name);
                    self.recover_queue();
                }
                Err(e)
            }
        }
    }

    /// True if what flight `i`'s S2MM took ends with the end-of-frame record of a frame
    /// before it (left in the core from before a recovery): dropped, and S2MM armed again.
    fn stale(&mut self, i: usize) -> Result<bool> {
        let f = &self.flights[i];
        let (Some(at), Some(no)) = (f.records_at, f.frame_no) else {
            return Ok(false);
        };
        if f.bytes < RECORD_BYTES || f.bytes % RECORD_BYTES != 0 {
            return Ok(false);
        }
        let mut end = [0u8; RECORD_BYTES];
        self.output.read(at + f.bytes - RECORD_BYTES, &mut end)?;
        let frame = u32::from_le_bytes([end[0], end[1], end[2], end[3]]);
        let older = end[15] == harrier_sim::record::KIND_END && (no.wrapping_sub(frame) as i32) > 0;
        if older {
            log::info!(
                "{}: dropped {} stale bytes (frame {frame}) before frame {no}'s records",
                self.name,
                f.bytes
            );
        }
        Ok(older)
    }

    /// Waits until the oldest frame's S2MM has taken its end-of-frame record, at most
    /// `timeout` from its MM2S start or from the previous frame's completion, the later.
    fn wait_front(&mut self) -> Result<()> {
        let started = self.flights[0].started.unwrap_or_else(Instant::now);
        let start = self.front_since.map_or(started, |t| t.max(started));
        let deadline = start + self.hw.options.timeout;
        let irq = self.hw.options.wait == WaitMode::Interrupt;
        loop {
            self.pump()?;
            if self.flights[0].s2mm == Stage::Done {
                return Ok(());
            }
            if irq {
                self.hw.dma_irq.enable()?;
                self.pump()?;
                if self.flights[0].s2mm == Stage::Done {
                    return Ok(());
                }
            }
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            if irq {
                if self.hw.dma_irq.wait(deadline - now)?.is_none() {
                    self.pump()?;
                    if self.flights[0].s2mm == Stage::Done {
                        self.hw.stats.missed_interrupts += 1;
                        log::warn!("completion without an interrupt (missed interrupt)");
                        return Ok(());
                    }
                    break;
                }
            } else {
                std::thread::sleep(Duration::from_micros(20));
            }
        }
        let st = self.hw.harris.status().0;
        Err(self.hw.dma.timeout(
            "the DMA to finish (S2MM completion)",
            self.hw.options.timeout,
            st,
        ))
    }

    /// Gives a frame's ranges back to the CPU (the output: the bytes S2MM wrote).
    fn release(&mut self, f: &mut Flight) {
        let l0 = self.lines();
        if let Some(o) = f.output.take() {
            let n = if f.s2mm == Stage::Done {
                f.bytes
            } else {
                o.len()
            };
            if let Err(e) = self.output.reclaim_range(o, n) {
                log::warn!("{}: reclaim: {e}", self.name);
            }
        }
        if let Some(i) = f.input.take() {
            if let Err(e) = self.input.reclaim_range(i, 0) {
                log::warn!("{}: reclaim: {e}", self.name);
            }
        }
        f.lines += self.lines().since(l0);
    }

    /// The oldest frame's records, decoded and checked.
    fn finish(&mut self, f: &mut Flight) -> Result<FrameReport> {
        let cfg = self.config.expect("a frame was submitted");
        let off = f.records_at.unwrap_or(0);
        let bytes = f.bytes;
        let c0 = self.copied();
        self.release(f);
        let out_len = Self::output_bytes(&cfg);
        if bytes > out_len {
            return Err(DriverError::Mismatch {
                core: self.name.clone(),
                what: "S2MM bytes above MAX_CORNERS + 1 records",
                expected: out_len as u64,
                found: bytes as u64,
            });
        }
        // Decoded where S2MM put them (no copy; a memory that cannot be read in place
        // copies, and that counts).
        let decoded = self.output.read_with(off, bytes, decode_frame);
        f.copied += self.copied() - c0;
        let records = decoded?.map_err(|source| DriverError::Records {
            core: self.name.clone(),
            bytes,
            source,
        })?;
        let frame_no = f.frame_no.expect("S2MM finished after MM2S started");
        let counters = self.hw.harris.counters();
        let mut checks = vec![(
            "end-of-frame frame number vs FRAMES at start",
            frame_no as u64,
            records.end.frame as u64,
        )];
        let ahead = counters.frames.wrapping_sub(frame_no);
        if ahead == 1 {
            // The core has run nothing since: its registers are this frame's.
            let status = self.hw.harris.status();
            self.hw.harris.clear_done();
            checks.push((
                "CORNERS vs corner records",
                records.corners.len() as u64,
                counters.corners as u64,
            ));
            checks.push((
                "STATUS flags vs end-of-frame status",
                records.end.status as u64,
                status.flags() as u64,
            ));
        } else if ahead != 2 {
            checks.push((
                "FRAMES after the frame",
                frame_no.wrapping_add(1) as u64,
                counters.frames as u64,
            ));
        }
        if let Some((what, expected, found)) = checks.into_iter().find(|(_, e, found)| e != found) {
            return Err(DriverError::Mismatch {
                core: self.name.clone(),
                what,
                expected,
                found,
            });
        }
        Ok(FrameReport {
            aborted: records.end.aborted(),
            records,
            counters,
            s2mm_bytes: bytes,
            elapsed: f.started.map(|t| t.elapsed()).unwrap_or_default(),
            lines: CacheLines::default(),
            ticket: f.ticket,
        })
    }

    /// A DMA error or a timeout with frames in flight: the error is the report of the
    /// frame it belongs to (a channel's error: the frame on that channel; a timeout: the
    /// oldest), the DMA and the core are recovered, and every other frame is run again
    /// from its input half (still there: the CPU has not touched it).
    fn fault(&mut self, e: DriverError) {
        let owner = match &e {
            DriverError::Dma { channel, .. } => {
                let stage = |f: &Flight| match channel {
                    Channel::Mm2s => f.mm2s,
                    Channel::S2mm => f.s2mm,
                };
                self.flights.iter().position(|f| stage(f) == Stage::Running)
            }
            _ => None,
        }
        .unwrap_or(0);
        log::warn!(
            "{}: {e}; recovering with {} frame(s) in flight",
            self.name,
            self.flights.len()
        );
        if let Some(f) = self.flights.get_mut(owner) {
            if f.failed.is_none() {
                f.failed = Some(e);
            }
        }
        self.recover_queue();
    }

    /// Recovers the DMA and the core with frames in flight and sets every frame not yet
    /// decided back to the start (run again by [`Core::pump`]).
    fn recover_queue(&mut self) {
        self.hw.stats.recoveries += 1;
        let armed = self.flights.iter().any(|f| f.s2mm == Stage::Running);
        self.needs_recovery = true;
        let q = self.hw.quiesce(armed);
        // The output ranges come back (invalidated whole: what S2MM wrote is unknown),
        // except a finished frame's: its records are whole in its half.
        for i in 0..self.flights.len() {
            if self.flights[i].s2mm == Stage::Done && self.flights[i].failed.is_none() {
                continue;
            }
            let l0 = self.lines();
            if let Some(o) = self.flights[i].output.take() {
                let n = o.len();
                if let Err(e) = self.output.reclaim_range(o, n) {
                    log::warn!("{}: reclaim: {e}", self.name);
                }
            }
            let l = self.lines().since(l0);
            let f = &mut self.flights[i];
            f.lines += l;
            f.rerun = true;
            f.mm2s = Stage::Pending;
            f.s2mm = Stage::Pending;
            f.frame_no = None;
            f.started = None;
            f.bytes = 0;
            f.records_at = None;
        }
        let restarted = match q {
            Err(e) => Err(self.poison(e)),
            Ok(()) => self.restart(),
        };
        match restarted {
            Ok(()) => {
                if let Err(e) = self.pump() {
                    log::error!("{}: restarting the queue: {e}", self.name);
                    self.abandon_all_with(&e.to_string());
                    self.needs_recovery = true;
                }
            }
            Err(e) => {
                log::error!("{}: recovery failed: {e}", self.name);
                self.abandon_all_with(&e.to_string());
                self.needs_recovery = true;
            }
        }
    }

    fn abandon_all_with(&mut self, cause: &str) {
        let core = self.name.clone();
        for f in self.flights.iter_mut() {
            if f.failed.is_none() {
                f.failed = Some(DriverError::Abandoned {
                    core: core.clone(),
                    ticket: f.ticket,
                    cause: cause.to_string(),
                });
            }
            f.mm2s = Stage::Pending;
            f.s2mm = Stage::Pending;
        }
    }

    /// Takes every lent range back (after the DMA was reset or before it is).
    fn reclaim_all(&mut self) {
        let mut flights = std::mem::take(&mut self.flights);
        for f in flights.iter_mut() {
            if let Some(o) = f.output.take() {
                let n = o.len();
                if let Err(e) = self.output.reclaim_range(o, n) {
                    log::warn!("{}: reclaim: {e}", self.name);
                }
            }
        }
        self.flights = flights;
    }
}

impl Drop for Core {
    /// Leaves the hardware quiet: anything the core still holds for S2MM drained, the core
    /// disabled with its interrupt off, the DMA soft
    /// reset (clearing RS alone leaves an armed S2MM undefined, PG021), then halted. The
    /// devices are then unmapped and unlocked as their handles drop.
    fn drop(&mut self) {
        // A failed recovery may have left records in the core: drain them, so that the
        // next opener's first transfer is its own.
        if self.hw.owed && self.poisoned.is_none() {
            if let Err(e) = self.recover() {
                log::warn!("{}: drain at close: {e}", self.name);
            }
        }
        self.hw.harris.disable();
        if let Err(e) = self.hw.dma.reset(self.hw.options.reset_timeout) {
            log::error!(
                "{}: DMA reset at close: {e}; reload the bitstream before reusing the buffers",
                self.name
            );
        }
        self.hw.dma.halt();
    }
}

impl Hw {
    /// SOFT_RESET of the core, then a soft reset of the DMA. The core keeps what it has
    /// queued for S2MM and closes a frame in flight with an ABORTED end-of-frame record
    /// (SPEC.md §6). While the transfer armed for this frame can still take it, it is
    /// drained up to that TLAST before the DMA reset: PG021 says a DMA stopped or reset
    /// with a stream coming "potentially terminates" it (S2MM data integrity not
    /// guaranteed), which could cut it mid-record and leave the rest to start the next
    /// transfer. What S2MM could not take (halted by an error) is drained after the
    /// restart, by [`Core::drain`].
    fn quiesce(&mut self, s2mm_armed: bool) -> Result<()> {
        let busy = self.harris.soft_reset();
        let s2 = self.dma.status(Channel::S2mm);
        let took_tlast = s2mm_armed && s2.idle() && s2.error().is_none();
        self.owed |= busy || (self.harris.counters().frames != self.mark && !took_tlast);
        if self.owed && s2mm_armed && !s2.halted() && !s2.idle() && s2.error().is_none() {
            let deadline = Instant::now() + self.options.reset_timeout;
            let taken = wait_until(None, deadline, &mut self.stats, &mut self.dma, |d| {
                let s = d.status(Channel::S2mm);
                Ok(if s.idle() || s.error().is_some() {
                    Progress::Done
                } else {
                    Progress::Nothing
                })
            })?;
            let s = self.dma.status(Channel::S2mm);
            self.owed = !(taken && s.idle() && s.error().is_none());
        }
        if !self.owed {
            self.mark = self.harris.counters().frames;
        }
        self.harris.clear_done();
        self.dma.reset(self.options.reset_timeout)
    }

    /// Collects interrupt events already pending, so that they do not count for the next frame.
    fn drain_interrupts(&mut self) -> Result<()> {
        for irq in [&mut self.dma_irq, &mut self.core_irq] {
            for _ in 0..8 {
                if irq.wait(Duration::ZERO)?.is_none() {
                    break;
                }
            }
        }
        Ok(())
    }

    /// Waits until S2MM has written the frame (and MM2S has sent it), or an error.
    fn wait_dma(&mut self, deadline: Instant) -> Result<()> {
        let mut mm2s_done = false;
        let dma = &mut self.dma;
        let check = |dma: &mut AxiDma| -> Result<Progress> {
            dma.check_errors()?;
            let mut moved = false;
            if !mm2s_done && dma.status(Channel::Mm2s).done() {
                mm2s_done = true;
                moved = true;
                dma.ack(Channel::Mm2s);
            }
            if mm2s_done && dma.status(Channel::S2mm).done() {
                return Ok(Progress::Done);
            }
            Ok(if moved {
                Progress::Moved
            } else {
                Progress::Nothing
            })
        };
        let irq = (self.options.wait == WaitMode::Interrupt).then_some(&mut self.dma_irq);
        let done = wait_until(irq, deadline, &mut self.stats, dma, check)?;
        if done {
            Ok(())
        } else {
            let st = self.harris.status().0;
            Err(self.dma.timeout(
                "the DMA to finish (S2MM completion)",
                self.options.timeout,
                st,
            ))
        }
    }

    /// Waits for the core's DONE (its end-of-frame record went out).
    fn wait_core(&mut self, deadline: Instant) -> Result<()> {
        let check = |h: &mut HarrisCore| -> Result<Progress> {
            Ok(if h.status().done() {
                Progress::Done
            } else {
                Progress::Nothing
            })
        };
        let irq = (self.options.wait == WaitMode::Interrupt).then_some(&mut self.core_irq);
        let done = wait_until(irq, deadline, &mut self.stats, &mut self.harris, check)?;
        if done {
            Ok(())
        } else {
            let st = self.harris.status().0;
            Err(self
                .dma
                .timeout("the core's DONE", self.options.timeout, st))
        }
    }
}

/// Waits until `check` says done, on the interrupt if there is one (re-enabled before
/// each wait; an event with nothing to show for it is spurious; a completion found only
/// at the deadline is a missed interrupt), else by polling. `Ok(false)` is a timeout.
fn wait_until<T: ?Sized>(
    irq: Option<&mut Box<dyn Interrupt>>,
    deadline: Instant,
    stats: &mut CoreStats,
    dev: &mut T,
    mut check: impl FnMut(&mut T) -> Result<Progress>,
) -> Result<bool> {
    match irq {
        None => loop {
            if let Progress::Done = check(dev)? {
                return Ok(true);
            }
            if Instant::now() >= deadline {
                return Ok(false);
            }
            std::thread::sleep(Duration::from_micros(20));
        },
        Some(irq) => loop {
            if let Progress::Done = check(dev)? {
                return Ok(true);
            }
            irq.enable()?;
            if let Progress::Done = check(dev)? {
                return Ok(true);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(false);
            }
            match irq.wait(deadline - now)? {
                Some(_) => match check(dev)? {
                    Progress::Done => return Ok(true),
                    Progress::Moved => {}
                    Progress::Nothing => {
                        stats.spurious_interrupts += 1;
                        log::debug!("spurious interrupt");
                    }
                },
                None => {
                    if let Progress::Done = check(dev)? {
                        stats.missed_interrupts += 1;
                        log::warn!("completion without an interrupt (missed interrupt)");
                        return Ok(true);
                    }
                    return Ok(false);
                }
            }
        },
    }
}
