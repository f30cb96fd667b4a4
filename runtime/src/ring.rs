//! The service's frame ring: each camera's last frames in a shared-memory file (a memfd)
//! that local clients get over the Unix socket (SCM_RIGHTS, protocol message Ring), so a
//! tracker on the same board reads the pixels of the frames whose corners it receives
//! without them crossing the socket. The layout is in `docs/protocol.md` ("The frame
//! ring").
//!
//! Frame `seq` lives in slot `seq % slots` until frame `seq + slots` overwrites it. The
//! server never waits for a reader: a reader that comes too late finds the slot holding
//! another frame (or being written) and has lost that frame, never the server's memory.
//! Each slot is a seqlock: `gen` is `2 seq + 1` while frame `seq` is written and `2 seq + 2`
//! once it is whole; a reader takes the frame only if `gen` reads `2 seq + 2` before and
//! after its copy.
//!
//! Both sides use `pread`/`pwrite` on the file: each is a system call, so the order of the
//! `gen` writes and the pixels is the kernel's, with no shared-memory atomics in this
//! process. A reader in another language may `mmap` it read-only (the file it gets is
//! opened read-only: it cannot write the ring or change its size).
//!
//! ```
//! use harrier_runtime::frame::Frame;
//! use harrier_runtime::ring::{FrameRing, RingWriter};
//! let w = RingWriter::new(7, 4, 64 * 48).unwrap();
//! let f = Frame::new(64, 48, vec![9; 64 * 48]).unwrap();
//! w.write(3, 123, harrier_runtime::capture::Clock::Monotonic, &f).unwrap();
//! let r = FrameRing::open(w.reader().unwrap()).unwrap();
//! let got = r.read(3).unwrap().unwrap();
//! assert_eq!((got.width, got.height, got.capture_ns), (64, 48, 123));
//! assert_eq!(got.pixels, f.pixels);
//! assert!(r.read(7).unwrap().is_none()); // not written: slot 3 holds frame 3
//! ```

use std::fs::File;
use std::os::fd::OwnedFd;
use std::os::unix::fs::FileExt;

use crate::capture::Clock;
use crate::frame::Frame;

/// The four bytes that open a ring file.
pub const MAGIC: [u8; 4] = *b"HRRG";
/// The ring layout's version.
pub const VERSION: u16 = 1;
/// Bytes of the file's header, and of each slot's header.
pub const HEADER: usize = 64;
/// The most slots a ring has.
pub const MAX_SLOTS: u16 = 1024;

/// Why a ring cannot be made or read.
#[derive(Debug, thiserror::Error)]
pub enum RingError {
    /// A system call failed.
    #[error("frame ring: {0}")]
    Io(#[from] std::io::Error),
    /// The file is not a ring this build reads.
    #[error("frame ring: {0}")]
    Format(String),
}

/// One frame read from a ring.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RingFrame {
    /// Its sequence number in the camera.
    pub seq: u64,
    /// Capture time, ns on `clock`.
    pub capture_ns: u64,
    /// The clock of `capture_ns`.
    pub clock: Clock,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` luma bytes, row-major.
    pub pixels: Vec<u8>,
}

/// A ring's shape, as its file header gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RingShape {
    /// The camera whose frames it holds.
    pub camera: u32,
    /// Slots.
    pub slots: u16,
    /// Bytes from one slot to the next (a slot header and the pixels, 64-byte aligned).
    pub slot_bytes: u32,
    /// The most pixel bytes a slot holds (a larger frame is not written: lost to readers).
    pub frame_bytes: u32,
}

impl RingShape {
    /// The shape of a ring of `slots` frames of at most `frame_bytes`.
    pub fn new(camera: u32, slots: u16, frame_bytes: u32) -> Result<Self, RingError> {
        if slots == 0 || slots > MAX_SLOTS {
            return Err(RingError::Format(format!(
                "{slots} slots (1..={MAX_SLOTS})"
            )));
        }
        let slot = (HEADER as u64 + frame_bytes as u64).div_ceil(64) * 64;
        let slot_bytes = u32::try_from(slot)
            .map_err(|_| RingError::Format(format!("a slot of {slot} bytes")))?;
        Ok(RingShape {
            camera,
            slots,
            slot_bytes,
            frame_bytes,
        })
    }

    /// The file's size.
    pub fn file_bytes(&self) -> u64 {
        HEADER as u64 + self.slots as u64 * self.slot_bytes as u64
    }

    fn slot_at(&self, seq: u64) -> u64 {
        HEADER as u64 + (seq % self.slots as u64) * self.slot_bytes as u64
    }

    fn header(&self) -> [u8; HEADER] {
        let mut h = [0u8; HEADER];
        h[0..4].copy_from_slice(&MAGIC);
        h[4..6].copy_from_slice(&VERSION.to_le_bytes());
        h[6..8].copy_from_slice(&self.slots.to_le_bytes());
        h[8..12].copy_from_slice(&self.slot_bytes.to_le_bytes());
        h[12..16].copy_from_slice(&self.frame_bytes.to_le_bytes());
        h[16..20].copy_from_slice(&self.camera.to_le_bytes());
        h
    }

    fn parse(h: &[u8; HEADER]) -> Result<Self, RingError> {
        let u16_at = |i: usize| u16::from_le_bytes([h[i], h[i + 1]]);
        let u32_at = |i: usize| u32::from_le_bytes([h[i], h[i + 1], h[i + 2], h[i + 3]]);
        if h[0..4] != MAGIC {
            return Err(RingError::Format("no HRRG magic".into()));
        }
        if u16_at(4) != VERSION {
            return Err(RingError::Format(format!(
                "layout version {}, this build reads {VERSION}",
                u16_at(4)
            )));
        }
        let shape = RingShape::new(u32_at(16), u16_at(6), u32_at(12))?;
        if shape.slot_bytes != u32_at(8) {
            return Err(RingError::Format(format!(
                "slot_bytes {} for frames of {} bytes",
                u32_at(8),
                shape.frame_bytes
            )));
        }
        Ok(shape)
    }
}

/// The server's side of a camera's ring: the memfd, written with `pwrite`.
#[derive(Debug)]
pub struct RingWriter {
    file: File,
    shape: RingShape,
}

impl RingWriter {
    /// A ring of `slots` frames of at most `frame_bytes` for `camera`, in a new memfd
    /// sealed against growing and shrinking. Its pages are taken as frames are written.
    pub fn new(camera: u32, slots: u16, frame_bytes: u32) -> Result<Self, RingError> {
        use nix::fcntl::{fcntl, FcntlArg, SealFlag};
        use nix::sys::memfd::{memfd_create, MemFdCreateFlag};
        let shape = RingShape::new(camera, slots, frame_bytes)?;
        let name = std::ffi::CString::new(format!("harrier-ring-{camera}")).expect("no NUL");
        let fd = memfd_create(
            &name,
            MemFdCreateFlag::MFD_CLOEXEC | MemFdCreateFlag::MFD_ALLOW_SEALING,
        )
        .map_err(std::io::Error::from)?;
        let file = File::from(fd);
        file.set_len(shape.file_bytes())?;
        file.write_all_at(&shape.header(), 0)?;
        use std::os::fd::AsRawFd;
        fcntl(
            file.as_raw_fd(),
            FcntlArg::F_ADD_SEALS(
                SealFlag::F_SEAL_GROW | SealFlag::F_SEAL_SHRINK | SealFlag::F_SEAL_SEAL,
            ),
        )
        .map_err(std::io::Error::from)?;
        Ok(RingWriter { file, shape })
    }

    /// Its shape.
    pub fn shape(&self) -> RingShape {
        self.shape
    }

    /// A new read-only descriptor of the ring, for a client (the Ring message's file):
    /// `/proc/self/fd` opened again with `O_RDONLY`, a file description that cannot write
    /// the ring nor map it writable.
    pub fn reader(&self) -> Result<OwnedFd, RingError> {
        use std::os::fd::AsRawFd;
        let path = format!("/proc/self/fd/{}", self.file.as_raw_fd());
        Ok(OwnedFd::from(File::open(path)?))
    }

    /// Writes frame `seq` into its slot (the one of frame `seq - slots` before); `false`
    /// if it is larger than a slot holds (then the slot is left as it was).
    pub fn write(
        &self,
        seq: u64,
        capture_ns: u64,
        clock: Clock,
        frame: &Frame,
    ) -> Result<bool, RingError> {
        if frame.pixels.len() > self.shape.frame_bytes as usize {
            return Ok(false);
        }
        let at = self.shape.slot_at(seq);
        let writing = seq.wrapping_mul(2).wrapping_add(1);
        self.file.write_all_at(&writing.to_le_bytes(), at)?;
        let mut h = [0u8; HEADER - 8];
        h[0..8].copy_from_slice(&seq.to_le_bytes());
        h[8..16].copy_from_slice(&capture_ns.to_le_bytes());
        h[16..20].copy_from_slice(&frame.width.to_le_bytes());
        h[20..24].copy_from_slice(&frame.height.to_le_bytes());
        h[24] = clock as u8;
        self.file.write_all_at(&h, at + 8)?;
        self.file.write_all_at(&frame.pixels, at + HEADER as u64)?;
        let whole = seq.wrapping_mul(2).wrapping_add(2);
        self.file.write_all_at(&whole.to_le_bytes(), at)?;
        Ok(true)
    }
}

/// A client's side of a ring: the file it got in the Ring message, read with `pread`.
#[derive(Debug)]
pub struct FrameRing {
    file: File,
    shape: RingShape,
}

impl FrameRing {
    /// Opens a ring from its file, checking its header and size.
    pub fn open(fd: OwnedFd) -> Result<Self, RingError> {
        let file = File::from(fd);
        let mut h = [0u8; HEADER];
        file.read_exact_at(&mut h, 0)?;
        let shape = RingShape::parse(&h)?;
        let len = file.metadata()?.len();
        if len < shape.file_bytes() {
            return Err(RingError::Format(format!(
                "{len} bytes, its header needs {}",
                shape.file_bytes()
            )));
        }
        Ok(FrameRing { file, shape })
    }

    /// Its shape.
    pub fn shape(&self) -> RingShape {
        self.shape
    }

    /// Frame `seq`, if its slot holds it whole; `None` if it was overwritten (the reader
    /// came more than `slots` frames late), is being written, was never written (a frame
    /// larger than a slot, or one with no pixels), or changed while it was read.
    pub fn read(&self, seq: u64) -> Result<Option<RingFrame>, RingError> {
        let at = self.shape.slot_at(seq);
        let want = seq.wrapping_mul(2).wrapping_add(2);
        let gen = |f: &File| -> Result<u64, RingError> {
            let mut g = [0u8; 8];
            f.read_exact_at(&mut g, at)?;
            Ok(u64::from_le_bytes(g))
        };
        if gen(&self.file)? != want {
            return Ok(None);
        }
        let mut h = [0u8; HEADER - 8];
        self.file.read_exact_at(&mut h, at + 8)?;
        let u32_at = |i: usize| u32::from_le_bytes([h[i], h[i + 1], h[i + 2], h[i + 3]]);
        let u64_at = |i: usize| u64::from_le_bytes(h[i..i + 8].try_into().expect("8 bytes"));
        let (width, height) = (u32_at(16), u32_at(20));
        let n = width as u64 * height as u64;
        if u64_at(0) != seq || n > self.shape.frame_bytes as u64 {
            return Ok(None);
        }
        let clock = Clock::from_wire(h[24]).unwrap_or(Clock::None);
        let mut pixels = vec![0u8; n as usize];
        self.file.read_exact_at(&mut pixels, at + HEADER as u64)?;
        if gen(&self.file)? != want {
            return Ok(None);
        }
        Ok(Some(RingFrame {
            seq,
            capture_ns: u64_at(8),
            clock,
            width,
            height,
            pixels,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(w: u32, h: u32, v: u8) -> Frame {
        Frame::new(w, h, vec![v; (w * h) as usize]).unwrap()
    }

    #[test]
    fn a_frame_overwritten_by_one_slots_later_is_lost_and_the_later_one_read() {
        let w = RingWriter::new(0, 3, 32 * 32).unwrap();
        let r = FrameRing::open(w.reader().unwrap()).unwrap();
        for seq in 0..5u64 {
            assert!(w
                .write(seq, seq * 10, Clock::Sequence, &frame(32, 32, seq as u8))
                .unwrap());
        }
        // Slots hold 3, 4, 2: frames 0 and 1 were overwritten.
        assert!(r.read(0).unwrap().is_none());
        assert!(r.read(1).unwrap().is_none());
        for seq in 2..5u64 {
            let f = r.read(seq).unwrap().unwrap();
            assert_eq!(
                (f.seq, f.capture_ns, f.clock),
                (seq, seq * 10, Clock::Sequence)
            );
            assert!(f.pixels.iter().all(|&p| p == seq as u8));
        }
        assert!(r.read(5).unwrap().is_none(), "not written yet");
    }

    #[test]
    fn a_frame_larger_than_a_slot_is_not_written() {
        let w = RingWriter::new(0, 2, 16 * 16).unwrap();
        let r = FrameRing::open(w.reader().unwrap()).unwrap();
        assert!(!w.write(0, 0, Clock::None, &frame(32, 32, 1)).unwrap());
        assert!(r.read(0).unwrap().is_none());
        assert!(w.write(1, 0, Clock::None, &frame(16, 16, 2)).unwrap());
        assert_eq!(r.read(1).unwrap().unwrap().pixels, vec![2; 256]);
    }

    #[test]
    fn a_half_written_slot_is_not_read() {
        let w = RingWriter::new(0, 2, 16 * 16).unwrap();
        let r = FrameRing::open(w.reader().unwrap()).unwrap();
        w.write(0, 0, Clock::None, &frame(16, 16, 1)).unwrap();
        // The writer's first step for frame 2 (gen odd): the slot is taken.
        w.file
            .write_all_at(&5u64.to_le_bytes(), HEADER as u64)
            .unwrap();
        assert!(r.read(0).unwrap().is_none());
        assert!(r.read(2).unwrap().is_none());
    }

    #[test]
    fn the_reader_cannot_write_the_ring_or_change_its_size() {
        let w = RingWriter::new(0, 2, 16 * 16).unwrap();
        let f = File::from(w.reader().unwrap());
        assert!(f.write_all_at(b"x", 0).is_err());
        assert!(f.set_len(0).is_err());
        // The writer's own file is sealed: it cannot grow or shrink either.
        assert!(w.file.set_len(1 << 20).is_err());
    }

    #[test]
    fn a_file_that_is_not_a_ring_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x");
        std::fs::write(&p, [0u8; 128]).unwrap();
        let e = FrameRing::open(OwnedFd::from(File::open(&p).unwrap())).unwrap_err();
        assert!(e.to_string().contains("magic"), "{e}");
        let w = RingWriter::new(0, 2, 16 * 16).unwrap();
        let mut h = w.shape().header();
        h[6] = 200; // slots: more than the file holds
        std::fs::write(&p, h).unwrap();
        let e = FrameRing::open(OwnedFd::from(File::open(&p).unwrap())).unwrap_err();
        assert!(e.to_string().contains("header needs"), "{e}");
    }
}
