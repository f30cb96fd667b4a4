//! The numbers of `hw/SPEC.md`, in one place. The RTL takes the same values as
//! parameters; changing one here is a change of the spec, and of the RTL.

/// 7-tap smoothing half of the Sobel-7 pair, `[1 6 15 20 15 6 1]` (sum 64).
pub const DERIV_SMOOTH: [i32; 7] = [1, 6, 15, 20, 15, 6, 1];
/// 7-tap derivative half of the Sobel-7 pair, `[-1 -4 -5 0 5 4 1]` (sum of |taps| 20).
pub const DERIV_DIFF: [i32; 7] = [-1, -4, -5, 0, 5, 4, 1];
/// Radius of the derivative kernels.
pub const DERIV_RADIUS: usize = 3;

/// 5-tap binomial used twice (rows, columns) for the second-moment smoothing (sum 16, 2-D sum 256).
pub const SMOOTH: [i64; 5] = [1, 4, 6, 4, 1];
/// Radius of the smoothing kernel.
pub const SMOOTH_RADIUS: usize = 2;

/// Non-max suppression window radius (5x5 window).
pub const NMS_RADIUS: usize = 2;

/// Ix, Iy are rounded by this many bits before squaring: G = rsym(I, G_SHIFT).
pub const G_SHIFT: u32 = 3;
/// Smoothed moments are rounded by this many bits: S = rsym(sum, S_SHIFT).
pub const S_SHIFT: u32 = 15;
/// The Harris response is shifted right (floor) by this many bits to make the score.
pub const R_SHIFT: u32 = 17;
/// k is Q0.16; the k·trace² product is shifted right (floor) by this many bits.
pub const K_FRAC_BITS: u32 = 16;
/// Largest legal k register value (k < 0.25).
pub const K_MAX: u32 = (1 << 14) - 1;

/// Sub-pixel offsets are in units of 1/SUBPIXEL_ONE px.
pub const SUBPIXEL_ONE: i32 = 256;
/// Sub-pixel offsets are clamped to ±SUBPIXEL_CLAMP (half a pixel).
pub const SUBPIXEL_CLAMP: i32 = 128;

/// Distance from the frame edge of the first pixel with a defined score (3 + 2).
pub const SCORE_MARGIN: usize = DERIV_RADIUS + SMOOTH_RADIUS;
/// Distance from the frame edge of the first pixel that can be a corner (its
/// 3x3 fit neighbourhood lies inside the scored region).
pub const CORNER_MARGIN: usize = SCORE_MARGIN + 1;

/// Smallest legal frame side.
pub const MIN_SIDE: u32 = 16;
/// Largest legal frame side (the RTL's MAX_WIDTH and MAX_HEIGHT defaults).
pub const MAX_SIDE: u32 = 2048;

/// Default k, 0.04 in Q0.16 (Vitis Vision maps 0.04 to the same 2621).
pub const DEFAULT_K: u32 = 2621;
/// Default score threshold (score units, see SPEC.md §4).
pub const DEFAULT_THRESHOLD: u32 = 5_000;
/// Default cap on corner records per frame.
pub const DEFAULT_MAX_CORNERS: u32 = 8192;

/// Symmetric rounding right shift: round half away from zero. Keeps `rsym(-v) == -rsym(v)`,
/// so that mirrored and rotated frames give mirrored and rotated results bit for bit.
#[inline]
pub fn rsym(v: i64, shift: u32) -> i64 {
    let half = 1i64 << (shift - 1);
    if v >= 0 {
        (v + half) >> shift
    } else {
        -((-v + half) >> shift)
    }
}

/// One part of the RTL core's latency: the `LATENCY_<name>` constant of
/// `hw/rtl/harris_latency.vh`, which the module that implements it takes as its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LatencyPart {
    /// The constant's suffix (`LATENCY_DERIV`).
    pub name: &'static str,
    /// Cycles (enabled cycles, slots, for the datapath's stages) with nothing stalled.
    pub cycles: u32,
    /// The module and what the cycles are.
    pub doc: &'static str,
}

/// The parts of [`PIPE_LATENCY`], in pipeline order: the single source of the RTL's stage
/// latencies. `hw/rtl/harris_latency.vh` is generated from this table
/// (`cargo run -p harrier-sim --example regmap -- --write`; a test fails when it has
/// drifted); the RTL modules take their latency from it and `harris_core` stops elaboration
/// unless its sum of them is [`PIPE_LATENCY`]; the co-simulation measures it.
pub const LATENCY_PARTS: [LatencyPart; 11] = [
    LatencyPart {
        name: "SKID",
        cycles: 1,
        doc: "axis_skid: an s_axis beat to the core's input register",
    },
    LatencyPart {
        name: "FRAME",
        cycles: 1,
        doc: "harris_frame: a frame's first beat waits for RUN",
    },
    LatencyPart {
        name: "FIN",
        cycles: 1,
        doc: "harris_frame: the flush slot that carries fin",
    },
    LatencyPart {
        name: "DERIV",
        cycles: 7,
        doc: "harris_deriv: Sobel-7 Ix, Iy",
    },
    LatencyPart {
        name: "PRODUCTS",
        cycles: 8,
        doc: "harris_products: G and the vertical pass of the products",
    },
    LatencyPart {
        name: "SMOOTH",
        cycles: 3,
        doc: "harris_smooth: the horizontal pass and the rounding",
    },
    LatencyPart {
        name: "SCORE",
        cycles: 11,
        doc: "harris_score: R and the region mask",
    },
    LatencyPart {
        name: "NMS",
        cycles: 10,
        doc: "harris_nms: threshold and 5x5 NMS",
    },
    LatencyPart {
        name: "FIT",
        cycles: 23,
        doc: "harris_fit: the sub-pixel fit (harris_qdiv inside)",
    },
    LatencyPart {
        name: "RECFIFO",
        cycles: 1,
        doc: "harris_recfifo: a record pushed to the FIFO's head",
    },
    LatencyPart {
        name: "SERIAL",
        cycles: 3,
        doc: "harris_serial: the head popped, then its two beats on m_axis",
    },
];

const fn latency_sum(parts: &[LatencyPart]) -> u32 {
    let mut i = 0;
    let mut s = 0;
    while i < parts.len() {
        s += parts[i].cycles;
        i += 1;
    }
    s
}

/// Cycles of the RTL (hw/rtl/harris_core.v) beyond one cycle per input slot and the
/// row of flush, when nothing stalls (SPEC.md §6), as the co-simulation measures them:
/// the sum of [`LATENCY_PARTS`]: 2 cycles from s_axis into the core (skid buffer, frame
/// start), 1 flush slot (the one that carries `fin`), 62 pipeline stages (derivatives 7,
/// products 8, smoothing 3, score 11, NMS 10, sub-pixel fit 23), and 4 from the
/// end-of-frame push to its last beat (FIFO 1, serializer 3); 69.
pub const PIPE_LATENCY: u32 = latency_sum(&LATENCY_PARTS);

/// `hw/rtl/harris_latency.vh`: [`LATENCY_PARTS`] as Verilog constants, and their sum.
pub fn verilog_latency_header() -> String {
    let mut s = String::new();
    s.push_str("// Generated from harrier-sim src/spec.rs: do not edit.\n");
    s.push_str("// Regenerate: cargo run -p harrier-sim --example regmap -- --write\n");
    s.push_str(
        "// Cycles each part of the core adds to a frame without stalls (SPEC.md §6): the modules take\n\
         // theirs from here, harris_core sums them and stops elaboration unless the sum is\n\
         // SPEC_PIPE_LATENCY (spec::PIPE_LATENCY).\n",
    );
    // (a module uses some of them)
    s.push_str("/* verilator lint_off UNUSEDPARAM */\n");
    for p in LATENCY_PARTS {
        s.push_str(&format!(
            "localparam integer LATENCY_{} = {};  // {}\n",
            p.name, p.cycles, p.doc
        ));
    }
    s.push_str(&format!(
        "localparam integer SPEC_PIPE_LATENCY = {PIPE_LATENCY};\n"
    ));
    s.push_str("/* verilator lint_on UNUSEDPARAM */\n");
    s
}

/// Cycles between the last input pixel and the end-of-frame record's last beat when
/// nothing stalls: one row of flush (the NMS window's last score row lies one row below
/// the last row the input can give) plus the pipeline latency.
pub fn tail_cycles(width: u32) -> u32 {
    width + PIPE_LATENCY
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rsym_rounds_half_away_from_zero() {
        assert_eq!(rsym(4, 3), 1);
        assert_eq!(rsym(3, 3), 0);
        assert_eq!(rsym(-4, 3), -1);
        assert_eq!(rsym(-3, 3), 0);
        assert_eq!(rsym(12, 3), 2);
        assert_eq!(rsym(-12, 3), -2);
        assert_eq!(rsym(11, 3), 1);
    }

    #[test]
    fn kernels_have_the_documented_sums() {
        assert_eq!(DERIV_SMOOTH.iter().sum::<i32>(), 64);
        assert_eq!(DERIV_DIFF.iter().map(|t| t.abs()).sum::<i32>(), 20);
        assert_eq!(SMOOTH.iter().sum::<i64>(), 16);
    }
}
