//! A [`Core`]: one AXI DMA, one Harris core, their interrupts and their two DMA buffers.
//! It runs a frame end to end and recovers from faults by a soft reset of both.

use std::time::{Duration, Instant};

use harrier_sim::record::RECORD_BYTES;
use harrier_sim::{decode_frame, Config, FrameRecords};

use crate::axi_dma::{AxiDma, Channel};
use crate::dmabuf::{CacheLines, DmaBuffer};
use crate::error::{DriverError, Result};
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
}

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
        self.hw.quiesce(false).map_err(|e| self.poison(e))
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
            let mut raw = vec![0u8; bytes];
            self.output.read(0, &mut raw)?;
            self.hw.stats.stale_transfers += 1;
            match decode_frame(&raw) {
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
        let cfg = self.config.ok_or_else(|| DriverError::NotConfigured {
            core: self.name.clone(),
        })?;
        if self.needs_recovery {
            self.recover()?;
        }
        let before = self.lines();
        let result = self.try_frame(pixels, &cfg);
        let lines = self.lines().since(before);
        self.hw.stats.lines += lines;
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
        let mut raw = vec![0u8; bytes];
        self.output.read(0, &mut raw)?;
        let records = decode_frame(&raw).map_err(|source| DriverError::Records {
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
        })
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
