//! Frame sources: image files, folders (the KITTI `image_0/000000.png` layout) and globs,
//! raw 8-bit video from a file or stdin, synthetic patterns, and (cargo feature `v4l2`)
//! a V4L2 camera.
//!
//! A source is named by one string, as on the command line:
//!
//! | spec | frames |
//! |---|---|
//! | `photo.png` | one image |
//! | `seq/` | the images in the folder in name order; `seq/image_0/` if it has one (KITTI) |
//! | `'seq/*.png'` | the matches of a glob, in name order |
//! | `video.raw` with `raw = WxH` | raw 8-bit frames of W·H bytes, back to back |
//! | `-` with `raw = WxH` | the same from stdin |
//! | `synthetic:squares:640x480:100` | a generated pattern (`squares`, `checker`, `noise`), 100 frames (0: endless) |
//! | `v4l2:/dev/video0` | a camera (feature `v4l2`): GREY, else YUYV (`:GREY`, `:YUYV` ask for one) |
//! | `v4l2:/dev/video0:GREY@harrier-capture` | a camera capturing straight into that u-dma-buf (`v4l2::dmabuf`, DMABUF): frames in DMA memory ([`crate::dma_frame`]), no copy |
//!
//! Each frame carries a capture time on a named clock ([`crate::capture`]): a camera's
//! buffer timestamp (`monotonic`); a folder's `times.txt`, in it or, for KITTI's
//! `image_0/`, beside it (`sequence`); an image file's modification time (`file`); the
//! time a raw frame was read (`realtime`); none for a synthetic pattern, which nothing
//! captured (so that a run of one is the same every time).
//!
//! ```
//! use harrier_runtime::source;
//! let src = source::open("synthetic:squares:64x48:3", None).unwrap();
//! assert_eq!(src.len, Some(3));
//! let frames: Vec<_> = src.frames.map(|f| f.unwrap()).collect();
//! assert_eq!(frames.len(), 3);
//! ```

use std::io::Read;
use std::path::{Path, PathBuf};

use crate::capture::{self, Capture};
use crate::frame::{Frame, FrameError};
use crate::scheduler::FrameInput;

/// One frame from a source.
#[derive(Debug)]
pub struct SourceFrame {
    /// Its name: the file path, or `NAME#index`.
    pub source: String,
    /// The pixels, or the file to decode.
    pub input: FrameInput,
    /// When it was captured, and on which clock.
    pub capture: Capture,
}

/// The frames of a source, in order.
pub type Frames = Box<dyn Iterator<Item = Result<SourceFrame, FrameError>> + Send>;

/// An opened source.
pub struct Source {
    /// What it is, for people.
    pub description: String,
    /// How many frames, if known.
    pub len: Option<usize>,
    /// The frames.
    pub frames: Frames,
    /// What was left out and why (dangling symlinks in a folder, say), for the summary.
    pub notes: Vec<String>,
}

impl std::fmt::Debug for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Source")
            .field("description", &self.description)
            .field("len", &self.len)
            .field("notes", &self.notes)
            .finish()
    }
}

/// Why a source cannot be opened.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// Nothing there.
    #[error("{0}: no such file or folder")]
    NotFound(String),
    /// A folder or glob with no images.
    #[error("{0}: no images (png, jpg, jpeg, pgm, ppm, pnm) found")]
    Empty(String),
    /// A malformed spec.
    #[error("{spec}: {reason}")]
    Spec {
        /// The spec.
        spec: String,
        /// What is wrong.
        reason: String,
    },
    /// A folder's `times.txt` does not fit its images.
    #[error(transparent)]
    Times(#[from] capture::TimesError),
    /// An I/O error.
    #[error("cannot open {path}")]
    Io {
        /// The path.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
}

/// Parses `WxH`.
pub fn parse_size(s: &str) -> Option<(u32, u32)> {
    let (w, h) = s.split_once(['x', 'X'])?;
    Some((w.trim().parse().ok()?, h.trim().parse().ok()?))
}

fn is_image(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .map(|e| {
            matches!(
                e.to_ascii_lowercase().as_str(),
                "png" | "jpg" | "jpeg" | "pgm" | "ppm" | "pnm"
            )
        })
        .unwrap_or(false)
}

/// Opens a source by its spec. `raw` is the frame size of a raw 8-bit video.
pub fn open(spec: &str, raw: Option<(u32, u32)>) -> Result<Source, SourceError> {
    if let Some(rest) = spec.strip_prefix("synthetic:") {
        return synthetic(spec, rest);
    }
    if let Some(dev) = spec.strip_prefix("v4l2:") {
        return v4l2(dev);
    }
    if let Some((w, h)) = raw {
        check_raw_size(spec, w, h)?;
        if spec == "-" {
            return Ok(raw_reader(
                "stdin".into(),
                Box::new(std::io::BufReader::with_capacity(1 << 20, std::io::stdin())),
                w,
                h,
            ));
        }
        let f = std::fs::File::open(spec).map_err(|source| SourceError::Io {
            path: spec.into(),
            source,
        })?;
        let len = f
            .metadata()
            .ok()
            .map(|m| (m.len() / (w as u64 * h as u64)) as usize);
        let mut s = raw_reader(
            spec.into(),
            Box::new(std::io::BufReader::with_capacity(1 << 20, f)),
            w,
            h,
        );
        s.len = len;
        return Ok(s);
    }
    let path = Path::new(spec);
    if spec.contains(['*', '?', '[']) && !path.exists() {
        let mut files: Vec<PathBuf> = glob::glob(spec)
            .map_err(|e| SourceError::Spec {
                spec: spec.into(),
                reason: e.to_string(),
            })?
            .filter_map(Result::ok)
            .filter(|p| p.is_file() && is_image(p))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(SourceError::Empty(spec.into()));
        }
        return Ok(files_source(format!("glob {spec}"), files, None));
    }
    if path.is_dir() {
        let kitti = path.join("image_0");
        let dir = if kitti.is_dir() {
            kitti
        } else {
            path.to_path_buf()
        };
        let rd = std::fs::read_dir(&dir).map_err(|source| SourceError::Io {
            path: dir.display().to_string(),
            source,
        })?;
        let (mut files, mut dangling): (Vec<PathBuf>, Vec<PathBuf>) = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| is_image(p) && (p.is_file() || !p.exists()))
            .partition(|p| p.is_file());
        files.sort();
        dangling.sort();
        if files.is_empty() {
            return Err(SourceError::Empty(dir.display().to_string()));
        }
        // A sequence's own times when it has them (KITTI), else each file's time.
        let (times, what) = match capture::times_file(&dir) {
            Some(t) => {
                let times = capture::read_times(&t, files.len())?;
                (Some(times), format!(", times from {}", t.display()))
            }
            None => (None, String::new()),
        };
        let mut s = files_source(format!("folder {}{what}", dir.display()), files, times);
        if !dangling.is_empty() {
            let names: Vec<String> = dangling
                .iter()
                .take(5)
                .map(|p| p.display().to_string())
                .collect();
            s.notes.push(format!(
                "{} skipped {} dangling symlink(s): {}{}",
                dir.display(),
                dangling.len(),
                names.join(", "),
                if dangling.len() > names.len() {
                    ", ..."
                } else {
                    ""
                }
            ));
        }
        return Ok(s);
    }
    if path.is_file() {
        return Ok(files_source(
            format!("file {spec}"),
            vec![path.to_path_buf()],
            None,
        ));
    }
    if path.exists() {
        return Err(SourceError::Spec {
            spec: spec.into(),
            reason: "not a regular file, folder or glob (a device or a FIFO? give --raw WxH \
                     to read raw 8-bit frames from it)"
                .into(),
        });
    }
    Err(SourceError::NotFound(spec.into()))
}

fn check_raw_size(spec: &str, w: u32, h: u32) -> Result<(), SourceError> {
    let legal = harrier_sim::spec::MIN_SIDE..=harrier_sim::spec::MAX_SIDE;
    if legal.contains(&w) && legal.contains(&h) {
        Ok(())
    } else {
        Err(SourceError::Spec {
            spec: spec.into(),
            reason: format!(
                "raw frame size {w}x{h} is outside {min}x{min} ..= {max}x{max}",
                min = legal.start(),
                max = legal.end()
            ),
        })
    }
}

/// A list of image files, decoded later on the core threads, stamped with `times` (one a
/// file) or else each file's modification time.
pub fn files_source(
    description: String,
    files: Vec<PathBuf>,
    times: Option<Vec<Capture>>,
) -> Source {
    let mut times = times.map(Vec::into_iter);
    Source {
        description,
        len: Some(files.len()),
        frames: Box::new(files.into_iter().map(move |p| {
            let capture = match times.as_mut().and_then(Iterator::next) {
                Some(t) => t,
                None => Capture::of_file(&p),
            };
            Ok(SourceFrame {
                source: p.display().to_string(),
                input: FrameInput::File(p),
                capture,
            })
        })),
        notes: Vec::new(),
    }
}

/// Frames already in memory, in order (`NAME#index`; what `harrier bench` times), with no
/// capture time ([`Clock::None`](crate::capture::Clock::None)): they were never captured.
pub fn frames_source(name: String, frames: Vec<Frame>) -> Source {
    Source {
        description: name.clone(),
        len: Some(frames.len()),
        frames: Box::new(frames.into_iter().enumerate().map(move |(i, f)| {
            Ok(SourceFrame {
                source: format!("{name}#{i}"),
                input: FrameInput::Ready(f),
                capture: Capture::NONE,
            })
        })),
        notes: Vec::new(),
    }
}

/// Raw 8-bit frames of `w * h` bytes from a reader.
pub fn raw_reader(name: String, mut r: Box<dyn Read + Send>, w: u32, h: u32) -> Source {
    let n = w as usize * h as usize;
    let mut index = 0usize;
    let mut done = false;
    let desc = format!("raw {w}x{h} video from {name}");
    let frames = std::iter::from_fn(move || {
        if done {
            return None;
        }
        let mut buf = vec![0u8; n];
        let mut got = 0;
        while got < n {
            match r.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(k) => got += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => {
                    done = true;
                    return Some(Err(FrameError::Io {
                        path: name.clone(),
                        source,
                    }));
                }
            }
        }
        if got == 0 {
            done = true;
            return None;
        }
        if got < n {
            done = true;
            return Some(Err(FrameError::Length {
                width: w,
                height: h,
                expected: n,
                got,
            }));
        }
        let i = index;
        index += 1;
        Some(Frame::new(w, h, buf).map(|f| SourceFrame {
            source: format!("{name}#{i}"),
            input: FrameInput::Ready(f),
            capture: Capture::now(),
        }))
    });
    Source {
        description: desc,
        len: None,
        frames: Box::new(frames),
        notes: Vec::new(),
    }
}

/// The synthetic patterns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pattern {
    /// Bright squares on a dark ramp, moving one pixel right and half a pixel down per frame.
    Squares,
    /// A checkerboard of 16 px cells, moving one pixel right per frame.
    Checker,
    /// Seeded noise (a fresh seed per frame).
    Noise,
}

/// Frame `index` of a pattern.
pub fn pattern_frame(p: Pattern, w: u32, h: u32, index: u64) -> Frame {
    let mut px = vec![0u8; w as usize * h as usize];
    match p {
        Pattern::Squares => {
            let ox = index as i64;
            let oy = (index / 2) as i64;
            for y in 0..h as i64 {
                for x in 0..w as i64 {
                    let bg = (20 + (x + y) % 40) as u8;
                    let (sx, sy) = ((x - ox).rem_euclid(64), (y - oy).rem_euclid(64));
                    let v = if (16..40).contains(&sx) && (16..40).contains(&sy) {
                        220
                    } else {
                        bg
                    };
                    px[(y * w as i64 + x) as usize] = v;
                }
            }
        }
        Pattern::Checker => {
            for y in 0..h as u64 {
                for x in 0..w as u64 {
                    let on = (((x + index) / 16) + (y / 16)) % 2 == 0;
                    px[(y * w as u64 + x) as usize] = if on { 200 } else { 40 };
                }
            }
        }
        Pattern::Noise => {
            let mut s = index.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
            for v in px.iter_mut() {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                *v = (s >> 24) as u8;
            }
        }
    }
    Frame {
        width: w,
        height: h,
        pixels: px,
    }
}

fn synthetic(spec: &str, rest: &str) -> Result<Source, SourceError> {
    let bad = |reason: &str| SourceError::Spec {
        spec: spec.into(),
        reason: reason.into(),
    };
    let mut parts = rest.split(':');
    let pattern = match parts.next().unwrap_or("") {
        "squares" => Pattern::Squares,
        "checker" => Pattern::Checker,
        "noise" => Pattern::Noise,
        _ => return Err(bad("unknown pattern (squares, checker, noise)")),
    };
    let (w, h) = match parts.next() {
        Some(s) => parse_size(s).ok_or_else(|| bad("expected a size WxH"))?,
        None => (640, 480),
    };
    check_raw_size(spec, w, h)?;
    let count: u64 = match parts.next() {
        Some(s) => s.parse().map_err(|_| bad("expected a frame count"))?,
        None => 100,
    };
    let name = format!("synthetic:{}", rest.split(':').next().unwrap_or(""));
    let frames = (0..)
        .take_while(move |&i| count == 0 || i < count)
        .map(move |i| {
            Ok(SourceFrame {
                source: format!("{name}#{i}"),
                input: FrameInput::Ready(pattern_frame(pattern, w, h, i)),
                capture: Capture::NONE,
            })
        });
    Ok(Source {
        description: format!("synthetic {rest}"),
        len: (count > 0).then_some(count as usize),
        frames: Box::new(frames),
        notes: Vec::new(),
    })
}

#[cfg(not(feature = "v4l2"))]
fn v4l2(dev: &str) -> Result<Source, SourceError> {
    Err(SourceError::Spec {
        spec: format!("v4l2:{dev}"),
        reason: "this build has no V4L2 support (build with --features v4l2)".into(),
    })
}

#[cfg(feature = "v4l2")]
fn v4l2(dev: &str) -> Result<Source, SourceError> {
    crate::v4l2::open(dev)
}

/// Converts packed YUYV (4:2:2) to luma: every other byte.
pub fn yuyv_to_luma(yuyv: &[u8]) -> Vec<u8> {
    yuyv.iter().step_by(2).copied().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("640x480"), Some((640, 480)));
        assert_eq!(parse_size("64X48"), Some((64, 48)));
        assert_eq!(parse_size("64"), None);
    }

    #[test]
    fn raw_frames_and_a_short_tail() {
        let data = vec![7u8; 16 * 16 * 2 + 5];
        let src = raw_reader("t".into(), Box::new(std::io::Cursor::new(data)), 16, 16);
        let v: Vec<_> = src.frames.collect();
        assert_eq!(v.len(), 3);
        assert!(v[0].is_ok() && v[1].is_ok());
        assert!(matches!(v[2], Err(FrameError::Length { got: 5, .. })));
    }

    #[test]
    fn yuyv() {
        assert_eq!(
            yuyv_to_luma(&[1, 100, 2, 200, 3, 100, 4, 200]),
            vec![1, 2, 3, 4]
        );
    }
}
