//! The Förstner locator on the host, for the cores that have the fit only (the RTL: the
//! `rtl` and `fpga` backends; hw/SPEC.md §5a).
//!
//! The core runs the frame with `locator = fit` and MAX_CORNERS at least the default, so
//! that the dedupe sees every candidate; the host then locates each record from the frame
//! it still holds ([`harrier_sim::locator::relocate`]; with a grid, the records the cells
//! kept, [`harrier_sim::locator::relocate_cells`]) and applies the asked-for cap: the
//! model's records with `locator = forstner`, byte for byte, unless a frame without a grid
//! had more candidates than the core's cap (its OVERFLOW then says so).

use harrier_sim::model::FrameOutput;
use harrier_sim::record::FrameRecords;
use harrier_sim::{locator, spec, Config, Locator};

use super::CoreError;

/// What a core with the fit only runs for `cfg`, and what the host does after.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Plan {
    /// The registers the core runs.
    pub core: Config,
    /// The cap the host applies after locating, when the host locates.
    pub host_cap: Option<u32>,
}

/// The plan for `cfg`: the registers as they are for the fit; for Förstner the fit with
/// MAX_CORNERS raised (with a grid, every kept record then comes out: at most
/// 16·16·8 < 8192).
pub(crate) fn plan(cfg: &Config) -> Plan {
    if cfg.locator == Locator::Fit {
        return Plan {
            core: *cfg,
            host_cap: None,
        };
    }
    Plan {
        core: cfg
            .with_locator(Locator::Fit)
            .with_max_corners(cfg.max_corners.max(spec::DEFAULT_MAX_CORNERS)),
        host_cap: Some(cfg.max_corners),
    }
}

impl Plan {
    /// The frame's records and DETECTED after the host's step: `frame` is the pixels the
    /// core read (its registers' size).
    pub fn finish(
        &self,
        core: usize,
        frame: &[u8],
        records: FrameRecords,
        detected: u32,
    ) -> Result<(FrameRecords, u32), CoreError> {
        let Some(cap) = self.host_cap else {
            return Ok((records, detected));
        };
        let fit = FrameOutput {
            corners: records.corners,
            end: records.end,
            detected,
        };
        let locate = match self.core.grid {
            None => locator::relocate,
            Some(_) => locator::relocate_cells,
        };
        let out = locate(frame, self.core.width as usize, &fit, cap).ok_or_else(|| {
            CoreError::Device {
                core,
                message: "a corner record outside the frame's scored region: the host cannot \
                          locate it"
                    .into(),
            }
        })?;
        Ok((
            FrameRecords {
                corners: out.corners,
                end: out.end,
            },
            out.detected,
        ))
    }
}
