//! DMA buffers with ownership: the CPU reads and writes a [`DmaBuffer`]; lending it to
//! the device ([`DmaBuffer::lend`]) flushes the range and hands out a [`DeviceLease`]
//! that borrows the buffer mutably, so the CPU cannot touch it until the lease is
//! [reclaimed](DeviceLease::reclaim) (which invalidates the range the device wrote).
//!
//! Only what needs it is maintained: lending cleans (or, for a device write, invalidates)
//! the part of the range the CPU wrote since it was last lent, nothing if it wrote none
//! (a clean line is never written back, so it cannot land on what the device writes);
//! reclaiming invalidates the bytes the device wrote, not the range lent. The lines
//! maintained are counted ([`DmaBuffer::lines`]).
//!
//! ```
//! # use harrier_driver::{DeviceModel, DmaBuffer, Manifest, Platform};
//! let model = DeviceModel::new(&Manifest::model(1));
//! let mut buf = DmaBuffer::new(model.open_buffer("harrier-in0").unwrap());
//! buf.write(0, &[1, 2, 3, 4]).unwrap();
//! let lease = buf.lend(0, 4).unwrap(); // flushed; the DMA owns it now
//! let bus_address = lease.phys_addr();
//! lease.reclaim(4).unwrap(); // invalidated; the CPU owns it again
//! let mut out = [0u8; 4];
//! buf.read(0, &mut out).unwrap();
//! # assert_eq!(out, [1, 2, 3, 4]); let _ = bus_address;
//! ```
//!
//! Reading while the device owns the buffer does not compile:
//!
//! ```compile_fail
//! # use harrier_driver::{DeviceModel, DmaBuffer, Manifest, Platform};
//! let model = DeviceModel::new(&Manifest::model(1));
//! let mut buf = DmaBuffer::new(model.open_buffer("harrier-in0").unwrap());
//! let lease = buf.lend(0, 4).unwrap();
//! let mut out = [0u8; 4];
//! buf.read(0, &mut out).unwrap(); // error: `buf` is borrowed by the lease
//! lease.reclaim(4).unwrap();
//! ```

use std::fmt;
use std::ops::Range;

use crate::error::{DriverError, Result};
use crate::hal::{Direction, DmaMemory};

/// The cache line of the Cortex-A9's L1 and of the L2C-310, in bytes: the unit of cache
/// maintenance.
pub const CACHE_LINE: usize = 32;

/// Disjoint dirty ranges a [`DmaBuffer`] keeps apart (the two halves of the two-frame
/// queue and what is left of a fresh buffer's); more are merged into their bounding range.
const DIRTY_RANGES: usize = 4;

/// The cache lines `len` bytes from `offset` touch.
pub fn lines_spanned(offset: usize, len: usize) -> u64 {
    if len == 0 {
        return 0;
    }
    ((offset + len).div_ceil(CACHE_LINE) - offset / CACHE_LINE) as u64
}

/// Cache lines maintained (cleaned for the device to read, invalidated before or after it
/// writes), counted by [`DmaBuffer`]; zero where the mapping needs no maintenance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CacheLines {
    /// Lines cleaned (written back) before the device read them.
    pub cleaned: u64,
    /// Lines invalidated around a device write.
    pub invalidated: u64,
}

impl CacheLines {
    /// Both counts.
    pub fn total(&self) -> u64 {
        self.cleaned + self.invalidated
    }

    /// The lines maintained since `earlier` (a reading of the same counter).
    pub fn since(&self, earlier: CacheLines) -> CacheLines {
        CacheLines {
            cleaned: self.cleaned - earlier.cleaned,
            invalidated: self.invalidated - earlier.invalidated,
        }
    }
}

impl std::ops::AddAssign for CacheLines {
    fn add_assign(&mut self, o: CacheLines) {
        self.cleaned += o.cleaned;
        self.invalidated += o.invalidated;
    }
}

/// A DMA buffer that the CPU owns.
pub struct DmaBuffer {
    mem: Box<dyn DmaMemory>,
    /// The bytes the CPU may hold dirty in its cache: written since they were last lent.
    /// Disjoint, at most [`DIRTY_RANGES`] (more merge into one).
    dirty: Vec<Range<usize>>,
    lines: CacheLines,
    /// Ranges lent with [`DmaBuffer::lend_range`]: the CPU keeps off them until reclaimed.
    lent: Vec<Range<usize>>,
    /// Bytes the CPU copied into or out of the buffer ([`DmaBuffer::write`], `read`).
    copied: std::cell::Cell<u64>,
}

/// A range of a [`DmaBuffer`] lent to the device across calls (the two-frame queue of
/// [`crate::Core::submit`]): unlike a [`DeviceLease`] it does not borrow the buffer, so
/// the CPU may fill the other half while the device reads this one; the buffer refuses
/// any CPU access overlapping it until [`DmaBuffer::reclaim_range`] takes it back.
/// Only a buffer makes one, so its address is always a buffer's.
#[derive(Debug, PartialEq, Eq)]
#[must_use = "a lent range stays off-limits to the CPU until it is reclaimed"]
pub struct LentRange {
    phys: u64,
    offset: usize,
    len: usize,
    dir: Direction,
}

impl LentRange {
    /// The bus address of the lent range.
    pub fn phys_addr(&self) -> u64 {
        self.phys
    }
    /// Offset in its buffer.
    pub fn offset(&self) -> usize {
        self.offset
    }
    /// Bytes lent.
    pub fn len(&self) -> usize {
        self.len
    }
    /// True if nothing was lent (never: a transfer is at least one byte).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Which way the device moves the data.
    pub fn direction(&self) -> Direction {
        self.dir
    }
}

impl fmt::Debug for DmaBuffer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DmaBuffer")
            .field("name", &self.mem.name())
            .field("phys_addr", &format_args!("{:#x}", self.mem.phys_addr()))
            .field("size", &self.mem.size())
            .finish()
    }
}

impl DmaBuffer {
    /// Maintains the part of `offset..offset+len` the CPU wrote since it was last lent,
    /// and takes it off the dirty ranges.
    fn prepare(&mut self, offset: usize, len: usize, dir: Direction) -> Result<()> {
        self.take_dirty(offset, len, Some(dir))
    }

    /// Takes `offset..offset+len` off the dirty ranges, maintaining each part for `dir`
    /// first (`None`: the caller maintained the whole range already).
    fn take_dirty(&mut self, offset: usize, len: usize, dir: Option<Direction>) -> Result<()> {
        let mut rest = Vec::with_capacity(self.dirty.len() + 1);
        for d in std::mem::take(&mut self.dirty) {
            let (start, end) = (d.start.max(offset), d.end.min(offset + len));
            if start >= end {
                rest.push(d);
                continue;
            }
            if let Some(dir) = dir {
                if let Err(e) = self.mem.sync_for_device(start, end - start, dir) {
                    rest.push(d);
                    self.dirty = rest;
                    return Err(e);
                }
                self.count(dir, start, end - start);
            }
            if d.start < start {
                rest.push(d.start..start);
            }
            if end < d.end {
                rest.push(end..d.end);
            }
        }
        self.dirty = rest;
        self.merge_dirty();
        Ok(())
    }

    /// Keeps at most [`DIRTY_RANGES`] ranges (the bounding range of them all beyond).
    fn merge_dirty(&mut self) {
        if self.dirty.len() > DIRTY_RANGES {
            let start = self.dirty.iter().map(|r| r.start).min().unwrap_or(0);
            let end = self.dirty.iter().map(|r| r.end).max().unwrap_or(0);
            self.dirty.clear();
            self.dirty.push(start..end);
        }
    }

    /// Wraps memory from a [`crate::Platform`]. The whole buffer counts as dirty until it
    /// is first lent: an earlier owner may have left lines in the cache.
    pub fn new(mem: Box<dyn DmaMemory>) -> Self {
        let size = mem.size();
        DmaBuffer {
            mem,
            dirty: std::iter::once(0..size).collect(),
            lines: CacheLines::default(),
            lent: Vec::new(),
            copied: std::cell::Cell::new(0),
        }
    }

    /// Bytes the CPU has copied into and out of this buffer so far.
    pub fn copied(&self) -> u64 {
        self.copied.get()
    }

    fn check_not_lent(&self, offset: usize, len: usize) -> Result<()> {
        let end = offset + len;
        if len > 0 && self.lent.iter().any(|r| r.start < end && offset < r.end) {
            return Err(DriverError::Queue {
                core: self.mem.name().to_string(),
                what: "the CPU touched a range lent to the device",
            });
        }
        Ok(())
    }

    /// Lends `offset..offset+len` to the device (cleaned for [`Direction::ToDevice`],
    /// invalidated where the CPU wrote for [`Direction::FromDevice`], as [`DmaBuffer::lend`])
    /// without borrowing the buffer: CPU access overlapping it is refused until
    /// [`DmaBuffer::reclaim_range`].
    pub fn lend_range(&mut self, offset: usize, len: usize, dir: Direction) -> Result<LentRange> {
        self.check(offset, len)?;
        self.check_not_lent(offset, len)?;
        self.prepare(offset, len, dir)?;
        Ok(self.mark_lent(offset, len, dir))
    }

    /// Records `offset..offset+len` as lent to the device (checked and synced already).
    fn mark_lent(&mut self, offset: usize, len: usize, dir: Direction) -> LentRange {
        self.lent.push(offset..offset + len);
        LentRange {
            phys: self.mem.phys_addr() + offset as u64,
            offset,
            len,
            dir,
        }
    }

    /// Lends a range that something other than this mapping wrote (a camera driver
    /// capturing into the buffer) for the device to read: the whole range is cleaned,
    /// since a producer that writes through the kernel's own mapping of these pages (a
    /// CPU-side capture such as vivid, or a driver that copies) may hold it dirty in the
    /// cache where this buffer's dirty ranges cannot see it. A camera's DMA leaves
    /// nothing dirty, and the clean then writes nothing back; its lines are counted all
    /// the same (the frame's lines, the host-path budget's share for the input).
    pub fn lend_written(&mut self, offset: usize, len: usize) -> Result<LentRange> {
        self.check(offset, len)?;
        self.check_not_lent(offset, len)?;
        self.mem.sync_for_device(offset, len, Direction::ToDevice)?;
        self.count(Direction::ToDevice, offset, len);
        self.take_dirty(offset, len, None)?;
        Ok(self.mark_lent(offset, len, Direction::ToDevice))
    }

    /// Takes a lent range back once the device is done with it: invalidates the `written`
    /// bytes the device wrote from its start (nothing for a range the device only read).
    ///
    /// # Panics
    /// If `lent` came from another buffer (a bug in the caller).
    pub fn reclaim_range(&mut self, lent: LentRange, written: usize) -> Result<()> {
        assert_eq!(
            lent.phys - lent.offset as u64,
            self.mem.phys_addr(),
            "{}: a range lent by another buffer",
            self.mem.name()
        );
        let range = lent.offset..lent.offset + lent.len;
        if let Some(i) = self.lent.iter().position(|r| *r == range) {
            self.lent.swap_remove(i);
        }
        let len = written.min(lent.len);
        if lent.dir == Direction::FromDevice {
            self.mem.sync_for_cpu(lent.offset, len)?;
            self.count(Direction::FromDevice, lent.offset, len);
        } else {
            self.mem.sync_for_cpu(lent.offset, 0)?;
        }
        Ok(())
    }

    /// The cache lines this buffer's transfers have maintained so far.
    pub fn lines(&self) -> CacheLines {
        self.lines
    }

    fn count(&mut self, dir: Direction, offset: usize, len: usize) {
        if self.mem.needs_maintenance() {
            let n = lines_spanned(offset, len);
            match dir {
                Direction::ToDevice => self.lines.cleaned += n,
                Direction::FromDevice => self.lines.invalidated += n,
            }
        }
    }

    /// The buffer's name.
    pub fn name(&self) -> &str {
        self.mem.name()
    }

    /// Size in bytes.
    pub fn size(&self) -> usize {
        self.mem.size()
    }

    /// Bus address (for messages; a transfer takes it from the lease).
    pub fn phys_addr(&self) -> u64 {
        self.mem.phys_addr()
    }

    fn check(&self, offset: usize, len: usize) -> Result<()> {
        match offset.checked_add(len) {
            Some(end) if end <= self.mem.size() => Ok(()),
            _ => Err(DriverError::BufferTooSmall {
                buffer: self.mem.name().to_string(),
                needed: offset.saturating_add(len),
                size: self.mem.size(),
            }),
        }
    }

    /// Exports a page-aligned range as a dma-buf ([`DmaMemory::export_dmabuf`]).
    pub fn export_dmabuf(&self, offset: usize, len: usize) -> Result<std::os::fd::OwnedFd> {
        self.mem.export_dmabuf(offset, len)
    }

    /// Copies bytes out of the buffer.
    pub fn read(&self, offset: usize, out: &mut [u8]) -> Result<()> {
        self.check(offset, out.len())?;
        self.check_not_lent(offset, out.len())?;
        self.mem.read(offset, out)?;
        self.copied.set(self.copied.get() + out.len() as u64);
        Ok(())
    }

    /// Copies out bytes that another device wrote (a camera capturing into the buffer):
    /// the range is invalidated first, so that no line the CPU cached from an earlier
    /// frame in the same place is read instead. Counted as lines invalidated.
    pub fn read_written(&mut self, offset: usize, out: &mut [u8]) -> Result<()> {
        self.check(offset, out.len())?;
        self.check_not_lent(offset, out.len())?;
        self.mem.sync_for_cpu(offset, out.len())?;
        self.count(Direction::FromDevice, offset, out.len());
        self.read(offset, out)
    }

    /// Runs `f` on the bytes `offset..offset+len` where they are: a mapped buffer's own
    /// bytes, not a copy (what a copy took, if the memory cannot be read in place, counts
    /// in [`DmaBuffer::copied`]). Refused, as [`DmaBuffer::read`], on a range lent to the
    /// device.
    pub fn read_with<R>(&self, offset: usize, len: usize, f: impl FnOnce(&[u8]) -> R) -> Result<R> {
        self.check(offset, len)?;
        self.check_not_lent(offset, len)?;
        let (mut f, mut out) = (Some(f), None);
        let copied = self.mem.read_in_place(offset, len, &mut |b| {
            if let Some(f) = f.take() {
                out = Some(f(b));
            }
        })?;
        self.copied.set(self.copied.get() + copied as u64);
        Ok(out.expect("DmaMemory::read_in_place calls its closure once"))
    }

    /// Copies bytes into the buffer.
    pub fn write(&mut self, offset: usize, data: &[u8]) -> Result<()> {
        self.check(offset, data.len())?;
        self.check_not_lent(offset, data.len())?;
        self.mem.write(offset, data)?;
        self.copied.set(self.copied.get() + data.len() as u64);
        if !data.is_empty() {
            let end = offset + data.len();
            let mut new = offset..end;
            self.dirty.retain(|d| {
                let touches = d.start <= new.end && new.start <= d.end;
                if touches {
                    new = d.start.min(new.start)..d.end.max(new.end);
                }
                !touches
            });
            self.dirty.push(new);
            self.merge_dirty();
        }
        Ok(())
    }

    /// Hands `offset..offset+len` to the device to read (MM2S): flushes it and returns
    /// the lease, which keeps the CPU off the whole buffer until it is reclaimed.
    pub fn lend(&mut self, offset: usize, len: usize) -> Result<DeviceLease<'_>> {
        self.lend_dir(offset, len, Direction::ToDevice)
    }

    /// Hands `offset..offset+len` to the device to write (S2MM): invalidates it (no
    /// dirty line may land on what the device writes) and returns the lease.
    pub fn lend_for_write(&mut self, offset: usize, len: usize) -> Result<DeviceLease<'_>> {
        self.lend_dir(offset, len, Direction::FromDevice)
    }

    fn lend_dir(&mut self, offset: usize, len: usize, dir: Direction) -> Result<DeviceLease<'_>> {
        self.check(offset, len)?;
        self.check_not_lent(offset, len)?;
        self.prepare(offset, len, dir)?;
        Ok(DeviceLease {
            buf: self,
            offset,
            len,
            dir,
            reclaimed: false,
        })
    }
}

/// A buffer the device owns. The CPU gets it back with [`DeviceLease::reclaim`]; dropping
/// the lease (an error path, after the DMA was reset) invalidates the whole buffer.
pub struct DeviceLease<'a> {
    buf: &'a mut DmaBuffer,
    offset: usize,
    len: usize,
    dir: Direction,
    reclaimed: bool,
}

impl fmt::Debug for DeviceLease<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DeviceLease")
            .field("buffer", &self.buf.name())
            .field("offset", &self.offset)
            .field("len", &self.len)
            .field("dir", &self.dir)
            .finish()
    }
}

impl DeviceLease<'_> {
    /// The bus address of the lent range. Only a lease reaches the DMA's address
    /// registers ([`crate::axi_dma::AxiDma::start_mm2s`], `arm_s2mm`): no safe function
    /// points the engine at an arbitrary physical address.
    pub fn phys_addr(&self) -> u64 {
        self.buf.mem.phys_addr() + self.offset as u64
    }

    /// Bytes lent.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if nothing was lent (never: a transfer is at least one byte).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Which way the device moves the data.
    pub fn direction(&self) -> Direction {
        self.dir
    }

    /// Ends the lease once the device is done: invalidates `len` bytes from the lent
    /// offset (what the device wrote) and gives the CPU the buffer back.
    pub fn reclaim(mut self, len: usize) -> Result<()> {
        self.reclaimed = true;
        let len = len.min(self.buf.size() - self.offset);
        self.buf.mem.sync_for_cpu(self.offset, len)?;
        if self.dir == Direction::FromDevice {
            self.buf.count(Direction::FromDevice, self.offset, len);
        }
        Ok(())
    }
}

impl Drop for DeviceLease<'_> {
    fn drop(&mut self) {
        if !self.reclaimed {
            let size = self.buf.size();
            match self.buf.mem.sync_for_cpu(0, size) {
                Ok(()) => self.buf.count(Direction::FromDevice, 0, size),
                Err(e) => log::warn!(
                    "{}: sync for CPU after an aborted transfer: {e}",
                    self.buf.name()
                ),
            }
        }
    }
}
