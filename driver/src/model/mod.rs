//! The device model: a public fake of the board, like probe-rs's fake probe. It emulates
//! the AXI DMA (PG021 direct register mode) and the Harris core's registers
//! (`harrier_sim::regs`: reset values, RO/RW/W1C masks, unmapped offsets read 0, latched
//! configuration, FRAMES as the end-of-frame frame number), moves frames from emulated
//! DDR through a pluggable [`FrameEngine`] (by default `harrier_sim::model::run_stream`),
//! writes the records back, and raises UIO-style interrupts. Faults are injected with
//! [`DeviceModel::inject`].
//!
//! It implements [`Platform`], so everything above the OS layer runs on it unchanged:
//!
//! ```
//! use harrier_driver::{Board, Fault};
//! use harrier_sim::Config;
//!
//! let (mut board, model) = Board::open_model(1).unwrap();
//! let mut core = board.take_core(0).unwrap();
//! core.configure(&Config::new(64, 64)).unwrap();
//! let mut frame = vec![10u8; 64 * 64];
//! for y in 20..44 { for x in 20..44 { frame[y * 64 + x] = 200; } }
//! assert_eq!(core.run_frame(&frame).unwrap().corners.len(), 4);
//!
//! model.inject(0, Fault::CoreHang);
//! let mut opts = core.options();
//! opts.timeout = std::time::Duration::from_millis(20);
//! core.set_options(opts).unwrap();
//! assert!(core.run_frame(&frame).is_err()); // a timeout, and the core is reset
//! assert_eq!(core.run_frame(&frame).unwrap().corners.len(), 4);
//! ```

use std::collections::{HashSet, VecDeque};
use std::fmt;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use harrier_sim::model::FrameOutput;
use harrier_sim::record::flags;
use harrier_sim::regs::{self, bits as hbits, offset as hoff};
use harrier_sim::Config;

use crate::axi_dma::{bits as dbits, reg as dreg, Channel, DmaFault};
use crate::dmabuf::CACHE_LINE;
use crate::error::{DriverError, Result};
use crate::hal::{Direction, DmaMemory, Interrupt, Platform, RegisterWindow, UioHandle};
use crate::manifest::Manifest;

mod dma;
mod engine;
mod platform;
#[cfg(feature = "rtl")]
pub mod rtl;

use dma::*;
pub use engine::*;
use platform::*;

pub mod cost {
    //! Markers around the device model's own work, for counting the host's instructions
    //! without the model's (`scripts/qemu-plugin/insncount.c` under qemu-arm: it counts
    //! the instructions executed between a call of [`harrier_model_enter`] and the
    //! matching [`harrier_model_leave`] apart). On a board there is no model: a register
    //! access is one load or store, a buffer sync one ioctl, an interrupt wait one
    //! `write` and one `read` of the UIO file. The pixels' copy into a buffer is the
    //! host's own work on a board too, so it stays outside.

    use std::sync::atomic::{AtomicU64, Ordering};

    static ENTERED: AtomicU64 = AtomicU64::new(0);
    static LEFT: AtomicU64 = AtomicU64::new(0);

    /// The model starts work for the host (a register access, a sync, a wait).
    #[no_mangle]
    #[inline(never)]
    pub extern "C" fn harrier_model_enter() {
        ENTERED.fetch_add(1, Ordering::Relaxed);
    }

    /// The model's work is done; the host's resumes.
    #[no_mangle]
    #[inline(never)]
    pub extern "C" fn harrier_model_leave() {
        LEFT.fetch_add(2, Ordering::Relaxed);
    }

    /// Times the model was entered (each one left again).
    pub fn entries() -> u64 {
        ENTERED.load(Ordering::Relaxed)
    }

    /// Enters the model until the guard drops.
    pub(crate) fn guard() -> Guard {
        harrier_model_enter();
        Guard
    }

    pub(crate) struct Guard;

    impl Drop for Guard {
        fn drop(&mut self) {
            harrier_model_leave();
        }
    }
}

/// What the PL did between frames, as the model counts it: whether each frame's input
/// was there when the core could take it, or the PL waited for the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlCounters {
    /// Frames whose input the core took.
    pub frames: u64,
    /// Frames whose input came after the core had finished the previous frame and sat
    /// idle: the PL waited for the host (the first frame after open or a DMA reset is
    /// not counted: there was no previous frame).
    pub input_waits: u64,
    /// The PL clock cycles the core sat idle in those waits (model time at the
    /// manifest's `pl_clock_hz`; zero when `input_waits` is).
    pub idle_cycles: u64,
    /// Frames whose records were ready with no S2MM transfer armed to take them (the
    /// core's output stream stalled for the host).
    pub output_waits: u64,
}

/// A fault to inject into one core of the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The next transfer on `channel` ends with this DMASR error.
    DmaError {
        /// The channel that fails.
        channel: Channel,
        /// Which error bit.
        fault: DmaFault,
    },
    /// The core accepts the next frame and never finishes it.
    CoreHang,
    /// The next S2MM transfer ends `missing_bytes` early (S2MM_LENGTH says so).
    ShortS2mm {
        /// Bytes cut off the end of the record stream.
        missing_bytes: usize,
    },
    /// The core ignores MAX_CORNERS for the next frame (more records than the driver armed).
    CornerOverflow,
    /// An interrupt with no cause, the next time the DMA's interrupt is enabled.
    SpuriousInterrupt,
    /// The next DMA interrupt is lost (the level stays, the edge never reaches the CPU).
    MissedInterrupt,
    /// The DMA's soft reset never completes (DMACR.Reset reads 1) until
    /// [`DeviceModel::clear_faults`]: an AXI transaction the engine cannot finish.
    ResetStuck,
    /// ID and VERSION read these values until [`DeviceModel::clear_faults`].
    WrongIdentity {
        /// The ID register's value.
        id: u32,
        /// The VERSION register's value.
        version: u32,
    },
}

/// One register access the model saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Access {
    /// Which device.
    pub device: Device,
    /// True for a write.
    pub write: bool,
    /// The offset.
    pub offset: usize,
    /// The value read or written.
    pub value: u32,
}

/// The two register windows of a model core.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Device {
    /// The AXI DMA.
    Dma,
    /// The Harris core.
    Core,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The PL as the FPGA manager and the clock framework report it.
#[derive(Debug, Clone)]
struct PlState {
    state: String,
    clock_hz: u64,
}

impl PlState {
    /// A register access completes (on a board: does not hang the CPU).
    fn alive(&self) -> bool {
        self.state == "operating" && self.clock_hz > 0
    }
}

#[derive(Debug)]
struct Slot {
    state: Mutex<CoreState>,
    cond: Condvar,
    ddr: Arc<Mutex<Ddr>>,
    pl: Arc<Mutex<PlState>>,
    dma_uio: String,
    core_uio: String,
}

impl Slot {
    /// False, with a violation recorded, if the PL is down: on a board the access would
    /// hang the CPU.
    fn pl_alive(&self, name: &str, offset: usize) -> bool {
        if lock(&self.pl).alive() {
            return true;
        }
        lock(&self.ddr).violations.push(format!(
            "{name}: register {offset:#x} accessed with the PL unprogrammed or unclocked (a hang on a board)"
        ));
        false
    }

    fn with<R>(&self, f: impl FnOnce(&mut CoreState, &Mutex<Ddr>) -> R) -> R {
        let mut st = lock(&self.state);
        st.advance(&self.ddr);
        let r = f(&mut st, &self.ddr);
        st.advance(&self.ddr);
        if st.update_irqs() {
            self.cond.notify_all();
        }
        r
    }
}

#[derive(Debug)]
struct Shared {
    slots: Vec<Arc<Slot>>,
    ddr: Arc<Mutex<Ddr>>,
    open: Arc<Mutex<HashSet<String>>>,
    pl: Arc<Mutex<PlState>>,
}

/// The emulated board. Cheap to clone: clones share the same devices, so a test keeps
/// one to inject faults while the driver owns the cores.
#[derive(Debug, Clone)]
pub struct DeviceModel {
    shared: Arc<Shared>,
}

/// Physical address of the model's first DMA buffer.
pub const DDR_BASE: u64 = 0x1000_0000;

impl DeviceModel {
    /// A model of the manifest's cores, each a [`SimCore`] (harrier-sim's bit-exact model).
    pub fn new(manifest: &Manifest) -> DeviceModel {
        // each core the build its manifest lists: CAPS as listed (CAPS.GRID says whether
        // the GRID register is there)
        Self::with_cores(manifest, |i| {
            Box::new(match manifest.cores[i].caps {
                Some(c) => SimCore::with_caps(SimEngine, c),
                None => SimCore::default(),
            })
        })
    }

    /// A model whose cores come from `make` (called with the core index), e.g. a
    /// Verilated core behind the same register window.
    pub fn with_cores(
        manifest: &Manifest,
        mut make: impl FnMut(usize) -> Box<dyn CoreEmulator>,
    ) -> DeviceModel {
        let ddr = Arc::new(Mutex::new(Ddr::default()));
        let pl = Arc::new(Mutex::new(PlState {
            state: "operating".into(),
            clock_hz: manifest.pl_clock_hz,
        }));
        let mut phys = DDR_BASE;
        let slots = manifest
            .cores
            .iter()
            .enumerate()
            .map(|(i, e)| {
                for (name, size) in [
                    (&e.input_buffer, e.input_bytes),
                    (&e.output_buffer, e.output_bytes),
                ] {
                    lock(&ddr)
                        .regions
                        .push(Region::new(name.clone(), phys, size));
                    phys += (size as u64).div_ceil(0x1000) * 0x1000;
                }
                Arc::new(Slot {
                    state: Mutex::new(CoreState {
                        mm2s: Chan::reset(),
                        s2mm: Chan::reset(),
                        s2mm_capacity: None,
                        pending_out: VecDeque::new(),
                        out_due: None,
                        stalled_in: None,
                        scheduled: None,
                        core: make(i),
                        irq: [Irq::default(); 2],
                        dma_faults: VecDeque::new(),
                        short: None,
                        identity: None,
                        reset_stuck: false,
                        log: VecDeque::new(),
                        length_mask: ((1u64 << e.dma_length_bits) - 1) as u32,
                        latency: Duration::from_micros(200),
                        tail: Duration::ZERO,
                        held: None,
                        idle_since: None,
                        pl: PlCounters::default(),
                        pl_hz: manifest.pl_clock_hz,
                    }),
                    cond: Condvar::new(),
                    ddr: ddr.clone(),
                    pl: pl.clone(),
                    dma_uio: e.dma_uio.clone(),
                    core_uio: e.core_uio.clone(),
                })
            })
            .collect();
        DeviceModel {
            shared: Arc::new(Shared {
                slots,
                ddr,
                open: Arc::new(Mutex::new(HashSet::new())),
                pl,
            }),
        }
    }

    fn slot(&self, core: usize) -> &Arc<Slot> {
        &self.shared.slots[core]
    }

    /// Injects a fault into core `core` (one-shot, except [`Fault::WrongIdentity`]; DMA
    /// errors queue: injected twice, the next two transfers on their channels fail).
    ///
    /// # Panics
    /// If `core` is out of range.
    pub fn inject(&self, core: usize, fault: Fault) {
        self.slot(core).with(|st, _| match fault {
            Fault::DmaError { channel, fault } => st.dma_faults.push_back((channel, fault)),
            Fault::CoreHang => {
                st.core.inject(CoreFault::Hang);
            }
            Fault::CornerOverflow => {
                st.core.inject(CoreFault::IgnoreMaxCorners);
            }
            Fault::ShortS2mm { missing_bytes } => st.short = Some(missing_bytes),
            Fault::SpuriousInterrupt => st.irq[0].spurious = true,
            Fault::MissedInterrupt => st.irq[0].suppress = true,
            Fault::WrongIdentity { id, version } => st.identity = Some((id, version)),
            Fault::ResetStuck => st.reset_stuck = true,
        });
    }

    /// Removes every fault not yet triggered, and a wrong identity.
    pub fn clear_faults(&self, core: usize) {
        self.slot(core).with(|st, _| {
            st.dma_faults.clear();
            st.short = None;
            st.identity = None;
            if st.reset_stuck {
                st.reset_stuck = false;
                st.dma_reset();
            }
            st.irq[0].spurious = false;
            st.irq[0].suppress = false;
        });
    }

    /// Sets what the FPGA manager's `state` and FCLK0's rate read (default `operating`
    /// and the manifest's `pl_clock_hz`). With the PL down, a register access records a
    /// violation and reads 0: on a board it would hang the CPU.
    pub fn set_pl(&self, state: &str, clock_hz: u64) {
        *lock(&self.shared.pl) = PlState {
            state: state.into(),
            clock_hz,
        };
    }

    /// How long the DMA takes to move a frame (model time; default 200 µs).
    pub fn set_latency(&self, core: usize, latency: Duration) {
        self.slot(core).with(|st, _| st.latency = latency);
    }

    /// How long the core takes from a frame's last input beat to its end-of-frame record
    /// (model time; default 0: the records come with the last beat). While a frame is in
    /// its tail the core takes no input: a transfer armed then waits, as on the board,
    /// where the core is BUSY until the frame's records are out.
    pub fn set_tail(&self, core: usize, tail: Duration) {
        self.slot(core).with(|st, _| st.tail = tail);
    }

    /// What the PL of core `core` did between frames ([`PlCounters`]).
    pub fn pl_counters(&self, core: usize) -> PlCounters {
        self.slot(core).with(|st, _| st.pl)
    }

    /// Writes `data` into a buffer at `offset` as a device would (a camera's DMA): no CPU
    /// cache line is involved, so nothing needs cleaning before the harrier DMA reads it
    /// (for [`crate::Core::submit_in_place`]).
    pub fn device_write(&self, buffer: &str, offset: usize, data: &[u8]) -> Result<()> {
        self.write_as(buffer, offset, data, false)
    }

    /// Writes `data` into a buffer as a capture driver that fills frames with the CPU does
    /// (vivid; a driver that copies): through the kernel's cached mapping of the pages, so
    /// the lines are dirty in the CPU's cache until cleaned, and a DMA that reads them
    /// first is a violation. What [`crate::DmaBuffer::lend_written`] is for.
    pub fn kernel_write(&self, buffer: &str, offset: usize, data: &[u8]) -> Result<()> {
        self.write_as(buffer, offset, data, true)
    }

    /// Adds a u-dma-buf buffer of `size` bytes beside the cores' (a camera's capture
    /// buffer, as a board's boot overlay makes `harrier-capture`); returns its bus address.
    pub fn add_buffer(&self, name: &str, size: usize) -> Result<u64> {
        let mut d = lock(&self.shared.ddr);
        if d.regions.iter().any(|r| r.name == name) {
            return Err(DriverError::Busy {
                name: format!("{name} (a buffer of that name exists)"),
            });
        }
        let phys = d
            .regions
            .iter()
            .map(|r| r.phys + (r.data.len() as u64).div_ceil(0x1000) * 0x1000)
            .max()
            .unwrap_or(DDR_BASE);
        d.regions.push(Region::new(name.into(), phys, size));
        Ok(phys)
    }

    fn write_as(&self, buffer: &str, offset: usize, data: &[u8], cached: bool) -> Result<()> {
        let _model = cost::guard();
        let mut d = lock(&self.shared.ddr);
        let r = d
            .regions
            .iter_mut()
            .find(|r| r.name == buffer)
            .ok_or_else(|| not_found("u-dma-buf buffer", buffer))?;
        let end = offset
            .checked_add(data.len())
            .filter(|&e| e <= r.data.len())
            .ok_or_else(|| DriverError::BufferTooSmall {
                buffer: buffer.into(),
                needed: offset.saturating_add(data.len()),
                size: r.data.len(),
            })?;
        r.data[offset..end].copy_from_slice(data);
        if cached && end > offset {
            Region::mark(&mut r.cpu_dirty, offset, end - offset, true);
        }
        Ok(())
    }

    /// The register accesses of core `core` so far (the last 4096), and clears the log.
    pub fn take_log(&self, core: usize) -> Vec<Access> {
        self.slot(core).with(|st, _| st.log.drain(..).collect())
    }

    /// Reads a register of a model core directly (bypassing the driver, not logged).
    pub fn peek(&self, core: usize, device: Device, offset: usize) -> u32 {
        self.slot(core).with(|st, _| match device {
            Device::Dma => st.read_dma(offset),
            Device::Core => st.read_core(offset),
        })
    }

    /// Cache-maintenance mistakes the model saw (a DMA read of memory the CPU wrote
    /// without a sync for the device, a CPU read of memory the DMA wrote without a sync
    /// for the CPU). A correct driver leaves this empty.
    pub fn violations(&self) -> Vec<String> {
        lock(&self.shared.ddr).violations.clone()
    }

    /// The devices and buffers open now (a dropped `Core` leaves nothing open).
    pub fn open_devices(&self) -> Vec<String> {
        let mut v: Vec<_> = lock(&self.shared.open).iter().cloned().collect();
        v.sort();
        v
    }

    fn claim(&self, name: &str) -> Result<Arc<Claim>> {
        let mut open = lock(&self.shared.open);
        if !open.insert(name.to_string()) {
            return Err(DriverError::Busy { name: name.into() });
        }
        Ok(Arc::new(Claim {
            open: self.shared.open.clone(),
            name: name.into(),
        }))
    }
}
