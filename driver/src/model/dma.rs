//! One core's slot of the model: the AXI DMA's two channels (PG021 direct register mode),
//! its interrupt line, the emulated DDR regions, and the transfers between them and the core.

use super::*;

#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Chan {
    pub(super) cr: u32,
    pub(super) sr: u32,
    pub(super) addr: u32,
    pub(super) addr_msb: u32,
    pub(super) length: u32,
}

impl Chan {
    pub(super) fn reset() -> Chan {
        Chan {
            cr: 0x0001_0000,
            sr: dbits::SR_HALTED,
            ..Chan::default()
        }
    }

    pub(super) fn halted(&self) -> bool {
        self.sr & dbits::SR_HALTED != 0
    }

    pub(super) fn error(&mut self, bit: u32) {
        self.sr |= bit | dbits::SR_ERR_IRQ | dbits::SR_HALTED;
        self.sr &= !dbits::SR_IDLE;
        self.cr &= !dbits::CR_RS;
    }

    pub(super) fn complete(&mut self) {
        self.sr |= dbits::SR_IDLE | dbits::SR_IOC_IRQ;
    }

    pub(super) fn line(&self) -> bool {
        self.sr & self.cr & dbits::SR_IRQ_ALL != 0
    }
}

#[derive(Debug, Default, Clone, Copy)]
pub(super) struct Irq {
    pub(super) enabled: bool,
    pub(super) count: u32,
    pub(super) spurious: bool,
    pub(super) suppress: bool,
    pub(super) swallowed: bool,
}

/// A buffer in the model's DDR, with what a cached, non-coherent CPU mapping of it would
/// hold, line by line ([`CACHE_LINE`]): a line the CPU wrote and did not clean could be
/// written back over what the device writes, or be missed by a device read; a line the
/// device wrote and the CPU did not invalidate may be a stale copy in the CPU's cache.
#[derive(Debug)]
pub(super) struct Region {
    pub(super) name: String,
    pub(super) phys: u64,
    pub(super) data: Vec<u8>,
    /// Per line: the CPU wrote it since the last sync for the device.
    pub(super) cpu_dirty: Vec<bool>,
    /// Per line: the device wrote it since the last sync for the CPU.
    pub(super) dev_dirty: Vec<bool>,
}

impl Region {
    pub(super) fn new(name: String, phys: u64, size: usize) -> Region {
        let lines = size.div_ceil(CACHE_LINE);
        Region {
            name,
            phys,
            data: vec![0; size],
            cpu_dirty: vec![false; lines],
            dev_dirty: vec![false; lines],
        }
    }

    pub(super) fn lines(off: usize, len: usize) -> Range<usize> {
        if len == 0 {
            return 0..0;
        }
        off / CACHE_LINE..(off + len).div_ceil(CACHE_LINE)
    }

    pub(super) fn mark(flags: &mut [bool], off: usize, len: usize, value: bool) {
        flags[Self::lines(off, len)].fill(value);
    }

    pub(super) fn any(flags: &[bool], off: usize, len: usize) -> bool {
        flags[Self::lines(off, len)].iter().any(|&f| f)
    }
}

#[derive(Debug, Default)]
pub(super) struct Ddr {
    pub(super) regions: Vec<Region>,
    pub(super) violations: Vec<String>,
}

impl Ddr {
    pub(super) fn find(&mut self, addr: u64, len: usize) -> Option<(&mut Region, usize)> {
        self.regions.iter_mut().find_map(|r| {
            let off = addr.checked_sub(r.phys)? as usize;
            (off.checked_add(len)? <= r.data.len()).then_some((r, off))
        })
    }
}

pub(super) struct CoreState {
    pub(super) mm2s: Chan,
    pub(super) s2mm: Chan,
    pub(super) s2mm_capacity: Option<usize>,
    /// The core's output not yet taken by S2MM, one transfer (up to TLAST) each: it
    /// stays in the core across a DMA reset.
    pub(super) pending_out: VecDeque<Vec<u8>>,
    /// Output made by a register write (SOFT_RESET) is on the stream until then.
    pub(super) out_due: Option<Instant>,
    pub(super) stalled_in: Option<Vec<u8>>,
    pub(super) scheduled: Option<(Instant, Channel)>,
    pub(super) core: Box<dyn CoreEmulator>,
    pub(super) irq: [Irq; 2],
    /// DMA errors to come, one transfer each, in the order injected.
    pub(super) dma_faults: VecDeque<(Channel, DmaFault)>,
    pub(super) short: Option<usize>,
    pub(super) identity: Option<(u32, u32)>,
    pub(super) reset_stuck: bool,
    pub(super) log: VecDeque<Access>,
    pub(super) length_mask: u32,
    pub(super) latency: Duration,
    /// The core's time from its last input beat to its end-of-frame record.
    pub(super) tail: Duration,
    /// The output of the frame in its tail, due then (the core is busy until then).
    pub(super) held: Option<(Instant, Vec<u8>)>,
    /// The core finished a frame then and has had no input since.
    pub(super) idle_since: Option<Instant>,
    pub(super) pl: PlCounters,
    pub(super) pl_hz: u64,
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

pub(super) const LOG_CAP: usize = 4096;

/// Model time for records a register write made to reach S2MM.
pub(super) const OUT_LATENCY: Duration = Duration::from_micros(100);

impl CoreState {
    pub(super) fn log(&mut self, device: Device, write: bool, offset: usize, value: u32) {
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

    pub(super) fn dma_reset(&mut self) {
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
    pub(super) fn core_ready(&mut self) -> bool {
        self.held.is_none() && self.core.ready()
    }

    /// The next instant the model has something to do by itself.
    pub(super) fn next_event(&self) -> Option<Instant> {
        [
            self.scheduled.map(|s| s.0),
            self.held.as_ref().map(|h| h.0),
            self.out_due,
        ]
        .into_iter()
        .flatten()
        .min()
    }

    pub(super) fn chan(&mut self, ch: Channel) -> &mut Chan {
        match ch {
            Channel::Mm2s => &mut self.mm2s,
            Channel::S2mm => &mut self.s2mm,
        }
    }

    pub(super) fn read_dma(&mut self, off: usize) -> u32 {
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

    pub(super) fn write_dma(&mut self, off: usize, v: u32, ddr: &Mutex<Ddr>) {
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

    pub(super) fn read_core(&mut self, off: usize) -> u32 {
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
    pub(super) fn advance(&mut self, ddr: &Mutex<Ddr>) {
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

    pub(super) fn run_mm2s(&mut self, ddr: &Mutex<Ddr>) {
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

    pub(super) fn feed(&mut self, data: &[u8], ddr: &Mutex<Ddr>) {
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

    pub(super) fn queue_output(&mut self, out: Vec<u8>, ddr: &Mutex<Ddr>) {
        if !out.is_empty() {
            if self.s2mm_capacity.is_none() {
                self.pl.output_waits += 1;
            }
            self.pending_out.push_back(out);
            self.deliver(ddr);
        }
    }

    pub(super) fn write_core(&mut self, off: usize, value: u32, ddr: &Mutex<Ddr>) {
        self.core.write32(off as u32, value);
        if let Some(out) = self.core.take_output() {
            self.out_due = Some(Instant::now() + OUT_LATENCY);
            self.queue_output(out, ddr);
        }
    }

    pub(super) fn deliver(&mut self, ddr: &Mutex<Ddr>) {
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
    pub(super) fn update_irqs(&mut self) -> bool {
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
