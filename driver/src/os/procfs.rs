//! `/proc`: the kernel's configuration (`config.gz`, or a `.config` file), `meminfo`'s CMA
//! pool and the boot arguments, read bounded (what the first-board checklist reads).

use std::io::Read;
use std::path::Path;

/// A kernel config larger than this is not a kernel config.
pub const MAX_CONFIG_BYTES: u64 = 8 << 20;

/// The text of a kernel config: gzip (`/proc/config.gz`, by its magic) or plain, at most
/// [`MAX_CONFIG_BYTES`] either way.
pub fn read_kernel_config(path: &Path) -> std::io::Result<String> {
    let f = std::fs::File::open(path)?;
    let mut raw = Vec::new();
    f.take(MAX_CONFIG_BYTES).read_to_end(&mut raw)?;
    if raw.starts_with(&[0x1f, 0x8b]) {
        let mut s = String::new();
        flate2::read::GzDecoder::new(&raw[..])
            .take(MAX_CONFIG_BYTES)
            .read_to_string(&mut s)?;
        Ok(s)
    } else {
        Ok(String::from_utf8_lossy(&raw).into_owned())
    }
}

/// `<proc_root>/meminfo`'s CmaTotal in bytes.
pub fn cma_total(proc_root: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(proc_root.join("meminfo")).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix("CmaTotal:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok())
        .map(|kb| kb * 1024)
}

/// `<proc_root>/cmdline`, trimmed.
pub fn cmdline(proc_root: &Path) -> Option<String> {
    std::fs::read_to_string(proc_root.join("cmdline"))
        .ok()
        .map(|c| c.trim().to_string())
}
