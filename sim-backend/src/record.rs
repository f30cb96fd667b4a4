//! The output records, byte by byte (SPEC.md §6). This is the one encoder and the one
//! decoder: the model, the device model, the driver and the Verilator bridge all use it.

/// Every record is this many bytes (two 64-bit beats on the output stream).
pub const RECORD_BYTES: usize = 16;
/// Byte 15 of a corner record.
pub const KIND_CORNER: u8 = 0xC1;
/// Byte 15 of an end-of-frame record.
pub const KIND_END: u8 = 0xEF;
/// Byte 14 of an end-of-frame record: the record-format version.
pub const FORMAT_VERSION: u8 = 1;

/// End-of-frame status flags (also STATUS bits 2..6).
pub mod flags {
    /// More corners were detected than MAX_CORNERS; the list holds the first ones in raster order.
    pub const OVERFLOW: u16 = 1 << 0;
    /// TLAST came before WIDTH x HEIGHT pixels; the rest of the frame was taken as zeros.
    pub const SHORT_FRAME: u16 = 1 << 1;
    /// No TLAST at pixel WIDTH x HEIGHT; pixels up to TLAST were dropped.
    pub const LONG_FRAME: u16 = 1 << 2;
    /// WIDTH, HEIGHT or K were illegal at frame start; the frame was dropped, no corners.
    pub const BAD_CONFIG: u16 = 1 << 3;
    /// CONTROL.SOFT_RESET abandoned the frame: the corner records before this one are a
    /// prefix of the frame's, and this record closes the output transfer (hw/SPEC.md §6).
    pub const ABORTED: u16 = 1 << 4;
    /// All flags the format defines.
    pub const ALL: u16 = OVERFLOW | SHORT_FRAME | LONG_FRAME | BAD_CONFIG | ABORTED;
}

/// One corner as the core reports it. Laid out as the record's first 12 bytes (on a
/// little-endian CPU the decoder's stores are the record's words).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(C)]
pub struct CornerRecord {
    /// Integer column of the local maximum.
    pub x: u16,
    /// Integer row of the local maximum.
    pub y: u16,
    /// Sub-pixel column offset in 1/256 px, in -128..=128.
    pub dx: i16,
    /// Sub-pixel row offset in 1/256 px, in -128..=128.
    pub dy: i16,
    /// Harris score in score units (SPEC.md §4).
    pub score: u32,
}

impl CornerRecord {
    /// Sub-pixel column, pixel (i, j)'s centre at (i, j).
    pub fn x_subpixel(&self) -> f64 {
        self.x as f64 + self.dx as f64 / 256.0
    }

    /// Sub-pixel row, pixel (i, j)'s centre at (i, j).
    pub fn y_subpixel(&self) -> f64 {
        self.y as f64 + self.dy as f64 / 256.0
    }

    /// The 16 bytes of this record.
    pub fn encode(&self) -> [u8; RECORD_BYTES] {
        let mut b = [0u8; RECORD_BYTES];
        b[0..2].copy_from_slice(&self.x.to_le_bytes());
        b[2..4].copy_from_slice(&self.y.to_le_bytes());
        b[4..6].copy_from_slice(&self.dx.to_le_bytes());
        b[6..8].copy_from_slice(&self.dy.to_le_bytes());
        b[8..12].copy_from_slice(&self.score.to_le_bytes());
        b[15] = KIND_CORNER;
        b
    }
}

/// The record that closes every frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EndOfFrame {
    /// Index of this frame: the FRAMES counter when the frame started.
    pub frame: u32,
    /// Corner records emitted before this record.
    pub corners: u32,
    /// Clock cycles from the first pixel accepted to this record (timing: not bit-exact, see SPEC.md §6).
    pub cycles: u32,
    /// [`flags`] bits.
    pub status: u16,
}

impl EndOfFrame {
    /// The 16 bytes of this record.
    pub fn encode(&self) -> [u8; RECORD_BYTES] {
        let mut b = [0u8; RECORD_BYTES];
        b[0..4].copy_from_slice(&self.frame.to_le_bytes());
        b[4..8].copy_from_slice(&self.corners.to_le_bytes());
        b[8..12].copy_from_slice(&self.cycles.to_le_bytes());
        b[12..14].copy_from_slice(&self.status.to_le_bytes());
        b[14] = FORMAT_VERSION;
        b[15] = KIND_END;
        b
    }

    /// True if the corner list was cut at MAX_CORNERS.
    pub fn overflow(&self) -> bool {
        self.status & flags::OVERFLOW != 0
    }

    /// True if the frame was closed early by SOFT_RESET (its corners are a prefix).
    pub fn aborted(&self) -> bool {
        self.status & flags::ABORTED != 0
    }
}

/// One decoded record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Record {
    /// A corner.
    Corner(CornerRecord),
    /// The end of a frame.
    End(EndOfFrame),
}

/// A frame's records, decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameRecords {
    /// The corners, in the order they came (raster order).
    pub corners: Vec<CornerRecord>,
    /// The closing record.
    pub end: EndOfFrame,
}

/// Why a byte stream is not a well-formed frame of records.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The byte count is not a whole number of records.
    #[error("{len} bytes is not a whole number of {RECORD_BYTES}-byte records")]
    Length {
        /// Bytes received.
        len: usize,
    },
    /// A record's kind byte is unknown, or its reserved bytes are not zero.
    #[error("record {index}: malformed (kind byte {kind:#04x})")]
    Malformed {
        /// Record index in the buffer.
        index: usize,
        /// Its kind byte.
        kind: u8,
    },
    /// The buffer holds no end-of-frame record.
    #[error("no end-of-frame record in {records} records")]
    NoEnd {
        /// Records seen.
        records: usize,
    },
    /// An end-of-frame record stands before the last record.
    #[error("end-of-frame record at {index}, before the last record {last}")]
    EarlyEnd {
        /// Where it stood.
        index: usize,
        /// Index of the last record.
        last: usize,
    },
    /// The end-of-frame count disagrees with the corner records present.
    #[error("end-of-frame record counts {claimed} corners, {present} present")]
    Count {
        /// Count in the end-of-frame record.
        claimed: u32,
        /// Corner records in the buffer.
        present: usize,
    },
}

/// Decodes one 16-byte record.
pub fn decode_record(b: &[u8; RECORD_BYTES], index: usize) -> Result<Record, DecodeError> {
    let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]);
    let u32_at = |o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    let malformed = DecodeError::Malformed { index, kind: b[15] };
    match b[15] {
        KIND_CORNER => {
            let dx = u16_at(4) as i16;
            let dy = u16_at(6) as i16;
            let clamp = crate::spec::SUBPIXEL_CLAMP as u16;
            if b[12..15] != [0, 0, 0] || dx.unsigned_abs() > clamp || dy.unsigned_abs() > clamp {
                return Err(malformed);
            }
            Ok(Record::Corner(CornerRecord {
                x: u16_at(0),
                y: u16_at(2),
                dx,
                dy,
                score: u32_at(8),
            }))
        }
        KIND_END => {
            let status = u16_at(12);
            if b[14] != FORMAT_VERSION || status & !flags::ALL != 0 {
                return Err(malformed);
            }
            Ok(Record::End(EndOfFrame {
                frame: u32_at(0),
                corners: u32_at(4),
                cycles: u32_at(8),
                status,
            }))
        }
        _ => Err(malformed),
    }
}

/// Decodes the bytes of one frame: corner records, then exactly one end-of-frame record
/// whose count matches. This is what the driver runs on the S2MM buffer.
pub fn decode_frame(bytes: &[u8]) -> Result<FrameRecords, DecodeError> {
    // The common case, a well-formed frame, in one pass of whole-word loads (the
    // driver's cost per frame on a Cortex-A9 is mostly this loop); anything else goes
    // the record-by-record way below, which makes the same records or the same error.
    if let Some(r) = decode_frame_fast(bytes) {
        return Ok(r);
    }
    decode_frame_checked(bytes)
}

/// A well-formed frame's records, or `None` (then [`decode_frame_checked`] says why).
///
/// The end-of-frame record first (its count against the bytes), then two tight passes
/// over the corner records, each record read as little-endian words: one that checks
/// them all, branch-free (word 3 and the sub-pixel offsets OR-ed into two flags looked at
/// once, at the end), and one that builds the vector (an exact-size `collect`, no
/// per-record capacity check). On a Cortex-A9 (armv7, qemu-arm) that is ~13 instructions
/// a record against ~35 of one pass that pushes (docs/history.md).
fn decode_frame_fast(bytes: &[u8]) -> Option<FrameRecords> {
    if bytes.len() % RECORD_BYTES != 0 || bytes.is_empty() {
        return None;
    }
    let (body, last) = bytes.split_at(bytes.len() - RECORD_BYTES);
    let n = body.len() / RECORD_BYTES;
    let end = match decode_record(last.try_into().ok()?, n).ok()? {
        Record::End(end) if end.corners as usize == n => end,
        _ => return None,
    };
    // Word 3 of a corner record: bytes 12..15 zero, byte 15 the kind.
    const CORNER_WORD3: u32 = (KIND_CORNER as u32) << 24;
    const CLAMP: i32 = crate::spec::SUBPIXEL_CLAMP;
    // |d| > CLAMP, as one unsigned compare.
    let out_of_clamp = |d: i16| ((d as i32 + CLAMP) as u32 > 2 * CLAMP as u32) as u32;
    let word =
        |c: &[u8; RECORD_BYTES], i: usize| u32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
    let (mut bad_word3, mut bad_offset) = (0u32, 0u32);
    for c in body.chunks_exact(RECORD_BYTES) {
        let c: &[u8; RECORD_BYTES] = c.try_into().ok()?;
        let (w1, w3) = (word(c, 4), word(c, 12));
        bad_word3 |= w3 ^ CORNER_WORD3;
        bad_offset |= out_of_clamp(w1 as u16 as i16) | out_of_clamp((w1 >> 16) as u16 as i16);
    }
    if (bad_word3 | bad_offset) != 0 {
        return None;
    }
    let corners = body
        .chunks_exact(RECORD_BYTES)
        .map(|c| {
            let c: &[u8; RECORD_BYTES] = c.try_into().expect("chunks_exact");
            let (w0, w1, w2) = (word(c, 0), word(c, 4), word(c, 8));
            CornerRecord {
                x: w0 as u16,
                y: (w0 >> 16) as u16,
                dx: w1 as u16 as i16,
                dy: (w1 >> 16) as u16 as i16,
                score: w2,
            }
        })
        .collect();
    Some(FrameRecords { corners, end })
}

/// [`decode_frame`] record by record: the records, or the first thing wrong.
pub fn decode_frame_checked(bytes: &[u8]) -> Result<FrameRecords, DecodeError> {
    if bytes.len() % RECORD_BYTES != 0 {
        return Err(DecodeError::Length { len: bytes.len() });
    }
    let n = bytes.len() / RECORD_BYTES;
    let mut corners = Vec::with_capacity(n.saturating_sub(1));
    for (index, chunk) in bytes.chunks_exact(RECORD_BYTES).enumerate() {
        let rec: &[u8; RECORD_BYTES] = chunk.try_into().expect("chunks_exact");
        match decode_record(rec, index)? {
            Record::Corner(c) => corners.push(c),
            Record::End(end) if index + 1 == n => {
                if end.corners as usize != corners.len() {
                    return Err(DecodeError::Count {
                        claimed: end.corners,
                        present: corners.len(),
                    });
                }
                return Ok(FrameRecords { corners, end });
            }
            Record::End(_) => return Err(DecodeError::EarlyEnd { index, last: n - 1 }),
        }
    }
    Err(DecodeError::NoEnd { records: n })
}

/// Encodes a frame's records as the core emits them.
pub fn encode_frame(corners: &[CornerRecord], end: &EndOfFrame) -> Vec<u8> {
    let mut out = Vec::with_capacity((corners.len() + 1) * RECORD_BYTES);
    for c in corners {
        out.extend_from_slice(&c.encode());
    }
    out.extend_from_slice(&end.encode());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fast_decoder_agrees_with_the_checked_one_byte_for_byte() {
        // Well-formed frames and every single-byte corruption of one: the same records
        // or the same error (the fast path gives up, the checked one says why).
        let (cs, end) = sample();
        let mut corners = vec![cs[0]; 5];
        corners[2].dx = -128;
        corners[3].dy = 128;
        corners[4].x = 0xFFFF;
        let good = encode_frame(&corners, &EndOfFrame { corners: 5, ..end });
        assert!(decode_frame_fast(&good).is_some());
        assert_eq!(decode_frame(&good), decode_frame_checked(&good));
        let mut seed = 0x9E37_79B9u32;
        for i in 0..good.len() {
            for v in [0u8, 1, 0x7F, 0x80, 0x81, 0xC1, 0xEF, 0xFF] {
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let mut b = good.clone();
                b[i] = v ^ (seed >> 24) as u8 & 1;
                assert_eq!(
                    decode_frame(&b),
                    decode_frame_checked(&b),
                    "byte {i} = {v:#x}"
                );
            }
        }
        for n in [0, 1, 15, 16, 17, good.len() - 16, good.len() - 1] {
            assert_eq!(
                decode_frame(&good[..n]),
                decode_frame_checked(&good[..n]),
                "{n} bytes"
            );
        }
        let only_end = end.encode();
        assert_eq!(decode_frame(&only_end), decode_frame_checked(&only_end));
    }

    fn sample() -> (Vec<CornerRecord>, EndOfFrame) {
        let c = CornerRecord {
            x: 0x1234,
            y: 0x0567,
            dx: -128,
            dy: 77,
            score: 0xDEAD_BEEF,
        };
        let e = EndOfFrame {
            frame: 7,
            corners: 1,
            cycles: 466_616,
            status: flags::OVERFLOW,
        };
        (vec![c], e)
    }

    #[test]
    fn layout_is_byte_exact() {
        let (c, e) = sample();
        assert_eq!(
            c[0].encode(),
            [0x34, 0x12, 0x67, 0x05, 0x80, 0xFF, 77, 0, 0xEF, 0xBE, 0xAD, 0xDE, 0, 0, 0, 0xC1]
        );
        assert_eq!(
            e.encode(),
            [7, 0, 0, 0, 1, 0, 0, 0, 0xB8, 0x1E, 0x07, 0, 1, 0, 1, 0xEF]
        );
    }

    #[test]
    fn round_trip() {
        let (c, e) = sample();
        let bytes = encode_frame(&c, &e);
        let f = decode_frame(&bytes).unwrap();
        assert_eq!(f.corners, c);
        assert_eq!(f.end, e);
    }

    #[test]
    fn malformed_streams_are_rejected() {
        let (c, e) = sample();
        let bytes = encode_frame(&c, &e);
        assert_eq!(
            decode_frame(&bytes[..31]),
            Err(DecodeError::Length { len: 31 })
        );
        assert_eq!(
            decode_frame(&bytes[..16]),
            Err(DecodeError::NoEnd { records: 1 })
        );
        let mut twice = e.encode().to_vec();
        twice.extend_from_slice(&bytes);
        assert!(matches!(
            decode_frame(&twice),
            Err(DecodeError::EarlyEnd { index: 0, .. })
        ));
        let mut bad = bytes.clone();
        bad[15] = 0x42;
        assert!(matches!(
            decode_frame(&bad),
            Err(DecodeError::Malformed { index: 0, .. })
        ));
        let mut wrong_count = bytes.clone();
        wrong_count[16 + 4] = 5;
        assert!(matches!(
            decode_frame(&wrong_count),
            Err(DecodeError::Count { claimed: 5, .. })
        ));
        let mut big_dx = bytes;
        big_dx[4..6].copy_from_slice(&200i16.to_le_bytes());
        assert!(decode_frame(&big_dx).is_err());
    }
}
