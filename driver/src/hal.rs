//! The bottom of the driver: the few traits that the OS layer ([`crate::os`]) and the
//! device model ([`crate::model`]) implement. Everything above ([`crate::axi_dma`],
//! [`crate::harris`], [`crate::Core`], [`crate::Board`]) uses only these, so it runs
//! unchanged on a Zynq and against the model.

use std::fmt;
use std::time::Duration;

use crate::error::Result;

/// A window of 32-bit memory-mapped registers (one UIO map, or its model).
///
/// Offsets are bytes from the window's start and must be 4-aligned and inside
/// [`RegisterWindow::size`]; the register blocks above check their highest offset once,
/// when they are built, so a register access never fails at run time. An implementation
/// panics on an offset outside the window (a bug in the driver, never a run-time state).
pub trait RegisterWindow: Send + fmt::Debug {
    /// A name for messages (the UIO device name).
    fn name(&self) -> &str;
    /// Size of the window in bytes.
    fn size(&self) -> usize;
    /// Reads the register at `offset`.
    fn read32(&self, offset: usize) -> u32;
    /// Writes the register at `offset`.
    fn write32(&self, offset: usize, value: u32);
}

/// An interrupt line as UIO gives it (`uio_pdrv_genirq`): the kernel disables the line in
/// its handler, so it must be re-enabled before every wait.
pub trait Interrupt: Send + fmt::Debug {
    /// Re-enables the interrupt (UIO: writes a 4-byte 1).
    fn enable(&mut self) -> Result<()>;
    /// Waits for an interrupt at most `timeout`. `Ok(Some(count))` is the total event
    /// count after the interrupt (a jump of more than one means interrupts were missed),
    /// `Ok(None)` a timeout. A zero timeout only collects an event already pending.
    fn wait(&mut self, timeout: Duration) -> Result<Option<u32>>;
}

/// Which way a DMA transfer moves data (u-dma-buf's `sync_direction`: 1 and 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// The device reads the buffer (MM2S).
    ToDevice,
    /// The device writes the buffer (S2MM).
    FromDevice,
}

/// Physically contiguous memory that the DMA reads and writes (a u-dma-buf buffer, or a
/// region of the model's DDR). The driver reaches it only through [`crate::DmaBuffer`],
/// which keeps the CPU off it while the DMA owns it.
pub trait DmaMemory: Send + fmt::Debug {
    /// The buffer's name (u-dma-buf `device-name`).
    fn name(&self) -> &str;
    /// Bus address the DMA uses.
    fn phys_addr(&self) -> u64;
    /// Size in bytes.
    fn size(&self) -> usize;
    /// Copies `out.len()` bytes from `offset` out of the buffer.
    fn read(&self, offset: usize, out: &mut [u8]) -> Result<()>;
    /// Calls `f` once with the bytes `offset..offset+len`, read where they are (a mapped
    /// buffer's own bytes: no copy) and returns the bytes copied to do it: 0 in place,
    /// `len` for this default, which copies them out first. Like [`DmaMemory::read`], only
    /// for bytes the device does not write meanwhile ([`crate::DmaBuffer`] sees to it).
    fn read_in_place(&self, offset: usize, len: usize, f: &mut dyn FnMut(&[u8])) -> Result<usize> {
        let mut copy = vec![0u8; len];
        self.read(offset, &mut copy)?;
        f(&copy);
        Ok(len)
    }
    /// Copies `data` into the buffer at `offset`.
    fn write(&mut self, offset: usize, data: &[u8]) -> Result<()>;
    /// Hands `offset..offset+len` to the device before a transfer: for
    /// [`Direction::ToDevice`] CPU writes become visible to it (cache clean); for
    /// [`Direction::FromDevice`] no dirty line may later overwrite what it writes (cache
    /// invalidate), as the kernel's `dma_sync_single_for_device` does for each direction.
    fn sync_for_device(&mut self, offset: usize, len: usize, dir: Direction) -> Result<()>;
    /// Makes device writes in `offset..offset+len` visible to the CPU (cache invalidate).
    fn sync_for_cpu(&mut self, offset: usize, len: usize) -> Result<()>;
    /// True if the CPU's mapping is cached and not coherent, so that the syncs maintain
    /// cache lines (false: a write-combining mapping, or a coherent buffer).
    fn needs_maintenance(&self) -> bool {
        true
    }
    /// Exports `offset..offset+len` (page-aligned) as a dma-buf, for a device driver that
    /// imports one (a V4L2 camera capturing straight into the buffer, `V4L2_MEMORY_DMABUF`).
    fn export_dmabuf(&self, offset: usize, len: usize) -> Result<std::os::fd::OwnedFd> {
        let _ = (offset, len);
        Err(crate::DriverError::io(
            self.name(),
            std::io::Error::new(
                std::io::ErrorKind::Unsupported,
                "this buffer cannot be exported as a dma-buf",
            ),
        ))
    }
}

/// A UIO device, opened: its first register map and its interrupt.
#[derive(Debug)]
pub struct UioHandle {
    /// Map 0 of the device.
    pub regs: Box<dyn RegisterWindow>,
    /// Its interrupt.
    pub irq: Box<dyn Interrupt>,
}

/// Where devices come from: the real kernel ([`crate::os::LinuxPlatform`]) or the device
/// model ([`crate::model::DeviceModel`]). Opening takes ownership: a second open of the
/// same device fails with [`crate::DriverError::Busy`] until the first is dropped.
pub trait Platform {
    /// Checks that the PL is programmed and its clock runs at `expected_hz` (the
    /// manifest's `pl_clock_hz`). Called before the first register access: on a Zynq a
    /// register read with the PL unprogrammed or unclocked hangs the CPU.
    fn check_pl(&self, expected_hz: u64) -> Result<()>;
    /// Opens the UIO device with this name (`/sys/class/uio/uioN/name`).
    fn open_uio(&self, name: &str) -> Result<UioHandle>;
    /// Opens the u-dma-buf buffer with this name.
    fn open_buffer(&self, name: &str) -> Result<Box<dyn DmaMemory>>;
}
