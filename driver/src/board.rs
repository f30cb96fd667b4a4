//! A [`Board`]: every core of a manifest, opened together, each taken out once.

use crate::core::{Core, CoreOptions};
use crate::error::{DriverError, Result};
use crate::hal::Platform;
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
        let manifest = Manifest::model(n);
        let model = DeviceModel::new(&manifest);
        let board = Self::open_with(&manifest, &model, options)?;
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
