//! Reading the small text files the program is given (manifests, configurations, tokens)
//! without trusting them: `/dev/zero` or a FIFO in their place must give an error, not
//! exhaust memory or block forever.

use std::io::Read;
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;

/// Reads a small text file: a regular file (not a device, a FIFO or a folder: opened
/// without blocking, checked before reading) of at most `max` bytes.
pub fn read_bounded(path: &Path, max: u64) -> std::io::Result<String> {
    let bad = |why: String| std::io::Error::new(std::io::ErrorKind::InvalidInput, why);
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(nix::libc::O_NONBLOCK)
        .open(path)?;
    let m = f.metadata()?;
    if !m.is_file() {
        return Err(bad("not a regular file".into()));
    }
    if m.len() > max {
        return Err(bad(format!("{} bytes, more than the {max} read", m.len())));
    }
    let mut text = String::new();
    f.take(max + 1).read_to_string(&mut text)?;
    if text.len() as u64 > max {
        return Err(bad(format!("more than the {max} bytes read")));
    }
    Ok(text)
}
