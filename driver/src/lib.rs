//! # harrier-driver
//!
//! The Linux userspace driver of the harrier Harris cores on a Zynq-7000: UIO register
//! windows and interrupts, u-dma-buf DMA buffers, the AXI DMA (PG021, direct register
//! mode), the Harris core's registers (`harrier_sim::regs`), the FPGA manager, and a
//! device model that runs everything above the OS layer without hardware.
//!
//! Layers, bottom up:
//! - [`hal`]: the traits [`RegisterWindow`], [`Interrupt`], [`DmaMemory`], [`Platform`].
//! - [`os`] (the kernel: UIO, u-dma-buf) and [`model`] (the device model) implement them.
//! - [`axi_dma`], [`harris`], [`Core`], [`Board`] use only the traits.
//!
//! Records are decoded by [`harrier_sim::decode_frame`], the one decoder of the project.
//!
//! ```
//! use harrier_driver::Board;
//! use harrier_sim::Config;
//!
//! // Five cores on the device model; on a Zynq: Board::open_linux(&Manifest::load(..)?).
//! let (mut board, _model) = Board::open_model(5).unwrap();
//! let mut core = board.take_core(2).unwrap();
//! core.configure(&Config::new(64, 48)).unwrap();
//! let frame = vec![0u8; 64 * 48];
//! let records = core.run_frame(&frame).unwrap();
//! assert!(records.corners.is_empty());
//! assert_eq!(records.end.frame, 0);
//! assert!(board.take_core(2).is_err()); // owned once
//! ```

pub mod axi_dma;
pub mod board;
pub mod core;
pub mod dmabuf;
pub mod error;
pub mod fclk;
pub mod file;
pub mod first_board;
pub mod hal;
pub mod harris;
pub mod manifest;
pub mod model;
pub mod os;
pub mod probe;
pub mod selftest;

pub use crate::board::Board;
pub use crate::core::{Core, CoreOptions, CoreStats, FrameReport, Ticket, WaitMode};
pub use crate::dmabuf::{CacheLines, DeviceLease, DmaBuffer, LentRange};
pub use crate::error::{DriverError, ErrorKind, Result};
pub use crate::hal::{Direction, DmaMemory, Interrupt, Platform, RegisterWindow, UioHandle};
pub use crate::harris::{Counters, Identity};
pub use crate::manifest::{CoreEntry, Manifest};
pub use crate::model::{DeviceModel, Fault, PlCounters};
/// Bitstream loading (the FPGA manager, configfs overlays): kernel interfaces, in `os/`.
pub use crate::os::fpga;
pub use crate::os::LinuxPlatform;

/// Compile-time check that a `Core` can move to another thread.
const _: fn() = || {
    fn send<T: Send>() {}
    send::<Core>();
    send::<Board>();
    send::<DeviceModel>();
};
