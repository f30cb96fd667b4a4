//! The AXI-Lite register map of one Harris core: the single source of truth. The Verilog
//! decode constants (`hw/rtl/harris_regs.vh`) and the table in `hw/SPEC.md` are generated
//! from this table (`cargo run -p harrier-sim --example regmap -- --write`), and a test
//! fails when either has drifted.

use crate::spec;

/// How software may access a register.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read-only: writes are ignored.
    Ro,
    /// Read-write.
    Rw,
    /// Read, and write 1 to clear individual bits.
    Rw1c,
}

impl Access {
    fn name(self) -> &'static str {
        match self {
            Access::Ro => "RO",
            Access::Rw => "RW",
            Access::Rw1c => "RW1C",
        }
    }
}

/// A bit field of a register.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// Upper-case name, used in the Verilog constants.
    pub name: &'static str,
    /// Lowest bit.
    pub lsb: u32,
    /// Width in bits.
    pub width: u32,
    /// Access of this field.
    pub access: Access,
    /// What it means.
    pub doc: &'static str,
}

impl Field {
    /// The mask of this field in place.
    pub const fn mask(&self) -> u32 {
        (((1u64 << self.width) - 1) << self.lsb) as u32
    }

    /// Extracts the field from a register value.
    pub const fn get(&self, reg: u32) -> u32 {
        (reg & self.mask()) >> self.lsb
    }
}

/// One 32-bit register.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Register {
    /// Upper-case name.
    pub name: &'static str,
    /// Byte offset in the core's 4 KiB window.
    pub offset: u32,
    /// Value after reset.
    pub reset: u32,
    /// Its fields; bits in no field read as zero and ignore writes.
    pub fields: &'static [Field],
    /// What it holds.
    pub doc: &'static str,
}

impl Register {
    /// Its value after reset in a build with the per-cell grid (`grid`) or without: CAPS
    /// differs by CAPS.GRID, every other register is the same.
    pub fn reset_in(&self, grid: bool) -> u32 {
        if grid && self.offset == offset::CAPS {
            self.reset | CAPS_GRID
        } else {
            self.reset
        }
    }

    /// Bits that a write can change (RW fields).
    pub fn write_mask(&self) -> u32 {
        self.fields
            .iter()
            .filter(|f| f.access == Access::Rw)
            .fold(0, |m, f| m | f.mask())
    }

    /// Bits that a 1 written clears (RW1C fields).
    pub fn clear_mask(&self) -> u32 {
        self.fields
            .iter()
            .filter(|f| f.access == Access::Rw1c)
            .fold(0, |m, f| m | f.mask())
    }

    /// The field with this name.
    pub fn field(&self, name: &str) -> Option<&'static Field> {
        self.fields.iter().find(|f| f.name == name)
    }
}

const fn f(name: &'static str, lsb: u32, width: u32, access: Access, doc: &'static str) -> Field {
    Field {
        name,
        lsb,
        width,
        access,
        doc,
    }
}

use Access::{Ro, Rw, Rw1c};

/// The value of the ID register: ASCII "HARR".
pub const ID_VALUE: u32 = 0x4841_5252;
/// Register-map version (VERSION register): major 1, minor 0, patch 0.
pub const VERSION_VALUE: u32 = 0x0001_0000;
/// Size of one core's register window in bytes; unmapped offsets read 0 and ignore writes.
pub const WINDOW_BYTES: u32 = 0x1000;

/// CAPS as the default build reports it: Sobel-7, binomial-5, 5x5 NMS, 8 sub-pixel bits,
/// logarithmic NMS, no per-cell grid.
pub const CAPS_VALUE: u32 = 7 | (5 << 8) | (5 << 16) | (8 << 24) | (1 << 28);
/// CAPS.GRID: the build has the per-cell grid (`harris_core #(.GRID(1))`, and the device
/// model); a manifest for such a build lists `CAPS_VALUE | CAPS_GRID`.
pub const CAPS_GRID: u32 = 1 << 29;
/// MAX_SIZE of the default build.
pub const MAX_SIZE_VALUE: u32 = spec::MAX_SIDE | (spec::MAX_SIDE << 16);

/// The register map.
pub const REGISTERS: &[Register] = &[
    Register {
        name: "ID",
        offset: 0x00,
        reset: ID_VALUE,
        fields: &[f("ID", 0, 32, Ro, "constant 0x48415252, ASCII \"HARR\"")],
        doc: "identity",
    },
    Register {
        name: "VERSION",
        offset: 0x04,
        reset: VERSION_VALUE,
        fields: &[
            f("PATCH", 0, 8, Ro, "patch"),
            f("MINOR", 8, 8, Ro, "minor: compatible additions"),
            f(
                "MAJOR",
                16,
                16,
                Ro,
                "major: the driver refuses a major it does not know",
            ),
        ],
        doc: "register-map and record-format version",
    },
    Register {
        name: "CAPS",
        offset: 0x08,
        reset: CAPS_VALUE,
        fields: &[
            f("DERIV_SIZE", 0, 8, Ro, "derivative kernel size (7)"),
            f("SMOOTH_SIZE", 8, 8, Ro, "smoothing kernel size (5)"),
            f("NMS_SIZE", 16, 8, Ro, "NMS window size (5)"),
            f("SUBPIXEL_BITS", 24, 4, Ro, "fraction bits of dx, dy (8)"),
            f(
                "NMS_LOG",
                28,
                1,
                Ro,
                "1: logarithmic NMS built, 0: factored",
            ),
            f(
                "GRID",
                29,
                1,
                Ro,
                "1: the per-cell grid built (GRID register, §5b), 0: GRID reads 0",
            ),
        ],
        doc: "what this build computes",
    },
    Register {
        name: "MAX_SIZE",
        offset: 0x0C,
        reset: MAX_SIZE_VALUE,
        fields: &[
            f("MAX_WIDTH", 0, 16, Ro, "largest WIDTH (line-buffer depth)"),
            f("MAX_HEIGHT", 16, 16, Ro, "largest HEIGHT"),
        ],
        doc: "frame-size limits of this build",
    },
    Register {
        name: "CONTROL",
        offset: 0x10,
        reset: 0,
        fields: &[
            f(
                "ENABLE",
                0,
                1,
                Rw,
                "1: accept frames (s_axis_tready may rise)",
            ),
            f("IRQ_EN", 1, 1, Rw, "1: irq follows STATUS.DONE"),
            f(
                "SOFT_RESET",
                2,
                1,
                Rw,
                "write 1: abandon the frame in flight, empty the pipeline; reads 0",
            ),
            f(
                "CLEAR_COUNTERS",
                3,
                1,
                Rw,
                "write 1: zero FRAMES and SIZE_ERRORS; reads 0",
            ),
        ],
        doc: "control (SOFT_RESET and CLEAR_COUNTERS self-clear)",
    },
    Register {
        name: "STATUS",
        offset: 0x14,
        reset: 0,
        fields: &[
            f("BUSY", 0, 1, Ro, "a frame is in flight"),
            f(
                "DONE",
                1,
                1,
                Rw1c,
                "an end-of-frame record was sent; write 1 to clear",
            ),
            f(
                "OVERFLOW",
                2,
                1,
                Ro,
                "last frame: corner list cut at MAX_CORNERS",
            ),
            f("SHORT_FRAME", 3, 1, Ro, "last frame: TLAST early"),
            f("LONG_FRAME", 4, 1, Ro, "last frame: TLAST late"),
            f(
                "BAD_CONFIG",
                5,
                1,
                Ro,
                "last frame: WIDTH, HEIGHT or K illegal",
            ),
            f(
                "ABORTED",
                6,
                1,
                Ro,
                "last frame: closed early by SOFT_RESET",
            ),
        ],
        doc: "status; bits 2..6 are the last end-of-frame record's flags",
    },
    Register {
        name: "WIDTH",
        offset: 0x18,
        reset: 0,
        fields: &[f("WIDTH", 0, 16, Rw, "pixels per line, 16..=MAX_WIDTH")],
        doc: "frame width, latched at frame start",
    },
    Register {
        name: "HEIGHT",
        offset: 0x1C,
        reset: 0,
        fields: &[f("HEIGHT", 0, 16, Rw, "lines per frame, 16..=MAX_HEIGHT")],
        doc: "frame height, latched at frame start",
    },
    Register {
        name: "THRESHOLD",
        offset: 0x20,
        reset: spec::DEFAULT_THRESHOLD,
        fields: &[f(
            "THRESHOLD",
            0,
            32,
            Rw,
            "corner iff score > THRESHOLD (score units)",
        )],
        doc: "score threshold, latched at frame start",
    },
    Register {
        name: "K",
        offset: 0x24,
        reset: spec::DEFAULT_K,
        fields: &[f(
            "K",
            0,
            16,
            Rw,
            "Harris k, Q0.16; values above 16383 (k >= 0.25) are BAD_CONFIG",
        )],
        doc: "Harris k, latched at frame start",
    },
    Register {
        name: "MAX_CORNERS",
        offset: 0x28,
        reset: spec::DEFAULT_MAX_CORNERS,
        fields: &[f(
            "MAX_CORNERS",
            0,
            32,
            Rw,
            "corner records per frame at most",
        )],
        doc: "corner cap, latched at frame start",
    },
    Register {
        name: "FRAMES",
        offset: 0x2C,
        reset: 0,
        fields: &[f(
            "FRAMES",
            0,
            32,
            Ro,
            "end-of-frame records sent since reset or CLEAR_COUNTERS",
        )],
        doc: "frame counter",
    },
    Register {
        name: "CORNERS",
        offset: 0x30,
        reset: 0,
        fields: &[f("CORNERS", 0, 32, Ro, "corner records of the last frame")],
        doc: "last frame's corner count",
    },
    Register {
        name: "DETECTED",
        offset: 0x34,
        reset: 0,
        fields: &[f(
            "DETECTED",
            0,
            32,
            Ro,
            "corners found in the last frame before the cap",
        )],
        doc: "last frame's corner count before MAX_CORNERS",
    },
    Register {
        name: "CYCLES",
        offset: 0x38,
        reset: 0,
        fields: &[f(
            "CYCLES",
            0,
            32,
            Ro,
            "cycles of the last frame (as its end-of-frame record)",
        )],
        doc: "last frame's cycle count",
    },
    Register {
        name: "SIZE_ERRORS",
        offset: 0x3C,
        reset: 0,
        fields: &[f(
            "SIZE_ERRORS",
            0,
            32,
            Ro,
            "frames with SHORT_FRAME or LONG_FRAME since reset or CLEAR_COUNTERS",
        )],
        doc: "size-error counter",
    },
    Register {
        name: "GRID",
        offset: 0x40,
        reset: 0,
        fields: &[
            f(
                "COLS",
                0,
                5,
                Rw,
                "cell columns, 1..=16; 0: no grid (the first MAX_CORNERS in raster order)",
            ),
            f("ROWS", 8, 5, Rw, "cell rows, 1..=16 (with COLS != 0)"),
            f(
                "PER_CELL",
                16,
                4,
                Rw,
                "corners kept a cell, 1..=8; out of range with COLS != 0: BAD_CONFIG",
            ),
        ],
        doc: "per-cell selection (SPEC.md §5b), latched at frame start; a build without it reads 0",
    },
];

/// The register with this name.
pub fn by_name(name: &str) -> Option<&'static Register> {
    REGISTERS.iter().find(|r| r.name == name)
}

/// The register at this offset.
pub fn by_offset(offset: u32) -> Option<&'static Register> {
    REGISTERS.iter().find(|r| r.offset == offset)
}

/// Named offsets, for code that wants constants.
pub mod offset {
    #![allow(missing_docs)]
    pub const ID: u32 = 0x00;
    pub const VERSION: u32 = 0x04;
    pub const CAPS: u32 = 0x08;
    pub const MAX_SIZE: u32 = 0x0C;
    pub const CONTROL: u32 = 0x10;
    pub const STATUS: u32 = 0x14;
    pub const WIDTH: u32 = 0x18;
    pub const HEIGHT: u32 = 0x1C;
    pub const THRESHOLD: u32 = 0x20;
    pub const K: u32 = 0x24;
    pub const MAX_CORNERS: u32 = 0x28;
    pub const FRAMES: u32 = 0x2C;
    pub const CORNERS: u32 = 0x30;
    pub const DETECTED: u32 = 0x34;
    pub const CYCLES: u32 = 0x38;
    pub const SIZE_ERRORS: u32 = 0x3C;
    pub const GRID: u32 = 0x40;
}

/// Named bits of CONTROL and STATUS.
pub mod bits {
    #![allow(missing_docs)]
    pub const CONTROL_ENABLE: u32 = 1 << 0;
    pub const CONTROL_IRQ_EN: u32 = 1 << 1;
    pub const CONTROL_SOFT_RESET: u32 = 1 << 2;
    pub const CONTROL_CLEAR_COUNTERS: u32 = 1 << 3;
    pub const STATUS_BUSY: u32 = 1 << 0;
    pub const STATUS_DONE: u32 = 1 << 1;
    /// STATUS bits 2..5 are the end-of-frame flags shifted left by this.
    pub const STATUS_FLAGS_SHIFT: u32 = 2;
}

/// `hw/rtl/harris_regs.vh`: Verilog constants for the decode.
pub fn verilog_header() -> String {
    let mut s = String::new();
    s.push_str("// Generated from harrier-sim src/regs.rs: do not edit.\n");
    s.push_str("// Regenerate: cargo run -p harrier-sim --example regmap -- --write\n");
    s.push_str(&format!(
        "localparam [31:0] HARRIS_ID_VALUE = 32'h{ID_VALUE:08x};\n"
    ));
    s.push_str(&format!(
        "localparam [31:0] HARRIS_VERSION_VALUE = 32'h{VERSION_VALUE:08x};\n"
    ));
    for r in REGISTERS {
        s.push_str(&format!(
            "localparam [11:0] REG_{} = 12'h{:03x};\n",
            r.name, r.offset
        ));
        s.push_str(&format!(
            "localparam [31:0] REG_{}_RESET = 32'h{:08x};\n",
            r.name, r.reset
        ));
        for fl in r.fields.iter().filter(|fl| fl.width < 32) {
            s.push_str(&format!(
                "localparam integer {}_{}_LSB = {};\nlocalparam integer {}_{}_WIDTH = {};\n",
                r.name, fl.name, fl.lsb, r.name, fl.name, fl.width
            ));
        }
    }
    s
}

/// The register table of `hw/SPEC.md`.
pub fn markdown_table() -> String {
    let mut s = String::from("| offset | register | reset | bits | field | access | meaning |\n|---|---|---|---|---|---|---|\n");
    for r in REGISTERS {
        for (i, fl) in r.fields.iter().enumerate() {
            let bits = if fl.width == 1 {
                format!("{}", fl.lsb)
            } else {
                format!("{}:{}", fl.lsb + fl.width - 1, fl.lsb)
            };
            let (off, name, reset) = if i == 0 {
                (
                    format!("0x{:02X}", r.offset),
                    r.name.to_string(),
                    format!("0x{:08X}", r.reset),
                )
            } else {
                (String::new(), String::new(), String::new())
            };
            s.push_str(&format!(
                "| {off} | {name} | {reset} | {bits} | {} | {} | {} |\n",
                fl.name,
                fl.access.name(),
                fl.doc.replace('|', "\\|")
            ));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_are_unique_aligned_and_match_the_constants() {
        for (i, a) in REGISTERS.iter().enumerate() {
            assert_eq!(a.offset % 4, 0);
            assert!(a.offset < WINDOW_BYTES);
            for b in &REGISTERS[i + 1..] {
                assert_ne!(a.offset, b.offset, "{} and {}", a.name, b.name);
            }
            let mut seen = 0u32;
            for fl in a.fields {
                assert_eq!(seen & fl.mask(), 0, "{}.{} overlaps", a.name, fl.name);
                seen |= fl.mask();
            }
            assert_eq!(
                a.reset & !seen,
                0,
                "{} reset sets bits outside fields",
                a.name
            );
        }
        let named = [
            ("ID", offset::ID),
            ("VERSION", offset::VERSION),
            ("CAPS", offset::CAPS),
            ("MAX_SIZE", offset::MAX_SIZE),
            ("CONTROL", offset::CONTROL),
            ("STATUS", offset::STATUS),
            ("WIDTH", offset::WIDTH),
            ("HEIGHT", offset::HEIGHT),
            ("THRESHOLD", offset::THRESHOLD),
            ("K", offset::K),
            ("MAX_CORNERS", offset::MAX_CORNERS),
            ("FRAMES", offset::FRAMES),
            ("CORNERS", offset::CORNERS),
            ("DETECTED", offset::DETECTED),
            ("CYCLES", offset::CYCLES),
            ("SIZE_ERRORS", offset::SIZE_ERRORS),
            ("GRID", offset::GRID),
        ];
        assert_eq!(named.len(), REGISTERS.len());
        for (name, off) in named {
            assert_eq!(by_name(name).unwrap().offset, off, "{name}");
        }
        let status = by_name("STATUS").unwrap();
        assert_eq!(status.clear_mask(), bits::STATUS_DONE);
        assert_eq!(
            status.field("OVERFLOW").unwrap().lsb,
            bits::STATUS_FLAGS_SHIFT
        );
        let control = by_name("CONTROL").unwrap();
        assert_eq!(
            control.field("SOFT_RESET").unwrap().mask(),
            bits::CONTROL_SOFT_RESET
        );
    }
}
