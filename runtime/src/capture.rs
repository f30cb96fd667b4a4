//! When a frame was captured, and on which clock. A tracker relates frames by the time
//! between them, so each frame carries the best time its source knows: the camera's own
//! buffer timestamp, a dataset's `times.txt`, and a file's modification time or the time
//! harrier read it only when nothing better exists. The clock travels with the time: two
//! times compare only on the same clock.
//!
//! ```
//! use harrier_runtime::capture::{parse_times, Clock};
//! let t = parse_times("times.txt", "0.000000e+00\n1.036990e-01\n", 2).unwrap();
//! assert_eq!(t[1].ns, 103_699_000);
//! assert_eq!(t[1].clock, Clock::Sequence);
//! ```

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// The clock a capture time is on (its wire value in `docs/protocol.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum Clock {
    /// No time is known (`capture_ns` is 0).
    #[default]
    None = 0,
    /// `CLOCK_REALTIME` when harrier read or was handed the frame (a pipe, generated or
    /// in-memory frames): ns since the Unix epoch.
    Realtime = 1,
    /// The image file's modification time: ns since the Unix epoch.
    File = 2,
    /// The camera driver's buffer timestamp on `CLOCK_MONOTONIC` (V4L2): ns since boot.
    Monotonic = 3,
    /// The sequence's own times (KITTI `times.txt`): ns since the sequence began.
    Sequence = 4,
}

impl Clock {
    /// Its name, as in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Clock::None => "none",
            Clock::Realtime => "realtime",
            Clock::File => "file",
            Clock::Monotonic => "monotonic",
            Clock::Sequence => "sequence",
        }
    }

    /// The clock of a wire value, `None` for a value no version defines.
    pub fn from_wire(v: u8) -> Option<Clock> {
        Some(match v {
            0 => Clock::None,
            1 => Clock::Realtime,
            2 => Clock::File,
            3 => Clock::Monotonic,
            4 => Clock::Sequence,
            _ => return None,
        })
    }
}

/// A capture time: `ns` on `clock`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Capture {
    /// Nanoseconds on `clock` (0 with [`Clock::None`]).
    pub ns: u64,
    /// Which clock.
    pub clock: Clock,
}

fn since_epoch(t: SystemTime) -> Option<u64> {
    t.duration_since(UNIX_EPOCH)
        .ok()
        .and_then(|d| u64::try_from(d.as_nanos()).ok())
}

impl Capture {
    /// No time known.
    pub const NONE: Capture = Capture {
        ns: 0,
        clock: Clock::None,
    };

    /// Now, on the real-time clock.
    pub fn now() -> Capture {
        match since_epoch(SystemTime::now()) {
            Some(ns) => Capture {
                ns,
                clock: Clock::Realtime,
            },
            None => Capture::NONE,
        }
    }

    /// A file's modification time, or now when the file system keeps none.
    pub fn of_file(path: &Path) -> Capture {
        match std::fs::metadata(path)
            .and_then(|m| m.modified())
            .ok()
            .and_then(since_epoch)
        {
            Some(ns) => Capture {
                ns,
                clock: Clock::File,
            },
            None => Capture::now(),
        }
    }

    /// The capture time of a dequeued V4L2 buffer (its `flags` and `timestamp`): the
    /// driver's timestamp when the flags say it is on `CLOCK_MONOTONIC` and it is not zero,
    /// else now on the real-time clock (a `COPY` or `UNKNOWN` timestamp means nothing here).
    pub fn of_v4l2_buffer(flags: u32, sec: i64, usec: i64) -> Capture {
        // linux/videodev2.h: V4L2_BUF_FLAG_TIMESTAMP_MASK, _MONOTONIC.
        const TIMESTAMP_MASK: u32 = 0x0000_e000;
        const TIMESTAMP_MONOTONIC: u32 = 0x0000_2000;
        if flags & TIMESTAMP_MASK == TIMESTAMP_MONOTONIC && (sec, usec) != (0, 0) {
            Capture::monotonic(sec, usec)
        } else {
            Capture::now()
        }
    }

    /// A camera driver's `CLOCK_MONOTONIC` timestamp, seconds and microseconds.
    pub fn monotonic(sec: i64, usec: i64) -> Capture {
        match u64::try_from(sec)
            .ok()
            .zip(u64::try_from(usec).ok())
            .and_then(|(s, u)| s.checked_mul(1_000_000_000)?.checked_add(u * 1000))
        {
            Some(ns) => Capture {
                ns,
                clock: Clock::Monotonic,
            },
            None => Capture::now(),
        }
    }
}

/// Why a `times.txt` cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TimesError {
    /// It cannot be read.
    #[error("cannot read {path}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A line is not a time.
    #[error("{path}:{line}: {what}")]
    Line {
        /// The file.
        path: String,
        /// 1-based.
        line: usize,
        /// What is wrong.
        what: String,
    },
    /// Not one time per frame.
    #[error("{path} has {times} times for {frames} images (one a frame, in name order)")]
    Count {
        /// The file.
        path: String,
        /// Times in it.
        times: usize,
        /// Images beside it.
        frames: usize,
    },
    /// Larger than a `times.txt` for that many images can be.
    #[error("{path} is larger than {max} bytes, more than a times.txt for {frames} images")]
    TooLarge {
        /// The file.
        path: String,
        /// The bytes read at most.
        max: u64,
        /// Images beside it.
        frames: usize,
    },
}

/// The most bytes of `times.txt` read for `frames` images: 64 a line (KITTI's are 13) and
/// 64 KiB of slack for blank lines and comments' worth of whitespace.
pub fn max_times_bytes(frames: usize) -> u64 {
    (frames as u64).saturating_mul(64).saturating_add(64 << 10)
}

/// Where a folder's sequence times are: `times.txt` in it, or (for KITTI's
/// `sequences/00/image_0/`) in its parent.
pub fn times_file(dir: &Path) -> Option<PathBuf> {
    let here = dir.join("times.txt");
    if here.is_file() {
        return Some(here);
    }
    let named_image = dir
        .file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| n.starts_with("image_"));
    let up = dir.parent()?.join("times.txt");
    (named_image && up.is_file()).then_some(up)
}

/// Reads a `times.txt` for `frames` images.
pub fn read_times(path: &Path, frames: usize) -> Result<Vec<Capture>, TimesError> {
    use std::io::Read;
    let name = path.display().to_string();
    let io = |source| TimesError::Io {
        path: name.clone(),
        source,
    };
    let max = max_times_bytes(frames);
    let mut text = String::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(max + 1)
        .read_to_string(&mut text)
        .map_err(io)?;
    if text.len() as u64 > max {
        return Err(TimesError::TooLarge {
            path: name,
            max,
            frames,
        });
    }
    parse_times(&name, &text, frames)
}

/// Parses KITTI's `times.txt`: one time in seconds a line (`1.036990e-01`), not
/// decreasing, one for each of `frames` images; blank lines are skipped.
pub fn parse_times(name: &str, text: &str, frames: usize) -> Result<Vec<Capture>, TimesError> {
    let mut out = Vec::with_capacity(frames.min(1 << 20));
    // Times past the images' count: counted (the error says how many there are), not kept.
    let mut extra = 0usize;
    let mut last = 0u64;
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let bad = |what: String| TimesError::Line {
            path: name.into(),
            line: i + 1,
            what,
        };
        let s: f64 = line
            .parse()
            .map_err(|_| bad(format!("{line:?} is not a time in seconds")))?;
        // Below 2^64 ns (584 years), and not negative.
        if !(0.0..1.8e10).contains(&s) {
            return Err(bad(format!("{line} s is out of range")));
        }
        let ns = (s * 1e9).round() as u64;
        if ns < last {
            return Err(bad(format!("{line} s is before the line above")));
        }
        last = ns;
        if out.len() == frames {
            extra += 1;
            continue;
        }
        out.push(Capture {
            ns,
            clock: Clock::Sequence,
        });
    }
    if out.len() != frames || extra > 0 {
        return Err(TimesError::Count {
            path: name.into(),
            times: out.len() + extra,
            frames,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_times_file_larger_than_its_images_need_is_refused_unread() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("times.txt");
        // 2 images: at most 64 KiB + 128 bytes read; 1 MiB of valid lines is refused.
        let line = "1.000000e+00\n";
        std::fs::write(&p, line.repeat((1 << 20) / line.len())).unwrap();
        match read_times(&p, 2) {
            Err(TimesError::TooLarge { max, frames: 2, .. }) => assert_eq!(max, 65_664),
            other => panic!("{other:?}"),
        }
        // The same lines for exactly their count are read.
        std::fs::write(&p, line.repeat(3)).unwrap();
        assert_eq!(read_times(&p, 3).unwrap().len(), 3);
        // One more time than images: the count says 4.
        std::fs::write(&p, line.repeat(4)).unwrap();
        let e = read_times(&p, 3).unwrap_err().to_string();
        assert!(e.contains("has 4 times for 3 images"), "{e}");
    }

    #[test]
    fn kitti_times_parse_to_nanoseconds() {
        let t = parse_times("t", "0.000000e+00\n1.036990e-01\n\n2.073980e-01\n", 3).unwrap();
        let ns: Vec<u64> = t.iter().map(|c| c.ns).collect();
        assert_eq!(ns, [0, 103_699_000, 207_398_000]);
        assert!(t.iter().all(|c| c.clock == Clock::Sequence));
    }

    #[test]
    fn bad_times_say_which_line_and_why() {
        let e = parse_times("t", "0.1\nfoo\n", 2).unwrap_err().to_string();
        assert_eq!(e, "t:2: \"foo\" is not a time in seconds");
        let e = parse_times("t", "0.2\n0.1\n", 2).unwrap_err().to_string();
        assert_eq!(e, "t:2: 0.1 s is before the line above");
        let e = parse_times("t", "-1\n", 1).unwrap_err().to_string();
        assert_eq!(e, "t:1: -1 s is out of range");
        let e = parse_times("t", "NaN\n", 1).unwrap_err().to_string();
        assert_eq!(e, "t:1: NaN s is out of range");
        let e = parse_times("t", "0\n1\n2\n", 2).unwrap_err().to_string();
        assert_eq!(e, "t has 3 times for 2 images (one a frame, in name order)");
        let e = parse_times("t", "0\n", 2).unwrap_err().to_string();
        assert_eq!(e, "t has 1 times for 2 images (one a frame, in name order)");
    }

    #[test]
    fn a_camera_timestamp_is_monotonic_nanoseconds() {
        let c = Capture::monotonic(12, 345_678);
        assert_eq!(c.ns, 12_345_678_000);
        assert_eq!(c.clock, Clock::Monotonic);
        // A negative time from a broken driver is not trusted.
        assert_eq!(Capture::monotonic(-1, 0).clock, Clock::Realtime);
    }

    #[test]
    fn only_a_monotonic_v4l2_timestamp_is_taken() {
        // V4L2_BUF_FLAG_MAPPED | V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC
        let t = Capture::of_v4l2_buffer(0x2001, 5, 250);
        assert_eq!((t.ns, t.clock), (5_000_250_000, Clock::Monotonic));
        // _COPY (an output device's time, copied), _UNKNOWN, and an unset timestamp.
        assert_eq!(
            Capture::of_v4l2_buffer(0x4000, 5, 250).clock,
            Clock::Realtime
        );
        assert_eq!(
            Capture::of_v4l2_buffer(0x0000, 5, 250).clock,
            Clock::Realtime
        );
        assert_eq!(Capture::of_v4l2_buffer(0x2000, 0, 0).clock, Clock::Realtime);
    }

    #[test]
    fn wire_values_round_trip() {
        for v in 0..=255u8 {
            if let Some(c) = Clock::from_wire(v) {
                assert_eq!(c as u8, v);
            }
        }
        assert_eq!(Clock::from_wire(5), None);
        assert_eq!(Clock::Sequence.name(), "sequence");
    }
}
