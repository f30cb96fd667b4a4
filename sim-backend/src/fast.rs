//! The fast path of the model (issue 12): the same function as [`crate::model::stages`] +
//! [`crate::model::corners_of`], bit for bit, computed the way the hardware does it.
//!
//! Rows stream through small ring buffers (five rows of products, five of scores) that stay
//! in L1/L2 instead of whole-frame planes; each stage is one pass over a row with the
//! kernels' symmetry folded in (`s[0](a0+a6) + s[1](a1+a5) + ...`), in the narrowest
//! widths SPEC.md §3 allows: the vertical Sobel pass in i16 (|vs| <= 64·255), the moments
//! and products in i32 (|G|² < 2^31), only the smoothing sums in i64 (< 2^39). The loops
//! are written over equal-length slices so the compiler drops the bounds checks and
//! vectorises them; [`Level`] picks an AVX-512 or AVX2 build of the same code at run time
//! (the portable build is what every other target, armv7 included, runs). NMS and the
//! sub-pixel fit run only at pixels whose score is above the threshold.
//!
//! The clear implementation in [`crate::model`] stays the oracle: `tests/fast.rs` compares
//! the two on the photos, random and adversarial frames, at every [`Level`].

use crate::model::{fit_terms, score_of, subpixel_offsets};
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
}

impl Level {
    /// The levels this CPU can run, the portable one first.
    pub fn available() -> Vec<Level> {
        [Level::Portable, Level::Avx2, Level::Avx512]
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
    assert!(
        level.is_available(),
        "{level:?} is not available on this CPU"
    );
    assert!(w >= spec::MIN_SIDE as usize && h >= spec::MIN_SIDE as usize);
    assert_eq!(pixels.len(), w * h, "pixel count");
    let mut out = Out {
        threshold: threshold as i64,
        cap,
        corners: Vec::new(),
        detected: 0,
    };
    match level {
        Level::Portable => pipeline(pixels, w, h, k, &mut out),
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: `is_available` checked above that the CPU has the features these builds
        // are compiled for.
        Level::Avx2 => unsafe { pipeline_avx2(pixels, w, h, k, &mut out) },
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        // SAFETY: as above.
        Level::Avx512 => unsafe { pipeline_avx512(pixels, w, h, k, &mut out) },
        #[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
        _ => unreachable!("only the portable level is available"),
    }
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
    threshold: i64,
    cap: usize,
    corners: Vec<CornerRecord>,
    detected: usize,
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

#[inline(always)]
fn rsym64(v: i64, s: u32) -> i64 {
    (v + (1 << (s - 1)) - (v < 0) as i64) >> s
}

/// The whole frame, one row of each stage per step. At step `t` the product row `t`, the
/// score row `t − 2` and the NMS row `t − 4` are made; each reads only rows already made.
#[inline(always)]
fn pipeline(p: &[u8], w: usize, h: usize, k: u32, out: &mut Out) {
    let mut vs = vec![0i16; w];
    let mut vd = vec![0i16; w];
    // Rings of five rows; entries outside a stage's region stay zero (SPEC.md §2).
    let mut pxx = vec![0i32; 5 * w];
    let mut pyy = vec![0i32; 5 * w];
    let mut pxy = vec![0i32; 5 * w];
    let mut vxx = vec![0i64; w];
    let mut vyy = vec![0i64; w];
    let mut vxy = vec![0i64; w];
    let mut score = vec![0i32; 5 * w];
    for t in 3..=h - 3 {
        if t < h - 3 {
            sobel_columns(p, w, t, &mut vs, &mut vd);
            let o = slot(t) * w;
            products(
                &vs,
                &vd,
                &mut pxx[o..o + w],
                &mut pyy[o..o + w],
                &mut pxy[o..o + w],
            );
        }
        let ys = t - 2;
        if (5..h - 5).contains(&ys) {
            smooth_columns(&pxx, w, ys, &mut vxx);
            smooth_columns(&pyy, w, ys, &mut vyy);
            smooth_columns(&pxy, w, ys, &mut vxy);
            let o = slot(ys) * w;
            score_row(&vxx, &vyy, &vxy, k, &mut score[o..o + w]);
        } else if ys == h - 5 {
            // The first row below the scored region: zeros for the last NMS rows.
            let o = slot(ys) * w;
            score[o..o + w].fill(0);
        }
        if t >= 10 && t - 4 < h - 6 {
            nms_row(&score, w, t - 4, out);
        }
    }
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

/// The horizontal Sobel pass, G = rsym(I, 3) and the products, for x in 3..w−3.
#[inline(always)]
fn products(vs: &[i16], vd: &[i16], pxx: &mut [i32], pyy: &mut [i32], pxy: &mut [i32]) {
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
    let (pxx, pyy, pxy) = (&mut pxx[3..3 + n], &mut pyy[3..3 + n], &mut pxy[3..3 + n]);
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
        pxx[x] = gx * gx;
        pyy[x] = gy * gy;
        pxy[x] = gx * gy;
    }
}

/// The vertical binomial pass over product rows y−2..=y+2 (a ring of five), for x in 3..w−3.
#[inline(always)]
fn smooth_columns(ring: &[i32], w: usize, y: usize, v: &mut [i64]) {
    let row = |j: usize| &ring[slot(y + j - 2) * w..][..w];
    let (q0, q1, q2, q3, q4) = (row(0), row(1), row(2), row(3), row(4));
    let v = &mut v[..w];
    for x in 3..w - 3 {
        let q = |r: &[i32]| r[x] as i64;
        v[x] = B[0] * (q(q0) + q(q4)) + B[1] * (q(q1) + q(q3)) + B[2] * q(q2);
    }
}

/// The horizontal binomial pass, S = rsym(Σ, 15) and the score, for x in 5..w−5.
#[inline(always)]
fn score_row(vxx: &[i64], vyy: &[i64], vxy: &[i64], k: u32, out: &mut [i32]) {
    let w = vxx.len();
    let n = w - 10;
    fn tap(v: &[i64], i: usize, n: usize) -> &[i64] {
        &v[3 + i..3 + i + n]
    }
    let (a0, a1, a2, a3, a4) = (
        tap(vxx, 0, n),
        tap(vxx, 1, n),
        tap(vxx, 2, n),
        tap(vxx, 3, n),
        tap(vxx, 4, n),
    );
    let (b0, b1, b2, b3, b4) = (
        tap(vyy, 0, n),
        tap(vyy, 1, n),
        tap(vyy, 2, n),
        tap(vyy, 3, n),
        tap(vyy, 4, n),
    );
    let (c0, c1, c2, c3, c4) = (
        tap(vxy, 0, n),
        tap(vxy, 1, n),
        tap(vxy, 2, n),
        tap(vxy, 3, n),
        tap(vxy, 4, n),
    );
    let out = &mut out[5..5 + n];
    let sm = |t0: i64, t1: i64, t2: i64, t3: i64, t4: i64| {
        rsym64(
            B[0] * (t0 + t4) + B[1] * (t1 + t3) + B[2] * t2,
            spec::S_SHIFT,
        ) as i32
    };
    for x in 0..n {
        let sxx = sm(a0[x], a1[x], a2[x], a3[x], a4[x]);
        let syy = sm(b0[x], b1[x], b2[x], b3[x], b4[x]);
        let sxy = sm(c0[x], c1[x], c2[x], c3[x], c4[x]);
        out[x] = score_of(sxx, syy, sxy, k);
    }
}

/// NMS (SPEC.md §5, the raster-order tie rule) and the fit for the corners of row `y`,
/// reading score rows y−2..=y+2 of the ring. Only pixels above the threshold are looked at.
#[inline(always)]
fn nms_row(ring: &[i32], w: usize, y: usize, out: &mut Out) {
    let row = |j: usize| &ring[slot(y + j - 2) * w..][..w];
    let r = [row(0), row(1), row(2), row(3), row(4)];
    let c = r[2];
    let m = spec::CORNER_MARGIN;
    for x in m..w - m {
        let s = c[x];
        if (s as i64) <= out.threshold {
            continue;
        }
        let win = |j: usize| &r[j][x - 2..x + 3];
        let wins = win(0).iter().chain(win(1)).all(|&q| q < s)
            && c[x - 2] < s
            && c[x - 1] < s
            && c[x + 1] <= s
            && c[x + 2] <= s
            && win(3).iter().chain(win(4)).all(|&q| q <= s);
        if !wins {
            continue;
        }
        out.detected += 1;
        if out.corners.len() < out.cap {
            let mut nb = [0i32; 9];
            for j in 0..3 {
                nb[3 * j..3 * j + 3].copy_from_slice(&r[j + 1][x - 1..x + 2]);
            }
            let (dx, dy) = subpixel_offsets(s, &fit_terms(&nb, 3, 4));
            out.corners.push(CornerRecord {
                x: x as u16,
                y: y as u16,
                dx,
                dy,
                score: s as u32, // > THRESHOLD >= 0
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn branchless_rsym_is_rsym() {
        for s in [3u32, 15] {
            for v in (-70_000i64..70_000).chain([i32::MIN as i64 / 2, i32::MAX as i64 / 2]) {
                assert_eq!(rsym32(v as i32, s) as i64, spec::rsym(v, s), "{v} >> {s}");
                assert_eq!(rsym64(v << 20, s), spec::rsym(v << 20, s), "{v}<<20 >> {s}");
            }
        }
    }
}
