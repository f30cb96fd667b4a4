//! The `rtl` backend: the Verilated Harris core (`hw/harrier-rtl`), one per worker thread.
//!
//! Built with `--features rtl` (`cargo run -p harrier --features rtl -- detect IMG
//! --backend rtl`); without it the variant does not exist.

use harrier_sim::record::FrameRecords;
use harrier_sim::Config;

use super::{detection_from_records, host_locator, Backend, BackendError, Core, CoreError};
use crate::detection::Detection;
use crate::frame::Frame;

/// Any number of Verilated cores (each lives in its worker thread's thread-local).
#[derive(Debug, Clone, Copy, Default)]
pub struct RtlBackend;

impl Backend for RtlBackend {
    fn name(&self) -> &'static str {
        "rtl"
    }
    fn max_cores(&self) -> Option<usize> {
        None
    }
    fn open(&self, n: usize) -> Result<Vec<Box<dyn Core>>, BackendError> {
        Ok((0..n)
            .map(|id| Box::new(RtlCore { id }) as Box<dyn Core>)
            .collect())
    }
}

/// One Verilated core: `harrier_rtl::run_frame` runs on the calling (worker) thread's own
/// model, so this handle is `Send` while the model is not.
#[derive(Debug)]
pub struct RtlCore {
    id: usize,
}

impl Core for RtlCore {
    fn id(&self) -> usize {
        self.id
    }
    fn detect(&mut self, frame: &Frame, cfg: &Config, n: u32) -> Result<Detection, CoreError> {
        // Förstner: the core runs the fit, the host locates its records.
        let plan = host_locator::plan(cfg);
        let out = harrier_rtl::run_frame(&frame.pixels, &plan.core, n).map_err(|e| {
            CoreError::Device {
                core: self.id,
                message: e.to_string(),
            }
        })?;
        let records = FrameRecords {
            corners: out.corners,
            end: out.end,
        };
        let (records, detected) = plan.finish(self.id, &frame.pixels, records, out.detected)?;
        Ok(detection_from_records(
            "rtl",
            frame.width,
            frame.height,
            &records,
            detected,
        ))
    }
}
