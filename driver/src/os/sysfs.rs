//! Reading and writing sysfs attributes, with the path in every error.

use std::path::Path;

use crate::error::{DriverError, Result};

/// Reads an attribute, trimmed.
pub fn read_attr(path: &Path) -> Result<String> {
    std::fs::read_to_string(path)
        .map(|s| s.trim().to_string())
        .map_err(|e| DriverError::io(path, e))
}

/// Parses `0x`-prefixed hex or decimal.
pub fn parse_int(s: &str) -> Option<u64> {
    let s = s.trim();
    match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u64::from_str_radix(h, 16).ok(),
        None => s.parse().ok(),
    }
}

/// Parses hex with or without `0x` (u-dma-buf's `phys_addr`).
pub fn parse_hex(s: &str) -> Option<u64> {
    let s = s.trim();
    let h = s
        .strip_prefix("0x")
        .or_else(|| s.strip_prefix("0X"))
        .unwrap_or(s);
    u64::from_str_radix(h, 16).ok()
}

/// Reads an integer attribute (`0x` hex or decimal).
pub fn read_int(path: &Path, what: &'static str) -> Result<u64> {
    let s = read_attr(path)?;
    parse_int(&s).ok_or(DriverError::Parse {
        path: path.to_path_buf(),
        what,
        value: s,
    })
}

/// Reads a hex attribute.
pub fn read_hex(path: &Path, what: &'static str) -> Result<u64> {
    let s = read_attr(path)?;
    parse_hex(&s).ok_or(DriverError::Parse {
        path: path.to_path_buf(),
        what,
        value: s,
    })
}

/// Writes an attribute (one `write` call, as sysfs wants).
pub fn write_attr(path: &Path, value: &str) -> Result<()> {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .truncate(true)
        .open(path)
        .map_err(|e| DriverError::io(path, e))?;
    f.write_all(value.as_bytes())
        .map_err(|e| DriverError::io(path, e))
}

/// The FPGA managers under `<sysfs>/class/fpga_manager` and their `state`, sorted (none if
/// the class is not there).
pub fn fpga_managers(sysfs_root: &Path) -> Vec<(String, String)> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(sysfs_root.join("class/fpga_manager")) {
        for ent in entries.flatten() {
            let name = ent.file_name().to_string_lossy().into_owned();
            let state = read_attr(&ent.path().join("state")).unwrap_or_else(|e| format!("? ({e})"));
            out.push((name, state));
        }
        out.sort();
    }
    out
}

/// The platform devices whose name starts with `prefix` (`<sysfs>/bus/platform/devices`)
/// and the kernel driver bound to each, sorted (a device with no driver is left out).
pub fn platform_drivers(sysfs_root: &Path, prefix: &str) -> Vec<(String, String)> {
    let Ok(entries) = std::fs::read_dir(sysfs_root.join("bus/platform/devices")) else {
        return Vec::new();
    };
    let mut found: Vec<(String, String)> = entries
        .flatten()
        .filter_map(|e| {
            let dev = e.file_name().to_string_lossy().into_owned();
            if !dev.starts_with(prefix) {
                return None;
            }
            let target = std::fs::read_link(e.path().join("driver")).ok()?;
            let driver = target.file_name()?.to_string_lossy().into_owned();
            Some((dev, driver))
        })
        .collect();
    found.sort();
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers() {
        assert_eq!(parse_int("0x1000\n"), Some(4096));
        assert_eq!(parse_int("4096"), Some(4096));
        assert_eq!(parse_int("zz"), None);
        assert_eq!(parse_hex("3f000000"), Some(0x3f00_0000));
        assert_eq!(parse_hex("0x3f000000"), Some(0x3f00_0000));
    }
}
