//! u-dma-buf buffers: physical address and size from sysfs, the buffer mapped from
//! `/dev/<name>`, cache maintenance by ioctl (u-dma-buf 4.7 and later: no string on the
//! hot path) or, where the ioctl is not there, through the sysfs `sync_*` attributes.
//! Cached with explicit sync is the fast path; the fallback is `O_SYNC` with u-dma-buf's
//! `sync_mode` 2, a write-combining mapping (Normal non-cacheable on ARM: unaligned
//! copies work, writes are buffered) with a barrier before each transfer. A plain
//! `O_SYNC` mapping is strongly ordered on ARM: every byte is a bus access, and an
//! unaligned `memcpy` takes an alignment fault.
//!
//! A user-space `dsb` is not the kernel's `wmb()` on a Zynq: `wmb()` is `dsb` plus
//! `outer_sync()`, a Cache Sync of the L2C-310 that drains its store buffer, where
//! non-cacheable writes can wait; user space cannot reach that register. So before a
//! device reads a write-combined buffer, the frame's last line goes through u-dma-buf's
//! sync-for-device ioctl: the kernel's `outer_clean_range` ends in that Cache Sync.

use std::fs::{File, OpenOptions};
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use memmap2::{MmapOptions, MmapRaw};
use nix::fcntl::{Flock, FlockArg, OFlag};

use super::sysfs::{read_attr, read_hex, read_int, write_attr};
use crate::dmabuf::CACHE_LINE;
use crate::error::{DriverError, Result};
use crate::hal::{Direction, DmaMemory};

/// u-dma-buf's `sync_mode` for write-combine under `O_SYNC`.
pub const SYNC_MODE_WRITE_COMBINE: u32 = 2;

/// A full data synchronisation barrier: the CPU's buffered (write-combined) stores reach
/// memory before the following register write starts the DMA, and the DMA's writes are
/// seen by loads after the completion was read. Linux's `wmb()`/`rmb()` on ARMv7.
pub fn dma_barrier() {
    #[cfg(target_arch = "arm")]
    // SAFETY: `dsb sy` only waits for outstanding memory accesses; it reads and writes
    // no register or memory of the program.
    unsafe {
        std::arch::asm!("dsb sy", options(nostack, preserves_flags))
    };
    #[cfg(not(target_arch = "arm"))]
    std::sync::atomic::fence(std::sync::atomic::Ordering::SeqCst);
}

/// True if a refused sync ioctl means "no such ioctl here" (u-dma-buf before 4.7, a plain
/// file; ENOSYS under qemu-user) and the sysfs attributes should be used. Any other
/// error (EINVAL: a bad offset or size) is a real error, not a missing ioctl.
pub fn ioctl_missing(e: nix::errno::Errno) -> bool {
    matches!(e, nix::errno::Errno::ENOTTY | nix::errno::Errno::ENOSYS)
}

/// How the CPU maps a buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CacheMode {
    /// Cached mapping, flushed and invalidated around each transfer (fast).
    #[default]
    Cached,
    /// `O_SYNC` with `sync_mode` = 2: uncached, write-combining; a barrier (ARM `dsb`)
    /// instead of cache maintenance around each transfer.
    Uncached,
}

/// A u-dma-buf buffer as sysfs describes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UdmaBufInfo {
    /// Its `device-name`.
    pub name: String,
    /// Its sysfs directory.
    pub sysfs: PathBuf,
    /// `phys_addr`.
    pub phys_addr: u64,
    /// `size`.
    pub size: usize,
    /// `dma_coherent` (1: no cache maintenance needed).
    pub coherent: bool,
}

/// The sysfs class directories u-dma-buf uses (current name first, then the old one).
pub const CLASS_DIRS: [&str; 2] = ["class/u-dma-buf", "class/udmabuf"];

/// Every u-dma-buf buffer under the sysfs root.
pub fn list(sysfs_root: &Path) -> Result<Vec<UdmaBufInfo>> {
    let mut out = Vec::new();
    for class in CLASS_DIRS {
        let dir = sysfs_root.join(class);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for ent in entries {
            let ent = ent.map_err(|e| DriverError::io(&dir, e))?;
            let name = ent.file_name().to_string_lossy().into_owned();
            out.push(describe(&ent.path(), &name)?);
        }
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(out)
}

fn describe(dir: &Path, name: &str) -> Result<UdmaBufInfo> {
    Ok(UdmaBufInfo {
        name: name.into(),
        sysfs: dir.to_path_buf(),
        phys_addr: read_hex(&dir.join("phys_addr"), "a physical address")?,
        size: read_int(&dir.join("size"), "a buffer size")? as usize,
        coherent: read_attr(&dir.join("dma_coherent"))
            .map(|s| s == "1")
            .unwrap_or(false),
    })
}

/// The buffer with this name.
pub fn find(sysfs_root: &Path, name: &str) -> Result<UdmaBufInfo> {
    for class in CLASS_DIRS {
        let dir = sysfs_root.join(class).join(name);
        if dir.is_dir() {
            return describe(&dir, name);
        }
    }
    Err(DriverError::NotFound {
        kind: "u-dma-buf buffer",
        name: name.into(),
        root: sysfs_root.join(CLASS_DIRS[0]),
    })
}

// u-dma-buf-ioctl.h: U_DMA_BUF_IOCTL_SET_SYNC_FOR_CPU = _IOW('U', 5, uint64_t),
// U_DMA_BUF_IOCTL_SET_SYNC_FOR_DEVICE = _IOW('U', 6, uint64_t).
nix::ioctl_write_ptr!(ioctl_sync_for_cpu, b'U', 5, u64);
nix::ioctl_write_ptr!(ioctl_sync_for_device, b'U', 6, u64);

/// The argument of u-dma-buf's sync ioctls: offset in bits 63:32, size in bits 31:4
/// (16-byte granules), direction in bits 3:2, bit 0 set.
pub fn sync_arg(offset: usize, len: usize, direction: u32) -> u64 {
    let size = (len as u64).div_ceil(16) * 16;
    ((offset as u64 & 0xFFFF_FFFF) << 32) | (size & 0xFFFF_FFF0) | ((direction as u64 & 3) << 2) | 1
}

/// u-dma-buf-ioctl.h's `u_dma_buf_ioctl_export_args`: a range of the buffer as a dma-buf.
#[repr(C)]
#[derive(Debug, Default)]
pub struct ExportArgs {
    /// Bits 31:0: the new file's flags (`O_CLOEXEC`, `O_SYNC` for an uncached mmap of it).
    pub flags: u64,
    /// Bytes (a multiple of the page size).
    pub size: u64,
    /// Offset in the buffer (page-aligned).
    pub offset: u64,
    /// Out: the range's bus address.
    pub addr: u64,
    /// Out: the dma-buf's file descriptor.
    pub fd: i32,
}

// U_DMA_BUF_IOCTL_EXPORT = _IOWR('U', 10, u_dma_buf_ioctl_export_args) (u-dma-buf 4.5+).
nix::ioctl_readwrite!(ioctl_export, b'U', 10, ExportArgs);

/// The page size the kernel exports dma-bufs in (u-dma-buf refuses another alignment).
pub const PAGE: usize = 4096;

/// How cache maintenance reaches the kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SyncPath {
    /// The ioctls (tried first).
    Ioctl,
    /// The sysfs attributes (after the ioctl was refused).
    Sysfs,
}

/// An open, mapped u-dma-buf buffer; unmapped and closed on drop.
#[derive(Debug)]
pub struct UdmaBuf {
    info: UdmaBufInfo,
    map: MmapRaw,
    mode: CacheMode,
    path: PathBuf,
    sync_path: SyncPath,
    file: Flock<File>,
}

impl UdmaBuf {
    /// Opens `<dev_root>/<name>` and maps it whole.
    pub fn open(info: UdmaBufInfo, dev_root: &Path, mode: CacheMode) -> Result<UdmaBuf> {
        let path = dev_root.join(&info.name);
        let mut opts = OpenOptions::new();
        opts.read(true).write(true);
        if mode == CacheMode::Uncached {
            // sync_mode is read at open: write-combine instead of strongly ordered.
            write_attr(
                &info.sysfs.join("sync_mode"),
                &SYNC_MODE_WRITE_COMBINE.to_string(),
            )?;
            opts.custom_flags(OFlag::O_SYNC.bits());
        }
        let file = opts.open(&path).map_err(|e| DriverError::io(&path, e))?;
        let file = match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
            Ok(f) => f,
            Err((_, nix::errno::Errno::EWOULDBLOCK)) => {
                return Err(DriverError::Busy {
                    name: format!("{} ({})", info.name, path.display()),
                })
            }
            Err((_, e)) => return Err(DriverError::io(&path, e.into())),
        };
        if info.size == 0 {
            return Err(DriverError::BufferTooSmall {
                buffer: info.name,
                needed: 1,
                size: 0,
            });
        }
        let map = MmapOptions::new()
            .len(info.size)
            .map_raw(&*file)
            .map_err(|e| DriverError::io(&path, e))?;
        Ok(UdmaBuf {
            info,
            map,
            mode,
            path,
            sync_path: SyncPath::Ioctl,
            file,
        })
    }

    /// What sysfs said about the buffer.
    pub fn info(&self) -> &UdmaBufInfo {
        &self.info
    }

    fn needs_sync(&self) -> bool {
        self.mode == CacheMode::Cached && !self.info.coherent
    }

    /// How syncs go now.
    pub fn sync_path(&self) -> SyncPath {
        self.sync_path
    }

    /// u-dma-buf's manual sync: the ioctl, or `sync_offset`, `sync_size`,
    /// `sync_direction`, then `sync_for_cpu` or `sync_for_device` in sysfs.
    fn sync(&mut self, offset: usize, len: usize, direction: u32, attr: &str) -> Result<()> {
        if self.mode == CacheMode::Uncached {
            dma_barrier();
            if direction == 1 && len > 0 {
                // Drain the L2C-310 store buffer (see the module's comment): one line, the
                // frame's tail, through the kernel.
                let tail = (offset + len - 1) / CACHE_LINE * CACHE_LINE;
                let tail_len = (tail + CACHE_LINE).min(self.info.size) - tail;
                return self.kernel_sync(tail, tail_len, direction, attr);
            }
            return Ok(());
        }
        if !self.needs_sync() || len == 0 {
            return Ok(());
        }
        self.kernel_sync(offset, len, direction, attr)
    }

    /// `dma_sync_single_for_{cpu,device}` on the range, by ioctl or sysfs.
    fn kernel_sync(&mut self, offset: usize, len: usize, direction: u32, attr: &str) -> Result<()> {
        if self.sync_path == SyncPath::Ioctl {
            let arg = sync_arg(offset, len, direction);
            let fd = self.file.as_raw_fd();
            // SAFETY: `fd` is this buffer's open u-dma-buf device file (owned by `self`),
            // and `arg` is a live u64 that the kernel only reads (an _IOW ioctl). On a file
            // that is not a u-dma-buf device the kernel refuses the request (ENOTTY).
            let r = unsafe {
                if direction == 1 {
                    ioctl_sync_for_device(fd, &arg)
                } else {
                    ioctl_sync_for_cpu(fd, &arg)
                }
            };
            match r {
                Ok(_) => return Ok(()),
                Err(e) if ioctl_missing(e) => {
                    log::debug!(
                        "{}: no sync ioctl (u-dma-buf < 4.7?), using sysfs",
                        self.info.name
                    );
                    self.sync_path = SyncPath::Sysfs;
                }
                Err(e) => return Err(DriverError::io(&self.path, e.into())),
            }
        }
        let d = &self.info.sysfs;
        write_attr(&d.join("sync_offset"), &offset.to_string())?;
        write_attr(&d.join("sync_size"), &len.to_string())?;
        write_attr(&d.join("sync_direction"), &direction.to_string())?;
        write_attr(&d.join(attr), "1")
    }

    fn check(&self, offset: usize, len: usize) -> Result<()> {
        match offset.checked_add(len) {
            Some(end) if end <= self.info.size => Ok(()),
            _ => Err(DriverError::BufferTooSmall {
                buffer: self.info.name.clone(),
                needed: offset.saturating_add(len),
                size: self.info.size,
            }),
        }
    }

    /// The device file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl DmaMemory for UdmaBuf {
    fn name(&self) -> &str {
        &self.info.name
    }

    fn phys_addr(&self) -> u64 {
        self.info.phys_addr
    }

    fn size(&self) -> usize {
        self.info.size
    }

    fn read(&self, offset: usize, out: &mut [u8]) -> Result<()> {
        self.check(offset, out.len())?;
        // SAFETY: `check` proved `offset + out.len() <= size`, the mapping's length, and
        // the mapping lives as long as `self`. `out` is a Rust buffer that cannot overlap
        // the mapping. The DMA does not write the buffer now: the driver reaches it only
        // through `DmaBuffer`, whose lease keeps the CPU off it while the DMA owns it.
        unsafe {
            std::ptr::copy_nonoverlapping(
                self.map.as_ptr().add(offset),
                out.as_mut_ptr(),
                out.len(),
            )
        };
        Ok(())
    }

    fn read_in_place(&self, offset: usize, len: usize, f: &mut dyn FnMut(&[u8])) -> Result<usize> {
        self.check(offset, len)?;
        // SAFETY: `check` proved `offset + len <= size`, the mapping's length; the mapping
        // is readable (both modes map it PROT_READ | PROT_WRITE; the uncached one is
        // Normal non-cacheable, where any load works) and lives as long as `self`, which
        // the slice cannot outlive (it is only lent to `f`). Nothing writes these bytes
        // while `f` runs: the CPU's writes need `&mut self`, and the DMA writes only a
        // range lent to it, which `DmaBuffer` refuses to read (and lending needs
        // `&mut DmaBuffer`, which cannot coexist with the `&self` of this read).
        let bytes = unsafe { std::slice::from_raw_parts(self.map.as_ptr().add(offset), len) };
        f(bytes);
        Ok(0)
    }

    fn write(&mut self, offset: usize, data: &[u8]) -> Result<()> {
        self.check(offset, data.len())?;
        // SAFETY: as in `read`: in bounds of the live mapping, no overlap with `data`,
        // and no DMA transfer in progress on this buffer (the lease rule).
        unsafe {
            std::ptr::copy_nonoverlapping(
                data.as_ptr(),
                self.map.as_mut_ptr().add(offset),
                data.len(),
            )
        };
        Ok(())
    }

    fn sync_for_device(&mut self, offset: usize, len: usize, dir: Direction) -> Result<()> {
        let direction = match dir {
            Direction::ToDevice => 1,
            Direction::FromDevice => 2,
        };
        self.sync(offset, len, direction, "sync_for_device")
    }

    fn sync_for_cpu(&mut self, offset: usize, len: usize) -> Result<()> {
        self.sync(offset, len, 2, "sync_for_cpu")
    }

    fn needs_maintenance(&self) -> bool {
        self.needs_sync()
    }

    fn export_dmabuf(&self, offset: usize, len: usize) -> Result<std::os::fd::OwnedFd> {
        use std::os::fd::FromRawFd;
        self.check(offset, len)?;
        if offset % PAGE != 0 || len % PAGE != 0 || len == 0 {
            return Err(DriverError::io(
                &self.path,
                std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    format!("a dma-buf of {len} bytes at {offset}: both must be whole pages"),
                ),
            ));
        }
        let mut args = ExportArgs {
            flags: OFlag::O_CLOEXEC.bits() as u64,
            size: len as u64,
            offset: offset as u64,
            ..ExportArgs::default()
        };
        // SAFETY: `fd` is this buffer's open u-dma-buf device file (owned by `self`), and
        // `args` a live ExportArgs laid out as u-dma-buf's u_dma_buf_ioctl_export_args
        // (repr(C)), which the kernel reads and writes and nothing beyond.
        unsafe { ioctl_export(self.file.as_raw_fd(), &mut args) }
            .map_err(|e| DriverError::io(&self.path, e.into()))?;
        if args.fd < 0 {
            return Err(DriverError::io(
                &self.path,
                std::io::Error::other("U_DMA_BUF_IOCTL_EXPORT gave no file"),
            ));
        }
        // SAFETY: the kernel just made `args.fd` for this process (dma_buf_fd) and nothing
        // else owns it: the OwnedFd is its one owner and closes it.
        Ok(unsafe { std::os::fd::OwnedFd::from_raw_fd(args.fd) })
    }
}
