//! The backends that turn a frame into a [`Detection`].

use harrier_sim::{model, reference, Config};

use crate::detection::{Corner, Detection, FrameInfo};
use crate::frame::Frame;

/// Which pipeline computes the corners.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// The bit-exact software model of the PL pipeline.
    Sim,
    /// The float CPU reference (same algorithm, no quantisation).
    Cpu,
}

impl BackendKind {
    /// The name used in JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Sim => "sim",
            BackendKind::Cpu => "cpu",
        }
    }
}

/// Runs one frame through the bit-exact model.
pub fn detect_sim(frame: &Frame, cfg: &Config, frame_number: u32) -> Detection {
    let out = model::run_stream(&frame.pixels, cfg, frame_number);
    let info = FrameInfo::from_end(&out.end, out.detected);
    Detection {
        width: frame.width,
        height: frame.height,
        backend: BackendKind::Sim.name().into(),
        corners: out
            .corners
            .iter()
            .map(|c| Corner {
                x: c.x_subpixel(),
                y: c.y_subpixel(),
                score: c.score as f64,
            })
            .collect(),
        overflow: info.overflow,
        frame: info,
    }
}

/// Runs one frame through the float reference, with the same threshold, k and cap.
pub fn detect_cpu(frame: &Frame, cfg: &Config, frame_number: u32) -> Detection {
    let all = reference::detect(
        &frame.pixels,
        frame.width as usize,
        frame.height as usize,
        cfg.threshold as f64,
        cfg.k as f64 / 65536.0,
    );
    let detected = all.len() as u32;
    let keep = all.len().min(cfg.max_corners as usize);
    let overflow = keep < all.len();
    Detection {
        width: frame.width,
        height: frame.height,
        backend: BackendKind::Cpu.name().into(),
        corners: all[..keep]
            .iter()
            .map(|c| Corner {
                x: c.x,
                y: c.y,
                score: c.score,
            })
            .collect(),
        overflow,
        frame: FrameInfo {
            frame: frame_number,
            corners: keep as u32,
            detected,
            cycles: None,
            status: if overflow {
                harrier_sim::record::flags::OVERFLOW
            } else {
                0
            },
            overflow,
            short_frame: false,
            long_frame: false,
            bad_config: false,
        },
    }
}

/// Runs one frame on the chosen backend.
pub fn detect(kind: BackendKind, frame: &Frame, cfg: &Config, frame_number: u32) -> Detection {
    match kind {
        BackendKind::Sim => detect_sim(frame, cfg, frame_number),
        BackendKind::Cpu => detect_cpu(frame, cfg, frame_number),
    }
}
