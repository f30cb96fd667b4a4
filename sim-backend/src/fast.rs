//! The fast path of the model (issue 12): the same function as [`crate::model::stages`] +
//! [`crate::model::corners_of`], bit for bit, computed the way the hardware does it.
//!
//! Rows stream through small ring buffers (five rows of products, five of scores) that stay
//! in L1/L2 instead of whole-frame planes; each stage is one pass over a row with the
//! kernels' symmetry folded in (`s[0](a0+a6) + s[1](a1+a5) + ...`), in the narrowest
//! widths SPEC.md §3 allows: the vertical Sobel pass in i16 (|vs| <= 64·255), the moments
//! and products in i32 (|G|² < 2^31), only the smoothing sums in i64 (< 2^39). The loops
//! are written over equal-length slices so the compiler drops the bounds checks and
//! vectorises them; [`Level`] picks an AVX-512 or AVX2 build of the same code at run time,
//! and names the NEON build of the Zynq (armv7 built with `+neon`, `.cargo/config.toml`).
//! NMS and the
//! sub-pixel fit run only at pixels whose score is above the threshold.
//!
//! The clear implementation in [`crate::model`] stays the oracle: `tests/fast.rs` compares
//! the two on the photos, random and adversarial frames, at every [`Level`].

use crate::grid::Gate;
use crate::locator::{self, Dedupe, Locator};
use crate::model::{fit_terms, subpixel_offsets};
use crate::record::CornerRecord;
use crate::spec::{self, DERIV_DIFF as D, DERIV_SMOOTH as S, SMOOTH as B};

// The folds below rely on the kernels' symmetry: smoothing taps symmetric, derivative
// taps antisymmetric with a zero centre (a different kernel is a change of this file).
const _: () = {
    let mut i = 0;
    while i < 7 {
        assert!(S[i] == S[6 - i] && D[i] == -D[6 - i]);
        i += 1;
    }
    let mut i = 0;
    while i < 5 {
        assert!(B[i] == B[4 - i]);
        i += 1;
    }
    assert!(spec::DERIV_RADIUS == 3 && spec::SMOOTH_RADIUS == 2 && spec::NMS_RADIUS == 2);
};

/// The instruction sets one build of the fast path is compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// The target's baseline (SSE2 on x86-64, plain ARMv7 on the Zynq): always available.
    Portable,
    /// x86 AVX2.
    Avx2,
    /// x86 AVX-512 (F, BW, DQ, VL).
    Avx512,
    /// 32-bit ARM with NEON, the Zynq-7000's Cortex-A9: available when the whole build is
    /// compiled for NEON (stable Rust has no per-function NEON on 32-bit ARM, so on such a
    /// build [`Level::Portable`] is the same NEON code).
    Neon,
}

impl Level {
    /// The levels this CPU can run, the portable one first.
    pub fn available() -> Vec<Level> {
        [Level::Portable, Level::Avx2, Level::Avx512, Level::Neon]
            .into_iter()
            .filter(|l| l.is_available())
            .collect()
    }

    /// The fastest level this CPU can run.
    pub fn best() -> Level {
        *Level::available().last().expect("the portable level")
    }

    /// Whether this CPU can run the level.
    pub fn is_available(self) -> bool {
        match self {
            Level::Portable => true,
            Level::Neon => cfg!(harrier_neon),
            #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
            Level::Avx2 => std::is_x86_feature_detected!("avx2"),
            #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
            Level::Avx512 => {
                std::is_x86_feature_detected!("avx512f")
                    && std::is_x86_feature_detected!("avx512bw")
                    && std::is_x86_feature_detected!("avx512dq")
                    && std::is_x86_feature_detected!("avx512vl")
            }
            #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
            _ => false,
        }
    }
}

/// The corners of a frame of `w * h` pixels (legal size, `k <= K_MAX`) in raster order:
/// at most `cap` records, and the count found before the cap (DETECTED).
pub fn corners(
    pixels: &[u8],
    w: usize,
    h: usize,
    threshold: u32,
    k: u32,
    cap: usize,
) -> (Vec<CornerRecord>, usize) {
    corners_at(Level::best(), pixels, w, h, threshold, k, cap)
}

/// [`corners`] computed by the build for `level`.
///
/// # Panics
/// If the CPU cannot run `level`, or the frame is smaller than 16x16 or not `w * h` pixels.
pub fn corners_at(
    level: Level,
    pixels: &[u8],
    w: usize,
    h: usize,
    threshold: u32,
    k: u32,
    cap: usize,
) -> (Vec<CornerRecord>, usize) {
    corners_in(
        &mut Scratch::default(),
        level,
        pixels,
        w,
        h,
        threshold,
        k,
        cap,
    )
}

/// The row buffers of the fast path (~170 bytes a column), kept by a caller that runs many
/// frames so that a frame allocates nothing but its corner list ([`corners_in`]).
#[derive(Debug, Default)]
pub struct Scratch {
    vs: Vec<i16>,
    vd: Vec<i16>,
    prod: Vec<i32>,
    v: Vec<i32>,
    score: Vec<i32>,
    win: Vec<u8>,
}

impl Scratch {
    /// Sizes every buffer for width `w`, all zeros (entries outside a stage's region must
    /// stay zero, SPEC.md §2): allocates only when `w` is wider than any frame before.
    fn reset(&mut self, w: usize) {
        fn zeros<T: Copy + Default>(b: &mut Vec<T>, n: usize) {
            b.clear();
            b.resize(n, T::default());
        }
        zeros(&mut self.vs, w);
        zeros(&mut self.vd, w);
        zeros(&mut self.prod, PLANES * 5 * w);
        zeros(&mut self.v, PLANES * w);
        zeros(&mut self.score, 5 * w);
        zeros(&mut self.win, w);
    }
}

/// [`corners_at`] with the buffers of `scratch` (the same result, bit for bit).
///
/// # Panics
/// As [`corners_at`].
#[allow(clippy::too_many_arguments)]
pub fn corners_in(
    scratch: &mut Scratch,
    level: Level,
    pixels: &[u8],
    w: usize,
    h: usize,
    threshold: u32,
    k: u32,
    cap: usize,
) -> (Vec<CornerRecord>, usize) {
    corners_located_in(
        scratch,
        level,
        pixels,
        w,
        h,
        threshold,
        k,
        cap,
        Locator::Fit,
    )
}

/// [`corners_in`] with the sub-pixel position from `locator`: with [`Locator::Forstner`]
/// the same as [`crate::model::corners_located`], bit for bit (the blended sums taken at each
/// corner straight from the pixels, [`locator::sums_blended_at`]).
///
/// # Panics
/// As [`corners_at`].
#[allow(clippy::too_many_arguments)]
pub fn corners_located_in(
    scratch: &mut Scratch,
    level: Level,
    pixels: &[u8],
    w: usize,
    h: usize,
    threshold: u32,
    k: u32,
    cap: usize,
    locator: Locator,
) -> (Vec<CornerRecord>, usize) {
    let gate = Gate::global(threshold);
    corners_gated_in(scratch, level, pixels, w, h, &gate, k, cap, locator)
}

/// [`corners_located_in`] with the threshold of every pixel from `gate` (a grid's cells,
/// hw/SPEC.md §5b): the same as [`crate::model::stages_gated`]'s maxima, bit for bit.
///
/// # Panics
/// As [`corners_at`].
#[allow(clippy::too_many_arguments)]
pub fn corners_gated_in(
    scratch: &mut Scratch,
    level: Level,
    pixels: &[u8],
    w: usize,
    h: usize,
    gate: &Gate,
    k: u32,
    cap: usize,
    locator: Locator,
) -> (Vec<CornerRecord>, usize) {
    assert!(
        level.is_available(),
        "{level:?} is not available on this CPU"
    );
    assert!(w >= spec::MIN_SIDE as usize && h >= spec::MIN_SIDE as usize);
    assert_eq!(pixels.len(), w * h, "pixel count");
    let mut out = Out {
        gate: gate.clone(),
        cap,
        corners: Vec::new(),
        detected: 0,
        scratch: std::mem::take(scratch),
        locator,
        dedupe: Dedupe::default(),
    };
    out.scratch.reset(w);
    match level {
        Level::Portable | Level::Neon => pipeline(pixels, w, h, k, &mut out),
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `is_available` checked above that the CPU has the features these builds
        // are compiled for.
        Level::Avx2 => unsafe { pipeline_avx2(pixels, w, h, k, &mut out) },
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: as above.
        Level::Avx512 => unsafe { pipeline_avx512(pixels, w, h, k, &mut out) },
        #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
        _ => unreachable!("only the portable and NEON levels exist off x86"),
    }
    *scratch = out.scratch;
    (out.corners, out.detected)
}

#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
#[target_feature(enable = "avx2")]
fn pipeline_avx2(p: &[u8], w: usize, h: usize, k: u32, out: &mut Out) {
    pipeline(p, w, h, k, out)
}

#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
#[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vl")]
fn pipeline_avx512(p: &[u8], w: usize, h: usize, k: u32, out: &mut Out) {
    pipeline(p, w, h, k, out)
}

struct Out {
    /// The threshold of every pixel (one, or a grid's cells).
    gate: Gate,
    cap: usize,
    corners: Vec<CornerRecord>,
    detected: usize,
    /// The row buffers, taken by [`pipeline`] for the frame.
    scratch: Scratch,
    /// The sub-pixel estimator.
    locator: Locator,
    /// The Förstner locator's dedupe (unused by the fit).
    dedupe: Dedupe,
}

/// Ring slot of a row (five rows live at a time).
#[inline(always)]
fn slot(row: usize) -> usize {
    row % 5
}

/// `spec::rsym` without a branch: `(v + 2^(s−1) − [v < 0]) >> s` (arithmetic shift).
#[inline(always)]
fn rsym32(v: i32, s: u32) -> i32 {
    (v + (1 << (s - 1)) - (v < 0) as i32) >> s
}

/// The whole frame, one row of each stage per step. At step `t` the product row `t`, the
/// score row `t − 2` and the NMS row `t − 4` are made; each reads only rows already made.
#[inline(always)]
fn pipeline(p: &[u8], w: usize, h: usize, k: u32, out: &mut Out) {
    // Rings of five rows; entries outside a stage's region stay zero (SPEC.md §2).
    let mut scratch = std::mem::take(&mut out.scratch);
    let Scratch {
        vs,
        vd,
        prod,
        v,
        score,
        win,
    } = &mut scratch;
    for t in 3..=h - 3 {
        if t < h - 3 {
            sobel_columns(p, w, t, vs, vd);
            let mut planes = prod
                .chunks_exact_mut(5 * w)
                .map(|r| &mut r[slot(t) * w..][..w]);
            let planes: [&mut [i32]; PLANES] =
                std::array::from_fn(|_| planes.next().expect("plane"));
            products(vs, vd, planes);
        }
        let ys = t - 2;
        if (5..h - 5).contains(&ys) {
            for (ring, v) in prod.chunks_exact(5 * w).zip(v.chunks_exact_mut(w)) {
                smooth_columns(ring, w, ys, v);
            }
            let o = slot(ys) * w;
            score_row(v, w, k, &mut score[o..o + w]);
        } else if ys == h - 5 {
            // The first row below the scored region: zeros for the last NMS rows.
            let o = slot(ys) * w;
            score[o..o + w].fill(0);
        }
        if t >= 10 && t - 4 < h - 6 {
            nms_row(p, score, w, t - 4, win, out);
        }
    }
    out.scratch = scratch;
}

/// The products are smoothed in two i32 halves instead of one i64: `P = hi·2^15 + lo`
/// (`hi = P >> 15`, `0 <= lo < 2^15`), so `Σ = 2^15·Σhi + Σlo` with |Σhi| < 256·2^16 and
/// Σlo < 256·2^15, and `rsym(Σ, 15)` is put together from the two sums ([`join`]). Planes:
/// xx hi, xx lo, yy hi, yy lo, xy hi, xy lo.
const PLANES: usize = 6;
const SPLIT: u32 = spec::S_SHIFT;
const LO: i32 = (1 << SPLIT) - 1;
// The halves' sums fit i32: 256·2^(31−SPLIT) and 256·2^SPLIT below 2^31.
const _: () = assert!(SPLIT >= 9 && SPLIT <= 22);

/// `rsym(2^15·hi + lo, 15)` for the sums of the halves: with `c = hi + (lo >> 15)` and
/// `l = lo & (2^15 − 1)` the value is `2^15·c + l`, negative exactly when `c` is, so
/// `rsym = c + ((l + 2^14 − [c < 0]) >> 15)`.
#[inline(always)]
fn join(hi: i32, lo: i32) -> i32 {
    let c = hi + (lo >> SPLIT);
    c + (((lo & LO) + (1 << (SPLIT - 1)) - (c < 0) as i32) >> SPLIT)
}

/// The vertical Sobel pass for moment row `y`: `vs = Σ s[j] p`, `vd = Σ d[j] p` over rows
/// y−3..=y+3. |vs| <= 64·255, |vd| <= 10·255: i16.
#[inline(always)]
fn sobel_columns(p: &[u8], w: usize, y: usize, vs: &mut [i16], vd: &mut [i16]) {
    let row = |j: usize| &p[(y + j - 3) * w..][..w];
    let (r0, r1, r2, r3, r4, r5, r6) = (row(0), row(1), row(2), row(3), row(4), row(5), row(6));
    let (vs, vd) = (&mut vs[..w], &mut vd[..w]);
    let s = S.map(|v| v as i16);
    let d = D.map(|v| v as i16);
    for x in 0..w {
        let a = [r0[x], r1[x], r2[x], r3[x], r4[x], r5[x], r6[x]].map(i16::from);
        vs[x] = s[0] * (a[0] + a[6]) + s[1] * (a[1] + a[5]) + s[2] * (a[2] + a[4]) + s[3] * a[3];
        vd[x] = d[6] * (a[6] - a[0]) + d[5] * (a[5] - a[1]) + d[4] * (a[4] - a[2]);
    }
}

/// The horizontal Sobel pass, G = rsym(I, 3), the products and their halves, for x in 3..w−3.
#[inline(always)]
fn products(vs: &[i16], vd: &[i16], planes: [&mut [i32]; PLANES]) {
    let w = vs.len();
    let n = w - 6;
    let (s0, s1, s2, s4, s5, s6) = (
        &vs[0..n],
        &vs[1..n + 1],
        &vs[2..n + 2],
        &vs[4..n + 4],
        &vs[5..n + 5],
        &vs[6..n + 6],
    );
    let (d0, d1, d2, d3, d4, d5, d6) = (
        &vd[0..n],
        &vd[1..n + 1],
        &vd[2..n + 2],
        &vd[3..n + 3],
        &vd[4..n + 4],
        &vd[5..n + 5],
        &vd[6..n + 6],
    );
    let [xh, xl, yh, yl, ch, cl] = planes.map(|p| &mut p[3..3 + n]);
    let (s, d) = (S, D);
    for x in 0..n {
        let i = |v: i16| v as i32;
        let ix = d[6] * (i(s6[x]) - i(s0[x]))
            + d[5] * (i(s5[x]) - i(s1[x]))
            + d[4] * (i(s4[x]) - i(s2[x]));
        let iy = s[0] * (i(d0[x]) + i(d6[x]))
            + s[1] * (i(d1[x]) + i(d5[x]))
            + s[2] * (i(d2[x]) + i(d4[x]))
            + s[3] * i(d3[x]);
        let (gx, gy) = (rsym32(ix, spec::G_SHIFT), rsym32(iy, spec::G_SHIFT));
        let (pxx, pyy, pxy) = (gx * gx, gy * gy, gx * gy); // < 2^31 (SPEC.md §3)
        (xh[x], xl[x]) = (pxx >> SPLIT, pxx & LO);
        (yh[x], yl[x]) = (pyy >> SPLIT, pyy & LO);
        (ch[x], cl[x]) = (pxy >> SPLIT, pxy & LO);
    }
}

/// The vertical binomial pass over rows y−2..=y+2 of one plane's ring, for x in 3..w−3.
#[inline(always)]
fn smooth_columns(ring: &[i32], w: usize, y: usize, v: &mut [i32]) {
    let row = |j: usize| &ring[slot(y + j - 2) * w + 3..][..w - 6];
    let (q0, q1, q2, q3, q4) = (row(0), row(1), row(2), row(3), row(4));
    let b = B.map(|t| t as i32);
    for (x, v) in v[3..w - 3].iter_mut().enumerate() {
        *v = b[0] * (q0[x] + q4[x]) + b[1] * (q1[x] + q3[x]) + b[2] * q2[x];
    }
}

/// The horizontal binomial pass of the six planes, S = rsym(Σ, 15) and the score, for x in
/// 5..w−5.
#[inline(always)]
fn score_row(v: &[i32], w: usize, k: u32, out: &mut [i32]) {
    let n = w - 10;
    // Tap i of plane p for centre x (from column 5) is taps[p][i][x].
    let taps: [[&[i32]; 5]; PLANES] =
        std::array::from_fn(|p| std::array::from_fn(|i| &v[p * w + 3 + i..][..n]));
    let out = &mut out[5..5 + n];
    let b = B.map(|t| t as i32);
    let sm = |t: &[&[i32]; 5], x: usize| {
        b[0] * (t[0][x] + t[4][x]) + b[1] * (t[1][x] + t[3][x]) + b[2] * t[2][x]
    };
    for (x, o) in out.iter_mut().enumerate() {
        let sxx = join(sm(&taps[0], x), sm(&taps[1], x));
        let syy = join(sm(&taps[2], x), sm(&taps[3], x));
        let sxy = join(sm(&taps[4], x), sm(&taps[5], x));
        *o = score_fast(sxx, syy, sxy, k);
    }
}

/// NMS (SPEC.md §5, the raster-order tie rule) and the fit for the corners of row `y`,
/// reading score rows y−2..=y+2 of the ring. The test runs branch-free over the row (the
/// factored form: the maxima before and after the centre), then only the winners are fitted.
#[inline(always)]
fn nms_row(p: &[u8], ring: &[i32], w: usize, y: usize, win: &mut [u8], out: &mut Out) {
    let m = spec::CORNER_MARGIN;
    let n = w - 2 * m;
    // Row j of the window, from column m − 2: tap (j, i) of centre x is rows[j][x + i].
    let rows: [&[i32]; 5] = std::array::from_fn(|j| &ring[slot(y + j - 2) * w + m - 2..][..n + 4]);
    let [r0, r1, r2, r3, r4] = rows;
    let t = out.gate.min().min(i32::MAX as u32) as i32; // a score > i32::MAX cannot exist
    let win = &mut win[..n];
    let max5 = |r: &[i32], x: usize| r[x].max(r[x + 1]).max(r[x + 2]).max(r[x + 3]).max(r[x + 4]);
    for x in 0..n {
        let s = r2[x + 2];
        let before = max5(r0, x).max(max5(r1, x)).max(r2[x]).max(r2[x + 1]);
        let after = max5(r3, x).max(max5(r4, x)).max(r2[x + 3]).max(r2[x + 4]);
        win[x] = ((s > t) & (before < s) & (after <= s)) as u8;
    }
    const CHUNK: usize = 32;
    for (ci, chunk) in win.chunks(CHUNK).enumerate() {
        if chunk.iter().fold(0, |a, &f| a | f) == 0 {
            continue;
        }
        for (i, _) in chunk.iter().enumerate().filter(|(_, &f)| f != 0) {
            let x = ci * CHUNK + i;
            let s = r2[x + 2];
            if s as i64 <= out.gate.at(x + m, y) as i64 {
                continue; // above the lowest threshold, not its cell's
            }
            if out.locator == Locator::Forstner {
                let mut nb = [0i32; 9];
                for j in 0..3 {
                    nb[3 * j..3 * j + 3].copy_from_slice(&rows[j + 1][x + 1..x + 4]);
                }
                let fit = subpixel_offsets(s, &fit_terms(&nb, 3, 4));
                let xc = x + m;
                let sums = locator::sums_blended_at(p, w, y * w + xc, fit);
                let ((rx, ry, dx, dy), off) = locator::locate(xc, y, &sums, fit);
                if out.dedupe.keep(xc, y, off) {
                    out.detected += 1;
                    if out.corners.len() < out.cap {
                        out.corners.push(CornerRecord {
                            x: rx,
                            y: ry,
                            dx,
                            dy,
                            score: s as u32, // > THRESHOLD >= 0
                        });
                    }
                }
                continue;
            }
            out.detected += 1;
            if out.corners.len() < out.cap {
                let mut nb = [0i32; 9];
                for j in 0..3 {
                    nb[3 * j..3 * j + 3].copy_from_slice(&rows[j + 1][x + 1..x + 4]);
                }
                let (dx, dy) = subpixel_offsets(s, &fit_terms(&nb, 3, 4));
                out.corners.push(CornerRecord {
                    x: (x + m) as u16,
                    y: y as u16,
                    dx,
                    dy,
                    score: s as u32, // > THRESHOLD >= 0
                });
            }
        }
    }
}

/// [`score_of`] with only widening 32x32→64-bit multiplies (one instruction a lane in
/// SSE2/AVX2/AVX-512, where a 64x64 multiply is several): Sxx, Syy < 2^24, |Sxy| < 2^25,
/// T < 2^25, so T² < 2^50 = A·2^32 + B and ⌊k·T²/2^16⌋ = k·A·2^16 + ⌊k·B/2^16⌋ exactly.
#[inline(always)]
fn score_fast(sxx: i32, syy: i32, sxy: i32, k: u32) -> i32 {
    let mul = |a: u32, b: u32| a as u64 * b as u64;
    let (a, c, b) = (sxx as u32, syy as u32, sxy.unsigned_abs());
    let t = a + c;
    let t2 = mul(t, t);
    let kt = (mul(k, (t2 >> 32) as u32) << 16) + (mul(k, t2 as u32) >> spec::K_FRAC_BITS);
    let r = mul(a, c) as i64 - mul(b, b) as i64 - kt as i64;
    (r >> spec::R_SHIFT) as i32 // |score| < 2^31 (SPEC.md §3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::score_of;

    #[test]
    fn score_fast_is_score_of_over_the_legal_range() {
        let s = 13_004_500i32; // the bound of Sxx, Syy, |Sxy| (SPEC.md §3)
        let edges = [0, 1, 2, 3, 1 << 12, 65_535, 65_536, 1 << 20, s - 1, s];
        let ks = [0, 1, 2621, 8192, spec::K_MAX];
        for &a in &edges {
            for &c in &edges {
                for &b in &edges {
                    for &k in &ks {
                        for b in [b, -b] {
                            assert_eq!(
                                score_fast(a, c, b, k),
                                score_of(a, c, b, k),
                                "{a} {c} {b} {k}"
                            );
                        }
                    }
                }
            }
        }
        // A pseudo-random sweep (xorshift) over the whole legal box.
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = |m: u64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x % m
        };
        for _ in 0..200_000 {
            let (a, c) = (next(s as u64 + 1) as i32, next(s as u64 + 1) as i32);
            let b = next(2 * s as u64 + 1) as i32 - s;
            let k = next(spec::K_MAX as u64 + 1) as u32;
            assert_eq!(
                score_fast(a, c, b, k),
                score_of(a, c, b, k),
                "{a} {c} {b} {k}"
            );
        }
    }

    #[test]
    fn the_halves_join_to_rsym() {
        // Every split of sums over the whole range of Σ (SPEC.md §3: |Σ| < 2^39).
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..200_000 {
            // 256 products, each split into halves, summed: the hi and lo sums of Σ.
            let hi = (next() % (1 << 25)) as i32 - (1 << 24);
            let lo = (next() % (1 << 23)) as i32;
            let sum = ((hi as i64) << SPLIT) + lo as i64;
            assert_eq!(join(hi, lo) as i64, spec::rsym(sum, SPLIT), "{hi} {lo}");
        }
        for hi in -70..70 {
            for lo in (0..1 << 17)
                .step_by(97)
                .chain([0, 1, LO, LO + 1, 1 << 14, (1 << 14) - 1])
            {
                let sum = ((hi as i64) << SPLIT) + lo as i64;
                assert_eq!(join(hi, lo) as i64, spec::rsym(sum, SPLIT), "{hi} {lo}");
            }
        }
    }

    #[test]
    fn branchless_rsym_is_rsym() {
        for s in [3u32, 15] {
            for v in (-70_000i64..70_000).chain([i32::MIN as i64 / 2, i32::MAX as i64 / 2]) {
                assert_eq!(rsym32(v as i32, s) as i64, spec::rsym(v, s), "{v} >> {s}");
            }
        }
    }
}
