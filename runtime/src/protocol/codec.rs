//! The codec: messages to bytes and back (the length prefix, the type byte, the payload).

use super::*;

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
        Message::PatchRequest { size } => {
            w.u8(kind::PATCH_REQUEST);
            w.u8(*size);
        }
        Message::RingRequest { camera } => {
            w.u8(kind::RING_REQUEST);
            w.u32(*camera);
        }
        Message::Ring(r) => {
            w.u8(kind::RING);
            w.u32(r.camera);
            w.u16(r.slots);
            w.u32(r.slot_bytes);
            w.u32(r.frame_bytes);
        }
        Message::Patches(p) => {
            w.u8(kind::PATCHES);
            w.u32(p.camera);
            w.u64(p.seq);
            w.u8(p.size);
            w.u32(p.count() as u32);
            w.0.extend_from_slice(&p.pixels[..p.count() * p.size as usize * p.size as usize]);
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
            w.u8(f.clock as u8);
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
        kind::PATCH_REQUEST => Message::PatchRequest { size: r.u8()? },
        kind::RING_REQUEST => Message::RingRequest { camera: r.u32()? },
        kind::RING => {
            let (camera, slots, slot_bytes, frame_bytes) = (r.u32()?, r.u16()?, r.u32()?, r.u32()?);
            if slots == 0 || slots > crate::ring::MAX_SLOTS {
                return Err(ProtocolError::Range("ring slots"));
            }
            Message::Ring(RingMsg {
                camera,
                slots,
                slot_bytes,
                frame_bytes,
            })
        }
        kind::PATCHES => {
            let (camera, seq, size) = (r.u32()?, r.u64()?, r.u8()?);
            let n = r.u32()? as usize;
            if size == 0 {
                return Err(ProtocolError::Range("patch size"));
            }
            let bytes = n
                .checked_mul(size as usize * size as usize)
                .filter(|&b| b <= r.b.len())
                .ok_or(ProtocolError::Truncated { kind: k })?;
            Message::Patches(PatchesMsg {
                camera,
                seq,
                size,
                pixels: r.take(bytes)?.to_vec(),
            })
        }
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
            let clock = Clock::from_wire(r.u8()?).ok_or(ProtocolError::Range("clock"))?;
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
                clock,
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
