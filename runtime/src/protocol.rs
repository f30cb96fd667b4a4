//! The feature service's wire protocol, version 1 (documented byte by byte in
//! `docs/protocol.md`).
//!
//! Every message is a little-endian `u32` length `N` (`1 ..= MAX_MESSAGE`) followed by `N`
//! bytes: a type byte and its payload. Strings are a `u16` byte count and UTF-8.
//!
//! ```
//! use harrier_runtime::protocol::{self, Message};
//! let bytes = protocol::encode(&Message::Hello { version: 1, client: "vo".into() });
//! let (msg, used) = protocol::decode_framed(&bytes).unwrap().unwrap();
//! assert_eq!(used, bytes.len());
//! assert_eq!(msg, Message::Hello { version: 1, client: "vo".into() });
//! ```

use crate::result::{FrameResult, Outcome};
use crate::scheduler::Stats;

/// The protocol version this build speaks.
pub const VERSION: u16 = 1;
/// The four bytes that open a Hello.
pub const MAGIC: [u8; 4] = *b"HRRR";
/// The largest message body (type byte and payload), in bytes, either way.
pub const MAX_MESSAGE: usize = 1 << 20;
/// The longest `note` of a Frame message, in bytes.
pub const MAX_NOTE: usize = 1024;
/// The bytes of a Frame body besides its corners and its note's text.
const FRAME_FIXED: usize = 1 + 4 + 8 + 8 + 2 + 2 + 4 + 2 + 1 + 1 + 4 * 4 + 4 + 2;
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
    /// Capture time, ns since the Unix epoch.
    pub capture_ns: u64,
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

// ---- encoding ----

#[derive(Debug, Default)]
struct W(Vec<u8>);

impl W {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u16(&mut self, v: u16) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn str(&mut self, s: &str) {
        let mut s = s.to_string();
        truncate_str(&mut s, u16::MAX as usize);
        self.u16(s.len() as u16);
        self.0.extend_from_slice(s.as_bytes());
    }
}

/// The body (type byte and payload) of a message, without the length prefix.
pub fn encode_body(m: &Message) -> Vec<u8> {
    let mut w = W::default();
    match m {
        Message::Hello { version, client } => {
            w.u8(kind::HELLO);
            w.0.extend_from_slice(&MAGIC);
            w.u16(*version);
            w.str(client);
        }
        Message::Subscribe { cameras } => {
            w.u8(kind::SUBSCRIBE);
            w.u16(cameras.len().min(u16::MAX as usize) as u16);
            for c in cameras.iter().take(u16::MAX as usize) {
                w.u32(*c);
            }
        }
        Message::StatsRequest => w.u8(kind::STATS_REQUEST),
        Message::Bye => w.u8(kind::BYE),
        Message::Auth { token } => {
            w.u8(kind::AUTH);
            w.str(token);
        }
        Message::Welcome {
            version,
            server,
            cameras,
        } => {
            w.u8(kind::WELCOME);
            w.u16(*version);
            w.str(server);
            w.u16(cameras.len() as u16);
            for c in cameras {
                w.u32(c.id);
                w.u32(c.width);
                w.u32(c.height);
                w.str(&c.name);
            }
        }
        Message::Frame(f) => {
            w.u8(kind::FRAME);
            w.u32(f.camera);
            w.u64(f.seq);
            w.u64(f.capture_ns);
            w.u16(f.width);
            w.u16(f.height);
            w.u32(f.threshold);
            w.u16(f.status);
            w.u8(f.outcome as u8);
            w.u8(f.core);
            w.u32(f.detected);
            w.u32(f.queued_us);
            w.u32(f.core_us);
            w.u32(f.total_us);
            w.u32(f.corners.len() as u32);
            for &(x, y, s) in &f.corners {
                w.f32(x);
                w.f32(y);
                w.f32(s);
            }
            w.str(&f.note);
        }
        Message::Stats(s) => {
            w.u8(kind::STATS);
            for v in [
                s.submitted,
                s.completed,
                s.dropped_queue,
                s.dropped_consumer,
                s.errors,
                s.client_dropped,
                s.client_sent,
            ] {
                w.u64(v);
            }
            w.u16(s.cores.len() as u16);
            for c in &s.cores {
                w.u16(c.id);
                w.u64(c.frames);
                w.u32(c.failures);
                w.u8(c.retired as u8);
            }
        }
        Message::Lagged { dropped, total } => {
            w.u8(kind::LAGGED);
            w.u64(*dropped);
            w.u64(*total);
        }
        Message::Error { code, message } => {
            w.u8(kind::ERROR);
            w.u16(*code);
            w.str(message);
        }
        Message::Shutdown { reason } => {
            w.u8(kind::SHUTDOWN);
            w.str(reason);
        }
    }
    w.0
}

/// A whole message: length prefix and body.
pub fn encode(m: &Message) -> Vec<u8> {
    let body = encode_body(m);
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&body);
    out
}

// ---- decoding ----

struct R<'a> {
    b: &'a [u8],
    kind: u8,
}

impl<'a> R<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], ProtocolError> {
        if self.b.len() < n {
            return Err(ProtocolError::Truncated { kind: self.kind });
        }
        let (a, rest) = self.b.split_at(n);
        self.b = rest;
        Ok(a)
    }
    fn u8(&mut self) -> Result<u8, ProtocolError> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<u16, ProtocolError> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().expect("2")))
    }
    fn u32(&mut self) -> Result<u32, ProtocolError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    fn u64(&mut self) -> Result<u64, ProtocolError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }
    fn f32(&mut self) -> Result<f32, ProtocolError> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    fn str(&mut self) -> Result<String, ProtocolError> {
        let n = self.u16()? as usize;
        let b = self.take(n)?;
        String::from_utf8(b.to_vec()).map_err(|_| ProtocolError::Utf8)
    }
}

/// Decodes a body (type byte and payload). Every byte must be used.
pub fn decode_body(body: &[u8]) -> Result<Message, ProtocolError> {
    let Some((&k, payload)) = body.split_first() else {
        return Err(ProtocolError::Length(0));
    };
    if body.len() > MAX_MESSAGE {
        return Err(ProtocolError::Length(body.len()));
    }
    let mut r = R {
        b: payload,
        kind: k,
    };
    let m = match k {
        kind::HELLO => {
            if r.take(4)? != MAGIC {
                return Err(ProtocolError::BadMagic);
            }
            Message::Hello {
                version: r.u16()?,
                client: r.str()?,
            }
        }
        kind::SUBSCRIBE => {
            let n = r.u16()? as usize;
            if n > MAX_SUBSCRIBE {
                return Err(ProtocolError::TooMany {
                    what: "subscribe",
                    count: n,
                    max: MAX_SUBSCRIBE,
                });
            }
            let mut cameras = Vec::with_capacity(n.min(r.b.len() / 4));
            for _ in 0..n {
                cameras.push(r.u32()?);
            }
            Message::Subscribe { cameras }
        }
        kind::STATS_REQUEST => Message::StatsRequest,
        kind::BYE => Message::Bye,
        kind::AUTH => {
            let token = r.str()?;
            if token.len() > MAX_TOKEN {
                return Err(ProtocolError::Range("token"));
            }
            Message::Auth { token }
        }
        kind::WELCOME => {
            let version = r.u16()?;
            let server = r.str()?;
            let n = r.u16()? as usize;
            let mut cameras = Vec::with_capacity(n.min(r.b.len() / 14));
            for _ in 0..n {
                cameras.push(CameraInfo {
                    id: r.u32()?,
                    width: r.u32()?,
                    height: r.u32()?,
                    name: r.str()?,
                });
            }
            Message::Welcome {
                version,
                server,
                cameras,
            }
        }
        kind::FRAME => {
            let camera = r.u32()?;
            let seq = r.u64()?;
            let capture_ns = r.u64()?;
            let width = r.u16()?;
            let height = r.u16()?;
            let threshold = r.u32()?;
            let status = r.u16()?;
            let outcome = match r.u8()? {
                0 => WireOutcome::Corners,
                1 => WireOutcome::Dropped,
                2 => WireOutcome::Error,
                _ => return Err(ProtocolError::Range("outcome")),
            };
            let core = r.u8()?;
            let detected = r.u32()?;
            let queued_us = r.u32()?;
            let core_us = r.u32()?;
            let total_us = r.u32()?;
            let n = r.u32()? as usize;
            if n > r.b.len() / 12 {
                return Err(ProtocolError::Truncated { kind: k });
            }
            let mut corners = Vec::with_capacity(n);
            for _ in 0..n {
                corners.push((r.f32()?, r.f32()?, r.f32()?));
            }
            let note = r.str()?;
            Message::Frame(FrameMsg {
                camera,
                seq,
                capture_ns,
                width,
                height,
                threshold,
                status,
                outcome,
                core,
                detected,
                queued_us,
                core_us,
                total_us,
                corners,
                note,
            })
        }
        kind::STATS => {
            let mut v = [0u64; 7];
            for x in v.iter_mut() {
                *x = r.u64()?;
            }
            let n = r.u16()? as usize;
            let mut cores = Vec::with_capacity(n.min(r.b.len() / 15));
            for _ in 0..n {
                let id = r.u16()?;
                let frames = r.u64()?;
                let failures = r.u32()?;
                let retired = match r.u8()? {
                    0 => false,
                    1 => true,
                    _ => return Err(ProtocolError::Range("retired")),
                };
                cores.push(CoreStatsMsg {
                    id,
                    frames,
                    failures,
                    retired,
                });
            }
            Message::Stats(StatsMsg {
                submitted: v[0],
                completed: v[1],
                dropped_queue: v[2],
                dropped_consumer: v[3],
                errors: v[4],
                client_dropped: v[5],
                client_sent: v[6],
                cores,
            })
        }
        kind::LAGGED => Message::Lagged {
            dropped: r.u64()?,
            total: r.u64()?,
        },
        kind::ERROR => Message::Error {
            code: r.u16()?,
            message: r.str()?,
        },
        kind::SHUTDOWN => Message::Shutdown { reason: r.str()? },
        other => return Err(ProtocolError::UnknownType(other)),
    };
    if !r.b.is_empty() {
        return Err(ProtocolError::Trailing {
            kind: k,
            extra: r.b.len(),
        });
    }
    Ok(m)
}

/// Checks a length prefix.
pub fn check_length(n: u32) -> Result<usize, ProtocolError> {
    let n = n as usize;
    if n == 0 || n > MAX_MESSAGE {
        Err(ProtocolError::Length(n))
    } else {
        Ok(n)
    }
}

/// Decodes the first message of a buffer: `Ok(None)` if it is not all there yet,
/// else the message and the bytes it took.
pub fn decode_framed(buf: &[u8]) -> Result<Option<(Message, usize)>, ProtocolError> {
    if buf.len() < 4 {
        return Ok(None);
    }
    let n = check_length(u32::from_le_bytes(buf[..4].try_into().expect("4")))?;
    if buf.len() < 4 + n {
        return Ok(None);
    }
    Ok(Some((decode_body(&buf[4..4 + n])?, 4 + n)))
}

/// Reads one message from an async reader: `Ok(None)` at a clean end of stream. Not
/// cancel-safe (bytes read before a cancellation are lost); keep a [`MessageReader`] for that.
pub async fn read_message<Rd: tokio::io::AsyncRead + Unpin>(
    r: &mut Rd,
) -> Result<Option<Message>, ReadError> {
    MessageReader::default().next(r).await
}

/// Reads messages from a stream into a buffer that grows with the bytes that have arrived
/// (never by what a length prefix claims), so a peer that announces 1 MiB and sends 1 byte
/// costs 1 byte. Cancel-safe: what was read stays buffered for the next call.
#[derive(Debug)]
pub struct MessageReader {
    buf: Vec<u8>,
    limit: usize,
}

impl Default for MessageReader {
    fn default() -> Self {
        Self::with_limit(MAX_MESSAGE)
    }
}

impl MessageReader {
    /// A reader that refuses messages longer than `limit` (at most [`MAX_MESSAGE`]) as soon
    /// as their length prefix has arrived: the server reads clients with
    /// [`MAX_CLIENT_MESSAGE`].
    pub fn with_limit(limit: usize) -> Self {
        MessageReader {
            buf: Vec::new(),
            limit: limit.min(MAX_MESSAGE),
        }
    }

    /// The length prefix's claim, checked against the limit, once it has arrived.
    fn claimed(&self) -> Result<Option<usize>, ProtocolError> {
        if self.buf.len() < 4 {
            return Ok(None);
        }
        let n = check_length(u32::from_le_bytes(self.buf[..4].try_into().expect("4")))?;
        if n > self.limit {
            return Err(ProtocolError::TooLong {
                len: n,
                max: self.limit,
            });
        }
        Ok(Some(n))
    }

    /// The next whole message in the buffer, if there is one (no I/O).
    pub fn try_next(&mut self) -> Result<Option<Message>, ProtocolError> {
        self.claimed()?;
        match decode_framed(&self.buf)? {
            Some((m, used)) => {
                self.buf.drain(..used);
                if self.buf.capacity() > 64 * 1024 && self.buf.len() < 1024 {
                    self.buf.shrink_to(1024);
                }
                Ok(Some(m))
            }
            None => Ok(None),
        }
    }

    /// Bytes of an incomplete message held.
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    /// Reads what has arrived (at most the rest of the current message, 64 KiB at a time).
    /// `Ok(false)` at the end of the stream.
    pub async fn fill<Rd: tokio::io::AsyncRead + Unpin>(
        &mut self,
        r: &mut Rd,
    ) -> Result<bool, ReadError> {
        use tokio::io::AsyncReadExt;
        let want = match self.claimed()? {
            None => 4 - self.buf.len(),
            Some(n) => (4 + n).saturating_sub(self.buf.len()).max(1),
        };
        // Room for what is due (more only by the Vec's growth): the buffer is never much
        // larger than what arrived. `read_buf` is cancel-safe.
        self.buf.reserve(want.min(64 * 1024));
        let got = r.read_buf(&mut self.buf).await?;
        Ok(got > 0)
    }

    /// The next message, reading as needed: `Ok(None)` at a clean end of stream (one that
    /// does not cut a message).
    pub async fn next<Rd: tokio::io::AsyncRead + Unpin>(
        &mut self,
        r: &mut Rd,
    ) -> Result<Option<Message>, ReadError> {
        loop {
            if let Some(m) = self.try_next()? {
                return Ok(Some(m));
            }
            if !self.fill(r).await? {
                return if self.buf.is_empty() {
                    Ok(None)
                } else {
                    Err(ReadError::Io(std::io::ErrorKind::UnexpectedEof.into()))
                };
            }
        }
    }
}

/// Writes one message.
pub async fn write_message<Wr: tokio::io::AsyncWrite + Unpin>(
    w: &mut Wr,
    m: &Message,
) -> std::io::Result<()> {
    use tokio::io::AsyncWriteExt;
    w.write_all(&encode(m)).await
}

/// Why a message could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The connection failed.
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    /// The bytes are not a message.
    #[error("protocol: {0}")]
    Protocol(#[from] ProtocolError),
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn samples() -> Vec<Message> {
        vec![
            Message::Hello {
                version: VERSION,
                client: "vo-ü".into(),
            },
            Message::Subscribe {
                cameras: vec![0, 3, 7],
            },
            Message::StatsRequest,
            Message::Bye,
            Message::Welcome {
                version: VERSION,
                server: "harrier 0.1".into(),
                cameras: vec![CameraInfo {
                    id: 0,
                    width: 640,
                    height: 480,
                    name: "synthetic".into(),
                }],
            },
            Message::Frame(FrameMsg {
                camera: 1,
                seq: 1 << 40,
                capture_ns: 123,
                width: 640,
                height: 480,
                threshold: 5000,
                status: 1,
                outcome: WireOutcome::Corners,
                core: 4,
                detected: 9000,
                queued_us: 1,
                core_us: 2,
                total_us: 3,
                corners: vec![(1.5, 2.25, 9000.0), (100.0, 7.0, 1.0)],
                note: String::new(),
            }),
            Message::Stats(StatsMsg {
                submitted: 10,
                completed: 8,
                dropped_queue: 1,
                dropped_consumer: 0,
                errors: 1,
                client_dropped: 2,
                client_sent: 6,
                cores: vec![CoreStatsMsg {
                    id: 2,
                    frames: 4,
                    failures: 1,
                    retired: true,
                }],
            }),
            Message::Lagged {
                dropped: 3,
                total: 9,
            },
            Message::Error {
                code: code::MALFORMED,
                message: "bad".into(),
            },
            Message::Shutdown {
                reason: "SIGTERM".into(),
            },
            Message::Auth {
                token: "0123456789abcdef".into(),
            },
        ]
    }

    #[test]
    fn every_message_round_trips() {
        for m in samples() {
            let b = encode(&m);
            let (d, used) = decode_framed(&b).unwrap().unwrap();
            assert_eq!(used, b.len());
            assert_eq!(d, m);
            // Every strict prefix is incomplete, never an error or a wrong message.
            for cut in 0..b.len() {
                assert_eq!(decode_framed(&b[..cut]), Ok(None));
            }
            // Every truncated body is an error.
            let body = &b[4..];
            for cut in 1..body.len() {
                assert!(decode_body(&body[..cut]).is_err(), "{m:?} cut at {cut}");
            }
        }
    }

    #[test]
    fn malformed_inputs_are_errors() {
        assert_eq!(check_length(0), Err(ProtocolError::Length(0)));
        assert!(check_length(MAX_MESSAGE as u32 + 1).is_err());
        assert_eq!(decode_body(&[0x7f]), Err(ProtocolError::UnknownType(0x7f)));
        assert_eq!(
            decode_body(&[kind::HELLO, b'X', b'R', b'R', b'R', 1, 0, 0, 0]),
            Err(ProtocolError::BadMagic)
        );
        assert!(matches!(
            decode_body(&[kind::BYE, 0]),
            Err(ProtocolError::Trailing { .. })
        ));
        // A frame claiming 2^32-1 corners does not allocate them.
        let mut b = encode_body(&samples()[5]);
        let n_at = 1 + 4 + 8 + 8 + 2 + 2 + 4 + 2 + 1 + 1 + 4 * 4;
        b[n_at..n_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode_body(&b).is_err());
    }

    fn text() -> impl Strategy<Value = String> {
        proptest::string::string_regex("(.|\\PC){0,40}").expect("regex")
    }

    /// Every message type, with any field values the protocol allows.
    fn message() -> impl Strategy<Value = Message> {
        let camera = (any::<u32>(), any::<u32>(), any::<u32>(), text()).prop_map(
            |(id, width, height, name)| CameraInfo {
                id,
                width,
                height,
                name,
            },
        );
        let frame = (
            (
                any::<u32>(),
                any::<u64>(),
                any::<u64>(),
                any::<u16>(),
                any::<u16>(),
            ),
            (
                any::<u32>(),
                any::<u16>(),
                0u8..3,
                any::<u8>(),
                any::<u32>(),
            ),
            (any::<u32>(), any::<u32>(), any::<u32>()),
            proptest::collection::vec((any::<f32>(), any::<f32>(), any::<f32>()), 0..50),
            text(),
        )
            .prop_map(
                |(
                    (camera, seq, capture_ns, width, height),
                    (threshold, status, o, core, detected),
                    (queued_us, core_us, total_us),
                    corners,
                    note,
                )| {
                    Message::Frame(FrameMsg {
                        camera,
                        seq,
                        capture_ns,
                        width,
                        height,
                        threshold,
                        status,
                        outcome: [
                            WireOutcome::Corners,
                            WireOutcome::Dropped,
                            WireOutcome::Error,
                        ][o as usize],
                        core,
                        detected,
                        queued_us,
                        core_us,
                        total_us,
                        corners,
                        note,
                    })
                },
            );
        let core = (any::<u16>(), any::<u64>(), any::<u32>(), any::<bool>()).prop_map(
            |(id, frames, failures, retired)| CoreStatsMsg {
                id,
                frames,
                failures,
                retired,
            },
        );
        let stats = (
            proptest::array::uniform7(any::<u64>()),
            proptest::collection::vec(core, 0..8),
        )
            .prop_map(|(v, cores)| {
                Message::Stats(StatsMsg {
                    submitted: v[0],
                    completed: v[1],
                    dropped_queue: v[2],
                    dropped_consumer: v[3],
                    errors: v[4],
                    client_dropped: v[5],
                    client_sent: v[6],
                    cores,
                })
            });
        prop_oneof![
            (any::<u16>(), text()).prop_map(|(version, client)| Message::Hello { version, client }),
            proptest::collection::vec(any::<u32>(), 0..40)
                .prop_map(|cameras| Message::Subscribe { cameras }),
            Just(Message::StatsRequest),
            Just(Message::Bye),
            text().prop_map(|token| Message::Auth { token }),
            (
                any::<u16>(),
                text(),
                proptest::collection::vec(camera, 0..5)
            )
                .prop_map(|(version, server, cameras)| Message::Welcome {
                    version,
                    server,
                    cameras
                }),
            frame,
            stats,
            (any::<u64>(), any::<u64>())
                .prop_map(|(dropped, total)| Message::Lagged { dropped, total }),
            (any::<u16>(), text()).prop_map(|(code, message)| Message::Error { code, message }),
            text().prop_map(|reason| Message::Shutdown { reason }),
        ]
    }

    /// Compares as bytes: NaN scores are legal on the wire and NaN != NaN.
    fn same(a: &Message, b: &Message) -> bool {
        encode(a) == encode(b)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1000))]
        #[test]
        fn valid_messages_round_trip(m in message(), junk in proptest::collection::vec(any::<u8>(), 0..8)) {
            let b = encode(&m);
            let (d, used) = decode_framed(&b).unwrap().unwrap();
            prop_assert_eq!(used, b.len());
            prop_assert!(same(&d, &m), "{:?} became {:?}", m, d);
            if !matches!(m, Message::Frame(ref f) if f.corners.iter().any(|c| c.0.is_nan() || c.1.is_nan() || c.2.is_nan())) {
                prop_assert_eq!(&d, &m);
            }
            // Streamed in pieces with more bytes after it: the same message, the rest kept.
            let mut stream = b.clone();
            stream.extend_from_slice(&junk);
            let rt = tokio::runtime::Builder::new_current_thread().build().unwrap();
            let mut rd = MessageReader::default();
            let got = rt.block_on(rd.next(&mut &stream[..])).unwrap().unwrap();
            prop_assert!(same(&got, &m));
            prop_assert!(rd.buffered() <= junk.len());
            // Every strict prefix is incomplete, never an error.
            for cut in [0, 1, 3, 4, b.len() / 2, b.len() - 1] {
                prop_assert_eq!(decode_framed(&b[..cut.min(b.len() - 1)]), Ok(None));
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            let _ = decode_framed(&bytes);
            if let Ok(m) = decode_body(&bytes) {
                // Whatever decodes re-encodes to the same bytes.
                prop_assert_eq!(encode_body(&m), bytes);
            }
        }

        #[test]
        fn mutated_messages_never_panic(i in 0usize..10, pos in any::<usize>(), val in any::<u8>()) {
            let mut b = encode(&samples()[i]);
            let p = pos % b.len();
            b[p] = val;
            let _ = decode_framed(&b);
        }
    }
}
