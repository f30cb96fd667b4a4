//! A V4L2 camera source (cargo feature `v4l2`): GREY, or YUYV converted to luma (the Y
//! bytes), memory-mapped streaming through the `v4l` crate. The capture runs on its own
//! thread and hands frames on through a queue of two: a slow pipeline loses the oldest
//! frames there, as a live camera must. Each frame carries the driver's buffer timestamp
//! when it is on `CLOCK_MONOTONIC` (vivid's and UVC's are), else the time it was dequeued.

use v4l::buffer::{Flags, Type};
use v4l::io::mmap::Stream;
use v4l::io::traits::CaptureStream;
use v4l::timestamp::Timestamp;
use v4l::video::Capture as _;
use v4l::{Device, FourCC};

use crate::capture::Capture;
use crate::frame::{Frame, FrameError};
use crate::scheduler::FrameInput;
use crate::source::{yuyv_to_luma, Source, SourceError, SourceFrame};

pub mod dmabuf;

/// Opens `/dev/videoN` (or `N`), in GREY if the camera offers it, else YUYV; a `:GREY`
/// or `:YUYV` suffix (`/dev/video0:YUYV`) asks for that format only. An `@BUFFER` suffix
/// (`/dev/video0:GREY@harrier-capture`) captures straight into that u-dma-buf buffer
/// ([`dmabuf`]): GREY only, and no copy of a frame on the host.
pub fn open(dev: &str) -> Result<Source, SourceError> {
    let (dev, buffer) = match dev.rsplit_once('@') {
        Some((d, b)) => (d, Some(b)),
        None => (dev, None),
    };
    let (dev, only) = match dev.rsplit_once(':') {
        Some((d, "GREY")) => (d, Some(FourCC::new(b"GREY"))),
        Some((d, "YUYV")) => (d, Some(FourCC::new(b"YUYV"))),
        _ => (dev, None),
    };
    let path = if dev.chars().all(|c| c.is_ascii_digit()) {
        format!("/dev/video{dev}")
    } else {
        dev.to_string()
    };
    let io = |source: std::io::Error| SourceError::Io {
        path: path.clone(),
        source,
    };
    let device = Device::with_path(&path).map_err(io)?;
    let mut fmt = device.format().map_err(io)?;
    let grey = FourCC::new(b"GREY");
    let yuyv = FourCC::new(b"YUYV");
    fmt.fourcc = only.unwrap_or(grey);
    // Zero asks the driver for its own row length: the one G_FMT gave is the previous
    // format's (YUYV's 2 bytes a pixel), which a driver may keep as padding.
    fmt.stride = 0;
    fmt.size = 0;
    let mut fmt = device.set_format(&fmt).map_err(io)?;
    if fmt.fourcc != grey && only.is_none() {
        fmt.fourcc = yuyv;
        fmt.stride = 0;
        fmt.size = 0;
        fmt = device.set_format(&fmt).map_err(io)?;
    }
    if fmt.fourcc != grey && fmt.fourcc != yuyv || only.is_some_and(|f| f != fmt.fourcc) {
        return Err(SourceError::Spec {
            spec: format!("v4l2:{dev}"),
            reason: format!(
                "the camera offers {} ({} needed)",
                fmt.fourcc,
                only.map_or("GREY or YUYV".into(), |f| f.to_string())
            ),
        });
    }
    if let Some(buffer) = buffer {
        if fmt.fourcc != grey {
            return Err(SourceError::Spec {
                spec: format!("v4l2:{dev}@{buffer}"),
                reason: format!(
                    "a capture buffer takes GREY frames, and the camera gives {} (YUYV is \
                     converted to luma on the host, so its frames are copied: drop @{buffer})",
                    fmt.fourcc
                ),
            });
        }
        return dmabuf::open(device, &path, fmt, buffer);
    }
    let (w, h, stride, is_grey) = (
        fmt.width,
        fmt.height,
        fmt.stride as usize,
        fmt.fourcc == grey,
    );
    let (tx, rx) = std::sync::mpsc::sync_channel::<Result<SourceFrame, FrameError>>(2);
    let name = path.clone();
    std::thread::Builder::new()
        .name("harrier-v4l2".into())
        .spawn(move || {
            let mut stream = match Stream::with_buffers(&device, Type::VideoCapture, 4) {
                Ok(s) => s,
                Err(source) => {
                    let _ = tx.send(Err(FrameError::Io { path: name, source }));
                    return;
                }
            };
            let mut index = 0u64;
            loop {
                let (buf, meta) = match stream.next() {
                    Ok(x) => x,
                    Err(source) => {
                        let _ = tx.send(Err(FrameError::Io { path: name, source }));
                        return;
                    }
                };
                let bpp = if is_grey { 1 } else { 2 };
                let row = w as usize * bpp;
                let stride = stride.max(row);
                let mut luma = Vec::with_capacity((w * h) as usize);
                for y in 0..h as usize {
                    let Some(line) = buf.get(y * stride..y * stride + row) else {
                        break;
                    };
                    if is_grey {
                        luma.extend_from_slice(line);
                    } else {
                        luma.extend(yuyv_to_luma(line));
                    }
                }
                let capture = camera_time(meta.flags, meta.timestamp);
                let item = Frame::new(w, h, luma).map(|f| SourceFrame {
                    source: format!("{name}#{index}"),
                    input: FrameInput::Ready(f),
                    capture,
                });
                index += 1;
                match tx.try_send(item) {
                    Ok(()) | Err(std::sync::mpsc::TrySendError::Full(_)) => {}
                    Err(std::sync::mpsc::TrySendError::Disconnected(_)) => return,
                }
            }
        })
        .map_err(io)?;
    Ok(Source {
        description: format!(
            "V4L2 camera {path} ({w}x{h} {})",
            if is_grey { "GREY" } else { "YUYV" }
        ),
        len: None,
        frames: Box::new(rx.into_iter()),
        notes: Vec::new(),
    })
}

// time_t is i32 on armv7 and i64 on x86_64: the conversion is needed on one of them.
#[allow(clippy::useless_conversion)]
fn camera_time(flags: Flags, t: Timestamp) -> Capture {
    Capture::of_v4l2_buffer(flags.bits(), i64::from(t.sec), i64::from(t.usec))
}
