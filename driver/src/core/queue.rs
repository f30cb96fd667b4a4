//! The two-frame queue of a [`Core`]: ping-pong input halves, a ring of output, the next
//! frame's MM2S armed while the core computes (`submit`, `complete`), and its recovery.

use super::*;

/// The two-frame queue: ping-pong halves of the input and output buffers, so that the
/// next frame's input is copied and cleaned while the core computes the current one, its
/// MM2S starts the moment the current one's MM2S completes (PG021 simple mode: one
/// transfer per channel at a time, LENGTH starts it), and its S2MM is armed the moment
/// the current one's S2MM has taken the end-of-frame record.
/// Where a submitted frame's pixels come from.
#[derive(Clone, Copy)]
pub(super) enum Pixels<'a> {
    /// Copied into the free input half.
    Copy(&'a [u8]),
    /// Already in the free input half (a device wrote them), this many bytes.
    InPlace(usize),
    /// In another DMA buffer, at this bus address, this many bytes.
    Foreign(u64, usize),
}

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
    pub(super) fn half_input(&self) -> usize {
        (self.input.size() / 2 / CACHE_LINE * CACHE_LINE).min(self.hw.dma.max_transfer())
    }

    /// A slot's input range: offset and capacity.
    pub(super) fn slot_input(&self, slot: usize) -> (usize, usize) {
        if self.depth() < 2 {
            (0, self.max_frame_bytes())
        } else {
            let h = self.half_input();
            (slot * h, h)
        }
    }

    /// Where flight `i`'s S2MM goes in the output ring: offset and capacity, or `None`
    /// while the unread records of the frame ahead leave no room for MAX_CORNERS + 1.
    pub(super) fn place_output(&self, i: usize) -> Option<(usize, usize)> {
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

    pub(super) fn check_idle(&self, what: &'static str) -> Result<()> {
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
        self.submit_with(Pixels::Copy(pixels))
    }

    /// Submits a frame that already lives in the next input slot ([`Core::next_input`]),
    /// written there by a device (a camera's DMA), not by the CPU: no copy and no cache
    /// clean. The CPU must not have written those bytes through a cached mapping.
    pub fn submit_in_place(&mut self, len: usize) -> Result<Ticket> {
        self.submit_with(Pixels::InPlace(len))
    }

    /// Submits a frame that lives in another DMA buffer: a camera's capture buffer, lent
    /// for the device to read with [`crate::DmaBuffer::lend_written`]. MM2S reads it where
    /// it is: no copy, and no cache maintenance by the core (the lend did it). It takes a
    /// place in the queue as any frame, not an input half.
    ///
    /// The caller keeps `frame` lent, and its bytes unchanged, until this frame's
    /// [`Core::complete`] has returned (a recovery runs the frame again from there), and
    /// only then reclaims it. MM2S only reads: a range given back too early can give a
    /// wrong frame, never a write to memory.
    pub fn submit_from(&mut self, frame: &LentRange) -> Result<Ticket> {
        if frame.direction() != Direction::ToDevice {
            return Err(DriverError::Unaligned {
                core: self.name.clone(),
                channel: crate::axi_dma::Channel::Mm2s,
                addr: frame.phys_addr(),
                align: crate::axi_dma::ADDRESS_ALIGN,
                reason: "the buffer was lent the other way",
            });
        }
        self.submit_with(Pixels::Foreign(frame.phys_addr(), frame.len()))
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

    pub(super) fn free_slot(&self) -> Result<usize> {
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

    pub(super) fn submit_with(&mut self, pixels: Pixels) -> Result<Ticket> {
        let n = match pixels {
            Pixels::Copy(p) => p.len(),
            Pixels::InPlace(n) | Pixels::Foreign(_, n) => n,
        };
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
        if n > cap && !matches!(pixels, Pixels::Foreign(..)) {
            return Err(DriverError::BufferTooSmall {
                buffer: format!("{} (half {slot})", self.input.name()),
                needed: n,
                size: cap,
            });
        }
        if let Pixels::Foreign(phys, _) = pixels {
            if phys % crate::axi_dma::ADDRESS_ALIGN != 0 {
                return Err(DriverError::Unaligned {
                    core: self.name.clone(),
                    channel: crate::axi_dma::Channel::Mm2s,
                    addr: phys,
                    align: crate::axi_dma::ADDRESS_ALIGN,
                    reason: "not aligned to the 64-bit memory-map width (no DRE)",
                });
            }
        }
        let (lines0, copied0) = (self.lines(), self.copied());
        if let Pixels::Copy(p) = pixels {
            self.input.write(off, p)?;
        }
        let (input, foreign) = match pixels {
            Pixels::Foreign(phys, n) => (None, Some((phys, n))),
            _ => (
                Some(self.input.lend_range(off, n, Direction::ToDevice)?),
                None,
            ),
        };
        let ticket = self.next_ticket;
        self.next_ticket += 1;
        self.flights.push_back(Flight {
            ticket,
            slot,
            input,
            foreign,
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
    pub(super) fn pump(&mut self) -> Result<()> {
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
                        match (&f.input, f.foreign) {
                            (Some(lent), _) => self.hw.dma.start_mm2s_range(lent)?,
                            (None, Some((phys, n))) => self.hw.dma.start_mm2s_at(phys, n)?,
                            (None, None) => unreachable!("a queued frame has its pixels"),
                        }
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
    pub(super) fn stale(&mut self, i: usize) -> Result<bool> {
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
    pub(super) fn wait_front(&mut self) -> Result<()> {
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
    pub(super) fn release(&mut self, f: &mut Flight) {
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
    pub(super) fn finish(&mut self, f: &mut Flight) -> Result<FrameReport> {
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
    pub(super) fn fault(&mut self, e: DriverError) {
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
    pub(super) fn recover_queue(&mut self) {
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

    pub(super) fn abandon_all_with(&mut self, cause: &str) {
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
    pub(super) fn reclaim_all(&mut self) {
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
