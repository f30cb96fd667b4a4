//! The files `harrier run` writes: JSON lines, or the compact binary corner file.
//!
//! The binary file (`docs/protocol.md`, "Corner files") is the 8 bytes `HRRF 2 0 0 0`
//! then, per frame, a `u32` length and that many bytes: the frame's source (`u16` byte
//! count and UTF-8) and then a protocol Frame message body (type byte `0x82` and payload),
//! with the timings and the core id zeroed so that the file is the same for any thread
//! count. The capture time and its clock are kept: they belong to the frame. Files of
//! version 1 (no clock, the capture time zeroed) are still read.

use std::io::Write;

use crate::protocol::{self, FrameMsg, Message, ProtocolError};
use crate::result::FrameResult;

/// The first bytes of a corner file (file version 2: protocol 2's Frame body).
pub const FILE_MAGIC: [u8; 8] = *b"HRRF\x02\x00\x00\x00";
/// The first bytes of a version-1 file (protocol 1's Frame body: no clock byte).
const FILE_MAGIC_V1: [u8; 8] = *b"HRRF\x01\x00\x00\x00";
/// Where a protocol-2 Frame body has its clock byte: after the type byte, camera, seq and
/// capture time.
const CLOCK_AT: usize = 1 + 4 + 8 + 8;

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OutputFormat {
    /// One JSON object per line: `harrier detect --format json`'s fields plus `source`,
    /// `seq` and `camera`.
    Jsonl,
    /// The compact binary corner file.
    Bin,
}

/// Writes results in a format.
#[derive(Debug)]
pub struct ResultWriter<W: Write> {
    w: W,
    format: OutputFormat,
}

impl<W: Write> ResultWriter<W> {
    /// Starts a file (writes the header of a binary file).
    pub fn new(mut w: W, format: OutputFormat) -> std::io::Result<Self> {
        if format == OutputFormat::Bin {
            w.write_all(&FILE_MAGIC)?;
        }
        Ok(ResultWriter { w, format })
    }

    /// Writes one frame.
    pub fn write(&mut self, r: &FrameResult) -> std::io::Result<()> {
        match self.format {
            OutputFormat::Jsonl => {
                self.w.write_all(r.to_json_line().as_bytes())?;
                self.w.write_all(b"\n")
            }
            OutputFormat::Bin => {
                let mut m = FrameMsg::from_result(r);
                m.queued_us = 0;
                m.core_us = 0;
                m.total_us = 0;
                m.core = 255;
                let body = protocol::encode_body(&Message::Frame(m));
                let mut src = r.source.clone();
                src.truncate(u16::MAX as usize);
                while !r.source.is_char_boundary(src.len()) {
                    src.pop();
                }
                let len = 2 + src.len() + body.len();
                self.w.write_all(&(len as u32).to_le_bytes())?;
                self.w.write_all(&(src.len() as u16).to_le_bytes())?;
                self.w.write_all(src.as_bytes())?;
                self.w.write_all(&body)
            }
        }
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.w.flush()?;
        Ok(self.w)
    }
}

/// Reads a binary corner file back: `(source, frame)` per record.
pub fn read_corner_file(bytes: &[u8]) -> Result<Vec<(String, FrameMsg)>, ProtocolError> {
    let v1 = match bytes.get(..8) {
        Some(m) if m == FILE_MAGIC => false,
        Some(m) if m == FILE_MAGIC_V1 => true,
        _ => return Err(ProtocolError::BadMagic),
    };
    let mut rest = &bytes[8..];
    let mut out = Vec::new();
    while !rest.is_empty() {
        if rest.len() < 4 {
            return Err(ProtocolError::Truncated { kind: 0 });
        }
        let n = u32::from_le_bytes(rest[..4].try_into().expect("4")) as usize;
        let rec = rest
            .get(4..4 + n)
            .ok_or(ProtocolError::Truncated { kind: 0 })?;
        rest = &rest[4 + n..];
        if rec.len() < 2 {
            return Err(ProtocolError::Truncated { kind: 0 });
        }
        let sl = u16::from_le_bytes([rec[0], rec[1]]) as usize;
        let src = rec
            .get(2..2 + sl)
            .ok_or(ProtocolError::Truncated { kind: 0 })?;
        let src = String::from_utf8(src.to_vec()).map_err(|_| ProtocolError::Utf8)?;
        let body = &rec[2 + sl..];
        let decoded = if v1 {
            // Version 1 had no clock (and zeroed the time): read it as clock 0, none.
            let at = CLOCK_AT.min(body.len());
            protocol::decode_body(&[&body[..at], &[0], &body[at..]].concat())?
        } else {
            protocol::decode_body(body)?
        };
        match decoded {
            Message::Frame(f) => out.push((src, f)),
            _ => return Err(ProtocolError::Range("record type")),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::Clock;
    use crate::protocol::WireOutcome;

    fn frame(capture_ns: u64, clock: Clock) -> FrameMsg {
        FrameMsg {
            camera: 0,
            seq: 7,
            capture_ns,
            clock,
            width: 96,
            height: 64,
            threshold: 5000,
            status: 0,
            outcome: WireOutcome::Corners,
            core: 255,
            detected: 2,
            queued_us: 0,
            core_us: 0,
            total_us: 0,
            corners: vec![(10.5, 20.25, 99.0), (30.0, 40.0, 7.0)],
            note: String::new(),
        }
    }

    fn file(magic: [u8; 8], body: &[u8]) -> Vec<u8> {
        let mut f = magic.to_vec();
        f.extend_from_slice(&(2 + 3 + body.len() as u32).to_le_bytes());
        f.extend_from_slice(&3u16.to_le_bytes());
        f.extend_from_slice(b"a#7");
        f.extend_from_slice(body);
        f
    }

    #[test]
    fn both_file_versions_read_back() {
        let m = frame(103_699_000, Clock::Sequence);
        let body = protocol::encode_body(&Message::Frame(m.clone()));
        assert_eq!(
            read_corner_file(&file(FILE_MAGIC, &body)).unwrap(),
            vec![("a#7".to_string(), m.clone())]
        );
        // Version 1: the same body without its clock byte, the time zeroed.
        let mut v1 = body.clone();
        assert_eq!(v1.remove(CLOCK_AT), Clock::Sequence as u8);
        v1[CLOCK_AT - 8..CLOCK_AT].fill(0);
        assert_eq!(
            read_corner_file(&file(FILE_MAGIC_V1, &v1)).unwrap(),
            vec![("a#7".to_string(), frame(0, Clock::None))]
        );
        // A version-1 body read as version 2 is malformed, not silently shifted.
        assert!(read_corner_file(&file(FILE_MAGIC, &v1)).is_err());
        let mut v3 = FILE_MAGIC;
        v3[4] = 3;
        assert_eq!(
            read_corner_file(&file(v3, &body)),
            Err(ProtocolError::BadMagic)
        );
    }
}
