//! The `harrier` binary's integration tests (one binary; see each module).

mod cli;
mod hostile;
mod service;
mod soak;

use std::path::PathBuf;

/// The shared data folder.
pub fn data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data")
}

/// The `harrier` binary.
pub fn harrier() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_harrier"))
}
