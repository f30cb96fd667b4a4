//! A frame at a time: [`Core::run_frame`] copies, cleans, arms both channels, waits and
//! decodes, with the cache lines and copies it cost counted.

use super::*;

impl Core {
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
    pub(super) fn lines(&self) -> CacheLines {
        let mut l = self.input.lines();
        l += self.output.lines();
        l
    }

    pub(super) fn copied(&self) -> u64 {
        self.input.copied() + self.output.copied()
    }

    pub(super) fn try_frame(&mut self, pixels: &[u8], cfg: &Config) -> Result<FrameReport> {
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
