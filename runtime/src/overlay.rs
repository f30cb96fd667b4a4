//! Draws corners on a frame, for a person to judge.

use std::path::Path;

use image::{ImageFormat, Rgb, RgbImage};

use crate::detection::Detection;
use crate::frame::Frame;

/// The frame in gray with a red ring (radius 4 px) and a yellow centre dot per corner.
pub fn render(frame: &Frame, det: &Detection) -> RgbImage {
    let mut img = RgbImage::from_fn(frame.width, frame.height, |x, y| {
        let v = frame.pixels[(y * frame.width + x) as usize];
        Rgb([v, v, v])
    });
    let mut put = |x: i64, y: i64, c: Rgb<u8>| {
        if (0..frame.width as i64).contains(&x) && (0..frame.height as i64).contains(&y) {
            img.put_pixel(x as u32, y as u32, c);
        }
    };
    for c in &det.corners {
        let (cx, cy) = (c.x.round() as i64, c.y.round() as i64);
        for dy in -5i64..=5 {
            for dx in -5i64..=5 {
                let d2 = dx * dx + dy * dy;
                if (13..=25).contains(&d2) {
                    put(cx + dx, cy + dy, Rgb([255, 32, 32]));
                }
            }
        }
        put(cx, cy, Rgb([255, 255, 0]));
    }
    img
}

/// The image format an overlay file's extension names: PNG or JPEG, else an error (so that
/// `x.jpg` never holds a PNG).
pub fn format_for(path: &Path) -> Result<ImageFormat, UnknownFormat> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => Ok(ImageFormat::Png),
        Some("jpg" | "jpeg") => Ok(ImageFormat::Jpeg),
        _ => Err(UnknownFormat(path.to_path_buf())),
    }
}

/// An overlay file name that names neither PNG nor JPEG.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("cannot write overlay {}: expected a .png, .jpg or .jpeg name", .0.display())]
pub struct UnknownFormat(pub std::path::PathBuf);
