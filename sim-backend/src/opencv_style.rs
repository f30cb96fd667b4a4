//! The CPU Harris that users know, in Rust: what OpenCV computes for
//! `cv2.cornerHarris(img, blockSize=5, ksize=7, k)`, a 5x5 dilation NMS with a threshold
//! relative to the frame's largest response, and `cv2.cornerSubPix` as the sub-pixel
//! refinement. It is the benchmark's baseline (`harrier bench --backends opencv-style`);
//! `tests/opencv_style.rs` checks it against real OpenCV (opencv-python-headless).
//!
//! Stage by stage (OpenCV 4, `modules/imgproc/src/corner.cpp`, `cornersubpix.cpp`):
//!
//! 1. **Sobel, ksize 7**, `CV_32F` output: the separable kernels `[1 6 15 20 15 6 1]`
//!    (smoothing) and `[-1 -4 -5 0 5 4 1]` (derivative), scaled by
//!    `1 / (2^(ksize-1) · blockSize · 255)` (OpenCV's scaling for 8-bit input), the image
//!    extended by `BORDER_REFLECT_101` (`gfedcb|abcdefgh|gfedcba`).
//! 2. **Structure tensor**: `Dx², DxDy, Dy²` per pixel.
//! 3. **Unnormalised 5x5 box sum** of each, again with `BORDER_REFLECT_101` (of the
//!    products, which cover the whole image).
//! 4. **Response** `R = a·c − b² − k·(a + c)²`.
//! 5. **NMS**: a corner where `R == dilate(R, 5x5)` and `R > quality · max R` (the usual
//!    OpenCV recipe; the dilation sees only in-image pixels, as `cv2.dilate`'s default
//!    border does). Plateaus keep every pixel, as OpenCV's recipe does.
//! 6. **cornerSubPix** (window `half`x`half` each side, no zero zone, up to `max_iter`
//!    iterations or a step below `eps`): the least-squares point where the window's
//!    gradients are orthogonal to the vectors to it, the window sampled bilinearly
//!    (`getRectSubPix`, border replicated) and weighted by `exp(−r²)`.
//!
//! The arithmetic is `f64` where OpenCV uses `f32`; the test's tolerance is float rounding.

/// The OpenCV defaults the benchmark uses.
pub const BLOCK_SIZE: usize = 5;
/// Sobel aperture.
pub const KSIZE: usize = 7;
/// cornerSubPix half window (OpenCV's `winSize`).
pub const SUBPIX_HALF: usize = 5;
/// cornerSubPix iteration cap.
pub const SUBPIX_MAX_ITER: usize = 40;
/// cornerSubPix stopping step, px.
pub const SUBPIX_EPS: f64 = 0.001;

const SMOOTH7: [f64; 7] = [1.0, 6.0, 15.0, 20.0, 15.0, 6.0, 1.0];
const DIFF7: [f64; 7] = [-1.0, -4.0, -5.0, 0.0, 5.0, 4.0, 1.0];

/// `BORDER_REFLECT_101` index into `0..n`.
fn reflect101(i: isize, n: usize) -> usize {
    let n = n as isize;
    if n == 1 {
        return 0;
    }
    let mut i = i;
    while i < 0 || i >= n {
        i = if i < 0 { -i } else { 2 * n - 2 - i };
    }
    i as usize
}

/// One separable pass: `out(x, y) = Σ_t k[t] · src(x + t − r, y)` (horizontal) or over `y`.
fn pass(src: &[f64], w: usize, h: usize, k: &[f64], horizontal: bool) -> Vec<f64> {
    let r = (k.len() / 2) as isize;
    let mut out = vec![0f64; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0f64;
            for (t, &kt) in k.iter().enumerate() {
                let o = t as isize - r;
                let q = if horizontal {
                    y * w + reflect101(x as isize + o, w)
                } else {
                    reflect101(y as isize + o, h) * w + x
                };
                acc += kt * src[q];
            }
            out[y * w + x] = acc;
        }
    }
    out
}

/// The Harris response map of `cv2.cornerHarris(p, 5, 7, k)` (stages 1–4), row-major.
pub fn response(p: &[u8], w: usize, h: usize, k: f64) -> Vec<f64> {
    assert_eq!(p.len(), w * h, "pixel count");
    let scale = 1.0 / ((1u32 << (KSIZE - 1)) as f64 * BLOCK_SIZE as f64 * 255.0);
    let img: Vec<f64> = p.iter().map(|&v| v as f64).collect();
    let sk: Vec<f64> = SMOOTH7.iter().map(|v| v * scale).collect();
    // Dx: derivative along x, smoothing along y; Dy the other way round.
    let dx = pass(&pass(&img, w, h, &DIFF7, true), w, h, &sk, false);
    let dy = pass(&pass(&img, w, h, &sk, true), w, h, &DIFF7, false);
    let ones = [1.0; BLOCK_SIZE];
    let boxed = |v: Vec<f64>| pass(&pass(&v, w, h, &ones, true), w, h, &ones, false);
    let a = boxed(dx.iter().map(|g| g * g).collect());
    let b = boxed(dx.iter().zip(&dy).map(|(g, e)| g * e).collect());
    let c = boxed(dy.iter().map(|g| g * g).collect());
    (0..w * h)
        .map(|i| a[i] * c[i] - b[i] * b[i] - k * (a[i] + c[i]) * (a[i] + c[i]))
        .collect()
}

/// Stage 5: the pixels where `r` equals its 5x5 dilation and exceeds `quality · max r`,
/// in raster order, as `(x, y)`.
pub fn peaks(r: &[f64], w: usize, h: usize, quality: f64) -> Vec<(usize, usize)> {
    let max = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let thr = quality * max;
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let s = r[y * w + x];
            if s <= thr {
                continue;
            }
            let is_max = (y.saturating_sub(2)..(y + 3).min(h))
                .all(|yy| (x.saturating_sub(2)..(x + 3).min(w)).all(|xx| r[yy * w + xx] <= s));
            if is_max {
                out.push((x, y));
            }
        }
    }
    out
}

/// `getRectSubPix`'s bilinear sample at `(x, y)`, the border replicated.
fn sample(p: &[u8], w: usize, h: usize, x: f64, y: f64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (a, b) = (x - x0, y - y0);
    let at = |i: f64, j: f64| {
        let i = (i as isize).clamp(0, w as isize - 1) as usize;
        let j = (j as isize).clamp(0, h as isize - 1) as usize;
        p[j * w + i] as f64
    };
    (1.0 - b) * ((1.0 - a) * at(x0, y0) + a * at(x0 + 1.0, y0))
        + b * ((1.0 - a) * at(x0, y0 + 1.0) + a * at(x0 + 1.0, y0 + 1.0))
}

/// Stage 6: `cv2.cornerSubPix(p, corners, (half, half), (-1, -1), (EPS|COUNT, max_iter, eps))`
/// for one corner starting at `(x, y)`.
pub fn corner_subpix(
    p: &[u8],
    w: usize,
    h: usize,
    (x, y): (f64, f64),
    half: usize,
    max_iter: usize,
    eps: f64,
) -> (f64, f64) {
    let n = 2 * half + 1;
    let hf = half as f64;
    let mask: Vec<f64> = (0..n * n)
        .map(|q| {
            let (i, j) = ((q / n) as f64, (q % n) as f64);
            let (yy, xx) = ((i - hf) / hf, (j - hf) / hf);
            (-yy * yy).exp() * (-xx * xx).exp()
        })
        .collect();
    let (mut cx, mut cy) = (x, y);
    let mut patch = vec![0f64; (n + 2) * (n + 2)];
    for _ in 0..max_iter.clamp(1, 100) {
        // The (n+2)² patch centred on the estimate, one pixel of margin for the gradients.
        let m = n + 2;
        let (ox, oy) = (cx - (m as f64 - 1.0) / 2.0, cy - (m as f64 - 1.0) / 2.0);
        for i in 0..m {
            for j in 0..m {
                patch[i * m + j] = sample(p, w, h, ox + j as f64, oy + i as f64);
            }
        }
        let (mut a, mut b, mut c, mut bb1, mut bb2) = (0f64, 0f64, 0f64, 0f64, 0f64);
        for i in 0..n {
            let py = i as f64 - hf;
            for j in 0..n {
                let q = (i + 1) * m + j + 1;
                let wt = mask[i * n + j];
                let gx = patch[q + 1] - patch[q - 1];
                let gy = patch[q + m] - patch[q - m];
                let (gxx, gxy, gyy) = (gx * gx * wt, gx * gy * wt, gy * gy * wt);
                let px = j as f64 - hf;
                a += gxx;
                b += gxy;
                c += gyy;
                bb1 += gxx * px + gxy * py;
                bb2 += gxy * px + gyy * py;
            }
        }
        let det = a * c - b * b;
        if det.abs() <= f64::EPSILON * f64::EPSILON {
            break;
        }
        let s = 1.0 / det;
        // OpenCV keeps the estimate as a Point2f.
        let nx = (cx + c * s * bb1 - b * s * bb2) as f32 as f64;
        let ny = (cy - b * s * bb1 + a * s * bb2) as f32 as f64;
        let err = (nx - cx).powi(2) + (ny - cy).powi(2);
        (cx, cy) = (nx, ny);
        if cx < 0.0 || cx >= w as f64 || cy < 0.0 || cy >= h as f64 || err <= eps * eps {
            break;
        }
    }
    // OpenCV keeps the start when the estimate wandered out of the window.
    if (cx - x).abs() > hf || (cy - y).abs() > hf {
        (x, y)
    } else {
        (cx, cy)
    }
}

/// One corner of the baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    /// Integer column of the peak.
    pub xi: usize,
    /// Integer row of the peak.
    pub yi: usize,
    /// Refined column.
    pub x: f64,
    /// Refined row.
    pub y: f64,
    /// OpenCV's response at the peak.
    pub response: f64,
}

/// The whole baseline: stages 1–6 with OpenCV's defaults (`quality` e.g. 0.01).
pub fn detect(p: &[u8], w: usize, h: usize, k: f64, quality: f64) -> Vec<Corner> {
    let r = response(p, w, h, k);
    peaks(&r, w, h, quality)
        .into_iter()
        .map(|(xi, yi)| {
            let (x, y) = corner_subpix(
                p,
                w,
                h,
                (xi as f64, yi as f64),
                SUBPIX_HALF,
                SUBPIX_MAX_ITER,
                SUBPIX_EPS,
            );
            Corner {
                xi,
                yi,
                x,
                y,
                response: r[yi * w + xi],
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect101_mirrors_without_repeating_the_edge() {
        let got: Vec<usize> = (-3..8).map(|i| reflect101(i, 5)).collect();
        assert_eq!(got, [3, 2, 1, 0, 1, 2, 3, 4, 3, 2, 1]);
    }
}
