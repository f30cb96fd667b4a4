//! A core's registers and interrupts apart from its buffers: quiescing, restarting and
//! waiting on them.

use super::*;

impl Hw {
    /// SOFT_RESET of the core, then a soft reset of the DMA. The core keeps what it has
    /// queued for S2MM and closes a frame in flight with an ABORTED end-of-frame record
    /// (SPEC.md §6). While the transfer armed for this frame can still take it, it is
    /// drained up to that TLAST before the DMA reset: PG021 says a DMA stopped or reset
    /// with a stream coming "potentially terminates" it (S2MM data integrity not
    /// guaranteed), which could cut it mid-record and leave the rest to start the next
    /// transfer. What S2MM could not take (halted by an error) is drained after the
    /// restart, by [`Core::drain`].
    pub(super) fn quiesce(&mut self, s2mm_armed: bool) -> Result<()> {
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
    pub(super) fn drain_interrupts(&mut self) -> Result<()> {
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
    pub(super) fn wait_dma(&mut self, deadline: Instant) -> Result<()> {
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
    pub(super) fn wait_core(&mut self, deadline: Instant) -> Result<()> {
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
