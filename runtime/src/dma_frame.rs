//! Frames that live in DMA memory: a camera captured them straight into a u-dma-buf (a
//! board's `harrier-capture`, V4L2 USERPTR), and the fpga backend's MM2S reads them there,
//! with no copy on the host. A backend that reads pixels on the CPU (sim, cpu) gets a copy
//! ([`DmaFrame::to_frame`]); so does a frame the service keeps for pixel patches.
//!
//! A [`DmaFrame`] holds its slot of the capture buffer until it is dropped, and then hands
//! the slot back to the camera (the V4L2 buffer is queued again), so a slow pipeline holds
//! the camera's buffers, never more memory.
//!
//! ```
//! use std::sync::Arc;
//! use harrier_driver::{DeviceModel, DmaBuffer, Manifest, Platform};
//! use harrier_runtime::dma_frame::{CaptureBuffer, DmaFrame};
//! let model = DeviceModel::new(&Manifest::model(1));
//! model.add_buffer("harrier-capture", 1 << 16).unwrap();
//! let buf = DmaBuffer::new(model.open_buffer("harrier-capture").unwrap());
//! let capture = Arc::new(CaptureBuffer::new(buf));
//! model.device_write("harrier-capture", 0, &[7u8; 64 * 48]).unwrap(); // the camera's DMA
//! let frame = DmaFrame::new(capture, 0, 64, 48, None).unwrap();
//! assert_eq!(frame.to_frame().unwrap().pixels, vec![7u8; 64 * 48]);
//! ```

use std::fmt;
use std::sync::{Arc, Mutex};

use harrier_driver::{DmaBuffer, DriverError, LentRange};

use crate::frame::{Frame, FrameError};

/// A capture buffer: the u-dma-buf a camera writes frames into, shared by the frames that
/// live in it (each locks it only to lend, reclaim or copy its own slot).
pub struct CaptureBuffer {
    buf: Mutex<DmaBuffer>,
    name: String,
}

impl CaptureBuffer {
    /// Wraps an opened buffer.
    pub fn new(buf: DmaBuffer) -> Self {
        CaptureBuffer {
            name: buf.name().to_string(),
            buf: Mutex::new(buf),
        }
    }

    /// The buffer's name (u-dma-buf `device-name`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Runs `f` on the buffer.
    pub fn with<R>(&self, f: impl FnOnce(&mut DmaBuffer) -> R) -> R {
        let mut b = self.buf.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut b)
    }
}

impl fmt::Debug for CaptureBuffer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("CaptureBuffer")
            .field("name", &self.name)
            .finish()
    }
}

/// What gives a frame's slot back to the camera when the frame is dropped.
pub type Release = Box<dyn FnOnce() + Send>;

/// One 8-bit grayscale frame in a capture buffer: `width * height` bytes, row-major, at
/// `offset`.
pub struct DmaFrame {
    width: u32,
    height: u32,
    offset: usize,
    buffer: Arc<CaptureBuffer>,
    release: Option<Release>,
}

impl DmaFrame {
    /// The frame at `offset` of `buffer`, checked against the pipeline's size limits and
    /// the buffer's size; `release` runs when it is dropped, or at once if the frame is
    /// refused (so a refused frame's slot still goes back to the camera).
    pub fn new(
        buffer: Arc<CaptureBuffer>,
        offset: usize,
        width: u32,
        height: u32,
        release: Option<Release>,
    ) -> Result<Self, FrameError> {
        let len = width as usize * height as usize;
        let size = buffer.with(|b| b.size());
        let checked = Frame {
            width,
            height,
            pixels: Vec::new(),
        }
        .check_size()
        .and_then(|()| match offset.checked_add(len) {
            Some(end) if end <= size => Ok(()),
            _ => Err(FrameError::Length {
                width,
                height,
                expected: len,
                got: size.saturating_sub(offset),
            }),
        });
        if let Err(e) = checked {
            if let Some(r) = release {
                r();
            }
            return Err(e);
        }
        Ok(DmaFrame {
            width,
            height,
            offset,
            buffer,
            release,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Bytes: `width * height`.
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Never: a legal frame has pixels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Where it is in its buffer.
    pub fn offset(&self) -> usize {
        self.offset
    }

    /// Its buffer.
    pub fn buffer(&self) -> &Arc<CaptureBuffer> {
        &self.buffer
    }

    /// A copy of the pixels in host memory, for a backend that reads them on the CPU.
    pub fn to_frame(&self) -> Result<Frame, FrameError> {
        let mut px = vec![0u8; self.len()];
        self.buffer
            .with(|b| b.read_written(self.offset, &mut px))
            .map_err(|e| FrameError::Io {
                path: self.buffer.name.clone(),
                source: std::io::Error::other(e.to_string()),
            })?;
        Frame::new(self.width, self.height, px)
    }

    /// Lends the frame for a DMA to read ([`DmaBuffer::lend_written`]: cleaned whole, as
    /// a CPU-side capture may hold it dirty). Give it back with [`DmaFrame::reclaim`] once
    /// the transfer is over.
    pub fn lend(&self) -> Result<LentRange, DriverError> {
        self.buffer
            .with(|b| b.lend_written(self.offset, self.len()))
    }

    /// Takes a range [`DmaFrame::lend`] made back.
    pub fn reclaim(&self, lent: LentRange) -> Result<(), DriverError> {
        self.buffer.with(|b| b.reclaim_range(lent, 0))
    }
}

impl Drop for DmaFrame {
    fn drop(&mut self) {
        if let Some(r) = self.release.take() {
            r();
        }
    }
}

impl fmt::Debug for DmaFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DmaFrame")
            .field("buffer", &self.buffer.name)
            .field("offset", &self.offset)
            .field("width", &self.width)
            .field("height", &self.height)
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use harrier_driver::{DeviceModel, Manifest, Platform};
    use std::sync::atomic::{AtomicUsize, Ordering};

    fn capture(size: usize) -> Arc<CaptureBuffer> {
        let model = DeviceModel::new(&Manifest::model(1));
        model.add_buffer("harrier-capture", size).unwrap();
        let buf = DmaBuffer::new(model.open_buffer("harrier-capture").unwrap());
        Arc::new(CaptureBuffer::new(buf))
    }

    #[test]
    fn a_refused_frame_gives_its_slot_back_at_once_and_a_kept_one_when_dropped() {
        let cap = capture(64 * 48);
        let released = Arc::new(AtomicUsize::new(0));
        let release = || {
            let r = released.clone();
            Some(Box::new(move || {
                r.fetch_add(1, Ordering::SeqCst);
            }) as Release)
        };
        // Too small a frame, and one past the buffer's end.
        assert!(DmaFrame::new(cap.clone(), 0, 8, 8, release()).is_err());
        assert!(DmaFrame::new(cap.clone(), 16, 64, 48, release()).is_err());
        assert_eq!(released.load(Ordering::SeqCst), 2);
        let f = DmaFrame::new(cap, 0, 64, 48, release()).unwrap();
        assert_eq!(released.load(Ordering::SeqCst), 2);
        drop(f);
        assert_eq!(released.load(Ordering::SeqCst), 3);
    }
}
