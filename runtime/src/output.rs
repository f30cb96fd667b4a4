//! The files `harrier run` writes: JSON lines, or the compact binary corner file.
//!
//! The binary file (`docs/protocol.md`, "Corner files") is the 8 bytes `HRRF 1 0 0 0`
//! then, per frame, a `u32` length and that many bytes: the frame's source (`u16` byte
//! count and UTF-8) and then a protocol Frame message body (type byte `0x82` and payload),
//! with the timings and the core id zeroed so that the file is the same for any thread
//! count.

use std::io::Write;

use crate::protocol::{self, FrameMsg, Message, ProtocolError};
use crate::result::FrameResult;

/// The first bytes of a corner file.
pub const FILE_MAGIC: [u8; 8] = *b"HRRF\x01\x00\x00\x00";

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
                m.capture_ns = 0;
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
    if bytes.len() < 8 || bytes[..8] != FILE_MAGIC {
        return Err(ProtocolError::BadMagic);
    }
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
        match protocol::decode_body(&rec[2 + sl..])? {
            Message::Frame(f) => out.push((src, f)),
            _ => return Err(ProtocolError::Range("record type")),
        }
    }
    Ok(out)
}
