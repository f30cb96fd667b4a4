//! The bit-exact fixed-point pipeline (SPEC.md §3–§5): a pure function of the frame and
//! the registers. Every stage is kept so that co-simulation compares stage by stage.

use crate::config::Config;
use crate::grid::{self, Gate, GridState};
use crate::locator::{self, Locator, Sums};
use crate::record::{encode_frame, flags, CornerRecord, EndOfFrame};
use crate::spec::{self, rsym};

/// Every intermediate value of one frame, row-major, `width * height` entries each.
/// Entries outside a stage's valid region (SPEC.md §3) are zero.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stages {
    /// Frame width.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// x moment (Sobel-7, exact), valid for 3 <= x < W-3, 3 <= y < H-3.
    pub ix: Vec<i32>,
    /// y moment (Sobel-7, exact), same region as `ix`.
    pub iy: Vec<i32>,
    /// Smoothed Gx², valid for 5 <= x < W-5, 5 <= y < H-5.
    pub sxx: Vec<i32>,
    /// Smoothed Gy², same region.
    pub syy: Vec<i32>,
    /// Smoothed Gx·Gy, same region.
    pub sxy: Vec<i32>,
    /// Harris score (signed: edges score below zero), same region; zero elsewhere.
    pub score: Vec<i32>,
    /// Local maxima above the threshold (before the MAX_CORNERS cap),
    /// valid for 6 <= x < W-6, 6 <= y < H-6.
    pub maxima: Vec<bool>,
}

/// What the core emits for one frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameOutput {
    /// Corner records, raster order, at most MAX_CORNERS.
    pub corners: Vec<CornerRecord>,
    /// The closing record.
    pub end: EndOfFrame,
    /// Corners found before the cap (the DETECTED register).
    pub detected: u32,
}

impl FrameOutput {
    /// The bytes on the output stream, exactly as the hardware writes them.
    pub fn bytes(&self) -> Vec<u8> {
        encode_frame(&self.corners, &self.end)
    }
}

/// Cycles the core needs for a frame with no stalls and no output backlog, from the first
/// pixel accepted to the end-of-frame record: one cycle per input beat (at least W·H),
/// plus the pipeline tail. The RTL measures the real count; this is the ideal one
/// (SPEC.md §6: the cycle field is the one field a bit-exact comparison leaves out).
pub fn ideal_cycles(width: u32, height: u32, beats_in: usize) -> u32 {
    let beats = beats_in.max(width as usize * height as usize) as u64;
    (beats + spec::tail_cycles(width) as u64).min(u32::MAX as u64) as u32
}

/// Runs one frame as the core sees it: `stream` is what came on the input stream up to
/// and including TLAST, `frame` the FRAMES counter. A short stream is padded with zeros,
/// a long one truncated, and the end-of-frame record says so.
///
/// Computed by the fast path ([`crate::fast`]); [`run_stream_oracle`] gives the same output
/// from the clear stage-by-stage implementation. With a grid, the cells' thresholds are
/// THRESHOLD (a core's first frame); [`run_stream_adaptive`] carries them between frames.
pub fn run_stream(stream: &[u8], cfg: &Config, frame: u32) -> FrameOutput {
    run_stream_adaptive(&mut GridState::default(), stream, cfg, frame)
}

/// [`run_stream`] with the grid's per-cell thresholds in `state`, adapted for the next
/// frame (hw/SPEC.md §5b): what one core does over a sequence of frames.
pub fn run_stream_adaptive(
    state: &mut GridState,
    stream: &[u8],
    cfg: &Config,
    frame: u32,
) -> FrameOutput {
    run_stream_in_adaptive(
        &mut crate::fast::Scratch::default(),
        state,
        stream,
        cfg,
        frame,
    )
}

/// [`run_stream`] on the fast path's build for `level` (the tests run every level).
///
/// # Panics
/// If the CPU cannot run `level`.
pub fn run_stream_at(
    level: crate::fast::Level,
    stream: &[u8],
    cfg: &Config,
    frame: u32,
) -> FrameOutput {
    let mut scratch = crate::fast::Scratch::default();
    run_with(
        stream,
        cfg,
        frame,
        &mut GridState::default(),
        |p, cfg, gate, cap| fast_path(&mut scratch, level, p, cfg, gate, cap),
    )
}

/// [`run_stream`] with the fast path's row buffers kept in `scratch` between calls: for a
/// caller that runs many frames (the Python `harrier.Model`); the same output, bit for bit.
pub fn run_stream_in(
    scratch: &mut crate::fast::Scratch,
    stream: &[u8],
    cfg: &Config,
    frame: u32,
) -> FrameOutput {
    run_stream_in_adaptive(scratch, &mut GridState::default(), stream, cfg, frame)
}

/// [`run_stream_in`] and [`run_stream_adaptive`] together.
pub fn run_stream_in_adaptive(
    scratch: &mut crate::fast::Scratch,
    state: &mut GridState,
    stream: &[u8],
    cfg: &Config,
    frame: u32,
) -> FrameOutput {
    run_with(stream, cfg, frame, state, |p, cfg, gate, cap| {
        fast_path(scratch, crate::fast::Level::best(), p, cfg, gate, cap)
    })
}

fn fast_path(
    scratch: &mut crate::fast::Scratch,
    level: crate::fast::Level,
    p: &[u8],
    cfg: &Config,
    gate: &Gate,
    cap: usize,
) -> (Vec<CornerRecord>, usize) {
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    crate::fast::corners_gated_in(scratch, level, p, w, h, gate, cfg.k, cap, cfg.locator)
}

/// [`run_stream`] computed from [`stages`] and [`corners_of`]: the oracle of the fast path.
pub fn run_stream_oracle(stream: &[u8], cfg: &Config, frame: u32) -> FrameOutput {
    run_stream_oracle_adaptive(&mut GridState::default(), stream, cfg, frame)
}

/// [`run_stream_adaptive`] computed as [`run_stream_oracle`] is.
pub fn run_stream_oracle_adaptive(
    state: &mut GridState,
    stream: &[u8],
    cfg: &Config,
    frame: u32,
) -> FrameOutput {
    run_with(stream, cfg, frame, state, |p, cfg, gate, cap| {
        let st = stages_gated(p, cfg, gate);
        let mut all = match cfg.locator {
            Locator::Fit => corners_of(&st),
            Locator::Forstner => corners_located(&st, &locator_sums(p, st.width, st.height)),
        };
        let detected = all.len();
        all.truncate(cap);
        (all, detected)
    })
}

/// The stream semantics around a detector that returns (at most `cap` records, corners
/// found before the cap) for a frame of exactly W·H pixels, a legal config and the
/// threshold of every pixel; with a grid, the cells' selection (hw/SPEC.md §5b) between
/// the detector and the MAX_CORNERS cap.
fn run_with(
    stream: &[u8],
    cfg: &Config,
    frame: u32,
    state: &mut GridState,
    detect: impl FnOnce(&[u8], &Config, &Gate, usize) -> (Vec<CornerRecord>, usize),
) -> FrameOutput {
    let cycles = ideal_cycles(cfg.width, cfg.height, stream.len());
    if cfg.validate().is_err() {
        return FrameOutput {
            corners: Vec::new(),
            end: EndOfFrame {
                frame,
                corners: 0,
                cycles: stream.len().min(u32::MAX as usize) as u32,
                status: flags::BAD_CONFIG,
            },
            detected: 0,
        };
    }
    let n = cfg.pixels();
    let mut status = 0;
    let padded;
    let pixels = match stream.len().cmp(&n) {
        std::cmp::Ordering::Equal => stream,
        std::cmp::Ordering::Greater => {
            status |= flags::LONG_FRAME;
            &stream[..n]
        }
        std::cmp::Ordering::Less => {
            status |= flags::SHORT_FRAME;
            let mut p = stream.to_vec();
            p.resize(n, 0);
            padded = p;
            &padded
        }
    };
    let cap = cfg.max_corners as usize;
    let (corners, found, capped) = match cfg.grid {
        None => {
            let (corners, found) = detect(pixels, cfg, &Gate::global(cfg.threshold), cap);
            let capped = corners.len() < found;
            (corners, found, capped)
        }
        Some(g) => {
            let (w, h, t) = (cfg.width, cfg.height, cfg.threshold);
            let gate = Gate::cells(g, w, h, state.thresholds(g, w, h, t));
            // The cells keep the fit's records; Förstner's locates what they kept (the
            // host can do that step for a core with the fit only: hw/SPEC.md §5b).
            let fit = cfg.with_locator(Locator::Fit);
            let (candidates, found) = detect(pixels, &fit, &gate, usize::MAX);
            let kept = grid::select(&candidates, g, w, h, t, state).corners;
            let (mut kept, found) = match cfg.locator {
                Locator::Fit => (kept, found),
                Locator::Forstner => {
                    let (located, dropped) = locator::locate_records(pixels, w as usize, &kept)
                        .expect("the NMS keeps corners in the scored region");
                    (located, found - dropped)
                }
            };
            let capped = kept.len() > cap;
            kept.truncate(cap);
            (kept, found, capped)
        }
    };
    let detected = found.min(u32::MAX as usize) as u32;
    if capped {
        status |= flags::OVERFLOW;
    }
    FrameOutput {
        end: EndOfFrame {
            frame,
            corners: corners.len() as u32,
            cycles,
            status,
        },
        corners,
        detected,
    }
}

/// Runs a frame of exactly `cfg.width * cfg.height` pixels.
///
/// # Panics
/// If the config is illegal or the pixel count is wrong; use [`run_stream`] for hardware semantics.
pub fn run_frame(pixels: &[u8], cfg: &Config, frame: u32) -> FrameOutput {
    cfg.validate().expect("illegal config");
    assert_eq!(pixels.len(), cfg.pixels(), "pixel count");
    run_stream(pixels, cfg, frame)
}

/// Computes every stage of the pipeline for a frame of `cfg.width * cfg.height` pixels.
pub fn stages(pixels: &[u8], cfg: &Config) -> Stages {
    stages_gated(pixels, cfg, &Gate::global(cfg.threshold))
}

/// [`stages`] with the threshold of every pixel from `gate` (the grid's cells, §5b).
pub fn stages_gated(pixels: &[u8], cfg: &Config, gate: &Gate) -> Stages {
    let (w, h) = (cfg.width as usize, cfg.height as usize);
    assert_eq!(pixels.len(), w * h, "pixel count");
    let (ix, iy) = moments(pixels, w, h);
    let (sxx, syy, sxy) = smoothed_products(&ix, &iy, w, h);
    let score = harris_score(&sxx, &syy, &sxy, w, h, cfg.k);
    let maxima = non_max_suppression(&score, w, h, gate);
    Stages {
        width: w,
        height: h,
        ix,
        iy,
        sxx,
        syy,
        sxy,
        score,
        maxima,
    }
}

/// Stage 1: Ix, Iy as exact integers, |I| <= 255·64·20 = 326,400 (20-bit signed).
/// Vertical pass first, so one set of line buffers of 8-bit pixels serves both.
fn moments(p: &[u8], w: usize, h: usize) -> (Vec<i32>, Vec<i32>) {
    let r = spec::DERIV_RADIUS;
    let (s, d) = (spec::DERIV_SMOOTH, spec::DERIV_DIFF);
    let mut vs = vec![0i32; w * h];
    let mut vd = vec![0i32; w * h];
    for y in r..h - r {
        for (j, (&sj, &dj)) in s.iter().zip(d.iter()).enumerate() {
            let src = &p[(y + j - r) * w..][..w];
            let (os, od) = (&mut vs[y * w..][..w], &mut vd[y * w..][..w]);
            for x in 0..w {
                let v = src[x] as i32;
                os[x] += sj * v;
                od[x] += dj * v;
            }
        }
    }
    let mut ix = vec![0i32; w * h];
    let mut iy = vec![0i32; w * h];
    for y in r..h - r {
        let (rs, rd) = (&vs[y * w..][..w], &vd[y * w..][..w]);
        for x in r..w - r {
            let (mut ax, mut ay) = (0, 0);
            for i in 0..2 * r + 1 {
                ax += d[i] * rs[x + i - r];
                ay += s[i] * rd[x + i - r];
            }
            ix[y * w + x] = ax;
            iy[y * w + x] = ay;
        }
    }
    (ix, iy)
}

/// Stages 2–3: G = rsym(I, 3) (|G| <= 40,800, 17-bit signed), products (|P| < 2^31),
/// 5x5 binomial sums (< 2^39), rounded by 15 bits (|S| <= 13,004,500 < 2^24).
fn smoothed_products(ix: &[i32], iy: &[i32], w: usize, h: usize) -> (Vec<i32>, Vec<i32>, Vec<i32>) {
    let r0 = spec::DERIV_RADIUS;
    let r = spec::SMOOTH_RADIUS;
    let wk = spec::SMOOTH;
    // Products on the moments' valid region.
    let mut pxx = vec![0i64; w * h];
    let mut pyy = vec![0i64; w * h];
    let mut pxy = vec![0i64; w * h];
    for y in r0..h - r0 {
        for x in r0..w - r0 {
            let i = y * w + x;
            let gx = rsym(ix[i] as i64, spec::G_SHIFT);
            let gy = rsym(iy[i] as i64, spec::G_SHIFT);
            pxx[i] = gx * gx;
            pyy[i] = gy * gy;
            pxy[i] = gx * gy;
        }
    }
    // Vertical then horizontal binomial pass.
    let m = r0 + r;
    let mut vxx = vec![0i64; w * h];
    let mut vyy = vec![0i64; w * h];
    let mut vxy = vec![0i64; w * h];
    for y in m..h - m {
        for (j, &wj) in wk.iter().enumerate() {
            let row = (y + j - r) * w;
            for x in r0..w - r0 {
                vxx[y * w + x] += wj * pxx[row + x];
                vyy[y * w + x] += wj * pyy[row + x];
                vxy[y * w + x] += wj * pxy[row + x];
            }
        }
    }
    let mut sxx = vec![0i32; w * h];
    let mut syy = vec![0i32; w * h];
    let mut sxy = vec![0i32; w * h];
    for y in m..h - m {
        for x in m..w - m {
            let (mut axx, mut ayy, mut axy) = (0i64, 0i64, 0i64);
            for (i, &wi) in wk.iter().enumerate() {
                let q = y * w + x + i - r;
                axx += wi * vxx[q];
                ayy += wi * vyy[q];
                axy += wi * vxy[q];
            }
            let o = y * w + x;
            sxx[o] = rsym(axx, spec::S_SHIFT) as i32;
            syy[o] = rsym(ayy, spec::S_SHIFT) as i32;
            sxy[o] = rsym(axy, spec::S_SHIFT) as i32;
        }
    }
    (sxx, syy, sxy)
}

/// Stage 4: R = Sxx·Syy − Sxy² − ⌊k·(Sxx+Syy)² / 2^16⌋, score = ⌊R / 2^17⌋.
/// |R| < 1.7·10^14, so the score fits 31 bits and a sign (SPEC.md §3): the clamp never acts.
#[inline]
pub fn score_of(sxx: i32, syy: i32, sxy: i32, k: u32) -> i32 {
    let (a, c, b) = (sxx as i64, syy as i64, sxy as i64);
    let tr = (a + c) as u64; // a, c >= 0: rounded sums of squares
    let ktr2 = ((k as u64 * (tr * tr)) >> spec::K_FRAC_BITS) as i64;
    let r = a * c - b * b - ktr2;
    (r >> spec::R_SHIFT).clamp(i32::MIN as i64, i32::MAX as i64) as i32
}

fn harris_score(sxx: &[i32], syy: &[i32], sxy: &[i32], w: usize, h: usize, k: u32) -> Vec<i32> {
    let m = spec::SCORE_MARGIN;
    let mut score = vec![0i32; w * h];
    for y in m..h - m {
        for x in m..w - m {
            let i = y * w + x;
            score[i] = score_of(sxx[i], syy[i], sxy[i], k);
        }
    }
    score
}

/// Stage 5: a pixel is a corner if its score is above the threshold, strictly greater
/// than the 12 window neighbours that precede it in raster order and at least as great
/// as the 12 that follow it (so of equal neighbours the first in raster order wins).
fn non_max_suppression(score: &[i32], w: usize, h: usize, gate: &Gate) -> Vec<bool> {
    let m = spec::CORNER_MARGIN;
    let r = spec::NMS_RADIUS as isize;
    let mut maxima = vec![false; w * h];
    for y in m..h - m {
        for x in m..w - m {
            let s = score[y * w + x];
            if s as i64 <= gate.at(x, y) as i64 {
                continue;
            }
            let mut is_max = true;
            'window: for dy in -r..=r {
                for dx in -r..=r {
                    let q = score[(y as isize + dy) as usize * w + (x as isize + dx) as usize];
                    let precedes = dy < 0 || (dy == 0 && dx < 0);
                    if (precedes && q >= s) || (!precedes && q > s) {
                        is_max = false;
                        break 'window;
                    }
                }
            }
            maxima[y * w + x] = is_max;
        }
    }
    maxima
}

/// The five sums of the 3x3 paraboloid fit around a corner (SPEC.md §5): the kernels
/// Kn (x and y), Kd (x and y) and the cross kernel Kq applied to the clamped scores.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FitTerms {
    /// Σ(h₊ − h₋) across columns (6b of the fit).
    pub nx: i64,
    /// Σ(h₊ − h₋) across rows.
    pub ny: i64,
    /// Σ(2h₀ − h₊ − h₋) along x (−6 times the fit's u² coefficient).
    pub dx: i64,
    /// Σ(2h₀ − h₊ − h₋) along y.
    pub dy: i64,
    /// h(1,1) + h(−1,−1) − h(1,−1) − h(−1,1) (4 times the fit's xy coefficient).
    pub q: i64,
}

/// The fit sums at pixel `i` of a `w`-wide score map. Neighbours are clamped from below at
/// −f₀ (the corner's own score), so a deep edge valley next to a corner cannot dominate.
#[inline]
pub fn fit_terms(score: &[i32], w: usize, i: usize) -> FitTerms {
    let f0 = score[i] as i64;
    let h = |dx: isize, dy: isize| {
        (score[(i as isize + dy * w as isize + dx) as usize] as i64).max(-f0)
    };
    let (mut nx, mut dx, mut ny, mut dy) = (0, 0, 0, 0);
    for t in -1..=1 {
        nx += h(1, t) - h(-1, t);
        dx += 2 * h(0, t) - h(1, t) - h(-1, t);
        ny += h(t, 1) - h(t, -1);
        dy += 2 * h(t, 0) - h(t, 1) - h(t, -1);
    }
    let q = h(1, 1) + h(-1, -1) - h(1, -1) - h(-1, 1);
    FitTerms { nx, ny, dx, dy, q }
}

/// Fraction bits the fit sums keep: they are shifted so that the corner's score fits 14 bits.
pub const FIT_BITS: u32 = 14;

/// Stage 6: the sub-pixel offset (dx, dy) in 1/256 px of the least-squares paraboloid
/// a + bu + cv + du² + ev² + guv over the 3x3 clamped scores:
/// u* = (8·Dy·Nx + 6·Q·Ny) / (16·Dx·Dy − 9·Q²), v* = (8·Dx·Ny + 6·Q·Nx) / (same), computed on
/// the sums rounded by s = max(0, bitlen(f₀) − 14) bits (rsym); rounded half up in magnitude,
/// clamped to ±128 (half a pixel), and (0, 0) where the paraboloid has no maximum.
#[inline]
pub fn subpixel_offsets(f0: i32, t: &FitTerms) -> (i16, i16) {
    let bitlen = 32 - (f0.max(0) as u32).leading_zeros();
    let s = bitlen.saturating_sub(FIT_BITS);
    // rsym keeps the fit odd under mirroring and rotation, as everywhere else.
    let r = |v: i64| if s == 0 { v } else { rsym(v, s) };
    let (nx, ny, dx, dy, q) = (r(t.nx), r(t.ny), r(t.dx), r(t.dy), r(t.q));
    let den = 16 * dx * dy - 9 * q * q;
    if dx <= 0 || den <= 0 {
        return (0, 0);
    }
    let num_x = 8 * dy * nx + 6 * q * ny;
    let num_y = 8 * dx * ny + 6 * q * nx;
    (quantise_offset(num_x, den), quantise_offset(num_y, den))
}

/// sign(num) · min(128, round(256·|num| / den)), den > 0: ⌊(512·|num| + den) / 2den⌋.
pub fn quantise_offset(num: i64, den: i64) -> i16 {
    let clamp = spec::SUBPIXEL_CLAMP as i64;
    let q = ((512 * num.abs() + den) / (2 * den)).min(clamp);
    (if num < 0 { -q } else { q }) as i16
}

/// All corners of a frame in raster order (before the MAX_CORNERS cap).
pub fn corners_of(st: &Stages) -> Vec<CornerRecord> {
    let w = st.width;
    st.maxima
        .iter()
        .enumerate()
        .filter(|(_, &m)| m)
        .map(|(i, _)| {
            let (dx, dy) = subpixel_offsets(st.score[i], &fit_terms(&st.score, w, i));
            CornerRecord {
                x: (i % w) as u16,
                y: (i / w) as u16,
                dx,
                dy,
                score: st.score[i] as u32, // > THRESHOLD >= 0
            }
        })
        .collect()
}

/// The locator's window sums at every pixel (zero outside `5 <= x < W−5`, `5 <= y < H−5`),
/// as the PL would stream them (crate::locator): the 3x3 Sobel, the three products, then,
/// for each of the ring's two separable terms `p`, `q`, column passes `Σ_v p(v)·P` of the
/// three products and `Σ_v v·p(v)·P` of `Pxy` and `Pyy` (ten), and fourteen row passes over
/// them (`Σ_u p(u)·C`, `Σ_u u·p(u)·C`, the `q` terms subtracted), all exact.
pub fn locator_sums(p: &[u8], w: usize, h: usize) -> Vec<Sums> {
    assert_eq!(p.len(), w * h, "pixel count");
    let r = locator::RADIUS;
    let (tp, tq) = (locator::RING_P, locator::RING_Q);
    let pos = |j: usize| j as i64 - r as i64;
    // Products where the Sobel is defined (1 <= x < W−1, 1 <= y < H−1).
    let mut prod = vec![(0i64, 0i64, 0i64); w * h];
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let (gx, gy) = locator::sobel3(p, w, y * w + x);
            let (gx, gy) = (gx as i64, gy as i64);
            prod[y * w + x] = (gx * gx, gx * gy, gy * gy);
        }
    }
    // Column passes, per term t in (p, q): Σ t Pxx, Σ t Pxy, Σ t Pyy, Σ v·t Pxy, Σ v·t Pyy.
    let m = locator::MARGIN;
    let mut col = vec![[[0i64; 5]; 2]; w * h];
    for y in m..h - m {
        for x in 1..w - 1 {
            let mut c = [[0i64; 5]; 2];
            for j in 0..2 * r + 1 {
                let (pxx, pxy, pyy) = prod[(y + j - r) * w + x];
                for (ct, t) in c.iter_mut().zip([tp[j], tq[j]]) {
                    ct[0] += t * pxx;
                    ct[1] += t * pxy;
                    ct[2] += t * pyy;
                    ct[3] += pos(j) * t * pxy;
                    ct[4] += pos(j) * t * pyy;
                }
            }
            col[y * w + x] = c;
        }
    }
    // Row passes: the p term's sums less the q term's.
    let mut out = vec![Sums::default(); w * h];
    for y in m..h - m {
        for x in m..w - m {
            let mut s = Sums::default();
            for i in 0..2 * r + 1 {
                let c = col[y * w + x + i - r];
                for (ct, t, sign) in [(c[0], tp[i], 1), (c[1], tq[i], -1)] {
                    let (t, tu) = (sign * t, sign * pos(i) * t);
                    s.a += t * ct[0];
                    s.b += t * ct[1];
                    s.c += t * ct[2];
                    s.r1 += tu * ct[0] + t * ct[3];
                    s.r2 += tu * ct[1] + t * ct[4];
                }
            }
            out[y * w + x] = s;
        }
    }
    out
}

/// All corners of a frame in raster order (before the MAX_CORNERS cap) with the Förstner
/// locator ([`crate::locator`]): each maximum's located point from the planes' sums of the
/// 3x3 pixels around it blended at the fit's peak (the fit's position where Förstner has
/// none), the corners whose located points coincide with an earlier one's dropped.
pub fn corners_located(st: &Stages, sums: &[Sums]) -> Vec<CornerRecord> {
    let w = st.width;
    let mut dedupe = locator::Dedupe::default();
    let mut out = Vec::new();
    for (i, _) in st.maxima.iter().enumerate().filter(|(_, &m)| m) {
        let fit = subpixel_offsets(st.score[i], &fit_terms(&st.score, w, i));
        let (x, y) = (i % w, i / w);
        let nb: [Sums; 9] = std::array::from_fn(|k| sums[i + k % 3 + (k / 3) * w - w - 1]);
        let ((rx, ry, dx, dy), off) = locator::locate(x, y, &locator::blend(&nb, fit), fit);
        if dedupe.keep(x, y, off) {
            out.push(CornerRecord {
                x: rx,
                y: ry,
                dx,
                dy,
                score: st.score[i] as u32, // > THRESHOLD >= 0
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locator_sums_are_the_direct_sums() {
        // The factored planes equal the window sums taken directly, at every defined pixel.
        let (w, h) = (24usize, 20usize);
        let mut x = 0x1234_5678u32;
        let p: Vec<u8> = (0..w * h)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                (x >> 24) as u8
            })
            .collect();
        let planes = locator_sums(&p, w, h);
        let m = locator::MARGIN;
        for y in m..h - m {
            for x in m..w - m {
                assert_eq!(
                    planes[y * w + x],
                    locator::sums_at(&p, w, y * w + x),
                    "{x} {y}"
                );
            }
        }
    }

    #[test]
    fn subpixel_rounding_and_clamp() {
        assert_eq!(quantise_offset(0, 10), 0);
        // 256·1/4 = 64
        assert_eq!(quantise_offset(1, 4), 64);
        assert_eq!(quantise_offset(-1, 4), -64);
        // 256·1/3 = 85.33 -> 85; 256·1/6 = 42.67 -> 43
        assert_eq!(quantise_offset(1, 3), 85);
        assert_eq!(quantise_offset(1, 6), 43);
        // 256·1/512 = 0.5 -> 1 (half away from zero)
        assert_eq!(quantise_offset(1, 512), 1);
        assert_eq!(quantise_offset(-1, 512), -1);
        // beyond half a pixel: clamped
        assert_eq!(quantise_offset(10, 3), 128);
        assert_eq!(quantise_offset(-10, 3), -128);
    }

    #[test]
    fn paraboloid_fit_by_hand() {
        // f = 1000 − 10(u − 0.25)² − 10v² sampled on the 3x3 grid: the fit is exact, u* = 0.25.
        let f = |u: f64, v: f64| (1000.0 - 10.0 * (u - 0.25).powi(2) - 10.0 * v * v).round() as i32;
        let w = 3;
        let score: Vec<i32> = (0..9)
            .map(|i| f((i % 3) as f64 - 1.0, (i / 3) as f64 - 1.0))
            .collect();
        let t = fit_terms(&score, w, 4);
        assert_eq!(t.q, 0);
        assert_eq!(subpixel_offsets(score[4], &t), (64, 0));
        // A tilted paraboloid: the cross term moves the maximum off the axes.
        let g = |u: f64, v: f64| {
            (50_000.0 - 400.0 * u * u - 400.0 * v * v + 300.0 * u * v + 120.0 * u) as i32
        };
        let score: Vec<i32> = (0..9)
            .map(|i| g((i % 3) as f64 - 1.0, (i / 3) as f64 - 1.0))
            .collect();
        let t = fit_terms(&score, w, 4);
        // Hessian [−800 300; 300 −800], gradient (120, 0): u* = 0.1745, v* = 0.0654.
        assert_eq!(subpixel_offsets(score[4], &t), (45, 17));
        // No maximum (a saddle): no offset.
        let saddle: Vec<i32> = (0..9i32)
            .map(|i| {
                let (u, v) = (i % 3 - 1, i / 3 - 1);
                100 + 10 * u * u - 10 * v * v
            })
            .collect();
        assert_eq!(
            subpixel_offsets(saddle[4], &fit_terms(&saddle, w, 4)),
            (0, 0)
        );
    }

    #[test]
    fn score_by_hand() {
        // R = 100·100 − 0 − ⌊2621·200²/65536⌋ = 10000 − 1599 = 8401, >> 17 = 0
        assert_eq!(score_of(100, 100, 0, 2621), 0);
        // Sxx = Syy = 2^20: R = 2^40 − ⌊2621·2^42/2^16⌋ = 2^40 − 2621·2^26
        let r = (1i64 << 40) - 2621 * (1i64 << 26);
        assert_eq!(score_of(1 << 20, 1 << 20, 0, 2621), (r >> 17) as i32);
        // An edge (Syy = 0) scores negative: −⌊2621·2^40/2^16⌋ >> 17 = −2621·2^7.
        assert_eq!(score_of(1 << 20, 0, 0, 2621), -2621 * 128);
        // Floor, not truncation, for negative R.
        assert_eq!(score_of(0, 0, 1, 0), -1);
        // The extremes of the moments stay inside 32 bits without the clamp acting.
        let s = 13_004_500;
        assert_eq!(score_of(s, s, 0, 0) as i64, (s as i64 * s as i64) >> 17);
        // Sxy = Sxx = Syy: det = 0 and R = −⌊k·T²/2^16⌋ is the most negative score.
        let worst = -(((16383 * (2 * s as u64).pow(2)) >> 16) as i64);
        assert_eq!(score_of(s, s, s, 16383) as i64, worst >> 17);
        assert!(worst >> 17 > i32::MIN as i64);
    }
}
