//! One frame's result, the same for every backend: what `harrier detect` prints and what
//! `harrier run` writes a line of.

use serde::Serialize;

use harrier_sim::record::{flags, EndOfFrame};

/// A corner in the OpenCV convention: x to the right, y down, pixel (i, j)'s centre at (i, j).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Corner {
    /// Sub-pixel column.
    pub x: f64,
    /// Sub-pixel row.
    pub y: f64,
    /// Harris score in the pipeline's score units (hw/SPEC.md §4).
    pub score: f64,
}

/// The end-of-frame record's fields, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct FrameInfo {
    /// Frame number (the core's FRAMES counter).
    pub frame: u32,
    /// Corners reported.
    pub corners: u32,
    /// Corners found before the MAX_CORNERS cap.
    pub detected: u32,
    /// Core clock cycles; `None` where no pipeline ran (the cpu backend).
    pub cycles: Option<u32>,
    /// The raw status flags (hw/SPEC.md §6).
    pub status: u16,
    /// The list was cut at MAX_CORNERS.
    pub overflow: bool,
    /// TLAST came early.
    pub short_frame: bool,
    /// TLAST came late.
    pub long_frame: bool,
    /// The registers were illegal.
    pub bad_config: bool,
    /// Closed early by the core's SOFT_RESET (a prefix of the corners).
    pub aborted: bool,
}

impl FrameInfo {
    /// From an end-of-frame record and the DETECTED count.
    pub fn from_end(end: &EndOfFrame, detected: u32) -> Self {
        FrameInfo {
            frame: end.frame,
            corners: end.corners,
            detected,
            cycles: Some(end.cycles),
            status: end.status,
            overflow: end.status & flags::OVERFLOW != 0,
            short_frame: end.status & flags::SHORT_FRAME != 0,
            long_frame: end.status & flags::LONG_FRAME != 0,
            bad_config: end.status & flags::BAD_CONFIG != 0,
            aborted: end.status & flags::ABORTED != 0,
        }
    }

    /// For a detector with no pipeline and so no end-of-frame record (cpu, opencv-style,
    /// null): no cycles, OVERFLOW the only flag that can be set.
    pub fn software(frame: u32, corners: u32, detected: u32) -> Self {
        let overflow = detected > corners;
        FrameInfo {
            frame,
            corners,
            detected,
            cycles: None,
            status: if overflow { flags::OVERFLOW } else { 0 },
            overflow,
            short_frame: false,
            long_frame: false,
            bad_config: false,
            aborted: false,
        }
    }
}

/// The result of one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Detection {
    /// Frame width.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Backend that computed it (`sim`, `cpu`, `rtl`, `fpga`).
    pub backend: String,
    /// Corners in raster order of their integer pixel.
    pub corners: Vec<Corner>,
    /// The list was cut at the corner cap.
    pub overflow: bool,
    /// The end-of-frame record.
    pub frame: FrameInfo,
}

impl Detection {
    /// CSV: a header line, then `x,y,score` per corner.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("x,y,score\n");
        for c in &self.corners {
            s.push_str(&format!("{},{},{}\n", c.x, c.y, c.score));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_aborted_record_says_so_in_json() {
        let end = EndOfFrame {
            frame: 3,
            corners: 2,
            cycles: 9,
            status: flags::ABORTED | flags::SHORT_FRAME,
        };
        let info = FrameInfo::from_end(&end, 2);
        assert!(info.aborted && info.short_frame && !info.overflow);
        let v = serde_json::to_value(info).unwrap();
        assert_eq!(v["aborted"], true);
        assert_eq!(v["status"], 0x12);
    }
}
