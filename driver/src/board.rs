//! A [`Board`]: every core of a manifest, opened together, each taken out once.

use crate::axi_dma::{AxiDma, Channel};
use crate::core::{Core, CoreOptions};
use crate::error::{DriverError, ErrorKind, Result};
use crate::hal::Platform;
use crate::harris::HarrisCore;
use crate::manifest::Manifest;
use crate::model::DeviceModel;
use crate::os::LinuxPlatform;

/// The cores of one bitstream.
#[derive(Debug)]
pub struct Board {
    manifest: Manifest,
    cores: Vec<Option<Core>>,
}

impl Board {
    /// Opens every core of the manifest on a platform (the kernel or the device model),
    /// with default options.
    pub fn open(manifest: &Manifest, platform: &dyn Platform) -> Result<Board> {
        Self::open_with(manifest, platform, CoreOptions::default())
    }

    /// [`Board::open`] with options for every core.
    pub fn open_with(
        manifest: &Manifest,
        platform: &dyn Platform,
        options: CoreOptions,
    ) -> Result<Board> {
        let cores = manifest
            .cores
            .iter()
            .map(|e| Core::open(e, platform, options).map(Some))
            .collect::<Result<Vec<_>>>()?;
        Ok(Board {
            manifest: manifest.clone(),
            cores,
        })
    }

    /// Opens the board through the kernel (`/sys`, `/dev`).
    pub fn open_linux(manifest: &Manifest) -> Result<Board> {
        Self::open(manifest, &LinuxPlatform::default())
    }

    /// A device model with `n` cores ([`Manifest::model`]) and the board opened on it;
    /// the model is the handle for fault injection.
    pub fn open_model(n: usize) -> Result<(Board, DeviceModel)> {
        Self::open_model_with(n, CoreOptions::default())
    }

    /// [`Board::open_model`] with options.
    pub fn open_model_with(n: usize, options: CoreOptions) -> Result<(Board, DeviceModel)> {
        Self::open_model_of(&Manifest::model(n), options)
    }

    /// A device model of the build `manifest` describes (its cores, each with the CAPS
    /// listed, so a build without CAPS.GRID refuses a grid) and the board opened on it.
    pub fn open_model_of(
        manifest: &Manifest,
        options: CoreOptions,
    ) -> Result<(Board, DeviceModel)> {
        let model = DeviceModel::new(manifest);
        let board = Self::open_with(manifest, &model, options)?;
        Ok((board, model))
    }

    /// The manifest the board was opened from.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Number of cores.
    pub fn len(&self) -> usize {
        self.cores.len()
    }

    /// True if the manifest has no cores (never, for a validated manifest).
    pub fn is_empty(&self) -> bool {
        self.cores.is_empty()
    }

    /// A core still on the board.
    pub fn core_mut(&mut self, index: usize) -> Option<&mut Core> {
        self.cores.get_mut(index).and_then(Option::as_mut)
    }

    /// Takes a core out (to move it to its own thread). A core is taken once: the second
    /// take is [`DriverError::NoSuchCore`].
    pub fn take_core(&mut self, index: usize) -> Result<Core> {
        match self.cores.get_mut(index) {
            None => Err(DriverError::NoSuchCore {
                index,
                reason: "out of range",
            }),
            Some(slot) => slot.take().ok_or(DriverError::NoSuchCore {
                index,
                reason: "taken already",
            }),
        }
    }

    /// Takes every core still on the board, in manifest order.
    pub fn take_all(&mut self) -> Vec<Core> {
        self.cores.iter_mut().filter_map(Option::take).collect()
    }
}

/// What [`stop_engines`] found and did for one core of the manifest.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EngineStop {
    /// The DMA was soft-reset and halted (`was_running`: a channel was not halted before),
    /// and the core soft-reset and disabled (`core_disabled`: false if its identity was not
    /// the manifest's, when only the DMA at the manifest's address was touched).
    Stopped {
        /// The core's name.
        core: String,
        /// A DMA channel was running (RS set, not halted).
        was_running: bool,
        /// The Harris core was disabled.
        core_disabled: bool,
    },
    /// The core's DMA device is not there (no overlay applied): nothing can be armed.
    Absent {
        /// The core's name.
        core: String,
    },
    /// The PL is not programmed or not clocked: nothing runs, and no register was touched
    /// (an access would hang the CPU).
    PlDown,
}

/// Stops every engine a crashed owner may have left armed, before `harrier load` frees or
/// reuses the buffers: a process that dies mid-frame leaves its S2MM armed with a buffer's
/// address and its core enabled, and removing the overlay hands that memory back to the
/// kernel while the engine can still write it. For each core: the DMA soft-reset (both
/// channels stop; no more writes to memory) and halted, then the Harris core soft-reset
/// and disabled. A core in use is refused ([`DriverError::Busy`], as its device is locked).
pub fn stop_engines(
    manifest: &Manifest,
    platform: &dyn Platform,
    reset_timeout: std::time::Duration,
) -> Result<Vec<EngineStop>> {
    if let Some(e) = manifest.cores.first() {
        if let Err(DriverError::PlNotReady { .. }) = platform.check_pl(e.pl_clock_hz) {
            return Ok(vec![EngineStop::PlDown]);
        }
    }
    let mut out = Vec::new();
    for e in &manifest.cores {
        let dev = match platform.open_uio(&e.dma_uio) {
            Ok(d) => d,
            Err(err)
                if matches!(
                    err.kind(),
                    ErrorKind::NotFound(_) | ErrorKind::Io(std::io::ErrorKind::NotFound)
                ) =>
            {
                out.push(EngineStop::Absent {
                    core: e.name.clone(),
                });
                continue;
            }
            Err(err) => return Err(err),
        };
        let mut dma = AxiDma::new(e.name.clone(), dev.regs, e.dma_length_bits)?;
        let was_running = [Channel::Mm2s, Channel::S2mm]
            .into_iter()
            .any(|ch| !dma.status(ch).halted());
        dma.reset(reset_timeout)?;
        dma.halt();
        let core_disabled = match platform
            .open_uio(&e.core_uio)
            .and_then(|d| HarrisCore::new(e.name.clone(), d.regs, e.id, e.version, e.caps))
        {
            Ok(mut h) => {
                h.soft_reset();
                h.disable();
                true
            }
            Err(err) => {
                log::warn!("{}: core left as it is: {err}", e.name);
                false
            }
        };
        out.push(EngineStop::Stopped {
            core: e.name.clone(),
            was_running,
            core_disabled,
        });
    }
    Ok(out)
}
