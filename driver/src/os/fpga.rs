//! Bitstream loading through the Linux FPGA manager (`/sys/class/fpga_manager/fpga0`):
//! a `.bin` as it is, or a `.bit` whose header is parsed and whose 32-bit words are
//! byte-swapped into the `.bin` the Zynq's manager wants; copied to the firmware folder,
//! `flags` set to 0 (full) every time, `firmware` written, `state` awaited.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nix::fcntl::{Flock, FlockArg};

use crate::error::{DriverError, Result};
use crate::manifest::Manifest;
use crate::os::sysfs::{read_attr, write_attr};
use crate::os::{udmabuf, uio};

/// The configuration sync word as it stands in a `.bit` file.
pub const SYNC_WORD: [u8; 4] = [0xAA, 0x99, 0x55, 0x66];

/// Where the FPGA manager and the firmware folder are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FpgaPaths {
    /// sysfs root (`/sys`).
    pub sysfs_root: PathBuf,
    /// Where the kernel's firmware loader looks (`/lib/firmware`).
    pub firmware_dir: PathBuf,
    /// The manager (`fpga0`).
    pub manager: String,
}

impl Default for FpgaPaths {
    fn default() -> Self {
        FpgaPaths {
            sysfs_root: PathBuf::from("/sys"),
            firmware_dir: PathBuf::from("/lib/firmware"),
            manager: "fpga0".into(),
        }
    }
}

impl FpgaPaths {
    /// The manager's sysfs directory.
    pub fn manager_dir(&self) -> PathBuf {
        self.sysfs_root
            .join("class/fpga_manager")
            .join(&self.manager)
    }
}

/// The header of a `.bit` file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BitHeader {
    /// Field `a`: design name and build options.
    pub design: String,
    /// Field `b`: the part, e.g. `7z020clg400`.
    pub part: String,
    /// Field `c`: date.
    pub date: String,
    /// Field `d`: time.
    pub time: String,
    /// Bytes of configuration data (field `e`).
    pub data_len: usize,
}

fn bad(path: &Path, message: impl Into<String>) -> DriverError {
    DriverError::Bitstream {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Parses a `.bit` file: its header and its configuration data.
pub fn parse_bit(bytes: &[u8]) -> std::result::Result<(BitHeader, &[u8]), String> {
    let mut at = 0usize;
    let take = |at: &mut usize, n: usize| -> std::result::Result<&[u8], String> {
        let s = bytes
            .get(*at..*at + n)
            .ok_or_else(|| format!("header ends early at byte {}", *at))?;
        *at += n;
        Ok(s)
    };
    let u16_at = |at: &mut usize| -> std::result::Result<usize, String> {
        let b = take(at, 2)?;
        Ok(u16::from_be_bytes([b[0], b[1]]) as usize)
    };
    let n = u16_at(&mut at)?;
    if n != 9 || take(&mut at, 9)? != [0x0F, 0xF0, 0x0F, 0xF0, 0x0F, 0xF0, 0x0F, 0xF0, 0x00] {
        return Err("not a .bit file (no Xilinx header magic)".into());
    }
    if u16_at(&mut at)? != 1 {
        return Err("unexpected .bit header layout".into());
    }
    let mut fields: [String; 4] = Default::default();
    loop {
        let key = take(&mut at, 1)?[0];
        match key {
            b'a'..=b'd' => {
                let n = u16_at(&mut at)?;
                let s = take(&mut at, n)?;
                let s = s.strip_suffix(&[0]).unwrap_or(s);
                fields[(key - b'a') as usize] = String::from_utf8_lossy(s).into_owned();
            }
            b'e' => {
                let b = take(&mut at, 4)?;
                let n = u32::from_be_bytes([b[0], b[1], b[2], b[3]]) as usize;
                let data = take(&mut at, n).map_err(|_| {
                    format!(
                        "field e claims {n} bytes, the file has {}",
                        bytes.len() - at
                    )
                })?;
                let [design, part, date, time] = fields;
                return Ok((
                    BitHeader {
                        design,
                        part,
                        date,
                        time,
                        data_len: n,
                    },
                    data,
                ));
            }
            k => return Err(format!("unknown .bit header field {:?}", k as char)),
        }
    }
}

/// `.bit` configuration data to `.bin`: every 32-bit word byte-swapped.
pub fn bit_to_bin(data: &[u8]) -> std::result::Result<Vec<u8>, String> {
    if data.len() % 4 != 0 {
        return Err(format!(
            "{} bytes of data is not whole 32-bit words",
            data.len()
        ));
    }
    Ok(data
        .chunks_exact(4)
        .flat_map(|w| [w[3], w[2], w[1], w[0]])
        .collect())
}

/// Bytes of the `.bin` the Zynq FPGA manager searches for the sync word: its
/// `initial_header_size` (drivers/fpga/zynq-fpga.c: 128), at 4-byte aligned offsets
/// (`zynq_fpga_has_sync` steps a word at a time).
pub const SYNC_WINDOW: usize = 128;

/// True if `word` is at a 4-aligned offset in the first [`SYNC_WINDOW`] bytes.
fn has_sync(bytes: &[u8], word: [u8; 4]) -> bool {
    bytes[..bytes.len().min(SYNC_WINDOW)]
        .chunks_exact(4)
        .any(|w| w == word)
}

/// Reads a bitstream and returns the `.bin` bytes the manager wants, and the `.bit`
/// header if it was one.
pub fn prepare(path: &Path) -> Result<(Vec<u8>, Option<BitHeader>)> {
    let bytes = std::fs::read(path).map_err(|e| DriverError::io(path, e))?;
    if bytes.starts_with(&[0x00, 0x09, 0x0F, 0xF0]) {
        let (header, data) = parse_bit(&bytes).map_err(|m| bad(path, m))?;
        if !has_sync(data, SYNC_WORD) {
            return Err(bad(
                path,
                "no sync word in the first 128 bytes of the configuration data (the kernel looks no further)",
            ));
        }
        let bin = bit_to_bin(data).map_err(|m| bad(path, m))?;
        return Ok((bin, Some(header)));
    }
    let swapped = [SYNC_WORD[3], SYNC_WORD[2], SYNC_WORD[1], SYNC_WORD[0]];
    if bytes.len() % 4 != 0 || bytes.is_empty() {
        return Err(bad(path, "a .bin must be whole 32-bit words"));
    }
    if has_sync(&bytes, swapped) {
        Ok((bytes, None))
    } else if has_sync(&bytes, SYNC_WORD) {
        Err(bad(
            path,
            "the words are not byte-swapped (a raw .bit body?): give the .bit, or `bootgen -process_bitstream bin`",
        ))
    } else {
        Err(bad(
            path,
            "neither a .bit nor a .bin (no sync word in the first 128 bytes, where the kernel looks)",
        ))
    }
}

/// What [`load`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoadReport {
    /// The manager's sysfs directory.
    pub manager: PathBuf,
    /// The file written to the firmware folder.
    pub firmware: PathBuf,
    /// Bytes of the `.bin`.
    pub bytes: usize,
    /// The `.bit` header, if the input was a `.bit`.
    pub bit_header: Option<BitHeader>,
    /// The manager's final state (`operating`).
    pub state: String,
}

impl std::fmt::Display for LoadReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if let Some(h) = &self.bit_header {
            writeln!(
                f,
                "bitstream: {} for {} ({} {})",
                h.design, h.part, h.date, h.time
            )?;
        }
        writeln!(
            f,
            "firmware:  {} ({} bytes)",
            self.firmware.display(),
            self.bytes
        )?;
        write!(
            f,
            "manager:   {} state {}",
            self.manager.display(),
            self.state
        )
    }
}

/// The manager's state (`operating`, `write error`, ...).
pub fn state(paths: &FpgaPaths) -> Result<String> {
    read_attr(&paths.manager_dir().join("state"))
}

/// Loads a bitstream (`.bit` or `.bin`) through the FPGA manager and waits up to 10 s
/// for `operating`. Apply the device-tree overlay afterwards (see `bitstreams/README.md`).
pub fn load(paths: &FpgaPaths, bitstream: &Path) -> Result<LoadReport> {
    load_with_timeout(paths, bitstream, Duration::from_secs(10))
}

/// [`load`] with a timeout for the manager.
pub fn load_with_timeout(
    paths: &FpgaPaths,
    bitstream: &Path,
    timeout: Duration,
) -> Result<LoadReport> {
    let manager = paths.manager_dir();
    if !manager.is_dir() {
        return Err(DriverError::NotFound {
            kind: "FPGA manager",
            name: paths.manager.clone(),
            root: paths.sysfs_root.join("class/fpga_manager"),
        });
    }
    let (bin, bit_header) = prepare(bitstream)?;
    let stem = bitstream
        .file_stem()
        .and_then(|s| s.to_str())
        .filter(|s| !s.is_empty())
        .unwrap_or("harrier");
    let name = format!("{stem}.bin");
    let firmware = paths.firmware_dir.join(&name);
    std::fs::write(&firmware, &bin).map_err(|e| DriverError::io(&firmware, e))?;
    // Stale flags from an earlier (e.g. partial) load break the next one: always set them.
    write_attr(&manager.join("flags"), "0")?;
    write_attr(&manager.join("firmware"), &name)?;
    let t0 = Instant::now();
    loop {
        let st = read_attr(&manager.join("state"))?;
        if st == "operating" {
            return Ok(LoadReport {
                manager,
                firmware,
                bytes: bin.len(),
                bit_header,
                state: st,
            });
        }
        if st.contains("error") || t0.elapsed() > timeout {
            return Err(DriverError::FpgaState { manager, state: st });
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The file operations the overlay lifecycle needs, so that it runs against the kernel's
/// configfs ([`RealFs`]) or a fake with the same rules in tests. configfs differs from a
/// plain folder: `mkdir` creates the attributes, `rmdir` removes a non-empty item (and
/// with it the overlay), a binary attribute is taken when the file is closed.
pub trait OverlayFs {
    /// `mkdir`.
    fn mkdir(&self, path: &Path) -> std::io::Result<()>;
    /// `rmdir` (not a recursive delete: configfs refuses to unlink attributes).
    fn rmdir(&self, path: &Path) -> std::io::Result<()>;
    /// Reads a whole attribute.
    fn read(&self, path: &Path) -> std::io::Result<Vec<u8>>;
    /// Writes a whole attribute in one open/write/close.
    fn write(&self, path: &Path, data: &[u8]) -> std::io::Result<()>;
    /// True if the path is a directory.
    fn is_dir(&self, path: &Path) -> bool;
}

/// The real file system.
#[derive(Debug, Clone, Copy, Default)]
pub struct RealFs;

impl OverlayFs for RealFs {
    fn mkdir(&self, path: &Path) -> std::io::Result<()> {
        std::fs::create_dir(path)
    }
    fn rmdir(&self, path: &Path) -> std::io::Result<()> {
        std::fs::remove_dir(path)
    }
    fn read(&self, path: &Path) -> std::io::Result<Vec<u8>> {
        std::fs::read(path)
    }
    fn write(&self, path: &Path, data: &[u8]) -> std::io::Result<()> {
        std::fs::write(path, data)
    }
    fn is_dir(&self, path: &Path) -> bool {
        path.is_dir()
    }
}

/// The configfs overlay directory, or an error that names the two kernel interfaces.
fn overlays_dir(fs: &dyn OverlayFs, configfs: &Path, name: &str) -> Result<PathBuf> {
    let base = configfs.join("device-tree/overlays");
    if !fs.is_dir(&base) {
        return Err(DriverError::NotFound {
            kind: "configfs overlay directory (mount -t configfs none /sys/kernel/config; a kernel with CONFIG_OF_OVERLAY and either linux-xlnx's CONFIG_OF_CONFIGFS or the dtbocfg module on mainline)",
            name: name.into(),
            root: base,
        });
    }
    Ok(base)
}

/// Status of an applied overlay: linux-xlnx's configfs says `applied`, dtbocfg `1`.
fn is_applied(status: &str) -> bool {
    status == "applied" || status == "1"
}

/// Removes the overlay `<configfs>/device-tree/overlays/<name>` if it is there (its
/// devices go with it). True if there was one.
pub fn remove_overlay(configfs: &Path, name: &str) -> Result<bool> {
    remove_overlay_in(&RealFs, configfs, name)
}

/// [`remove_overlay`] on another [`OverlayFs`].
pub fn remove_overlay_in(fs: &dyn OverlayFs, configfs: &Path, name: &str) -> Result<bool> {
    let dir = overlays_dir(fs, configfs, name)?.join(name);
    if !fs.is_dir(&dir) {
        return Ok(false);
    }
    fs.rmdir(&dir).map_err(|e| DriverError::io(&dir, e))?;
    Ok(true)
}

/// Applies a device-tree overlay through configfs (`<configfs>/device-tree/overlays/<name>`)
/// so that the UIO and u-dma-buf nodes appear, and checks its `status`. The directory
/// must not exist: a configfs item whose `dtbo` was set is never reused (the kernel
/// refuses a second `dtbo`); remove the old overlay first ([`remove_overlay`], which
/// `harrier load` does). Works with linux-xlnx's `CONFIG_OF_CONFIGFS` (applied when
/// `dtbo` is written) and with dtbocfg (applied when `status` is set to 1).
/// `configfs` is usually `/sys/kernel/config`.
pub fn apply_overlay(configfs: &Path, name: &str, dtbo: &Path) -> Result<()> {
    apply_overlay_in(&RealFs, configfs, name, dtbo)
}

/// [`apply_overlay`] on another [`OverlayFs`].
pub fn apply_overlay_in(
    fs: &dyn OverlayFs,
    configfs: &Path,
    name: &str,
    dtbo: &Path,
) -> Result<()> {
    let dir = overlays_dir(fs, configfs, name)?.join(name);
    let blob = std::fs::read(dtbo).map_err(|e| DriverError::io(dtbo, e))?;
    if !blob.starts_with(&[0xD0, 0x0D, 0xFE, 0xED]) {
        return Err(bad(
            dtbo,
            "not a device-tree blob (compile the .dtso with dtc -@ -I dts -O dtb)",
        ));
    }
    if fs.is_dir(&dir) {
        return Err(DriverError::Overlay {
            status: "present already: remove it first (`harrier load` does; or rmdir it)".into(),
            dir,
        });
    }
    fs.mkdir(&dir).map_err(|e| DriverError::io(&dir, e))?;
    let target = dir.join("dtbo");
    fs.write(&target, &blob)
        .map_err(|e| DriverError::io(&target, e))?;
    let status_path = dir.join("status");
    let read_status = || -> Result<String> {
        fs.read(&status_path)
            .map(|b| String::from_utf8_lossy(&b).trim().to_string())
            .map_err(|e| DriverError::io(&status_path, e))
    };
    let mut status = read_status()?;
    if status == "0" {
        // dtbocfg keeps the blob until told to apply it.
        fs.write(&status_path, b"1")
            .map_err(|e| DriverError::io(&status_path, e))?;
        status = read_status()?;
    }
    if !is_applied(&status) {
        return Err(DriverError::Overlay { dir, status });
    }
    Ok(())
}

/// Refuses if any device of the harrier overlay is open in any process: each UIO device
/// and u-dma-buf buffer of the manifest (without one: every device named `harrier*`) is
/// locked as [`crate::Core`] locks it, and released at once. Reprogramming the PL under
/// an open `Core` pulls its registers and buffers from under armed DMAs.
pub fn check_no_users(
    sysfs_root: &Path,
    dev_root: &Path,
    manifest: Option<&Manifest>,
) -> Result<()> {
    let ours = |name: &str| crate::manifest::names_device(manifest, name);
    let mut devices: Vec<(String, PathBuf)> = Vec::new();
    if sysfs_root.join("class/uio").is_dir() {
        for u in uio::list(sysfs_root)? {
            if ours(&u.name) {
                devices.push((u.name.clone(), u.dev_path(dev_root)));
            }
        }
    }
    for b in udmabuf::list(sysfs_root)? {
        if ours(&b.name) {
            devices.push((b.name.clone(), dev_root.join(&b.name)));
        }
    }
    for (name, path) in devices {
        let Ok(file) = std::fs::File::open(&path) else {
            continue; // no device file: nobody can have it open
        };
        match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
            Ok(_) => {}
            Err((_, nix::errno::Errno::EWOULDBLOCK)) => {
                return Err(DriverError::Busy {
                    name: format!(
                        "{name} ({}): a harrier core is open; stop the program that drives it before reprogramming the PL",
                        path.display()
                    ),
                })
            }
            Err((_, e)) => return Err(DriverError::io(&path, e.into())),
        }
    }
    Ok(())
}

/// The file the run-time overlay's FPGA-region fragment names (`firmware-name` in
/// bitstreams/harrier-overlay.dtso). A mainline kernel's FPGA manager has no `firmware`
/// attribute: there the PL is programmed by `of-fpga-region` from this file, in the firmware
/// folder, while the overlay is applied.
pub const OVERLAY_FIRMWARE: &str = "harrier.bin";

/// What `harrier load` does with an overlay.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OverlayPlan {
    /// configfs mount (`/sys/kernel/config`).
    pub configfs: PathBuf,
    /// The overlay's directory name (`harrier`).
    pub name: String,
    /// The compiled overlay to apply after loading, if any.
    pub dtbo: Option<PathBuf>,
}

/// True if a compiled overlay carries an FPGA-region fragment that programs the PL
/// (a `firmware-name` property: of-fpga-region loads that file when the overlay applies).
pub fn overlay_programs_pl(blob: &[u8]) -> bool {
    blob.windows(14).any(|w| w == b"firmware-name\0")
}

/// The whole reload: refuse while a core is open ([`check_no_users`]), remove the old
/// overlay (its UIO and u-dma-buf devices go), program the PL once, apply the overlay in
/// a fresh configfs directory.
///
/// The PL is programmed by one path only. An overlay with an FPGA-region fragment
/// (`firmware-name`, as `harrier-overlay.dtbo`) programs it on both kernels when it is
/// applied, so the manager's `firmware` attribute is not written as well (on linux-xlnx
/// that was a second configuration, from a file the region named but nobody wrote).
/// Without such a fragment (an overlay for a PL already programmed, or none), linux-xlnx's
/// `firmware` attribute does it; mainline has none, and is refused.
pub fn reload(
    fs: &dyn OverlayFs,
    paths: &FpgaPaths,
    dev_root: &Path,
    overlay: &OverlayPlan,
    manifest: Option<&Manifest>,
    bitstream: &Path,
) -> Result<LoadReport> {
    check_no_users(&paths.sysfs_root, dev_root, manifest)?;
    if fs.is_dir(&overlay.configfs.join("device-tree/overlays")) || overlay.dtbo.is_some() {
        remove_overlay_in(fs, &overlay.configfs, &overlay.name)?;
    }
    let region = match &overlay.dtbo {
        Some(dtbo) => {
            overlay_programs_pl(&std::fs::read(dtbo).map_err(|e| DriverError::io(dtbo, e))?)
        }
        None => false,
    };
    if !region && paths.manager_dir().join("firmware").exists() {
        // linux-xlnx, and an overlay that does not program the PL: the manager does.
        let report = load(paths, bitstream)?;
        if let Some(dtbo) = &overlay.dtbo {
            apply_overlay_in(fs, &overlay.configfs, &overlay.name, dtbo)?;
        }
        return Ok(report);
    }
    load_through_region(fs, paths, overlay, region, bitstream)
}

/// The FPGA region's way ([`OVERLAY_FIRMWARE`]): the bitstream goes to the firmware folder
/// under the name the overlay asks for, and applying the overlay programs the PL; the
/// kernel refuses the whole overlay (no device appears) when programming fails.
fn load_through_region(
    fs: &dyn OverlayFs,
    paths: &FpgaPaths,
    overlay: &OverlayPlan,
    region: bool,
    bitstream: &Path,
) -> Result<LoadReport> {
    let manager = paths.manager_dir();
    if !manager.is_dir() {
        return Err(DriverError::NotFound {
            kind: "FPGA manager",
            name: paths.manager.clone(),
            root: paths.sysfs_root.join("class/fpga_manager"),
        });
    }
    let Some(dtbo) = &overlay.dtbo else {
        return Err(bad(
            &manager,
            "this kernel's FPGA manager has no `firmware` attribute (mainline): the PL is \
             programmed by applying the overlay, whose FPGA-region fragment loads harrier.bin; \
             give the overlay (--overlay)",
        ));
    };
    if !region {
        return Err(bad(
            dtbo,
            "this overlay has no FPGA-region fragment (no firmware-name) and this kernel's FPGA \
             manager has no `firmware` attribute (mainline): nothing would program the PL; \
             give harrier-overlay.dtbo",
        ));
    }
    let (bin, bit_header) = prepare(bitstream)?;
    let firmware = paths.firmware_dir.join(OVERLAY_FIRMWARE);
    std::fs::write(&firmware, &bin).map_err(|e| DriverError::io(&firmware, e))?;
    apply_overlay_in(fs, &overlay.configfs, &overlay.name, dtbo)?;
    let st = read_attr(&manager.join("state"))?;
    if st != "operating" {
        return Err(DriverError::FpgaState { manager, state: st });
    }
    Ok(LoadReport {
        manager,
        firmware,
        bytes: bin.len(),
        bit_header,
        state: st,
    })
}
