//! `harrier selftest`: one built-in frame through every core of a board, its records
//! compared byte for byte with harrier-sim's (the end-of-frame record's cycle count, a
//! timing field, left out as SPEC.md §6 says), one line per core.

use std::fmt;

use harrier_sim::record::RECORD_BYTES;
use harrier_sim::{model, Config};

use crate::board::Board;

/// The built-in frame: 160x120, bright squares and a checkerboard patch on a ramp, so
/// that every core sees corners with sub-pixel offsets and a range of scores.
pub fn frame() -> (Config, Vec<u8>) {
    let (w, h) = (160usize, 120usize);
    let mut px = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut v = 20 + (x / 8) as u8;
            if (12..44).contains(&x) && (14..40).contains(&y) {
                v = 210;
            }
            if (70..100).contains(&x)
                && (50..90).contains(&y)
                && ((x - 70) / 10 + (y - 50) / 10) % 2 == 0
            {
                v = 180;
            }
            if (120..150).contains(&x) && (20..36).contains(&y) {
                v = 140 + (y as u8 % 5);
            }
            px[y * w + x] = v;
        }
    }
    (Config::new(w as u32, h as u32).with_threshold(1000), px)
}

/// One core's result.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CoreCheck {
    /// The core's name.
    pub name: String,
    /// True if the records were harrier-sim's.
    pub ok: bool,
    /// What was seen (corners and bytes, the first difference, or the driver's error).
    pub detail: String,
}

/// Every core's result.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SelftestReport {
    /// In board order.
    pub cores: Vec<CoreCheck>,
}

impl SelftestReport {
    /// True if every core matched.
    pub fn passed(&self) -> bool {
        !self.cores.is_empty() && self.cores.iter().all(|c| c.ok)
    }
}

impl fmt::Display for SelftestReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for c in &self.cores {
            writeln!(
                f,
                "{:<8} {:<4} {}",
                c.name,
                if c.ok { "ok" } else { "FAIL" },
                c.detail
            )?;
        }
        write!(
            f,
            "{}/{} cores bit-exact with harrier-sim",
            self.cores.iter().filter(|c| c.ok).count(),
            self.cores.len()
        )
    }
}

/// The bytes compared: every corner record, and the end record without its cycles.
fn comparable(bytes: &[u8]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    if b.len() >= RECORD_BYTES {
        let end = b.len() - RECORD_BYTES;
        b[end + 8..end + 12].fill(0);
    }
    b
}

/// Runs the built-in frame through every core still on the board.
pub fn run(board: &mut Board) -> SelftestReport {
    let (cfg, px) = frame();
    let mut cores = Vec::new();
    for i in 0..board.len() {
        let Some(core) = board.core_mut(i) else {
            continue;
        };
        let name = core.name().to_string();
        let check = (|| {
            core.configure(&cfg)?;
            let frame_no = core.counters().frames;
            let got = core.run_frame_report(&px)?;
            let want = model::run_frame(&px, &cfg, frame_no);
            let got_bytes = comparable(&harrier_sim::record::encode_frame(
                &got.records.corners,
                &got.records.end,
            ));
            let want_bytes = comparable(&want.bytes());
            Ok::<_, crate::DriverError>(match first_difference(&got_bytes, &want_bytes) {
                None => (
                    true,
                    format!(
                        "{} corners, {} record bytes identical",
                        want.corners.len(),
                        got.s2mm_bytes
                    ),
                ),
                Some(at) => (
                    false,
                    format!(
                        "records differ from harrier-sim at byte {at} (record {}): {} bytes, harrier-sim {}",
                        at / RECORD_BYTES,
                        got_bytes.len(),
                        want_bytes.len()
                    ),
                ),
            })
        })();
        let (ok, detail) = check.unwrap_or_else(|e| (false, format!("error: {e}")));
        cores.push(CoreCheck { name, ok, detail });
    }
    SelftestReport { cores }
}

fn first_difference(a: &[u8], b: &[u8]) -> Option<usize> {
    a.iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .or((a.len() != b.len()).then(|| a.len().min(b.len())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_frame_has_corners() {
        let (cfg, px) = frame();
        let out = model::run_frame(&px, &cfg, 0);
        assert!(out.corners.len() >= 8, "{}", out.corners.len());
        assert!(!out.end.overflow());
    }
}
