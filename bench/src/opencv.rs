//! The `opencv-style` baseline ([`harrier_sim::opencv_style`]) as a backend, so that the
//! harness times it through the same scheduler as the others.

use harrier_sim::{opencv_style, Config};

use harrier_runtime::backend::{Backend, BackendError, Core, CoreError};
use harrier_runtime::detection::{Corner, Detection, FrameInfo};
use harrier_runtime::frame::Frame;

/// OpenCV's Harris recipe on CPU threads; `quality` is the threshold as a share of the
/// frame's largest response (OpenCV's units are not the pipeline's score units).
#[derive(Debug, Clone, Copy)]
pub struct OpencvStyle {
    /// Threshold: `R > quality · max R`.
    pub quality: f64,
}

/// One frame through the baseline (k from `cfg`, the cap from `cfg`).
pub fn detect(frame: &Frame, cfg: &Config, quality: f64, frame_number: u32) -> Detection {
    let k = cfg.k as f64 / 65536.0;
    let all = opencv_style::detect(
        &frame.pixels,
        frame.width as usize,
        frame.height as usize,
        k,
        quality,
    );
    let keep = all.len().min(cfg.max_corners as usize);
    let overflow = keep < all.len();
    Detection {
        width: frame.width,
        height: frame.height,
        backend: "opencv-style".into(),
        corners: all[..keep]
            .iter()
            .map(|c| Corner {
                x: c.x,
                y: c.y,
                score: c.response,
            })
            .collect(),
        overflow,
        frame: FrameInfo::software(frame_number, keep as u32, all.len() as u32),
    }
}

#[derive(Debug)]
struct OpencvCore {
    id: usize,
    quality: f64,
}

impl Core for OpencvCore {
    fn id(&self) -> usize {
        self.id
    }
    fn detect(&mut self, frame: &Frame, cfg: &Config, n: u32) -> Result<Detection, CoreError> {
        Ok(detect(frame, cfg, self.quality, n))
    }
}

impl Backend for OpencvStyle {
    fn name(&self) -> &'static str {
        "opencv-style"
    }
    fn max_cores(&self) -> Option<usize> {
        None
    }
    fn open(&self, n: usize) -> Result<Vec<Box<dyn Core>>, BackendError> {
        Ok((0..n)
            .map(|id| {
                Box::new(OpencvCore {
                    id,
                    quality: self.quality,
                }) as Box<dyn Core>
            })
            .collect())
    }
}
