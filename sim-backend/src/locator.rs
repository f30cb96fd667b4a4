//! The corner locator (issue 20): where the edges meet, not where the Harris response peaks.
//!
//! With the 7x7 Sobel and the 5x5 window the response of an L-corner peaks 1.5–2.3 px
//! inside it, and the 3x3 fit refines that peak, not the corner. Förstner's estimator puts
//! the corner at the point `q` that is closest, in the least-squares sense, to the lines
//! through every pixel `p` of a window orthogonal to the gradient `g` there:
//! `q = (Σ w g gᵀ)⁻¹ Σ w g gᵀ p` (one step of what OpenCV's `cornerSubPix` iterates).
//! It is evaluated at every corner the NMS emits, in a 9x9 window that follows the fit's
//! sub-pixel peak (the blend below).
//!
//! Everything is integer, with the widths stated (hw/SPEC.md §5a), and made for the PL:
//!
//! - `g` is the 3x3 Sobel of the 8-bit pixels (exact, `|gx|, |gy| <= 4·255 = 1020`: s11);
//!   a narrower derivative than the detector's Sobel-7 keeps the blurred tip of the corner
//!   (which pulls the estimate inwards) small.
//! - The weights are a ring, `W(u, v) = p(u)·p(v) − q(u)·q(v)` on `u, v = −4..=4` with
//!   `p = [3 6 7 6 5 6 7 6 3]`, `q = [3 4 0 −3 −5 −3 0 4 3]` (the rank-2 integer approximation
//!   of the distance from the centre, cut at 4.5 px): zero at the centre, where the tip is,
//!   up to 50 at 3–4 px, 0 at the window's corners, `W >= 0`, `ΣW = 2392`. The mean vertex
//!   error on the bench's polygon scenes: 0.171 px with the separable `(4 + |u|)(4 + |v|)`
//!   of the first version, 0.094 with the ring (the float ring 0.093), 0.091 with the blend.
//! - The sums are position-weighted convolutions of the three products `Pxx = gx²`,
//!   `Pxy = gx·gy`, `Pyy = gy²` (u20, s21, u20): with `Wu = u·W`, `Wv = v·W`,
//!   `a = Σ W Pxx`, `b = Σ W Pxy`, `c = Σ W Pyy` (u32, s33, u32: `2392 · 1020² < 2^32`),
//!   `r1 = Σ Wu Pxx + Σ Wv Pxy`, `r2 = Σ Wu Pxy + Σ Wv Pyy` (s35: `2 · Σ|u|W · 1020² < 2^34`,
//!   `Σ|u|W = 4774`). Each weight is two separable terms, so each sum is two of the
//!   paraboloid fit's kind of factored convolution (ten column passes, fourteen row passes:
//!   [`crate::model::locator_sums`]) at one pixel per clock.
//! - The blend: a window fixed on the NMS pixel moves by a whole pixel when that pixel does,
//!   and the estimate jumps with it (measured on the bench's shift scene: 0.090 px against
//!   the fit's 0.051). So the sums of the 3x3 pixels around the NMS pixel are blended with
//!   the quadratic B-spline taps of the fit's sub-pixel peak, a window that moves smoothly
//!   with the corner (0.038 px): with the fit's offset `o` (1/256 px) rounded to 1/16 px,
//!   `d = sign(o)·⌊(|o| + 8)/16⌋` (−8..=8; 1/256 measured the same), the taps of the pixels
//!   at −1, 0, +1 are `(8 − d)², 384 − 2d², (8 + d)²` (sum 512, 9 bits), the blended sum is
//!   `Σ_ij Bx(i)·By(j)·S(x + i, y + j)` with each anchor's `r` taken about the NMS pixel
//!   (`r1 + i·a + j·b`, `r2 + i·b + j·c`), exact: a, c < 2^50, b s51, r s53 (`2^18` times
//!   the sums' bounds, `|r| + |a| + |b| < 2^34`). It is Förstner with the 11x11 kernel
//!   `W ⊛ (Bx ⊗ By)`, rank 2 again ([`sums_blended_at`] computes it so).
//! - The blended sums are rounded by `s = max(0, bitlen(a + c) − 17)` bits (`rsym`, as the fit's),
//!   so `a', c' < 2^17`, `|b'| <= 2^16`, `|r'| < 7.5·2^17 + 1 < 2^20` (s21: the blended
//!   kernel is `>= 0` and reaches 5 px, so `|r1| <= 5a + 5|b| <= 7.5(a + c)`): the
//!   multiplies are 17x21, 18x21, 17x17 and 18x18 (one DSP48E1 each),
//!   `den = a'c' − b'²` (u34, > 0 for a corner), `num_x = c'·r1' − b'·r2'`,
//!   `num_y = a'·r2' − b'·r1'` (s40).
//! - The offset of the located point from the NMS pixel, in 1/256 px, is
//!   `sign(num) · ⌊(512·|num| + den) / (2·den)⌋` (the fit's rounding); it is used when
//!   `den > 0` and both offsets are within the window (`|off| <= 4·256`); otherwise the
//!   corner keeps the fit's position. A non-restoring divider like `harris_qdiv.v` with 11
//!   quotient bits (bit 10: more than 4 px, saturated) gives both, one after the other.
//!
//! The record format is the fit's (hw/SPEC.md §6): `(x, y)` is the pixel nearest the located
//! point and `dx, dy` (1/256 px, −128..=128) the rest, so every decoder reads it unchanged.
//!
//! X-corners (a checkerboard's): the NMS can keep several maxima around one crossing (the
//! score has four equal peaks there when the crossing is between pixels); their located
//! points coincide. A corner whose located point is within 1 px in both axes
//! (`|Δ| <= 256`) of an earlier kept corner's whose NMS pixel is within the 9x9 window
//! (`|Δx|, |Δy| <= 4`, before it in raster order) is dropped ([`Dedupe`]).

use crate::spec::rsym;

/// Which estimator gives a corner's sub-pixel position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Locator {
    /// The 3x3 paraboloid fit of the Harris score (hw/SPEC.md §5): the RTL's.
    #[default]
    Fit,
    /// Förstner's estimator where the edges meet, with the X-corner dedupe (this module).
    /// Not in the RTL: the rtl and fpga backends locate on the host ([`relocate`]).
    Forstner,
}

impl Locator {
    /// The name in configs and on the command line (`fit`, `forstner`).
    pub fn name(self) -> &'static str {
        match self {
            Locator::Fit => "fit",
            Locator::Forstner => "forstner",
        }
    }
}

impl std::str::FromStr for Locator {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "fit" => Ok(Locator::Fit),
            "forstner" => Ok(Locator::Forstner),
            _ => Err(format!("unknown locator '{s}': expected fit or forstner")),
        }
    }
}

impl std::fmt::Display for Locator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Radius of the locator's window (9x9).
pub const RADIUS: usize = 4;
/// The ring's first separable term, `p(u)`, `u = −4..=4`.
pub const RING_P: [i64; 2 * RADIUS + 1] = [3, 6, 7, 6, 5, 6, 7, 6, 3];
/// The ring's second separable term, `q(u)` (subtracted).
pub const RING_Q: [i64; 2 * RADIUS + 1] = [3, 4, 0, -3, -5, -3, 0, 4, 3];

/// The window's weight at offset `(u, v)` from its centre, `p(u)p(v) − q(u)q(v)`.
#[inline]
pub const fn weight(u: isize, v: isize) -> i64 {
    let (i, j) = (
        (u + RADIUS as isize) as usize,
        (v + RADIUS as isize) as usize,
    );
    RING_P[i] * RING_P[j] - RING_Q[i] * RING_Q[j]
}

/// Bits the sums keep before the solve (`a' + c' < 2^17`).
pub const SOLVE_BITS: u32 = 17;
/// The located point may move at most this far from the NMS pixel, in 1/256 px (the window).
pub const MAX_OFFSET: i64 = RADIUS as i64 * 256;
/// Dedupe: located points this close (1/256 px, both axes) are one corner.
pub const DEDUPE_DIST: i32 = 256;
/// Dedupe: only corners whose NMS pixels are this close (both axes) are compared.
pub const DEDUPE_WINDOW: i32 = RADIUS as i32;
/// Border: the 3x3 Sobel is defined for `1 <= x < W−1`; the window reaches 4 more.
pub const MARGIN: usize = RADIUS + 1;
// The blend reads the sums one pixel further out: MARGIN + 1 <= CORNER_MARGIN.
const _: () = assert!(MARGIN < crate::spec::CORNER_MARGIN);
/// The blend's step: the fit's offset is rounded to 1/16 px.
pub const BLEND_STEP: i32 = 16;
/// The blend's taps sum to this (`2·16²`).
pub const BLEND_SUM: i64 = 512;

/// The seven window sums at one corner (widths in the module's notes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sums {
    /// Σ W gx² (u32).
    pub a: i64,
    /// Σ W gx·gy (s33).
    pub b: i64,
    /// Σ W gy² (u32).
    pub c: i64,
    /// Σ Wu gx² + Σ Wv gx·gy (s35).
    pub r1: i64,
    /// Σ Wu gx·gy + Σ Wv gy² (s35).
    pub r2: i64,
}

/// The 3x3 Sobel at pixel `i` of a `w`-wide frame (inside `1 <= x < W−1`, `1 <= y < H−1`):
/// exact, s11.
#[inline]
pub fn sobel3(p: &[u8], w: usize, i: usize) -> (i32, i32) {
    let at = |d: isize| p[(i as isize + d) as usize] as i32;
    let w = w as isize;
    let gx = (at(-w + 1) - at(-w - 1)) + 2 * (at(1) - at(-1)) + (at(w + 1) - at(w - 1));
    let gy = (at(w - 1) - at(-w - 1)) + 2 * (at(w) - at(-w)) + (at(w + 1) - at(-w + 1));
    (gx, gy)
}

/// The sums at pixel `i` straight from the pixels, tap by tap (what the fast path does at
/// each corner; [`crate::model::locator_sums`] computes them factored).
#[inline]
pub fn sums_at(p: &[u8], w: usize, i: usize) -> Sums {
    window_sums(p, w, i, RADIUS as isize, weight)
}

/// The widest window [`window_sums`] takes: the blended kernel's 11 taps a side.
const MAX_TAPS: usize = 2 * RADIUS + 3;

/// The sums at pixel `i` over the `(2r + 1)²` window of `kernel(u, v)`, row by row: each
/// row's gradients and weights in 32-bit tables, then five dot products a row (`kv` terms
/// from the row's sums times `v`). Integer sums in another order: the same values exactly.
#[inline]
fn window_sums(
    p: &[u8],
    w: usize,
    i: usize,
    r: isize,
    kernel: impl Fn(isize, isize) -> i64,
) -> Sums {
    let n = (2 * r + 1) as usize;
    assert!(n <= MAX_TAPS, "a {n}-tap window");
    // Every factor fits 32 bits (|k| < 2^25, |u·k| < 2^28, products <= 1020²), so each
    // product is one 32x32 -> 64-bit multiply-accumulate (an A9's SMLAL, NEON's VMLAL).
    let dot =
        |a: &[i32], b: &[i32]| -> i64 { a.iter().zip(b).map(|(&x, &y)| x as i64 * y as i64).sum() };
    let mut s = Sums::default();
    for v in -r..=r {
        // The row's first tap, and the three pixel rows of its Sobels, n + 2 wide.
        let centre = (i as isize + v * w as isize - r) as usize;
        let row = |d: isize| &p[(centre as isize + d * w as isize - 1) as usize..][..n + 2];
        let (up, mid, down) = (row(-1), row(0), row(1));
        let (mut k, mut ku) = ([0i32; MAX_TAPS], [0i32; MAX_TAPS]);
        let (mut pxx, mut pxy, mut pyy) = ([0i32; MAX_TAPS], [0i32; MAX_TAPS], [0i32; MAX_TAPS]);
        for j in 0..n {
            let u = j as isize - r;
            let kj = i32::try_from(kernel(u, v)).expect("a window weight fits 32 bits");
            let at = |q: &[u8], o: usize| q[j + o] as i32;
            let gx = (at(up, 2) - at(up, 0))
                + 2 * (at(mid, 2) - at(mid, 0))
                + (at(down, 2) - at(down, 0));
            let gy = (at(down, 0) - at(up, 0))
                + 2 * (at(down, 1) - at(up, 1))
                + (at(down, 2) - at(up, 2));
            (k[j], ku[j]) = (kj, u as i32 * kj);
            (pxx[j], pxy[j], pyy[j]) = (gx * gx, gx * gy, gy * gy);
        }
        let (k, ku) = (&k[..n], &ku[..n]);
        let (b, c) = (dot(k, &pxy[..n]), dot(k, &pyy[..n]));
        s.a += dot(k, &pxx[..n]);
        s.b += b;
        s.c += c;
        s.r1 += dot(ku, &pxx[..n]) + v as i64 * b;
        s.r2 += dot(ku, &pxy[..n]) + v as i64 * c;
    }
    s
}

/// The blend's taps for the pixels at −1, 0, +1 from the NMS pixel, for the fit's offset
/// `o` (1/256 px, −128..=128): the quadratic B-spline at `d/16`, scaled by 512.
#[inline]
pub fn blend_taps(o: i16) -> [i64; 3] {
    let step = BLEND_STEP as i64;
    let o = o as i64;
    let d = o.signum() * ((o.abs() + step / 2) / step);
    let half = step / 2;
    [
        (half - d).pow(2),
        3 * step * step / 2 - 2 * d * d,
        (half + d).pow(2),
    ]
}

/// The blended sums from the unblended ones of the 3x3 pixels around the NMS pixel
/// (`nb[3·(j+1) + (i+1)]` at `(x + i, y + j)`), each anchor's `r` taken about the NMS pixel:
/// what the PL does with the streamed sums ([`crate::model::locator_sums`]).
pub fn blend(nb: &[Sums; 9], fit: (i16, i16)) -> Sums {
    let (bx, by) = (blend_taps(fit.0), blend_taps(fit.1));
    let mut out = Sums::default();
    for (k, s) in nb.iter().enumerate() {
        let (i, j) = ((k % 3) as i64 - 1, (k / 3) as i64 - 1);
        let t = bx[k % 3] * by[k / 3];
        out.a += t * s.a;
        out.b += t * s.b;
        out.c += t * s.c;
        out.r1 += t * (s.r1 + i * s.a + j * s.b);
        out.r2 += t * (s.r2 + i * s.b + j * s.c);
    }
    out
}

/// The blended sums at pixel `i` straight from the pixels: Förstner with the 11x11 kernel
/// `W ⊛ (Bx ⊗ By)`, which is `(p ⊛ Bx)(p ⊛ By) − (q ⊛ Bx)(q ⊛ By)` (what the fast path does
/// at each corner; equal to [`blend`] of the nine [`sums_at`], a test checks it).
#[inline]
pub fn sums_blended_at(p: &[u8], w: usize, i: usize, fit: (i16, i16)) -> Sums {
    const N: usize = 2 * RADIUS + 3;
    // |p ⊛ B| <= 7·512 and |q ⊛ B| <= 5·512: the kernel's products fit 32 bits.
    let conv = |t: &[i64; 2 * RADIUS + 1], b: [i64; 3]| -> [i32; N] {
        let mut o = [0i32; N];
        for (k, &tk) in t.iter().enumerate() {
            for (m, &bm) in b.iter().enumerate() {
                o[k + m] += (tk * bm) as i32;
            }
        }
        o
    };
    let (bx, by) = (blend_taps(fit.0), blend_taps(fit.1));
    let (px, py, qx, qy) = (
        conv(&RING_P, bx),
        conv(&RING_P, by),
        conv(&RING_Q, bx),
        conv(&RING_Q, by),
    );
    let r = RADIUS as isize + 1;
    let at = |u: isize| (u + r) as usize;
    window_sums(p, w, i, r, |u, v| {
        (px[at(u)] * py[at(v)] - qx[at(u)] * qy[at(v)]) as i64
    })
}

/// The located point's offset from the NMS pixel in 1/256 px, or `None` where the window
/// has no corner to locate (`den <= 0`) or the point lies outside the window.
#[inline]
pub fn offset(s: &Sums) -> Option<(i32, i32)> {
    let t = s.a + s.c; // u33
    let bitlen = 64 - (t.max(0) as u64).leading_zeros();
    let sh = bitlen.saturating_sub(SOLVE_BITS);
    let r = |v: i64| if sh == 0 { v } else { rsym(v, sh) };
    let (a, b, c, r1, r2) = (r(s.a), r(s.b), r(s.c), r(s.r1), r(s.r2));
    let den = a * c - b * b;
    if den <= 0 {
        return None;
    }
    let num_x = c * r1 - b * r2;
    let num_y = a * r2 - b * r1;
    let q = |num: i64| -> Option<i32> {
        // ⌊(512|num| + den) / 2den⌋, saturated one past the window (11 quotient bits).
        let m = ((512 * num.unsigned_abs() as i128 + den as i128) / (2 * den as i128))
            .min(MAX_OFFSET as i128 + 1) as i64;
        (m <= MAX_OFFSET).then_some(if num < 0 { -m } else { m } as i32)
    };
    Some((q(num_x)?, q(num_y)?))
}

/// The record's (x, y, dx, dy) for a located offset `(ox, oy)` (1/256 px) from the NMS pixel
/// `(x, y)`: the nearest pixel (half away from zero) and the rest, −128..=128.
#[inline]
pub fn split(x: usize, y: usize, (ox, oy): (i32, i32)) -> (u16, u16, i16, i16) {
    let whole = |o: i32| o.signum() * ((o.abs() + 128) >> 8);
    let (kx, ky) = (whole(ox), whole(oy));
    (
        (x as i32 + kx) as u16,
        (y as i32 + ky) as u16,
        (ox - 256 * kx) as i16,
        (oy - 256 * ky) as i16,
    )
}

/// One corner through the locator, from its blended sums (`sums`, [`blend`]): the fit's
/// offsets `fit` when Förstner has nothing. Returns the record's (x, y, dx, dy) and the
/// located offset from the NMS pixel.
#[inline]
pub fn locate(
    x: usize,
    y: usize,
    sums: &Sums,
    fit: (i16, i16),
) -> ((u16, u16, i16, i16), (i32, i32)) {
    let off = offset(sums).unwrap_or((fit.0 as i32, fit.1 as i32));
    (split(x, y, off), off)
}

/// Förstner over the fit's records of a frame: what the model gives with `locator = forstner`
/// and MAX_CORNERS `cap`, for a core that has the fit only (the RTL: the host locates,
/// hw/SPEC.md §5a). `frame` is the `width`-wide frame the core read; `fit` its records, end
/// record and DETECTED with `locator = fit`, the same registers otherwise and MAX_CORNERS at
/// least `cap`. The corners are the model's as long as the fit's list was not cut (its
/// OVERFLOW clear); a cut list's candidates past the cut are counted in DETECTED as they came,
/// without the dedupe. `None` if a record lies outside the frame's scored region (only a
/// faulty core writes one).
pub fn relocate(
    frame: &[u8],
    width: usize,
    fit: &crate::model::FrameOutput,
    cap: u32,
) -> Option<crate::model::FrameOutput> {
    relocated(frame, width, fit, cap, false)
}

/// [`relocate`] for a frame run with a grid (hw/SPEC.md §5b): `fit` is what the cells kept,
/// band by band. The cells keep the fit's records (by its pixel and score); the locator
/// then moves each and the dedupe drops the kept ones that are one corner, and MAX_CORNERS
/// caps what is left: the model's grid with `locator = forstner`, byte for byte, when the
/// core ran MAX_CORNERS at least `cols·rows·per_cell` (every kept record out).
pub fn relocate_cells(
    frame: &[u8],
    width: usize,
    fit: &crate::model::FrameOutput,
    cap: u32,
) -> Option<crate::model::FrameOutput> {
    relocated(frame, width, fit, cap, true)
}

/// The fit's records `fit` located from the `width`-wide `frame`, in their order, with the
/// ones the dedupe drops (compared in raster order of their NMS pixels) removed: the
/// located records and how many were dropped. `None` if a record lies outside the frame's
/// scored region.
pub fn locate_records(
    frame: &[u8],
    width: usize,
    fit: &[crate::CornerRecord],
) -> Option<(Vec<crate::CornerRecord>, usize)> {
    use crate::spec::CORNER_MARGIN;
    let height = frame.len() / width.max(1);
    let mut located = Vec::with_capacity(fit.len());
    for c in fit {
        let (x, y) = (c.x as usize, c.y as usize);
        if x < CORNER_MARGIN
            || y < CORNER_MARGIN
            || x + CORNER_MARGIN >= width
            || y + CORNER_MARGIN >= height
        {
            return None;
        }
        let fit_off = (c.dx, c.dy);
        let sums = sums_blended_at(frame, width, y * width + x, fit_off);
        let ((rx, ry, dx, dy), off) = locate(x, y, &sums, fit_off);
        let record = crate::CornerRecord {
            x: rx,
            y: ry,
            dx,
            dy,
            score: c.score,
        };
        located.push((x, y, off, record));
    }
    // The dedupe keeps the earliest in raster order: the order a grid's records leave in
    // is not (a stable sort leaves a raster-ordered list as it is).
    let mut order: Vec<usize> = (0..located.len()).collect();
    order.sort_by_key(|&i| (located[i].1, located[i].0));
    let mut keep = vec![false; located.len()];
    let mut dedupe = Dedupe::default();
    for i in order {
        let (x, y, off, _) = located[i];
        keep[i] = dedupe.keep(x, y, off);
    }
    let dropped = keep.iter().filter(|&&k| !k).count();
    let kept = located
        .into_iter()
        .zip(keep)
        .filter_map(|(l, k)| k.then_some(l.3))
        .collect();
    Some((kept, dropped))
}

fn relocated(
    frame: &[u8],
    width: usize,
    fit: &crate::model::FrameOutput,
    cap: u32,
    cells: bool,
) -> Option<crate::model::FrameOutput> {
    use crate::record::flags::OVERFLOW;
    let (mut corners, dropped) = locate_records(frame, width, &fit.corners)?;
    let kept = corners.len();
    corners.truncate(cap as usize);
    // DETECTED: the candidates, less the ones the dedupe dropped (without a grid, the same
    // as the located corners and the ones past a cut).
    let detected = fit.detected.saturating_sub(dropped as u32);
    let mut end = fit.end;
    end.corners = corners.len() as u32;
    // OVERFLOW: MAX_CORNERS cut the list (without a grid, DETECTED counts the ones cut; with
    // one, DETECTED counts what the cells did not keep too).
    let cut = if cells {
        kept > corners.len() || fit.end.status & OVERFLOW != 0
    } else {
        detected > end.corners
    };
    end.status &= !OVERFLOW;
    if cut {
        end.status |= OVERFLOW;
    }
    Some(crate::model::FrameOutput {
        corners,
        end,
        detected,
    })
}

/// The X-corner dedupe over one frame's corners in raster order of their NMS pixels.
#[derive(Debug, Default, Clone)]
pub struct Dedupe {
    /// Kept corners: NMS pixel and located point (1/256 px), in raster order.
    kept: Vec<(i32, i32, i32, i32)>,
}

impl Dedupe {
    /// Whether the corner at NMS pixel `(x, y)`, located `off` from it, is new (then it is
    /// kept and later ones are compared with it).
    pub fn keep(&mut self, x: usize, y: usize, off: (i32, i32)) -> bool {
        let (x, y) = (x as i32, y as i32);
        let (lx, ly) = (256 * x + off.0, 256 * y + off.1);
        // Kept corners are in raster order: walk back while their row can be in the window.
        for &(kx, ky, klx, kly) in self.kept.iter().rev() {
            if y - ky > DEDUPE_WINDOW {
                break;
            }
            if (x - kx).abs() <= DEDUPE_WINDOW
                && (lx - klx).abs() <= DEDUPE_DIST
                && (ly - kly).abs() <= DEDUPE_DIST
            {
                return false;
            }
        }
        self.kept.push((x, y, lx, ly));
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ring_is_symmetric_non_negative_and_zero_at_the_centre() {
        let r = RADIUS as isize;
        let (mut sum, mut abs_u) = (0, 0);
        for v in -r..=r {
            for u in -r..=r {
                let w = weight(u, v);
                assert!(w >= 0, "({u}, {v})");
                assert_eq!(w, weight(v, u));
                assert_eq!(w, weight(-u, v));
                assert_eq!(w, weight(u, -v));
                sum += w;
                abs_u += u.abs() as i64 * w;
            }
        }
        assert_eq!(weight(0, 0), 0);
        assert_eq!(weight(4, 4), 0);
        // The widths in the module's notes.
        assert_eq!((sum, abs_u), (2392, 4774));
        assert!(sum * 1020 * 1020 < 1 << 32);
        assert!(2 * abs_u * 1020 * 1020 < 1 << 34);
    }

    #[test]
    fn blend_taps_are_the_b_spline_and_the_kernel_is_the_blend() {
        for o in -128..=128i16 {
            let t = blend_taps(o);
            assert_eq!(t.iter().sum::<i64>(), BLEND_SUM, "{o}");
            assert!(t.iter().all(|&v| (0..=384).contains(&v)), "{o}");
            let mut m = blend_taps(-o);
            m.reverse();
            assert_eq!(t, m, "odd in o");
        }
        assert_eq!(blend_taps(0), [64, 384, 64]);
        assert_eq!(blend_taps(128), [0, 256, 256]);
        // The 11x11 kernel equals the blend of the nine anchors' sums, on random pixels.
        let (w, h) = (23usize, 21usize);
        // Knuth's multiplicative hash of the index: pixels with no structure.
        let p: Vec<u8> = (0..(w * h) as u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8)
            .collect();
        let i = 10 * w + 11;
        for fit in [
            (0, 0),
            (128, -128),
            (7, 8),
            (-9, 100),
            (-128, 24),
            (57, -73),
        ] {
            let nb: [Sums; 9] =
                std::array::from_fn(|k| sums_at(&p, w, i + k % 3 + (k / 3) * w - w - 1));
            assert_eq!(sums_blended_at(&p, w, i, fit), blend(&nb, fit), "{fit:?}");
        }
    }

    #[test]
    fn split_is_odd_and_in_range() {
        for o in -1024..=1024 {
            let (x, _, dx, _) = split(100, 100, (o, 0));
            assert_eq!((x as i32 - 100) * 256 + dx as i32, o);
            assert!((-128..=128).contains(&dx), "{o}");
            let (xm, _, dxm, _) = split(100, 100, (-o, 0));
            assert_eq!((xm as i32 - 100, dxm), (100 - x as i32, -dx));
        }
    }

    #[test]
    fn an_ideal_l_corner_is_located_at_its_vertex() {
        // A bright quadrant x >= 20, y >= 14 (edges between pixels: the vertex at (19.5, 13.5)),
        // located from NMS pixels around it.
        let (w, h) = (40usize, 30usize);
        let p: Vec<u8> = (0..w * h)
            .map(|i| if i % w >= 20 && i / w >= 14 { 200 } else { 20 })
            .collect();
        for (x, y) in [(21, 15), (20, 14), (22, 16), (22, 15)] {
            let off = offset(&sums_blended_at(&p, w, y * w + x, (0, 0))).expect("a corner");
            let (lx, ly) = (
                x as f64 + off.0 as f64 / 256.0,
                y as f64 + off.1 as f64 / 256.0,
            );
            // Measured at most 0.059 px an axis: the unblurred tip's diagonal gradients,
            // which the ring weighs 20–49 from these centres, move it a little.
            assert!(
                (lx - 19.5).abs() <= 0.07 && (ly - 13.5).abs() <= 0.07,
                "from ({x}, {y}): ({lx}, {ly})"
            );
        }
        // A straight edge has no corner: no offset.
        let e: Vec<u8> = (0..w * h)
            .map(|i| if i % w >= 20 { 200 } else { 20 })
            .collect();
        assert_eq!(offset(&sums_blended_at(&e, w, 15 * w + 21, (0, 0))), None);
    }

    #[test]
    fn sums_fit_their_widths_at_the_extremes() {
        // A full-contrast checkerboard of 1-px cells: |gx|, |gy| at their maximum everywhere.
        let (w, h) = (20usize, 20usize);
        let p: Vec<u8> = (0..w * h)
            .map(|i| if (i % w + i / w) % 2 == 0 { 255 } else { 0 })
            .collect();
        let s = sums_at(&p, w, 10 * w + 10);
        assert!(s.a < 1 << 32 && s.c < 1 << 32 && s.b.abs() < 1 << 32);
        assert!(s.r1.abs() < 1 << 34 && s.r2.abs() < 1 << 34);
        for fit in [(0, 0), (128, 128), (-128, 64)] {
            let s = sums_blended_at(&p, w, 10 * w + 10, fit);
            assert!(s.a < 1 << 50 && s.c < 1 << 50 && s.b.abs() < 1 << 50);
            assert!(s.r1.abs() < 1 << 52 && s.r2.abs() < 1 << 52);
        }
    }

    #[test]
    fn dedupe_keeps_the_first_of_coinciding_points() {
        let mut d = Dedupe::default();
        assert!(d.keep(10, 10, (128, 128)));
        // (12, 10) located at (10.5, 10.5) too: dropped.
        assert!(!d.keep(12, 10, (-384, 128)));
        // Far away in the located point: kept.
        assert!(d.keep(14, 10, (0, 0)));
        // Same located point but the NMS pixel outside the window: kept.
        assert!(d.keep(16, 11, (-5 * 256 - 128, -128)));
    }
}
