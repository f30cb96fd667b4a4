//! The Xilinx AXI DMA (PG021) in direct register mode: reset, start, arm S2MM before
//! MM2S, LENGTH last, completion and every error bit decoded.

use std::fmt;
use std::time::{Duration, Instant};

use crate::dmabuf::{DeviceLease, LentRange};
use crate::error::{DriverError, Result};
use crate::hal::{Direction, RegisterWindow};

/// Alignment of MM2S source and S2MM destination addresses: the block design builds the
/// DMA with 64-bit memory-map data (`c_m_axi_mm2s_data_width 64`) and without the data
/// realignment engine (`c_include_mm2s_dre 0`), so PG021 requires 8-byte aligned addresses.
pub const ADDRESS_ALIGN: u64 = 8;

/// PG021 register offsets (direct register mode).
pub mod reg {
    /// MM2S control.
    pub const MM2S_DMACR: usize = 0x00;
    /// MM2S status.
    pub const MM2S_DMASR: usize = 0x04;
    /// MM2S source address, low 32 bits.
    pub const MM2S_SA: usize = 0x18;
    /// MM2S source address, high 32 bits (64-bit builds only; written 0 otherwise harmless).
    pub const MM2S_SA_MSB: usize = 0x1C;
    /// MM2S transfer length in bytes: writing it starts the transfer.
    pub const MM2S_LENGTH: usize = 0x28;
    /// S2MM control.
    pub const S2MM_DMACR: usize = 0x30;
    /// S2MM status.
    pub const S2MM_DMASR: usize = 0x34;
    /// S2MM destination address, low 32 bits.
    pub const S2MM_DA: usize = 0x48;
    /// S2MM destination address, high 32 bits.
    pub const S2MM_DA_MSB: usize = 0x4C;
    /// S2MM buffer length in; after completion the bytes actually written.
    pub const S2MM_LENGTH: usize = 0x58;
    /// Bytes of window the driver needs.
    pub const WINDOW: usize = 0x5C;
}

/// DMACR and DMASR bits (PG021).
pub mod bits {
    /// DMACR: run/stop.
    pub const CR_RS: u32 = 1 << 0;
    /// DMACR: soft reset (self-clearing; resets both channels).
    pub const CR_RESET: u32 = 1 << 2;
    /// DMACR: interrupt on complete enable.
    pub const CR_IOC_IRQ_EN: u32 = 1 << 12;
    /// DMACR: delay interrupt enable.
    pub const CR_DLY_IRQ_EN: u32 = 1 << 13;
    /// DMACR: error interrupt enable.
    pub const CR_ERR_IRQ_EN: u32 = 1 << 14;
    /// DMASR: halted (1 after reset and after an error).
    pub const SR_HALTED: u32 = 1 << 0;
    /// DMASR: idle (transfer done; reads 0 before the first transfer).
    pub const SR_IDLE: u32 = 1 << 1;
    /// DMASR: scatter-gather engine included (never in this design).
    pub const SR_SG_INCLD: u32 = 1 << 3;
    /// DMASR: internal error (length 0, packet longer than LENGTH, missing TLAST).
    pub const SR_DMA_INT_ERR: u32 = 1 << 4;
    /// DMASR: slave error (memory refused the access).
    pub const SR_DMA_SLV_ERR: u32 = 1 << 5;
    /// DMASR: decode error (no slave at the address).
    pub const SR_DMA_DEC_ERR: u32 = 1 << 6;
    /// DMASR: SG internal error.
    pub const SR_SG_INT_ERR: u32 = 1 << 8;
    /// DMASR: SG slave error.
    pub const SR_SG_SLV_ERR: u32 = 1 << 9;
    /// DMASR: SG decode error.
    pub const SR_SG_DEC_ERR: u32 = 1 << 10;
    /// DMASR: interrupt on complete (write 1 to clear).
    pub const SR_IOC_IRQ: u32 = 1 << 12;
    /// DMASR: delay interrupt (write 1 to clear).
    pub const SR_DLY_IRQ: u32 = 1 << 13;
    /// DMASR: error interrupt (write 1 to clear).
    pub const SR_ERR_IRQ: u32 = 1 << 14;
    /// All write-1-to-clear bits.
    pub const SR_IRQ_ALL: u32 = SR_IOC_IRQ | SR_DLY_IRQ | SR_ERR_IRQ;
    /// All error bits.
    pub const SR_ERR_ALL: u32 = SR_DMA_INT_ERR
        | SR_DMA_SLV_ERR
        | SR_DMA_DEC_ERR
        | SR_SG_INT_ERR
        | SR_SG_SLV_ERR
        | SR_SG_DEC_ERR;
}

/// The two channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Memory to stream: pixels into the core.
    Mm2s,
    /// Stream to memory: records out of the core.
    S2mm,
}

impl Channel {
    fn cr(self) -> usize {
        match self {
            Channel::Mm2s => reg::MM2S_DMACR,
            Channel::S2mm => reg::S2MM_DMACR,
        }
    }

    fn sr(self) -> usize {
        match self {
            Channel::Mm2s => reg::MM2S_DMASR,
            Channel::S2mm => reg::S2MM_DMASR,
        }
    }
}

impl fmt::Display for Channel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Channel::Mm2s => "MM2S",
            Channel::S2mm => "S2MM",
        })
    }
}

/// One DMASR error bit, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DmaFault {
    /// DMAIntErr (0x10): length 0, a packet longer than S2MM_LENGTH, or no TLAST.
    Internal,
    /// DMASlvErr (0x20): the memory refused the access.
    Slave,
    /// DMADecErr (0x40): no slave at the address (a bad buffer address).
    Decode,
    /// SGIntErr (scatter-gather; not expected in direct mode).
    SgInternal,
    /// SGSlvErr (scatter-gather; not expected in direct mode).
    SgSlave,
    /// SGDecErr (scatter-gather; not expected in direct mode).
    SgDecode,
}

impl DmaFault {
    /// Every error bit set in a DMASR value, most specific first (decode, slave, internal).
    pub fn all(status: u32) -> Vec<DmaFault> {
        [
            (bits::SR_DMA_DEC_ERR, DmaFault::Decode),
            (bits::SR_DMA_SLV_ERR, DmaFault::Slave),
            (bits::SR_DMA_INT_ERR, DmaFault::Internal),
            (bits::SR_SG_DEC_ERR, DmaFault::SgDecode),
            (bits::SR_SG_SLV_ERR, DmaFault::SgSlave),
            (bits::SR_SG_INT_ERR, DmaFault::SgInternal),
        ]
        .into_iter()
        .filter(|(b, _)| status & b != 0)
        .map(|(_, f)| f)
        .collect()
    }

    /// The DMASR bit of this fault.
    pub fn bit(self) -> u32 {
        match self {
            DmaFault::Internal => bits::SR_DMA_INT_ERR,
            DmaFault::Slave => bits::SR_DMA_SLV_ERR,
            DmaFault::Decode => bits::SR_DMA_DEC_ERR,
            DmaFault::SgInternal => bits::SR_SG_INT_ERR,
            DmaFault::SgSlave => bits::SR_SG_SLV_ERR,
            DmaFault::SgDecode => bits::SR_SG_DEC_ERR,
        }
    }
}

impl fmt::Display for DmaFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DmaFault::Internal => "internal error (length mismatch or missing TLAST)",
            DmaFault::Slave => "slave error (memory refused the access)",
            DmaFault::Decode => "decode error (invalid address)",
            DmaFault::SgInternal => "scatter-gather internal error",
            DmaFault::SgSlave => "scatter-gather slave error",
            DmaFault::SgDecode => "scatter-gather decode error",
        })
    }
}

/// A DMASR value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DmaStatus(pub u32);

impl DmaStatus {
    /// Halted.
    pub fn halted(self) -> bool {
        self.0 & bits::SR_HALTED != 0
    }
    /// Idle.
    pub fn idle(self) -> bool {
        self.0 & bits::SR_IDLE != 0
    }
    /// Interrupt on complete pending.
    pub fn ioc(self) -> bool {
        self.0 & bits::SR_IOC_IRQ != 0
    }
    /// Any error bit.
    pub fn error(self) -> Option<DmaFault> {
        DmaFault::all(self.0).into_iter().next()
    }
    /// A transfer finished: Idle and IOC.
    pub fn done(self) -> bool {
        self.idle() && self.ioc()
    }
}

/// Typed access to the DMA's registers, borrowed from its window.
#[derive(Debug, Clone, Copy)]
pub struct DmaRegs<'a> {
    win: &'a dyn RegisterWindow,
}

impl DmaRegs<'_> {
    /// Reads a register.
    pub fn read(&self, offset: usize) -> u32 {
        self.win.read32(offset)
    }
    /// Writes a register (crate-private: the address registers take only a lease).
    pub(crate) fn write(&self, offset: usize, value: u32) {
        self.win.write32(offset, value)
    }
    /// A channel's status.
    pub fn status(&self, ch: Channel) -> DmaStatus {
        DmaStatus(self.win.read32(ch.sr()))
    }
    /// A channel's control.
    pub fn control(&self, ch: Channel) -> u32 {
        self.win.read32(ch.cr())
    }
}

/// One AXI DMA in direct register mode.
#[derive(Debug)]
pub struct AxiDma {
    name: String,
    win: Box<dyn RegisterWindow>,
    length_bits: u32,
}

impl AxiDma {
    /// Wraps the DMA's register window. `length_bits` is the build's LENGTH width
    /// (`c_sg_length_width`, from the manifest).
    pub fn new(
        name: impl Into<String>,
        win: Box<dyn RegisterWindow>,
        length_bits: u32,
    ) -> Result<Self> {
        let name = name.into();
        if win.size() < reg::WINDOW {
            return Err(DriverError::Window {
                device: name,
                size: win.size(),
                offset: reg::WINDOW,
            });
        }
        Ok(AxiDma {
            name,
            win,
            length_bits,
        })
    }

    /// The registers.
    pub fn regs(&self) -> DmaRegs<'_> {
        DmaRegs { win: &*self.win }
    }

    /// The LENGTH register's width in bits (from the manifest).
    pub fn length_bits(&self) -> u32 {
        self.length_bits
    }

    /// The largest transfer LENGTH allows.
    pub fn max_transfer(&self) -> usize {
        (1usize << self.length_bits.min(31)) - 1
    }

    /// Soft reset (DMACR.Reset resets both channels); waits for the bit to clear.
    pub fn reset(&mut self, timeout: Duration) -> Result<()> {
        let r = self.regs();
        r.write(reg::MM2S_DMACR, bits::CR_RESET);
        let t0 = Instant::now();
        loop {
            let busy = (r.control(Channel::Mm2s) | r.control(Channel::S2mm)) & bits::CR_RESET != 0;
            if !busy {
                return Ok(());
            }
            if t0.elapsed() > timeout {
                return Err(self.timeout("the DMA soft reset to finish", timeout, 0));
            }
            std::thread::yield_now();
        }
    }

    /// Soft reset through one channel's DMACR (PG021: either channel's Reset resets the
    /// whole engine); waits for both channels' Reset bits to clear and returns how long
    /// that took. `harrier selftest --board` resets through each channel in turn.
    pub fn reset_channel(&mut self, ch: Channel, timeout: Duration) -> Result<Duration> {
        let r = self.regs();
        r.write(ch.cr(), bits::CR_RESET);
        let t0 = Instant::now();
        loop {
            let busy = (r.control(Channel::Mm2s) | r.control(Channel::S2mm)) & bits::CR_RESET != 0;
            if !busy {
                return Ok(t0.elapsed());
            }
            if t0.elapsed() > timeout {
                return Err(self.timeout(
                    match ch {
                        Channel::Mm2s => "the DMA soft reset through MM2S_DMACR to finish",
                        Channel::S2mm => "the DMA soft reset through S2MM_DMACR to finish",
                    },
                    timeout,
                    0,
                ));
            }
            std::thread::yield_now();
        }
    }

    /// Stops both channels (RS = 0, interrupts off) without waiting.
    pub fn halt(&mut self) {
        let r = self.regs();
        for ch in [Channel::Mm2s, Channel::S2mm] {
            r.write(ch.cr(), 0);
            r.write(ch.sr(), bits::SR_IRQ_ALL);
        }
    }

    /// Sets RS on both channels with the interrupt enables, clears stale interrupt bits,
    /// and waits until neither channel is halted.
    pub fn start(&mut self, irq: bool, timeout: Duration) -> Result<()> {
        let r = self.regs();
        let cr = bits::CR_RS
            | if irq {
                bits::CR_IOC_IRQ_EN | bits::CR_ERR_IRQ_EN
            } else {
                0
            };
        for ch in [Channel::S2mm, Channel::Mm2s] {
            r.write(ch.cr(), cr);
            r.write(ch.sr(), bits::SR_IRQ_ALL);
        }
        let t0 = Instant::now();
        while r.status(Channel::S2mm).halted() || r.status(Channel::Mm2s).halted() {
            if t0.elapsed() > timeout {
                return Err(self.timeout("the DMA to leave Halted", timeout, 0));
            }
            std::thread::yield_now();
        }
        Ok(())
    }

    fn check_length(&self, len: usize) -> Result<()> {
        if len == 0 || len > self.max_transfer() {
            return Err(DriverError::TransferLength {
                core: self.name.clone(),
                bytes: len,
                bits: self.length_bits,
            });
        }
        Ok(())
    }

    fn check_lease(&self, ch: Channel, lease: &DeviceLease<'_>, want: Direction) -> Result<u64> {
        self.check_range(ch, lease.phys_addr(), lease.len(), lease.direction(), want)
    }

    fn check_range(
        &self,
        ch: Channel,
        addr: u64,
        len: usize,
        dir: Direction,
        want: Direction,
    ) -> Result<u64> {
        if dir != want || addr % ADDRESS_ALIGN != 0 {
            return Err(DriverError::Unaligned {
                core: self.name.clone(),
                channel: ch,
                addr,
                align: ADDRESS_ALIGN,
                reason: if dir != want {
                    "the buffer was lent the other way"
                } else {
                    "not aligned to the 64-bit memory-map width (no DRE)"
                },
            });
        }
        self.check_length(len)?;
        Ok(addr)
    }

    /// [`AxiDma::arm_s2mm`] on a range lent with [`crate::DmaBuffer::lend_range`].
    pub fn arm_s2mm_range(&mut self, lent: &LentRange) -> Result<()> {
        let addr = self.check_range(
            Channel::S2mm,
            lent.phys_addr(),
            lent.len(),
            lent.direction(),
            Direction::FromDevice,
        )?;
        self.write_s2mm(addr, lent.len());
        Ok(())
    }

    /// [`AxiDma::start_mm2s`] on a range lent with [`crate::DmaBuffer::lend_range`].
    pub fn start_mm2s_range(&mut self, lent: &LentRange) -> Result<()> {
        let addr = self.check_range(
            Channel::Mm2s,
            lent.phys_addr(),
            lent.len(),
            lent.direction(),
            Direction::ToDevice,
        )?;
        self.write_mm2s(addr, lent.len());
        Ok(())
    }

    /// [`AxiDma::start_mm2s`] at a bus address that another buffer lent for reading
    /// ([`crate::Core::submit_from`]: the range itself stays with its owner).
    pub(crate) fn start_mm2s_at(&mut self, addr: u64, len: usize) -> Result<()> {
        let addr = self.check_range(
            Channel::Mm2s,
            addr,
            len,
            Direction::ToDevice,
            Direction::ToDevice,
        )?;
        self.write_mm2s(addr, len);
        Ok(())
    }

    fn write_s2mm(&mut self, addr: u64, len: usize) {
        let r = self.regs();
        r.write(reg::S2MM_DMASR, bits::SR_IRQ_ALL);
        r.write(reg::S2MM_DA, addr as u32);
        r.write(reg::S2MM_DA_MSB, (addr >> 32) as u32);
        r.write(reg::S2MM_LENGTH, len as u32);
    }

    fn write_mm2s(&mut self, addr: u64, len: usize) {
        let r = self.regs();
        r.write(reg::MM2S_DMASR, bits::SR_IRQ_ALL);
        r.write(reg::MM2S_SA, addr as u32);
        r.write(reg::MM2S_SA_MSB, (addr >> 32) as u32);
        r.write(reg::MM2S_LENGTH, len as u32);
    }

    /// Arms S2MM on a buffer lent for writing: address, then LENGTH (the whole lease)
    /// last. Arm it before MM2S. The bytes received are [`AxiDma::s2mm_bytes`].
    pub fn arm_s2mm(&mut self, lease: &DeviceLease<'_>) -> Result<()> {
        let addr = self.check_lease(Channel::S2mm, lease, Direction::FromDevice)?;
        self.write_s2mm(addr, lease.len());
        Ok(())
    }

    /// Starts MM2S on a lent buffer: address, then LENGTH (the whole lease) last (writing
    /// it starts the transfer).
    ///
    /// ```compile_fail
    /// # fn f(dma: &mut harrier_driver::axi_dma::AxiDma) {
    /// dma.start_mm2s(0x1000_0000, 4096); // a raw address: refused at compile time
    /// # }
    /// ```
    pub fn start_mm2s(&mut self, lease: &DeviceLease<'_>) -> Result<()> {
        let addr = self.check_lease(Channel::Mm2s, lease, Direction::ToDevice)?;
        self.write_mm2s(addr, lease.len());
        Ok(())
    }

    /// A channel's status.
    pub fn status(&self, ch: Channel) -> DmaStatus {
        self.regs().status(ch)
    }

    /// Clears a channel's interrupt bits (write 1 to clear).
    pub fn ack(&mut self, ch: Channel) {
        self.regs().write(ch.sr(), bits::SR_IRQ_ALL);
    }

    /// Bytes the S2MM channel wrote in the last transfer (S2MM_LENGTH after completion).
    pub fn s2mm_bytes(&self) -> usize {
        self.regs().read(reg::S2MM_LENGTH) as usize
    }

    /// The first error on either channel, as a typed error.
    pub fn check_errors(&self) -> Result<()> {
        for ch in [Channel::Mm2s, Channel::S2mm] {
            let st = self.status(ch);
            if let Some(fault) = st.error() {
                return Err(DriverError::Dma {
                    core: self.name.clone(),
                    channel: ch,
                    fault,
                    status: st.0,
                });
            }
        }
        Ok(())
    }

    pub(crate) fn timeout(
        &self,
        what: &'static str,
        timeout: Duration,
        core_status: u32,
    ) -> DriverError {
        DriverError::Timeout {
            core: self.name.clone(),
            waiting_for: what,
            timeout,
            mm2s_status: self.status(Channel::Mm2s).0,
            s2mm_status: self.status(Channel::S2mm).0,
            core_status,
        }
    }
}
