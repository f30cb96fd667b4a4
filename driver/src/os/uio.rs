//! UIO (`uio_pdrv_genirq`, `generic-uio` nodes): discovery by name under a sysfs root,
//! register maps with memmap2, interrupts with poll and a timeout. The volatile register
//! access of the whole driver is here, in [`UioWindow`].

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use memmap2::{MmapOptions, MmapRaw};
use nix::fcntl::{Flock, FlockArg};
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};

use super::sysfs::{read_attr, read_int};
use crate::error::{DriverError, Result};
use crate::hal::{Interrupt, RegisterWindow, UioHandle};

/// The Zynq's page size; the driver asks the kernel ([`page_size`]).
#[deprecated(note = "use page_size(), the kernel's page size")]
pub const PAGE_SIZE: u64 = 4096;

/// The kernel's page size (`sysconf(_SC_PAGESIZE)`): UIO maps map M at file offset
/// M x page size. 4 KiB on the Zynq's Cortex-A9, but a kernel may use larger pages.
pub fn page_size() -> u64 {
    match nix::unistd::sysconf(nix::unistd::SysconfVar::PAGE_SIZE) {
        Ok(Some(n)) if n > 0 => n as u64,
        _ => 4096,
    }
}

/// One register map of a UIO device (`maps/mapM`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UioMap {
    /// M.
    pub index: usize,
    /// Physical address (`addr`).
    pub addr: u64,
    /// Size in bytes (`size`).
    pub size: usize,
    /// Offset of the registers in the first page (`offset`).
    pub offset: u64,
}

impl UioMap {
    /// Where the registers are in the mapping: (byte offset of the registers, bytes to
    /// map, bytes of registers). Since Linux 5.x `uio_pdrv_genirq` gives a page-aligned
    /// `addr`, the registers' place in the page as `offset`, and a `size` that already
    /// counts that offset (rounded up to pages). Older kernels gave the unaligned `addr`,
    /// `offset` 0 and the `reg` size: the offset is then `addr`'s place in its page. The
    /// offset is counted once either way.
    pub fn layout(&self, page: u64) -> (usize, usize, usize) {
        let in_page = self.addr % page;
        if in_page != 0 {
            // Old layout: the mapping starts at the page below addr.
            let start = in_page as usize;
            (start, start + self.size, self.size)
        } else {
            let start = (self.offset % page) as usize;
            (start, self.size, self.size.saturating_sub(start))
        }
    }
}

/// A UIO device as sysfs describes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UioInfo {
    /// N of `uioN`.
    pub number: u32,
    /// Its `name`.
    pub name: String,
    /// Its sysfs directory.
    pub sysfs: PathBuf,
    /// Its maps, in order.
    pub maps: Vec<UioMap>,
}

impl UioInfo {
    /// The device file, `<dev_root>/uioN`.
    pub fn dev_path(&self, dev_root: &Path) -> PathBuf {
        dev_root.join(format!("uio{}", self.number))
    }
}

fn class_dir(sysfs_root: &Path) -> PathBuf {
    sysfs_root.join("class/uio")
}

/// True if a UIO device's `name` is `wanted`, with or without the `@unit-address` suffix
/// that Linux 6.10 and later add to device-tree UIO names (`harrier-core0@43c00000`).
pub fn name_matches(name: &str, wanted: &str) -> bool {
    name == wanted
        || name
            .strip_prefix(wanted)
            .and_then(|rest| rest.strip_prefix('@'))
            .is_some_and(|unit| {
                !unit.is_empty() && unit.bytes().all(|b| b.is_ascii_hexdigit() || b == b',')
            })
}

/// Every UIO device under `<sysfs_root>/class/uio`, by number. A device whose attributes
/// cannot be read (another driver's, root-only) is left out with a debug message, so that
/// an unrelated `/dev/uio*` never hides the harrier devices; [`list_all`] keeps the errors.
pub fn list(sysfs_root: &Path) -> Result<Vec<UioInfo>> {
    Ok(list_all(sysfs_root)?
        .into_iter()
        .filter_map(|r| match r {
            Ok(u) => Some(u),
            Err(e) => {
                log::debug!("skipping a UIO device: {e}");
                None
            }
        })
        .collect())
}

/// Every UIO device under `<sysfs_root>/class/uio`, by number, each described or the
/// error that stopped it. Fails only if the class directory cannot be read.
pub fn list_all(sysfs_root: &Path) -> Result<Vec<Result<UioInfo>>> {
    let dir = class_dir(sysfs_root);
    let entries = std::fs::read_dir(&dir).map_err(|e| DriverError::io(&dir, e))?;
    let mut out = Vec::new();
    for ent in entries {
        let ent = ent.map_err(|e| DriverError::io(&dir, e))?;
        let fname = ent.file_name();
        let Some(number) = fname
            .to_str()
            .and_then(|s| s.strip_prefix("uio"))
            .and_then(|n| n.parse::<u32>().ok())
        else {
            continue;
        };
        out.push((number, describe(&ent.path(), number)));
    }
    out.sort_by_key(|(n, _)| *n);
    Ok(out.into_iter().map(|(_, r)| r).collect())
}

fn describe(dir: &Path, number: u32) -> Result<UioInfo> {
    let name = read_attr(&dir.join("name"))?;
    let mut maps = Vec::new();
    for index in 0.. {
        let m = dir.join(format!("maps/map{index}"));
        if !m.is_dir() {
            break;
        }
        maps.push(UioMap {
            index,
            addr: read_int(&m.join("addr"), "a map address")?,
            size: read_int(&m.join("size"), "a map size")? as usize,
            offset: read_int(&m.join("offset"), "a map offset").unwrap_or(0),
        });
    }
    Ok(UioInfo {
        number,
        name,
        sysfs: dir.to_path_buf(),
        maps,
    })
}

/// The UIO device with this name.
pub fn find(sysfs_root: &Path, name: &str) -> Result<UioInfo> {
    list(sysfs_root)?
        .into_iter()
        .find(|u| name_matches(&u.name, name))
        .ok_or_else(|| DriverError::NotFound {
            kind: "UIO device",
            name: name.into(),
            root: class_dir(sysfs_root),
        })
}

/// An open UIO device file, locked exclusively (a second opener, in this process or
/// another, gets [`DriverError::Busy`]); unlocked and closed when the last user drops.
#[derive(Debug)]
enum DevFile {
    Locked(Flock<File>),
    Plain(File),
}

impl DevFile {
    fn file(&self) -> &File {
        match self {
            DevFile::Locked(f) => f,
            DevFile::Plain(f) => f,
        }
    }
}

fn open_locked(path: &Path, name: &str) -> Result<DevFile> {
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(|e| DriverError::io(path, e))?;
    match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
        Ok(f) => Ok(DevFile::Locked(f)),
        Err((_, nix::errno::Errno::EWOULDBLOCK)) => Err(DriverError::Busy {
            name: format!("{name} ({})", path.display()),
        }),
        Err((_, e)) => Err(DriverError::io(path, e.into())),
    }
}

/// Opens a UIO device: map 0 as its register window and its interrupt.
pub fn open(info: &UioInfo, dev_root: &Path) -> Result<UioHandle> {
    let path = info.dev_path(dev_root);
    let file = Arc::new(open_locked(&path, &info.name)?);
    let map = info.maps.first().ok_or_else(|| DriverError::NotFound {
        kind: "UIO register map",
        name: format!("{}/maps/map0", info.name),
        root: info.sysfs.clone(),
    })?;
    let regs = UioWindow::map(file.clone(), &path, &info.name, map)?;
    Ok(UioHandle {
        regs: Box::new(regs),
        irq: Box::new(UioIrq {
            file,
            path,
            count: None,
        }),
    })
}

/// One mapped UIO register window. It owns the device file and the mapping and unmaps
/// on drop; register blocks borrow it. The only volatile access of the driver.
#[derive(Debug)]
pub struct UioWindow {
    map: MmapRaw,
    /// Byte offset of the registers in the mapping (`maps/mapM/offset`).
    start: usize,
    size: usize,
    name: String,
    _file: Arc<DevFile>,
}

impl UioWindow {
    fn map(file: Arc<DevFile>, path: &Path, name: &str, m: &UioMap) -> Result<UioWindow> {
        let (start, len, size) = m.layout(page_size());
        if size < 4 {
            return Err(DriverError::Window {
                device: name.into(),
                size,
                offset: 4,
            });
        }
        let map = MmapOptions::new()
            .offset(m.index as u64 * page_size())
            .len(len)
            .map_raw(file.file())
            .map_err(|e| DriverError::io(path, e))?;
        if (map.as_ptr() as usize + start) % 4 != 0 {
            return Err(DriverError::Window {
                device: name.into(),
                size,
                offset: start,
            });
        }
        Ok(UioWindow {
            map,
            start,
            size,
            name: name.into(),
            _file: file,
        })
    }

    fn check(&self, offset: usize) -> usize {
        assert!(
            offset % 4 == 0 && offset + 4 <= self.size && self.start % 4 == 0,
            "{}: register offset {offset:#x} outside the {:#x}-byte window",
            self.name,
            self.size
        );
        self.start + offset
    }
}

impl RegisterWindow for UioWindow {
    fn name(&self) -> &str {
        &self.name
    }

    fn size(&self) -> usize {
        self.size
    }

    fn read32(&self, offset: usize) -> u32 {
        let at = self.check(offset);
        // SAFETY: `check` proved `at + 4 <= start + size`, the length of the mapping,
        // and `at` 4-aligned from a page-aligned (checked) base, so the pointer is valid
        // and aligned for a u32. The mapping lives as long as `self`. The memory is
        // device registers (or a plain file in tests) that no Rust reference aliases;
        // volatile keeps every access, in order, as the device needs.
        unsafe { std::ptr::read_volatile(self.map.as_ptr().add(at) as *const u32) }
    }

    fn write32(&self, offset: usize, value: u32) {
        let at = self.check(offset);
        // SAFETY: as in `read32`: in bounds, aligned, mapped for the life of `self`, and
        // not aliased by any Rust reference (MmapRaw hands out only raw pointers).
        unsafe { std::ptr::write_volatile(self.map.as_mut_ptr().add(at) as *mut u32, value) }
    }
}

/// A UIO interrupt: `read` of 4 bytes gives the event count, `write` of a 4-byte 1
/// re-enables the interrupt; `poll` gives the timeout.
#[derive(Debug)]
pub struct UioIrq {
    file: Arc<DevFile>,
    path: PathBuf,
    count: Option<u32>,
}

impl UioIrq {
    /// An interrupt on an already open device file (unlocked). For tests of the OS layer
    /// against a FIFO standing in for `/dev/uioN`.
    pub fn from_file(file: File, path: impl Into<PathBuf>) -> UioIrq {
        UioIrq {
            file: Arc::new(DevFile::Plain(file)),
            path: path.into(),
            count: None,
        }
    }

    /// The last event count read.
    pub fn count(&self) -> Option<u32> {
        self.count
    }
}

impl Interrupt for UioIrq {
    fn enable(&mut self) -> Result<()> {
        let mut f = self.file.file();
        f.write_all(&1u32.to_ne_bytes())
            .map_err(|e| DriverError::io(&self.path, e))
    }

    fn wait(&mut self, timeout: Duration) -> Result<Option<u32>> {
        // Round up to whole milliseconds so that a short timeout does not become 0.
        let ms = timeout.as_micros().div_ceil(1000).min(i32::MAX as u128) as i32;
        let f = self.file.file();
        let mut fds = [PollFd::new(f.as_fd(), PollFlags::POLLIN)];
        let ready = loop {
            match poll(
                &mut fds,
                PollTimeout::try_from(ms).unwrap_or(PollTimeout::MAX),
            ) {
                Err(nix::errno::Errno::EINTR) => continue,
                Err(e) => return Err(DriverError::io(&self.path, e.into())),
                Ok(n) => break n,
            }
        };
        if ready == 0 {
            return Ok(None);
        }
        let mut buf = [0u8; 4];
        let mut f = self.file.file();
        f.read_exact(&mut buf)
            .map_err(|e| DriverError::io(&self.path, e))?;
        let count = u32::from_ne_bytes(buf);
        if let Some(prev) = self.count {
            if count.wrapping_sub(prev) > 1 {
                log::debug!(
                    "{}: {} interrupts since the last wait",
                    self.path.display(),
                    count.wrapping_sub(prev)
                );
            }
        }
        self.count = Some(count);
        Ok(Some(count))
    }
}
