//! Bitstream loading through the Linux FPGA manager (`/sys/class/fpga_manager/fpga0`):
//! a `.bin` as it is, or a `.bit` whose header is parsed and whose 32-bit words are
//! byte-swapped into the `.bin` the Zynq's manager wants; copied to the firmware folder,
//! `flags` set to 0 (full) every time, `firmware` written, `state` awaited.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::error::{DriverError, Result};
use crate::os::sysfs::{read_attr, write_attr};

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

fn find(hay: &[u8], needle: &[u8]) -> bool {
    hay.windows(needle.len()).any(|w| w == needle)
}

/// Reads a bitstream and returns the `.bin` bytes the manager wants, and the `.bit`
/// header if it was one.
pub fn prepare(path: &Path) -> Result<(Vec<u8>, Option<BitHeader>)> {
    let bytes = std::fs::read(path).map_err(|e| DriverError::io(path, e))?;
    if bytes.starts_with(&[0x00, 0x09, 0x0F, 0xF0]) {
        let (header, data) = parse_bit(&bytes).map_err(|m| bad(path, m))?;
        if !find(&data[..data.len().min(1024)], &SYNC_WORD) {
            return Err(bad(path, "no sync word in the configuration data"));
        }
        let bin = bit_to_bin(data).map_err(|m| bad(path, m))?;
        return Ok((bin, Some(header)));
    }
    let head = &bytes[..bytes.len().min(1024)];
    let swapped = [SYNC_WORD[3], SYNC_WORD[2], SYNC_WORD[1], SYNC_WORD[0]];
    if bytes.len() % 4 != 0 || bytes.is_empty() {
        return Err(bad(path, "a .bin must be whole 32-bit words"));
    }
    if find(head, &swapped) {
        Ok((bytes, None))
    } else if find(head, &SYNC_WORD) {
        Err(bad(
            path,
            "the words are not byte-swapped (a raw .bit body?): give the .bit, or `bootgen -process_bitstream bin`",
        ))
    } else {
        Err(bad(path, "neither a .bit nor a .bin (no sync word)"))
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

/// Applies a device-tree overlay through configfs (`<configfs>/device-tree/overlays/<name>`)
/// so that the UIO and u-dma-buf nodes appear, and checks its `status` (`applied`).
/// `configfs` is usually `/sys/kernel/config`.
pub fn apply_overlay(configfs: &Path, name: &str, dtbo: &Path) -> Result<()> {
    let base = configfs.join("device-tree/overlays");
    if !base.is_dir() {
        return Err(DriverError::NotFound {
            kind: "configfs overlay directory (mount configfs; kernel with CONFIG_OF_OVERLAY)",
            name: name.into(),
            root: base,
        });
    }
    let dir = base.join(name);
    if !dir.is_dir() {
        std::fs::create_dir(&dir).map_err(|e| DriverError::io(&dir, e))?;
    }
    let blob = std::fs::read(dtbo).map_err(|e| DriverError::io(dtbo, e))?;
    if !blob.starts_with(&[0xD0, 0x0D, 0xFE, 0xED]) {
        return Err(bad(
            dtbo,
            "not a device-tree blob (compile the .dtso with dtc -@ -I dts -O dtb)",
        ));
    }
    let target = dir.join("dtbo");
    std::fs::write(&target, &blob).map_err(|e| DriverError::io(&target, e))?;
    let status = read_attr(&dir.join("status"))?;
    if status != "applied" {
        return Err(DriverError::Overlay { dir, status });
    }
    Ok(())
}
