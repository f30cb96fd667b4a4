//! The feature service's wire protocol, version 2 (documented byte by byte in
//! `docs/protocol.md`).
//!
//! Every message is a little-endian `u32` length `N` (`1 ..= MAX_MESSAGE`) followed by `N`
//! bytes: a type byte and its payload. Strings are a `u16` byte count and UTF-8.
//!
//! ```
//! use harrier_runtime::protocol::{self, Message};
//! let bytes = protocol::encode(&Message::Hello { version: 2, client: "vo".into() });
//! let (msg, used) = protocol::decode_framed(&bytes).unwrap().unwrap();
//! assert_eq!(used, bytes.len());
//! assert_eq!(msg, Message::Hello { version: 2, client: "vo".into() });
//! ```

use crate::capture::Clock;
use crate::result::{FrameResult, Outcome};
use crate::scheduler::Stats;

/// The protocol version this build speaks (2: Frame carries the capture time's clock; the
/// frame ring's RingRequest and Ring were added within it: a client asks for them).
pub const VERSION: u16 = 2;
/// The four bytes that open a Hello.
pub const MAGIC: [u8; 4] = *b"HRRR";
/// The largest message body (type byte and payload), in bytes, either way.
pub const MAX_MESSAGE: usize = 1 << 20;
/// The longest `note` of a Frame message, in bytes.
pub const MAX_NOTE: usize = 1024;
/// The bytes of a Frame body besides its corners and its note's text.
const FRAME_FIXED: usize = 1 + 4 + 8 + 8 + 1 + 2 + 2 + 4 + 2 + 1 + 1 + 4 * 4 + 4 + 2;
/// The most corners one Frame message carries (87 291): a frame with more goes out as an
/// `error` frame saying so, so that no message is ever larger than [`MAX_MESSAGE`].
pub const MAX_FRAME_CORNERS: usize = (MAX_MESSAGE - FRAME_FIXED - MAX_NOTE) / 12;
/// The most camera ids one Subscribe may name.
pub const MAX_SUBSCRIBE: usize = 1024;
/// The largest message body a client may send (64 KiB): no valid one is larger but a Hello
/// with a name of nearly 64 KiB (a Subscribe of [`MAX_SUBSCRIBE`] ids is 4.1 KB).
pub const MAX_CLIENT_MESSAGE: usize = 64 << 10;
/// The longest token in an Auth message, in bytes.
pub const MAX_TOKEN: usize = 1024;
/// The largest pixel patch a client may ask for (a side, in pixels; odd).
pub const MAX_PATCH: u8 = 63;
/// The bytes of a Patches body besides its pixels.
const PATCHES_FIXED: usize = 1 + 4 + 8 + 1 + 4;

/// Message type bytes.
pub mod kind {
    /// Client: hello and version.
    pub const HELLO: u8 = 0x01;
    /// Client: the cameras to receive.
    pub const SUBSCRIBE: u8 = 0x02;
    /// Client: ask for counters.
    pub const STATS_REQUEST: u8 = 0x03;
    /// Client: leaving.
    pub const BYE: u8 = 0x04;
    /// Client, right after Hello on TCP: the token.
    pub const AUTH: u8 = 0x05;
    /// Client: send the pixels around each corner (a Patches after each Frame).
    pub const PATCH_REQUEST: u8 = 0x06;
    /// Client (Unix socket): send a camera's frame ring.
    pub const RING_REQUEST: u8 = 0x07;
    /// Server: accepted, and the cameras.
    pub const WELCOME: u8 = 0x81;
    /// Server: one frame's result.
    pub const FRAME: u8 = 0x82;
    /// Server: counters.
    pub const STATS: u8 = 0x83;
    /// Server: frames this client missed because it read too slowly.
    pub const LAGGED: u8 = 0x84;
    /// Server: an error (the connection closes after a fatal one).
    pub const ERROR: u8 = 0x85;
    /// Server: the service is stopping; no more frames follow.
    pub const SHUTDOWN: u8 = 0x86;
    /// Server: the pixels around each corner of the Frame before it.
    pub const PATCHES: u8 = 0x87;
    /// Server: a camera's frame ring, its file passed with the message (SCM_RIGHTS).
    pub const RING: u8 = 0x88;
}

/// Error codes in an Error message.
pub mod code {
    /// The message could not be decoded (the server disconnects).
    pub const MALFORMED: u16 = 1;
    /// The client speaks another protocol version (the server disconnects).
    pub const VERSION: u16 = 2;
    /// A subscribed camera does not exist.
    pub const UNKNOWN_CAMERA: u16 = 3;
    /// A message out of turn, e.g. Subscribe before Hello (the server disconnects).
    pub const UNEXPECTED: u16 = 4;
    /// The message is longer than MAX_MESSAGE (the server disconnects).
    pub const TOO_LARGE: u16 = 5;
    /// A core was taken out of the pool (informational).
    pub const CORE_RETIRED: u16 = 6;
    /// The server has as many clients as it takes (`service.max_clients`; it disconnects).
    pub const BUSY: u16 = 7;
    /// The client took too long: no Hello, or a message not finished, within its deadline
    /// (the server disconnects).
    pub const TIMEOUT: u16 = 8;
    /// A part of the service failed (a camera's feeder, the distributor): it stops.
    pub const FAULT: u16 = 9;
    /// A TCP client without the right token in Auth (the server disconnects).
    pub const UNAUTHORIZED: u16 = 10;
    /// The client sent more messages than `service.client_messages_per_s` allows (the
    /// server disconnects).
    pub const TOO_FAST: u16 = 11;
    /// A PatchRequest the server does not offer: an even size, or above
    /// `service.max_patch` (it goes on, without patches).
    pub const BAD_PATCH: u16 = 12;
    /// A RingRequest the server cannot answer: over TCP (a file descriptor does not cross
    /// it), an unknown camera, or `service.ring_slots` = 0 (it goes on, without the ring).
    pub const NO_RING: u16 = 13;
}

/// What became of a frame, on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum WireOutcome {
    /// Corners follow.
    Corners = 0,
    /// Dropped (`note` says why).
    Dropped = 1,
    /// Failed (`note` says why).
    Error = 2,
}

/// A camera the service offers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CameraInfo {
    /// Id, as in Frame messages.
    pub id: u32,
    /// Frame width, 0 if not known in advance.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Its source, for people.
    pub name: String,
}

/// One frame's result on the wire.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMsg {
    /// Camera id.
    pub camera: u32,
    /// Sequence number in the camera.
    pub seq: u64,
    /// Capture time, ns on `clock`.
    pub capture_ns: u64,
    /// The clock of `capture_ns`.
    pub clock: Clock,
    /// Frame width.
    pub width: u16,
    /// Frame height.
    pub height: u16,
    /// The threshold it ran with.
    pub threshold: u32,
    /// Status flags of the end-of-frame record (bit 0 OVERFLOW, ...).
    pub status: u16,
    /// Corners, dropped or error.
    pub outcome: WireOutcome,
    /// The core that ran it, 255 if none.
    pub core: u8,
    /// Corners found before the hardware cap.
    pub detected: u32,
    /// Microseconds queued before a core took it.
    pub queued_us: u32,
    /// Microseconds on the core.
    pub core_us: u32,
    /// Microseconds from submission to result.
    pub total_us: u32,
    /// `(x, y, score)`: sub-pixel position (OpenCV convention) and Harris score.
    pub corners: Vec<(f32, f32, f32)>,
    /// Why it was dropped or failed; empty otherwise.
    pub note: String,
}

impl FrameMsg {
    /// The wire form of a result.
    pub fn from_result(r: &FrameResult) -> Self {
        let us = |d: std::time::Duration| d.as_micros().min(u32::MAX as u128) as u32;
        let (outcome, note, status, detected) = match &r.outcome {
            Outcome::Corners(d) => (
                WireOutcome::Corners,
                String::new(),
                d.frame.status,
                d.frame.detected,
            ),
            Outcome::Dropped(why) => (WireOutcome::Dropped, why.name().to_string(), 0, 0),
            Outcome::Error(e) => (WireOutcome::Error, e.clone(), 0, 0),
        };
        let corners = r.corners();
        let (outcome, corners, note) = if corners.len() > MAX_FRAME_CORNERS {
            let why = format!(
                "too-many-corners: {} corners, more than the {MAX_FRAME_CORNERS} one message carries \
                 (raise the threshold or lower max_corners)",
                corners.len()
            );
            (WireOutcome::Error, &[][..], why)
        } else {
            (outcome, corners, note)
        };
        let mut note = note;
        truncate_str(&mut note, MAX_NOTE);
        FrameMsg {
            camera: r.camera,
            seq: r.seq,
            capture_ns: r.capture_ns(),
            clock: r.clock(),
            width: r.width.min(u16::MAX as u32) as u16,
            height: r.height.min(u16::MAX as u32) as u16,
            threshold: r.threshold,
            status,
            outcome,
            core: r.core.map(|c| c.min(254) as u8).unwrap_or(255),
            detected,
            queued_us: us(r.timings.queued),
            core_us: us(r.timings.on_core),
            total_us: us(r.timings.total),
            corners: corners
                .iter()
                .map(|c| (c.x as f32, c.y as f32, c.score as f32))
                .collect(),
            note,
        }
    }
}

fn truncate_str(s: &mut String, max: usize) {
    if s.len() > max {
        let mut i = max;
        while !s.is_char_boundary(i) {
            i -= 1;
        }
        s.truncate(i);
    }
}

/// One core in a Stats message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CoreStatsMsg {
    /// Core index.
    pub id: u16,
    /// Frames done.
    pub frames: u64,
    /// Frames failed.
    pub failures: u32,
    /// Taken out of the pool.
    pub retired: bool,
}

/// Counters.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StatsMsg {
    /// Frames submitted by the sources.
    pub submitted: u64,
    /// Frames with corners.
    pub completed: u64,
    /// Frames dropped at the input queue.
    pub dropped_queue: u64,
    /// Frames dropped because the service's consumer stage was slow.
    pub dropped_consumer: u64,
    /// Frames with errors.
    pub errors: u64,
    /// Frames this client missed (its queue was full).
    pub client_dropped: u64,
    /// Frames sent to this client.
    pub client_sent: u64,
    /// Per core.
    pub cores: Vec<CoreStatsMsg>,
}

impl StatsMsg {
    /// From the scheduler's counters and a client's own.
    pub fn new(s: &Stats, client_sent: u64, client_dropped: u64) -> Self {
        StatsMsg {
            submitted: s.submitted,
            completed: s.completed,
            dropped_queue: s.dropped_queue,
            dropped_consumer: s.dropped_consumer,
            errors: s.errors,
            client_dropped,
            client_sent,
            cores: s
                .cores
                .iter()
                .map(|c| CoreStatsMsg {
                    id: c.id as u16,
                    frames: c.frames,
                    failures: c.failures.min(u32::MAX as u64) as u32,
                    retired: c.retired.is_some(),
                })
                .collect(),
        }
    }
}

/// A protocol message.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// Client → server, first: the version it speaks and its name.
    Hello {
        /// Protocol version.
        version: u16,
        /// Client name, for the log.
        client: String,
    },
    /// Client → server: receive these cameras (empty: all).
    Subscribe {
        /// Camera ids.
        cameras: Vec<u32>,
    },
    /// Client → server: send a Stats message.
    StatsRequest,
    /// Client → server: closing.
    Bye,
    /// Client → server, right after Hello: the token a TCP connection needs (ignored on
    /// the Unix socket, whose file mode is its access control).
    Auth {
        /// The token of `service.tcp_token_file`.
        token: String,
    },
    /// Server → client: the answer to Hello.
    Welcome {
        /// Protocol version.
        version: u16,
        /// Server name and version.
        server: String,
        /// The cameras.
        cameras: Vec<CameraInfo>,
    },
    /// Server → client: a frame's result.
    Frame(FrameMsg),
    /// Server → client: counters.
    Stats(StatsMsg),
    /// Server → client: frames missed since the last Lagged, and in all.
    Lagged {
        /// Since the last Lagged message.
        dropped: u64,
        /// Since the connection opened.
        total: u64,
    },
    /// Server → client: an error.
    Error {
        /// See [`code`].
        code: u16,
        /// For people.
        message: String,
    },
    /// Server → client: the service is stopping.
    Shutdown {
        /// Why.
        reason: String,
    },
    /// Client → server: after each Frame with corners, send a Patches message with the
    /// `size` x `size` pixels around each corner (odd, at most the server's
    /// `service.max_patch`; 0 stops them).
    PatchRequest {
        /// The patch side in pixels.
        size: u8,
    },
    /// Server → client: the pixels around the corners of the Frame just sent.
    Patches(PatchesMsg),
    /// Client → server (Unix socket): send this camera's frame ring.
    RingRequest {
        /// Camera id.
        camera: u32,
    },
    /// Server → client: a camera's frame ring; its read-only file comes with the message
    /// as SCM_RIGHTS ancillary data ([`crate::ring`] reads it).
    Ring(RingMsg),
}

/// The shape of a camera's frame ring, as the ring file's header repeats it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RingMsg {
    /// Camera id.
    pub camera: u32,
    /// Slots: frame `seq` is in slot `seq % slots` until frame `seq + slots`.
    pub slots: u16,
    /// Bytes from one slot to the next.
    pub slot_bytes: u32,
    /// The most pixel bytes a slot holds.
    pub frame_bytes: u32,
}

/// The pixels around a frame's corners: patch `i` is `size` x `size` bytes, row by row,
/// centred on corner `i`'s nearest pixel, the frame's edge pixels repeated beyond it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PatchesMsg {
    /// Camera id, as in the Frame.
    pub camera: u32,
    /// The Frame's sequence number.
    pub seq: u64,
    /// The side of a patch in pixels.
    pub size: u8,
    /// The patches, one after another (`size * size` bytes each): the Frame's first
    /// corners, as many as fit one message ([`PatchesMsg::most`]).
    pub pixels: Vec<u8>,
}

impl PatchesMsg {
    /// The most patches of side `size` one message carries.
    pub fn most(size: u8) -> usize {
        (MAX_MESSAGE - PATCHES_FIXED) / (size as usize * size as usize).max(1)
    }

    /// The patches of side `size` around `corners` (`(x, y)`, the OpenCV convention) in a
    /// `width` x `height` frame of `pixels`.
    pub fn cut(
        camera: u32,
        seq: u64,
        size: u8,
        (width, height, pixels): (u32, u32, &[u8]),
        corners: impl Iterator<Item = (f64, f64)>,
    ) -> PatchesMsg {
        let s = size as i64;
        let (w, h) = (width as i64, height as i64);
        let mut out = Vec::new();
        for (x, y) in corners.take(Self::most(size)) {
            let (cx, cy) = ((x + 0.5).floor() as i64, (y + 0.5).floor() as i64);
            for dy in -(s / 2)..=s / 2 {
                let row = (cy + dy).clamp(0, h - 1) * w;
                for dx in -(s / 2)..=s / 2 {
                    out.push(pixels[(row + (cx + dx).clamp(0, w - 1)) as usize]);
                }
            }
        }
        PatchesMsg {
            camera,
            seq,
            size,
            pixels: out,
        }
    }

    /// How many patches it holds.
    pub fn count(&self) -> usize {
        self.pixels.len() / (self.size as usize * self.size as usize).max(1)
    }

    /// Patch `i`, row by row.
    pub fn patch(&self, i: usize) -> Option<&[u8]> {
        let n = self.size as usize * self.size as usize;
        self.pixels.get(i * n..(i + 1) * n)
    }
}

/// Why bytes are not a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProtocolError {
    /// The length prefix is 0 or above MAX_MESSAGE.
    #[error("message length {0} is outside 1..={MAX_MESSAGE}")]
    Length(usize),
    /// The length prefix is above what this side takes (a client's messages: 64 KiB).
    #[error("message length {len} is above the {max} bytes taken")]
    TooLong {
        /// The length claimed.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// The payload ended early.
    #[error("message type {kind:#04x} is truncated")]
    Truncated {
        /// Type byte.
        kind: u8,
    },
    /// Bytes left after the payload.
    #[error("message type {kind:#04x} has {extra} bytes after its payload")]
    Trailing {
        /// Type byte.
        kind: u8,
        /// Extra bytes.
        extra: usize,
    },
    /// An unknown type byte.
    #[error("unknown message type {0:#04x}")]
    UnknownType(u8),
    /// A Hello without the magic bytes.
    #[error("hello without the HRRR magic")]
    BadMagic,
    /// A string that is not UTF-8.
    #[error("a string is not UTF-8")]
    Utf8,
    /// A field value out of range.
    #[error("field {0} out of range")]
    Range(&'static str),
    /// A list longer than the protocol allows.
    #[error("{what}: {count} entries, at most {max} allowed")]
    TooMany {
        /// The list.
        what: &'static str,
        /// Entries it claims.
        count: usize,
        /// The limit.
        max: usize,
    },
}

mod codec;
pub mod fdpass;
mod stream;
#[cfg(test)]
mod tests;

pub use codec::{check_length, decode_body, decode_framed, encode, encode_body};
pub use stream::{read_message, write_message, MessageReader, ReadError};
