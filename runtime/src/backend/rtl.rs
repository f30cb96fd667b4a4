//! The `rtl` backend: the Verilated Harris core (`hw/harrier-rtl`), one per worker thread.
//!
//! Built with `--features rtl` (`cargo run -p harrier --features rtl -- detect IMG
//! --backend rtl`); without it the variant does not exist.

use harrier_sim::record::FrameRecords;
use harrier_sim::Config;

use super::{detection_from_records, Backend, BackendError, Core, CoreError};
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
        if let Err(e @ harrier_sim::ConfigError::ModelOnly { .. }) = cfg.validate_for_rtl() {
            return Err(CoreError::BadFrame {
                core: self.id,
                message: e.to_string(),
            });
        }
        let out = harrier_rtl::run_frame(&frame.pixels, cfg, n).map_err(|e| CoreError::Device {
            core: self.id,
            message: e.to_string(),
        })?;
        let records = FrameRecords {
            corners: out.corners,
            end: out.end,
        };
        Ok(detection_from_records(
            "rtl",
            frame.width,
            frame.height,
            &records,
            out.detected,
        ))
    }
}
