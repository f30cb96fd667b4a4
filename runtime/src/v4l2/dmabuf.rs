//! V4L2 capture straight into a u-dma-buf buffer (`V4L2_MEMORY_DMABUF`): each slot of the
//! capture buffer (`harrier-capture` on a board, from the boot overlay) is exported as a
//! dma-buf (u-dma-buf's `U_DMA_BUF_IOCTL_EXPORT`) and queued to the camera, whose driver
//! writes the frame into it; the frame goes on as a [`DmaFrame`] that the fpga backend's
//! MM2S reads where it is, and no byte of it is copied on the host. The slot is queued to
//! the camera again when the pipeline drops the frame, so a slow pipeline holds the
//! camera's slots (the camera then drops frames, as a live camera must), never more memory.
//!
//! Why DMABUF and not USERPTR: videobuf2 pins user pages with `FOLL_LONGTERM`, which
//! refuses pages of a CMA area, and Linux 6.1's `__gup_longterm_locked` retries for ever
//! when it cannot migrate them (a u-dma-buf's pages are not on the LRU): a USERPTR QBUF
//! into the boot overlay's CMA pool hangs in the kernel (seen in the QEMU guest). A camera
//! driver that fills frames with the CPU (vivid, uvcvideo: videobuf2-vmalloc) maps an
//! imported dma-buf with `dma_buf_vmap`, which u-dma-buf 5.5.0 lacks: the vendored module
//! adds it (bitstreams/linux/SOURCES.md); a DMA camera maps it for its device instead.
//!
//! This module is the camera's lowest layer: its V4L2 ioctls are here, each `unsafe`
//! block with its reasoning.

use std::mem;
use std::os::fd::{AsRawFd, OwnedFd};
use std::os::raw::c_void;
use std::sync::Arc;
use std::time::{Duration, Instant};

use harrier_driver::os::udmabuf::PAGE;
use harrier_driver::os::LinuxPlatform;
use harrier_driver::{DmaBuffer, Platform};
use v4l::buffer::{Flags, Type};
use v4l::format::Format;
use v4l::memory::Memory;
use v4l::v4l2::vidioc;
use v4l::v4l_sys::{v4l2_buffer, v4l2_buffer__bindgen_ty_1, v4l2_requestbuffers};
use v4l::Device;

use crate::dma_frame::{CaptureBuffer, DmaFrame};
use crate::frame::FrameError;
use crate::scheduler::FrameInput;
use crate::source::{Source, SourceError, SourceFrame};

/// The most slots a capture buffer is cut into (V4L2 buffers queued to the camera).
pub const MAX_SLOTS: usize = 8;
/// The fewest: one the camera fills while the pipeline holds another.
pub const MIN_SLOTS: usize = 2;
/// How long the capture thread waits for a frame before it looks for returned slots.
const POLL_MS: i32 = 200;
/// A camera that gives no usable frame for this long, with slots queued, is an error.
const STALL: Duration = Duration::from_secs(5);

/// The capture buffer's slots for frames of `image_bytes`: their stride (whole pages, as
/// u-dma-buf exports them) and count, or why the buffer cannot hold [`MIN_SLOTS`].
pub fn slots(buffer_bytes: usize, image_bytes: usize) -> Result<(usize, usize), String> {
    let stride = image_bytes.div_ceil(PAGE).max(1) * PAGE;
    let n = (buffer_bytes / stride).min(MAX_SLOTS);
    if n < MIN_SLOTS {
        return Err(format!(
            "{buffer_bytes} bytes hold {n} frames of {image_bytes} bytes ({stride} a slot); \
             {MIN_SLOTS} are needed"
        ));
    }
    Ok((stride, n))
}

/// Starts capture from `device` (already set to GREY, `fmt`) into the u-dma-buf `buffer`.
pub fn open(device: Device, path: &str, fmt: Format, buffer: &str) -> Result<Source, SourceError> {
    let spec = format!("v4l2:{path}@{buffer}");
    let refuse = |reason: String| SourceError::Spec {
        spec: spec.clone(),
        reason,
    };
    let (w, h) = (fmt.width, fmt.height);
    let frame_bytes = w as usize * h as usize;
    let legal = harrier_sim::spec::MIN_SIDE..=harrier_sim::spec::MAX_SIDE;
    if !legal.contains(&w) || !legal.contains(&h) {
        return Err(refuse(format!(
            "the camera gives {w}x{h}; the pipeline takes {0}x{0} up to {1}x{1}",
            legal.start(),
            legal.end()
        )));
    }
    if fmt.stride as usize != w as usize {
        return Err(refuse(format!(
            "the camera pads each {w}-pixel row to {} bytes; the core reads rows back to back",
            fmt.stride
        )));
    }
    let mem = LinuxPlatform::default()
        .open_buffer(buffer)
        .map_err(|e| refuse(e.to_string()))?;
    let capture = Arc::new(CaptureBuffer::new(DmaBuffer::new(mem)));
    let image = (fmt.size as usize).max(frame_bytes);
    let (stride, n) = slots(capture.with(|b| b.size()), image).map_err(refuse)?;
    let fd = device.handle().fd();
    let n = request_buffers(fd, n as u32).map_err(|e| {
        refuse(format!(
            "the camera takes no DMABUF buffers (VIDIOC_REQBUFS: {e}); drop @{buffer}"
        ))
    })? as usize;
    if n < MIN_SLOTS {
        return Err(refuse(format!("the camera gave {n} DMABUF buffers")));
    }
    // Each slot as its own dma-buf, queued to the camera.
    let slots: Vec<OwnedFd> = (0..n)
        .map(|i| capture.with(|b| b.export_dmabuf(i * stride, stride)))
        .collect::<Result<_, _>>()
        .map_err(|e| {
            refuse(format!(
                "cannot export it as dma-bufs (u-dma-buf 4.5+, its export ioctl): {e}"
            ))
        })?;
    for (i, slot) in slots.iter().enumerate() {
        queue(fd, i as u32, slot, stride).map_err(|e| {
            let hint = if e.raw_os_error() == Some(nix::libc::EFAULT) {
                " (a camera that fills frames with the CPU maps the dma-buf: u-dma-buf \
                 needs the vmap that bitstreams/linux/modules/u-dma-buf adds)"
            } else {
                ""
            };
            refuse(format!("VIDIOC_QBUF: {e}{hint}"))
        })?;
    }
    stream(fd, true).map_err(|source| SourceError::Io {
        path: path.to_string(),
        source,
    })?;
    let (tx, rx) = std::sync::mpsc::sync_channel::<Result<SourceFrame, FrameError>>(2);
    let name = path.to_string();
    let capture_thread = move || {
        let fail = |source| {
            Err(FrameError::Io {
                path: name.clone(),
                source,
            })
        };
        let (back_tx, back_rx) = crossbeam_channel::unbounded::<u32>();
        let (mut queued, mut index, mut last_frame) = (n, 0u64, Instant::now());
        'capture: loop {
            // Slots the pipeline is done with go back to the camera; with none queued,
            // wait for one (every frame held is dropped in the end).
            let mut back: Vec<u32> = Vec::new();
            if queued == 0 {
                back.extend(back_rx.recv().ok());
                // The camera had nothing to fill while the pipeline held every slot.
                last_frame = Instant::now();
            }
            back.extend(back_rx.try_iter());
            for i in back {
                if let Err(e) = queue(fd, i, &slots[i as usize], stride) {
                    let _ = tx.send(fail(e));
                    break 'capture;
                }
                queued += 1;
            }
            if last_frame.elapsed() > STALL {
                let _ = tx.send(fail(std::io::Error::new(
                    std::io::ErrorKind::TimedOut,
                    format!(
                        "no usable frame in {} s with {queued} of {n} buffers queued",
                        STALL.as_secs()
                    ),
                )));
                break;
            }
            match device.handle().poll(nix::libc::POLLIN, POLL_MS) {
                Ok(0) => continue,
                Ok(_) => {}
                Err(e) => {
                    let _ = tx.send(fail(e));
                    break;
                }
            }
            let buf = match dequeue(fd) {
                Ok(b) => b,
                Err(e) => {
                    let _ = tx.send(fail(e));
                    break;
                }
            };
            queued -= 1;
            let i = buf.index;
            let corrupt = buf.flags & Flags::ERROR.bits() != 0;
            if corrupt || (buf.bytesused as usize) < frame_bytes || i as usize >= n {
                log::warn!(
                    "{name}: buffer {i} came back with {} bytes{}: dropped",
                    buf.bytesused,
                    if corrupt { ", flagged corrupt" } else { "" }
                );
                if (i as usize) < n {
                    let _ = back_tx.send(i);
                }
                continue;
            }
            last_frame = Instant::now();
            let capture_time = super::camera_time(
                Flags::from(buf.flags),
                v4l::timestamp::Timestamp::from(buf.timestamp),
            );
            let back = back_tx.clone();
            let release = Box::new(move || {
                let _ = back.send(i);
            });
            let item = DmaFrame::new(capture.clone(), i as usize * stride, w, h, Some(release))
                .map(|f| SourceFrame {
                    source: format!("{name}#{index}"),
                    input: FrameInput::Captured(f),
                    capture: capture_time,
                });
            index += 1;
            match tx.try_send(item) {
                // Full: the pipeline is behind; the frame is dropped and its slot goes back
                // to the camera.
                Ok(()) | Err(std::sync::mpsc::TrySendError::Full(_)) => {}
                Err(std::sync::mpsc::TrySendError::Disconnected(_)) => break,
            }
        }
        let _ = stream(fd, false);
        // The device lets go of the dma-bufs when it is closed; the slots' files after it.
        drop(device);
        drop(slots);
    };
    std::thread::Builder::new()
        .name("harrier-v4l2-dma".into())
        .spawn(capture_thread)
        .map_err(|source| SourceError::Io {
            path: path.to_string(),
            source,
        })?;
    let description = format!(
        "V4L2 camera {path} ({w}x{h} GREY) captured into {buffer} ({n} slots of {stride} \
         bytes, DMABUF, no copy)"
    );
    Ok(Source {
        notes: vec![description.clone()],
        description,
        len: None,
        frames: Box::new(rx.into_iter()),
    })
}

fn zeroed_buffer() -> v4l2_buffer {
    // SAFETY: v4l2_buffer is a C struct of integers and a union of integers and a pointer;
    // all zeros is a valid value of each (the pointer null), as the V4L2 API expects of
    // the fields an ioctl does not use.
    let mut b: v4l2_buffer = unsafe { mem::zeroed() };
    b.type_ = Type::VideoCapture as u32;
    b.memory = Memory::DmaBuf as u32;
    b
}

fn request_buffers(fd: i32, count: u32) -> std::io::Result<u32> {
    // SAFETY: as in `zeroed_buffer`: a C struct of integers.
    let mut req: v4l2_requestbuffers = unsafe { mem::zeroed() };
    req.count = count;
    req.type_ = Type::VideoCapture as u32;
    req.memory = Memory::DmaBuf as u32;
    // SAFETY: `fd` is the open device's descriptor and `req` a live v4l2_requestbuffers
    // that VIDIOC_REQBUFS reads and writes, nothing beyond it.
    unsafe {
        v4l::v4l2::ioctl(
            fd,
            vidioc::VIDIOC_REQBUFS,
            &mut req as *mut _ as *mut c_void,
        )?
    };
    Ok(req.count)
}

/// Queues slot `index` (its dma-buf, `len` bytes) to the camera: from now until it is
/// dequeued, the camera's driver may write into it.
fn queue(fd: i32, index: u32, slot: &OwnedFd, len: usize) -> std::io::Result<()> {
    let mut b = zeroed_buffer();
    b.index = index;
    b.m = v4l2_buffer__bindgen_ty_1 {
        fd: slot.as_raw_fd(),
    };
    b.length = len as u32;
    // SAFETY: `b` is a live v4l2_buffer that VIDIOC_QBUF reads and writes, nothing beyond
    // it. It names the slot by a dma-buf file, not by an address: the kernel reaches the
    // memory through the exporter (u-dma-buf), whose buffer stays allocated while a file
    // or an attachment holds it. No Rust reference into a queued slot exists: the CPU
    // reads a slot only through the DmaFrame made when it was dequeued (a copy, through
    // the driver's mapping), and a slot is queued again only once that frame is dropped.
    unsafe { v4l::v4l2::ioctl(fd, vidioc::VIDIOC_QBUF, &mut b as *mut _ as *mut c_void) }
}

fn dequeue(fd: i32) -> std::io::Result<v4l2_buffer> {
    let mut b = zeroed_buffer();
    // SAFETY: `b` is a live v4l2_buffer that VIDIOC_DQBUF fills in; it writes no memory
    // beyond it.
    unsafe { v4l::v4l2::ioctl(fd, vidioc::VIDIOC_DQBUF, &mut b as *mut _ as *mut c_void)? };
    Ok(b)
}

fn stream(fd: i32, on: bool) -> std::io::Result<()> {
    let mut t = Type::VideoCapture as u32;
    let req = if on {
        vidioc::VIDIOC_STREAMON
    } else {
        vidioc::VIDIOC_STREAMOFF
    };
    // SAFETY: `t` is a live u32 (the buffer type) that the ioctl only reads.
    unsafe { v4l::v4l2::ioctl(fd, req, &mut t as *mut _ as *mut c_void) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_are_whole_pages_and_bounded() {
        // A 1241x376 KITTI frame in the boot overlay's 4 MiB: 8 slots of 114 pages.
        assert_eq!(slots(4 << 20, 1241 * 376), Ok((466_944, 8)));
        assert_eq!(slots(1 << 20, 640 * 480), Ok((307_200, 3)));
        assert!(slots(600_000, 640 * 480)
            .unwrap_err()
            .contains("2 are needed"));
        assert_eq!(slots(64 << 20, 64 * 48).unwrap().1, MAX_SLOTS);
    }
}
