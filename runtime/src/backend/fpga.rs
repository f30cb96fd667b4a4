//! The `fpga` backend: the Harris cores through `harrier-driver`.

use super::{Backend, BackendError, OpenOptions};

/// Opens the board (or the device model).
pub fn open(_opts: &OpenOptions) -> Result<Box<dyn Backend>, BackendError> {
    Err(BackendError::Unavailable {
        backend: "fpga",
        reason: "the driver is not wired in yet".into(),
    })
}
