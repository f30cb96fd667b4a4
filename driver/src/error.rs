//! The one error type of the driver. Every variant carries what failed (path, register,
//! offset, core) and its doc comment says how to fix it.

use std::path::PathBuf;
use std::time::Duration;

use harrier_sim::{ConfigError, DecodeError};

use crate::axi_dma::{Channel, DmaFault};

/// Result with [`DriverError`].
pub type Result<T, E = DriverError> = std::result::Result<T, E>;

/// Everything that can go wrong between the driver and the board (or its device model).
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// A file or directory could not be read or written.
    ///
    /// Fix: check that the path exists (`harrier probe` lists what is there) and that the
    /// bitstream and its device-tree overlay are loaded.
    #[error("{path}: {source}")]
    Io {
        /// The path that failed.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },

    /// The OS refused access.
    ///
    /// Fix: run as root, or give your user access to the devices, e.g. a udev rule
    /// `SUBSYSTEM=="uio", MODE="0660", GROUP="harrier"` and the same for `u-dma-buf`, plus
    /// write access to `/sys/class/u-dma-buf/*/sync_*` and `/sys/class/fpga_manager/fpga0/*`.
    #[error("{path}: permission denied (run as root or grant access to /dev/uio* and /dev/<u-dma-buf>; see the udev rule in driver/README.md)")]
    PermissionDenied {
        /// The path that was refused.
        path: PathBuf,
    },

    /// A device named in the manifest is not present.
    ///
    /// Fix: load the bitstream and its overlay (`harrier load`), check `uio_pdrv_genirq.of_id=generic-uio`
    /// on the kernel command line and that the u-dma-buf module is loaded; `harrier probe` shows what is missing.
    #[error("no {kind} named {name:?} under {root} (is the bitstream and its overlay loaded? try `harrier probe`)")]
    NotFound {
        /// "UIO device", "u-dma-buf buffer", "FPGA manager", ...
        kind: &'static str,
        /// The name looked for.
        name: String,
        /// Where it was looked for.
        root: PathBuf,
    },

    /// The device is already owned, by this process or another one.
    ///
    /// Fix: a core is owned once; drop the other `Core` (or stop the other process) first.
    #[error("{name} is already in use (a core is owned once: close the other owner first)")]
    Busy {
        /// The device or core.
        name: String,
    },

    /// A sysfs attribute did not hold what it should.
    ///
    /// Fix: the kernel interface is not the expected one; check the module versions.
    #[error("{path}: cannot parse {value:?} as {what}")]
    Parse {
        /// The attribute.
        path: PathBuf,
        /// The expected kind of value.
        what: &'static str,
        /// What was there.
        value: String,
    },

    /// The manifest is malformed or inconsistent.
    ///
    /// Fix: the message names the field; see `bitstreams/README.md` for the format.
    #[error("manifest{}: {message}", path.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    Manifest {
        /// The manifest file, if it came from one.
        path: Option<PathBuf>,
        /// What is wrong.
        message: String,
    },

    /// A register window is smaller than the register block needs, or an access is outside it.
    ///
    /// Fix: the device tree gives the wrong `reg` size for this device; see the overlay.
    #[error("{device}: register window of {size:#x} bytes, offset {offset:#x} needed")]
    Window {
        /// The device.
        device: String,
        /// The window size.
        size: usize,
        /// The offset that does not fit.
        offset: usize,
    },

    /// The core's identity register is not the manifest's: the wrong bitstream, or the
    /// wrong UIO device under that name.
    ///
    /// Fix: load the bitstream the manifest describes (`harrier load`).
    #[error("{core}: {register} reads {found:#010x}, the manifest expects {expected:#010x} (wrong bitstream loaded?)")]
    Identity {
        /// The core.
        core: String,
        /// `ID` or `VERSION`.
        register: &'static str,
        /// The manifest's value.
        expected: u32,
        /// The register's value.
        found: u32,
    },

    /// The register map's major version is one this driver does not know.
    ///
    /// Fix: update the driver to one built for this bitstream.
    #[error("{core}: register map version {found:#010x}, this driver knows major {known}")]
    UnsupportedVersion {
        /// The core.
        core: String,
        /// The VERSION register.
        found: u32,
        /// The major version this driver implements.
        known: u32,
    },

    /// The core's capabilities (kernels, NMS, sub-pixel bits) are not the manifest's.
    ///
    /// Fix: the bitstream was built with other kernel parameters; load the right one.
    #[error("{core}: CAPS reads {found:#010x}, the manifest expects {expected:#010x}")]
    Caps {
        /// The core.
        core: String,
        /// The manifest's value.
        expected: u32,
        /// The register's value.
        found: u32,
    },

    /// The frame settings are illegal (SPEC.md §2, §4) or beyond this build's MAX_SIZE.
    ///
    /// Fix: use a frame size from 16x16 to MAX_SIZE and k below 0.25.
    #[error("{core}: bad configuration: {source}")]
    Config {
        /// The core.
        core: String,
        /// What is wrong.
        #[source]
        source: ConfigError,
    },

    /// `run_frame` before `configure`.
    ///
    /// Fix: call `Core::configure` first.
    #[error("{core}: not configured (call Core::configure first)")]
    NotConfigured {
        /// The core.
        core: String,
    },

    /// A DMA buffer is too small for the transfer.
    ///
    /// Fix: raise the u-dma-buf `size` in the device-tree overlay (and the reserved memory).
    #[error(
        "buffer {buffer}: {needed} bytes needed, {size} available (raise its size in the overlay)"
    )]
    BufferTooSmall {
        /// The buffer.
        buffer: String,
        /// Bytes the transfer needs.
        needed: usize,
        /// Bytes the buffer has.
        size: usize,
    },

    /// A transfer is longer than the DMA's LENGTH register can express (or empty).
    ///
    /// Fix: rebuild the AXI DMA with a wider LENGTH (`c_sg_length_width`, at least 19 bits
    /// for a 1241x376 frame), and say so in the manifest.
    #[error("{core}: a transfer of {bytes} bytes does not fit a {bits}-bit LENGTH register (or is empty)")]
    TransferLength {
        /// The core.
        core: String,
        /// The transfer size.
        bytes: usize,
        /// The LENGTH width from the manifest.
        bits: u32,
    },

    /// The AXI DMA reported an error (PG021 DMASR bits 4..6, 8..10).
    ///
    /// Fix: an internal error is a length mismatch (more records than the S2MM buffer, no
    /// TLAST); a slave or decode error is a bad buffer address (check the u-dma-buf
    /// physical address and the HP port's address map). The driver has reset the DMA.
    #[error("{core}: AXI DMA {channel} error: {fault} (DMASR {status:#010x})")]
    Dma {
        /// The core.
        core: String,
        /// The channel.
        channel: Channel,
        /// The first error bit found (internal, slave, decode, ...).
        fault: DmaFault,
        /// The whole status register.
        status: u32,
    },

    /// A DMA address the engine cannot take (unaligned without DRE), or a lease of the
    /// wrong direction.
    ///
    /// Fix: lend the buffer from an 8-byte aligned offset (u-dma-buf buffers are
    /// page-aligned), MM2S with `DmaBuffer::lend`, S2MM with `DmaBuffer::lend_for_write`.
    #[error(
        "{core}: AXI DMA {channel} cannot take address {addr:#x}: {reason} (alignment {align})"
    )]
    Unaligned {
        /// The core.
        core: String,
        /// The channel.
        channel: Channel,
        /// The lease's bus address.
        addr: u64,
        /// The alignment the engine needs.
        align: u64,
        /// What is wrong.
        reason: &'static str,
    },

    /// Something did not happen in time.
    ///
    /// Fix: a core that never finishes (check ENABLE, the clock, and that the stream
    /// reaches the core); the driver has reset the DMA and the core.
    #[error("{core}: timed out after {timeout:?} waiting for {waiting_for} (MM2S_DMASR {mm2s_status:#010x}, S2MM_DMASR {s2mm_status:#010x}, STATUS {core_status:#010x})")]
    Timeout {
        /// The core.
        core: String,
        /// What was awaited.
        waiting_for: &'static str,
        /// How long.
        timeout: Duration,
        /// MM2S_DMASR at the time.
        mm2s_status: u32,
        /// S2MM_DMASR at the time.
        s2mm_status: u32,
        /// The core's STATUS at the time.
        core_status: u32,
    },

    /// The bytes that came back are not a well-formed frame of records.
    ///
    /// Fix: a short S2MM transfer or a corrupted stream; the driver has reset the core.
    #[error("{core}: {bytes} bytes came back, not a frame of records: {source}")]
    Records {
        /// The core.
        core: String,
        /// The S2MM byte count.
        bytes: usize,
        /// What the decoder found.
        #[source]
        source: DecodeError,
    },

    /// The records and the core's counters disagree.
    ///
    /// Fix: a hardware fault or a second writer to the core; the driver has reset the core.
    #[error("{core}: {what}: expected {expected}, found {found}")]
    Mismatch {
        /// The core.
        core: String,
        /// What disagrees.
        what: &'static str,
        /// The expected value.
        expected: u64,
        /// The value found.
        found: u64,
    },

    /// A core index that does not exist, or a core taken already.
    ///
    /// Fix: take each core once; `Board::len` says how many there are.
    #[error("core {index}: {reason}")]
    NoSuchCore {
        /// The index asked for.
        index: usize,
        /// "taken already" or "out of range".
        reason: &'static str,
    },

    /// A bitstream file is malformed.
    ///
    /// Fix: give the `.bit` Vivado wrote or the `.bin` from `bootgen -process_bitstream bin`.
    #[error("bitstream {path}: {message}")]
    Bitstream {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },

    /// A device-tree overlay was not applied.
    ///
    /// Fix: see dmesg; the base tree must be compiled with `-@` (symbols) and the overlay
    /// must match it (`bitstreams/check.sh`).
    #[error("overlay {dir}: status {status:?} (expected \"applied\"; see dmesg)")]
    Overlay {
        /// The overlay's configfs directory.
        dir: PathBuf,
        /// Its status.
        status: String,
    },

    /// The PL is not programmed or not clocked: a register access would hang the CPU, so
    /// none was made.
    ///
    /// Fix: as the message says (load the bitstream, give FCLK0 a consumer, mount debugfs).
    #[error("the PL is not ready: {what} (no register was touched; fix: {fix})")]
    PlNotReady {
        /// What is wrong.
        what: String,
        /// What to do.
        fix: &'static str,
    },

    /// A DMA soft reset did not complete: the engine may still be writing its buffers, so
    /// the core refuses to touch them again.
    ///
    /// Fix: reset the PL by loading the bitstream again (`harrier load`, which also
    /// re-applies the overlay), then reopen the core.
    #[error("{core}: {cause}; the DMA may still write its buffers, so they are poisoned until the PL is reset: reload the bitstream (`harrier load`) and reopen the core")]
    Poisoned {
        /// The core.
        core: String,
        /// The failed reset.
        cause: String,
    },

    /// The FPGA manager did not reach the `operating` state.
    ///
    /// Fix: check `dmesg`; the bitstream may be for another part.
    #[error(
        "FPGA manager {manager}: state {state:?} after loading (expected \"operating\"; see dmesg)"
    )]
    FpgaState {
        /// The manager's sysfs directory.
        manager: PathBuf,
        /// Its last state.
        state: String,
    },

    /// The two-frame queue ([`crate::Core::submit`], [`crate::Core::complete`]) was used
    /// out of turn: a third frame submitted, a completion with none in flight, or a
    /// one-at-a-time call ([`crate::Core::run_frame`], `configure`, `reset`) with frames in flight.
    ///
    /// Fix: keep at most [`crate::Core::depth`] frames submitted; complete them (or
    /// abandon them) before a one-at-a-time call.
    #[error("{core}: {what}")]
    Queue {
        /// The core.
        core: String,
        /// What was asked out of turn.
        what: &'static str,
    },

    /// A frame in flight behind a failed one could not be run again after the recovery
    /// (its input slot was lost with the fault), or was abandoned. Its report is this error:
    /// no frame leaves the queue without one.
    ///
    /// Fix: submit the frame again.
    #[error("{core}: frame {ticket} abandoned: {cause}")]
    Abandoned {
        /// The core.
        core: String,
        /// The frame's ticket.
        ticket: u64,
        /// Why.
        cause: String,
    },
}

/// What kind of failure a [`DriverError`] is, without what differs from one core to the
/// next (its name, its registers' figures, the byte counts): two cores that fail a frame
/// alike give equal kinds, whatever their messages say.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// [`DriverError::Io`], with the OS error's kind.
    Io(std::io::ErrorKind),
    /// [`DriverError::PermissionDenied`].
    PermissionDenied,
    /// [`DriverError::NotFound`], with what was looked for.
    NotFound(&'static str),
    /// [`DriverError::Busy`].
    Busy,
    /// [`DriverError::Parse`], with the expected kind of value.
    Parse(&'static str),
    /// [`DriverError::Manifest`].
    Manifest,
    /// [`DriverError::Window`].
    Window,
    /// [`DriverError::Identity`], with the register.
    Identity(&'static str),
    /// [`DriverError::UnsupportedVersion`].
    UnsupportedVersion,
    /// [`DriverError::Caps`].
    Caps,
    /// [`DriverError::Config`].
    Config,
    /// [`DriverError::NotConfigured`].
    NotConfigured,
    /// [`DriverError::BufferTooSmall`].
    BufferTooSmall,
    /// [`DriverError::TransferLength`].
    TransferLength,
    /// [`DriverError::Dma`]: the channel and the error bit (not the whole DMASR).
    Dma {
        /// The channel.
        channel: Channel,
        /// The first error bit.
        fault: DmaFault,
    },
    /// [`DriverError::Unaligned`], with the channel.
    Unaligned(Channel),
    /// [`DriverError::Timeout`], with what was awaited (not the status registers).
    Timeout(&'static str),
    /// [`DriverError::Records`].
    Records,
    /// [`DriverError::Mismatch`], with what disagreed (not the figures).
    Mismatch(&'static str),
    /// [`DriverError::NoSuchCore`].
    NoSuchCore,
    /// [`DriverError::Bitstream`].
    Bitstream,
    /// [`DriverError::Overlay`].
    Overlay,
    /// [`DriverError::PlNotReady`].
    PlNotReady,
    /// [`DriverError::Poisoned`].
    Poisoned,
    /// [`DriverError::FpgaState`].
    FpgaState,
    /// [`DriverError::Queue`], with what was asked out of turn.
    Queue(&'static str),
    /// [`DriverError::Abandoned`].
    Abandoned,
}

impl DriverError {
    /// What kind of failure this is, without the core's name or figures (see [`ErrorKind`]).
    pub fn kind(&self) -> ErrorKind {
        match self {
            DriverError::Io { source, .. } => ErrorKind::Io(source.kind()),
            DriverError::PermissionDenied { .. } => ErrorKind::PermissionDenied,
            DriverError::NotFound { kind, .. } => ErrorKind::NotFound(kind),
            DriverError::Busy { .. } => ErrorKind::Busy,
            DriverError::Parse { what, .. } => ErrorKind::Parse(what),
            DriverError::Manifest { .. } => ErrorKind::Manifest,
            DriverError::Window { .. } => ErrorKind::Window,
            DriverError::Identity { register, .. } => ErrorKind::Identity(register),
            DriverError::UnsupportedVersion { .. } => ErrorKind::UnsupportedVersion,
            DriverError::Caps { .. } => ErrorKind::Caps,
            DriverError::Config { .. } => ErrorKind::Config,
            DriverError::NotConfigured { .. } => ErrorKind::NotConfigured,
            DriverError::BufferTooSmall { .. } => ErrorKind::BufferTooSmall,
            DriverError::TransferLength { .. } => ErrorKind::TransferLength,
            DriverError::Dma { channel, fault, .. } => ErrorKind::Dma {
                channel: *channel,
                fault: *fault,
            },
            DriverError::Unaligned { channel, .. } => ErrorKind::Unaligned(*channel),
            DriverError::Timeout { waiting_for, .. } => ErrorKind::Timeout(waiting_for),
            DriverError::Records { .. } => ErrorKind::Records,
            DriverError::Mismatch { what, .. } => ErrorKind::Mismatch(what),
            DriverError::NoSuchCore { .. } => ErrorKind::NoSuchCore,
            DriverError::Bitstream { .. } => ErrorKind::Bitstream,
            DriverError::Overlay { .. } => ErrorKind::Overlay,
            DriverError::PlNotReady { .. } => ErrorKind::PlNotReady,
            DriverError::Poisoned { .. } => ErrorKind::Poisoned,
            DriverError::FpgaState { .. } => ErrorKind::FpgaState,
            DriverError::Queue { what, .. } => ErrorKind::Queue(what),
            DriverError::Abandoned { .. } => ErrorKind::Abandoned,
        }
    }

    /// An I/O error on `path`, with permission errors made explicit.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        let path = path.into();
        if source.kind() == std::io::ErrorKind::PermissionDenied {
            DriverError::PermissionDenied { path }
        } else {
            DriverError::Io { path, source }
        }
    }

    /// True if recovery (a reset of the DMA and the core) is the right answer to this error.
    pub fn is_frame_fault(&self) -> bool {
        matches!(
            self,
            DriverError::Dma { .. }
                | DriverError::Timeout { .. }
                | DriverError::Records { .. }
                | DriverError::Mismatch { .. }
        )
    }
}
