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

mod hw;
mod queue;
mod single;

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
    /// The bus address and length of pixels in another buffer ([`Core::submit_from`]).
    foreign: Option<(u64, usize)>,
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
