//! Frames as the pipeline takes them: 8-bit luma, row-major, with their size.

use std::path::Path;

use harrier_sim::spec;

/// One 8-bit grayscale frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` luma bytes, row-major.
    pub pixels: Vec<u8>,
}

/// Why a frame cannot be had or used.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The file could not be read.
    #[error("cannot read {path}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not an image this build decodes (PNG, JPEG, PGM/PPM).
    #[error("{path} is not a readable image: {reason}")]
    Decode {
        /// The file.
        path: String,
        /// What the decoder said.
        reason: String,
    },
    /// The frame size is outside what the pipeline takes.
    #[error("frame is {width}x{height}; the pipeline takes {min}x{min} up to {max}x{max}")]
    Size {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Smallest side.
        min: u32,
        /// Largest side.
        max: u32,
    },
    /// Not a regular file (a device, a FIFO, a folder).
    #[error("{path} is not a regular file")]
    NotAFile {
        /// The path.
        path: String,
    },
    /// Larger than any image of a legal frame size can be.
    #[error("{path} is larger than {max} bytes, more than any image the pipeline takes")]
    TooLarge {
        /// The file.
        path: String,
        /// The limit.
        max: u64,
    },
    /// The pixel buffer does not match the size.
    #[error("{got} bytes for a {width}x{height} frame (expected {expected})")]
    Length {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Expected byte count.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
}

impl Frame {
    /// A frame from raw luma bytes, checked against the pipeline's size limits.
    pub fn new(width: u32, height: u32, pixels: Vec<u8>) -> Result<Self, FrameError> {
        let expected = width as usize * height as usize;
        if pixels.len() != expected {
            return Err(FrameError::Length {
                width,
                height,
                expected,
                got: pixels.len(),
            });
        }
        let f = Frame {
            width,
            height,
            pixels,
        };
        f.check_size()?;
        Ok(f)
    }

    /// Checks the size against the spec's limits.
    pub fn check_size(&self) -> Result<(), FrameError> {
        let legal = spec::MIN_SIDE..=spec::MAX_SIDE;
        if legal.contains(&self.width) && legal.contains(&self.height) {
            Ok(())
        } else {
            Err(FrameError::Size {
                width: self.width,
                height: self.height,
                min: spec::MIN_SIDE,
                max: spec::MAX_SIDE,
            })
        }
    }

    /// Reads a PNG, JPEG or PGM/PPM file; colour is converted to luma as OpenCV's
    /// `cvtColor(COLOR_BGR2GRAY)` does ([`luma_bt601`]), so that a photo gives the corners
    /// that OpenCV's grey of it gives.
    /// Bounded: at most [`MAX_IMAGE_FILE`] bytes are read, and the size in the header is
    /// checked before anything is decoded.
    pub fn load(path: &Path) -> Result<Self, FrameError> {
        use std::io::Read;
        let name = path.display().to_string();
        let io = |source| FrameError::Io {
            path: name.clone(),
            source,
        };
        let f = std::fs::File::open(path).map_err(io)?;
        if !f.metadata().map_err(io)?.is_file() {
            return Err(FrameError::NotAFile { path: name });
        }
        let mut bytes = Vec::new();
        f.take(MAX_IMAGE_FILE + 1)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        if bytes.len() as u64 > MAX_IMAGE_FILE {
            return Err(FrameError::TooLarge {
                path: name,
                max: MAX_IMAGE_FILE,
            });
        }
        let decode_err = |e: image::ImageError| FrameError::Decode {
            path: name.clone(),
            reason: e.to_string(),
        };
        let reader = || {
            image::ImageReader::new(std::io::Cursor::new(&bytes[..]))
                .with_guessed_format()
                .map_err(io)
        };
        let (width, height) = reader()?.into_dimensions().map_err(decode_err)?;
        Frame {
            width,
            height,
            pixels: Vec::new(),
        }
        .check_size()?;
        let mut limits = image::Limits::default();
        limits.max_image_width = Some(spec::MAX_SIDE);
        limits.max_image_height = Some(spec::MAX_SIDE);
        limits.max_alloc = Some(MAX_DECODE_ALLOC);
        let mut r = reader()?;
        r.limits(limits);
        let img = r.decode().map_err(decode_err)?;
        let (width, height) = (img.width(), img.height());
        let pixels = if img.color().has_color() {
            // Alpha is dropped, as OpenCV's imread does by default.
            img.to_rgb8()
                .pixels()
                .map(|p| luma_bt601(p.0[0], p.0[1], p.0[2]))
                .collect()
        } else {
            img.to_luma8().into_raw()
        };
        Frame::new(width, height, pixels)
    }
}

/// BT.601 luma in OpenCV's fixed point (`RGB2Gray<uchar>`: 15 fractional bits,
/// 0.299 R + 0.587 G + 0.114 B as 9798, 19235 and 3735, rounded half up; checked against
/// cv2 on random colours and on photos). The `image` crate's `to_luma8` uses Rec. 709
/// weights instead.
pub fn luma_bt601(r: u8, g: u8, b: u8) -> u8 {
    const SHIFT: u32 = 15;
    let y = 9798 * r as u32 + 19235 * g as u32 + 3735 * b as u32 + (1 << (SHIFT - 1));
    (y >> SHIFT) as u8
}

/// The largest image file read (a 2048x2048 16-bit RGB PNG stored uncompressed is ~25 MB).
pub const MAX_IMAGE_FILE: u64 = 64 << 20;
/// The most the image decoder may allocate for one frame.
const MAX_DECODE_ALLOC: u64 = 128 << 20;
