//! The per-frame settings: the values of the core's WIDTH, HEIGHT, THRESHOLD, K and
//! MAX_CORNERS registers, latched at the start of a frame.

use crate::grid::{Grid, GridError};
use crate::locator::Locator;
use crate::spec;

/// The registers that decide what a frame produces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Config {
    /// Frame width in pixels (WIDTH register).
    pub width: u32,
    /// Frame height in pixels (HEIGHT register).
    pub height: u32,
    /// A pixel can be a corner only if its score is strictly greater than this (THRESHOLD).
    pub threshold: u32,
    /// Harris k in Q0.16 (K register), at most [`spec::K_MAX`].
    pub k: u32,
    /// At most this many corner records per frame (MAX_CORNERS); the rest set OVERFLOW.
    pub max_corners: u32,
    /// Which estimator gives the sub-pixel position ([`Locator::Fit`], the RTL's, by
    /// default; [`Locator::Forstner`] is the software model's only so far).
    pub locator: Locator,
    /// Per-cell selection (hw/SPEC.md §5b), or none: the first MAX_CORNERS in raster order.
    /// The software model's only so far.
    pub grid: Option<Grid>,
}

/// Why a [`Config`] cannot run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// Width or height outside the legal range.
    #[error("frame size {width}x{height} is outside {min}x{min} ..= {max}x{max}")]
    Size {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
        /// Smallest legal side.
        min: u32,
        /// Largest legal side.
        max: u32,
    },
    /// k too large (k must stay below 0.25).
    #[error("k = {k} (Q0.16) is above the largest legal value {max} (k < 0.25)")]
    K {
        /// Requested value.
        k: u32,
        /// Largest legal value.
        max: u32,
    },
    /// A setting the software model has and the RTL does not (yet).
    #[error("locator = {locator} is in the software model only, not in the RTL core (it has the fit only; the runtime's rtl and fpga backends locate its corners on the host)")]
    ModelOnly {
        /// The locator asked for.
        locator: Locator,
    },
    /// The grid registers are out of range.
    #[error(transparent)]
    Grid(#[from] GridError),
    /// The core's GRID register did not read back what was written: a build without the
    /// per-cell grid (SPEC.md §5b).
    #[error("this core's build has no per-cell grid (CAPS.GRID is 0, or GRID reads 0): cells = {grid} needs a bitstream with it")]
    NoGrid {
        /// The grid asked for.
        grid: Grid,
    },
}

impl Config {
    /// The defaults for a frame of the given size (k = 0.04, the default threshold and cap).
    pub fn new(width: u32, height: u32) -> Self {
        Config {
            width,
            height,
            threshold: spec::DEFAULT_THRESHOLD,
            k: spec::DEFAULT_K,
            max_corners: spec::DEFAULT_MAX_CORNERS,
            locator: Locator::Fit,
            grid: None,
        }
    }

    /// Sets the threshold.
    pub fn with_threshold(mut self, threshold: u32) -> Self {
        self.threshold = threshold;
        self
    }

    /// Sets k (Q0.16).
    pub fn with_k(mut self, k: u32) -> Self {
        self.k = k;
        self
    }

    /// Sets the corner cap.
    pub fn with_max_corners(mut self, max_corners: u32) -> Self {
        self.max_corners = max_corners;
        self
    }

    /// Sets the locator.
    pub fn with_locator(mut self, locator: Locator) -> Self {
        self.locator = locator;
        self
    }

    /// Sets the per-cell grid (or none).
    pub fn with_grid(mut self, grid: Option<Grid>) -> Self {
        self.grid = grid;
        self
    }

    /// Converts a real k (e.g. 0.04) to the Q0.16 register value, rounding to nearest.
    pub fn k_from_f64(k: f64) -> Option<u32> {
        let q = (k * 65536.0).round();
        (k.is_finite() && (0.0..=spec::K_MAX as f64).contains(&q)).then_some(q as u32)
    }

    /// Number of pixels in a frame of this size.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Checks that the RTL core can run these settings ([`Config::validate`] and no
    /// model-only setting): what the rtl and fpga backends and the driver call.
    pub fn validate_for_rtl(&self) -> Result<(), ConfigError> {
        self.validate()?;
        if self.locator != Locator::Fit {
            return Err(ConfigError::ModelOnly {
                locator: self.locator,
            });
        }
        Ok(())
    }

    /// Checks the settings against the spec's limits.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let legal = spec::MIN_SIDE..=spec::MAX_SIDE;
        if !legal.contains(&self.width) || !legal.contains(&self.height) {
            return Err(ConfigError::Size {
                width: self.width,
                height: self.height,
                min: spec::MIN_SIDE,
                max: spec::MAX_SIDE,
            });
        }
        if self.k > spec::K_MAX {
            return Err(ConfigError::K {
                k: self.k,
                max: spec::K_MAX,
            });
        }
        if let Some(g) = self.grid {
            g.validate()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits() {
        assert!(Config::new(16, 16).validate().is_ok());
        assert!(Config::new(2048, 2048).validate().is_ok());
        assert!(Config::new(15, 16).validate().is_err());
        assert!(Config::new(16, 2049).validate().is_err());
        assert!(Config::new(64, 64).with_k(16384).validate().is_err());
        assert_eq!(Config::k_from_f64(0.04), Some(2621));
        assert_eq!(Config::k_from_f64(0.3), None);
        assert_eq!(Config::k_from_f64(f64::NAN), None);
        let f = Config::new(64, 64).with_locator(Locator::Forstner);
        assert!(f.validate().is_ok());
        let e = f.validate_for_rtl().unwrap_err().to_string();
        assert!(e.contains("software model only"), "{e}");
        assert!(Config::new(64, 64).validate_for_rtl().is_ok());
        let g = crate::grid::Grid::parse("8x6", 4).unwrap();
        let gc = Config::new(64, 64).with_grid(Some(g));
        assert!(gc.validate().is_ok());
        // the RTL core has the grid (hw/SPEC.md §5b)
        assert!(gc.validate_for_rtl().is_ok());
        let bad = crate::grid::Grid { per_cell: 9, ..g };
        assert!(Config::new(64, 64).with_grid(Some(bad)).validate().is_err());
    }
}
