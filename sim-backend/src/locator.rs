//! The corner locator (issue 20): where the edges meet, not where the Harris response peaks.
//!
//! With the 7x7 Sobel and the 5x5 window the response of an L-corner peaks 1.5–2.3 px
//! inside it, and the 3x3 fit refines that peak, not the corner. Förstner's estimator puts
//! the corner at the point `q` that is closest, in the least-squares sense, to the lines
//! through every pixel `p` of a window orthogonal to the gradient `g` there:
//! `q = (Σ w g gᵀ)⁻¹ Σ w g gᵀ p` (one step of what OpenCV's `cornerSubPix` iterates).
//! It is evaluated at every corner the NMS emits, in a 9x9 window centred on the NMS pixel.
//!
//! Everything is integer, with the widths stated (hw/SPEC.md §5a), and made for the PL:
//!
//! - `g` is the 3x3 Sobel of the 8-bit pixels (exact, `|gx|, |gy| <= 4·255 = 1020`: s11);
//!   a narrower derivative than the detector's Sobel-7 keeps the blurred tip of the corner
//!   (which pulls the estimate inwards) small.
//! - The weights are separable, `w(u)·w(v)` with `w(u) = 4 + |u|` on `u = −4..=4`
//!   (`[8 7 6 5 4 5 6 7 8]`, sum 56): the rim of the window counts more than its centre,
//!   where the tip is (measured: a box window is 0.05 px worse on the polygon scenes).
//! - The seven sums are separable position-weighted convolutions of the three products
//!   `Pxx = gx²`, `Pxy = gx·gy`, `Pyy = gy²` (u20, s21, u20): with `W = w ⊗ w`,
//!   `Wu = (u·w) ⊗ w` (x-weighted), `Wv = w ⊗ (v·w)`:
//!   `a = Σ W Pxx`, `b = Σ W Pxy`, `c = Σ W Pyy` (u32, s33, u32),
//!   `r1 = Σ Wu Pxx + Σ Wv Pxy`, `r2 = Σ Wu Pxy + Σ Wv Pyy` (s35 each: `Σ|u·w(u)| = 140`).
//!   Each is the paraboloid fit's kind of factored convolution (a column pass, a row pass)
//!   at one pixel per clock.
//! - The sums are rounded by `s = max(0, bitlen(a + c) − 17)` bits (`rsym`, as the fit's),
//!   so `a', c' < 2^17`, `|b'| <= 2^16`, `|r'| < 6·2^17 < 2^20` (s21): the multiplies are
//!   17x21, 18x21, 17x17 and 18x18 (one DSP48E1 each),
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
    /// Software model only so far: the RTL does not have it.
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
/// The window's 1-D weights `w(u) = 4 + |u|`, `u = −4..=4`.
pub const WEIGHT: [i64; 2 * RADIUS + 1] = [8, 7, 6, 5, 4, 5, 6, 7, 8];
/// The x-weighted taps `u·w(u)`.
pub const WEIGHT_U: [i64; 2 * RADIUS + 1] = [-32, -21, -12, -5, 0, 5, 12, 21, 32];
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
const _: () = assert!(MARGIN <= crate::spec::CORNER_MARGIN);
// The widths of the sums (|g| <= 1020): 56² · 1020² < 2^32, 2 · 140 · 56 · 1020² < 2^34.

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

/// The sums at pixel `i` straight from the pixels (what the fast path does at each corner).
#[inline]
pub fn sums_at(p: &[u8], w: usize, i: usize) -> Sums {
    let r = RADIUS as isize;
    let mut s = Sums::default();
    for (jv, v) in (-r..=r).enumerate() {
        let row = (i as isize + v * w as isize) as usize;
        // Column sums of this row: Σ w(u) P and Σ u·w(u) P.
        let (mut xx, mut xy, mut yy, mut uxx, mut uxy) = (0i64, 0i64, 0i64, 0i64, 0i64);
        for (ju, u) in (-r..=r).enumerate() {
            let (gx, gy) = sobel3(p, w, (row as isize + u) as usize);
            let (pxx, pxy, pyy) = ((gx * gx) as i64, (gx * gy) as i64, (gy * gy) as i64);
            let (wu, uu) = (WEIGHT[ju], WEIGHT_U[ju]);
            xx += wu * pxx;
            xy += wu * pxy;
            yy += wu * pyy;
            uxx += uu * pxx;
            uxy += uu * pxy;
        }
        let (wv, vv) = (WEIGHT[jv], WEIGHT_U[jv]);
        s.a += wv * xx;
        s.b += wv * xy;
        s.c += wv * yy;
        s.r1 += wv * uxx + vv * xy;
        s.r2 += wv * uxy + vv * yy;
    }
    s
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

/// One corner through the locator: the fit's offsets `fit` when Förstner has nothing.
/// Returns the record's (x, y, dx, dy) and the located offset from the NMS pixel.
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
    fn taps_are_u_times_w() {
        for (i, (&w, &wu)) in WEIGHT.iter().zip(&WEIGHT_U).enumerate() {
            let u = i as i64 - RADIUS as i64;
            assert_eq!(w, 4 + u.abs());
            assert_eq!(wu, u * w);
        }
        assert_eq!(WEIGHT.iter().sum::<i64>(), 56);
        assert_eq!(WEIGHT_U.iter().map(|t| t.abs()).sum::<i64>(), 140);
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
            let off = offset(&sums_at(&p, w, y * w + x)).expect("a corner");
            let (lx, ly) = (
                x as f64 + off.0 as f64 / 256.0,
                y as f64 + off.1 as f64 / 256.0,
            );
            // Measured 0.027 px: the unblurred tip's diagonal gradients pull it in a little.
            assert!(
                (lx - 19.5).abs() <= 0.04 && (ly - 13.5).abs() <= 0.04,
                "from ({x}, {y}): ({lx}, {ly})"
            );
        }
        // A straight edge has no corner: no offset.
        let e: Vec<u8> = (0..w * h)
            .map(|i| if i % w >= 20 { 200 } else { 20 })
            .collect();
        assert_eq!(offset(&sums_at(&e, w, 15 * w + 21)), None);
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
