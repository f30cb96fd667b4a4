//! The paper's method for a convolution kernel that is not separable, and the bit-exact
//! model of `hw/study/conv_factored.v`.
//!
//! A kernel K (N x N, N odd) is factored by its singular value decomposition into rank-1
//! terms σᵣ uᵣ ⊗ vᵣ ([`factor`]); the first k terms are the best rank-k approximation.
//! [`quantise`] turns them into `conv_factored`'s coefficient format: signed `tw`-bit
//! integer taps `U[r][j]` (rows) and `V[r][k]` (columns), with one power-of-two scale for
//! the whole kernel, K ≈ 2^-shift · Σᵣ Uᵣ ⊗ Vᵣ. [`Quantised::convolve`] is what the RTL
//! computes from those taps, exactly (integer arithmetic, the RTL's factored order).
//!
//! ```
//! use harrier_sim::kernel::{factor, quantise, Kernel};
//!
//! // a separable kernel is one term
//! let k = Kernel::new(vec![vec![1.0, 2.0, 1.0], vec![2.0, 4.0, 2.0], vec![1.0, 2.0, 1.0]]).unwrap();
//! let terms = factor(&k);
//! assert!(terms[1].sigma < 1e-12 * terms[0].sigma);
//! let q = quantise(&k, &terms, 1, 12).unwrap();
//! assert_eq!(q.error(&k), 0.0);
//! ```

use nalgebra::DMatrix;

/// The largest kernel side (`conv_factored`'s N bound).
pub const MAX_SIDE: usize = 31;
/// The bound of `conv_factored`'s tap bits (TW).
pub const MAX_TAP_BITS: u32 = 18;

/// Why a kernel or a quantisation is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KernelError {
    /// Not a square matrix.
    #[error("the kernel is not square: row {row} has {len} values, row 0 has {first}")]
    NotSquare {
        /// The first row whose length differs.
        row: usize,
        /// Its length.
        len: usize,
        /// The length of row 0.
        first: usize,
    },
    /// Side not odd or out of range (also: rows count differs from the side).
    #[error("the kernel is {rows}x{cols}; it must be square with an odd side in 3..={max}")]
    Side {
        /// Rows.
        rows: usize,
        /// Columns of the first row.
        cols: usize,
        /// [`MAX_SIDE`].
        max: usize,
    },
    /// A value that is NaN or infinite.
    #[error("the kernel value at row {row}, column {col} is not a finite number")]
    NotFinite {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
    },
    /// All zero: nothing to factor.
    #[error("the kernel is all zero")]
    Zero,
    /// Tap bits outside 2..=MAX_TAP_BITS, or a rank outside 1..=N.
    #[error("{0}")]
    Format(String),
}

/// A square kernel, row-major, odd side.
#[derive(Debug, Clone, PartialEq)]
pub struct Kernel {
    n: usize,
    values: Vec<f64>,
}

impl Kernel {
    /// A kernel from its rows (row 0 is the top of the window, column 0 the left).
    pub fn new(rows: Vec<Vec<f64>>) -> Result<Self, KernelError> {
        let n = rows.len();
        let first = rows.first().map_or(0, Vec::len);
        if let Some((row, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != first) {
            return Err(KernelError::NotSquare {
                row,
                len: r.len(),
                first,
            });
        }
        if n != first || !(3..=MAX_SIDE).contains(&n) || n % 2 == 0 {
            return Err(KernelError::Side {
                rows: n,
                cols: first,
                max: MAX_SIDE,
            });
        }
        for (row, r) in rows.iter().enumerate() {
            if let Some(col) = r.iter().position(|v| !v.is_finite()) {
                return Err(KernelError::NotFinite { row, col });
            }
        }
        let values: Vec<f64> = rows.into_iter().flatten().collect();
        if values.iter().all(|&v| v == 0.0) {
            return Err(KernelError::Zero);
        }
        Ok(Self { n, values })
    }

    /// The side N.
    pub fn side(&self) -> usize {
        self.n
    }

    /// `K[row][col]`.
    pub fn at(&self, row: usize, col: usize) -> f64 {
        self.values[row * self.n + col]
    }

    /// The Frobenius norm.
    pub fn norm(&self) -> f64 {
        self.values.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// The N x N Laplacian of Gaussian, -∇²G with σ = `sigma` up to scale, made zero-sum
    /// (flat regions give 0) by subtracting its mean; not separable: rank 3.
    pub fn laplacian_of_gaussian(n: usize, sigma: f64) -> Self {
        let r = (n / 2) as f64;
        let mut rows: Vec<Vec<f64>> = (0..n)
            .map(|y| {
                (0..n)
                    .map(|x| {
                        let (dx, dy) = (x as f64 - r, y as f64 - r);
                        let q = (dx * dx + dy * dy) / (2.0 * sigma * sigma);
                        (1.0 - q) * (-q).exp()
                    })
                    .collect()
            })
            .collect();
        let mean = rows.iter().flatten().sum::<f64>() / (n * n) as f64;
        rows.iter_mut().flatten().for_each(|v| *v -= mean);
        Self::new(rows).expect("a valid kernel")
    }

    /// The derivative of a Gaussian (σ = `sigma`) along the direction `degrees` from the
    /// x axis: cos θ Gx + sin θ Gy (not separable unless θ is a multiple of 90°).
    pub fn rotated_derivative(n: usize, sigma: f64, degrees: f64) -> Self {
        let r = (n / 2) as f64;
        let (s, c) = degrees.to_radians().sin_cos();
        let rows = (0..n)
            .map(|y| {
                (0..n)
                    .map(|x| {
                        let (dx, dy) = (x as f64 - r, y as f64 - r);
                        let g = (-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp();
                        -(c * dx + s * dy) / (sigma * sigma) * g
                    })
                    .collect()
            })
            .collect();
        Self::new(rows).expect("a valid kernel")
    }
}

/// One rank-1 term σ u ⊗ v of the SVD, u and v of unit length.
#[derive(Debug, Clone, PartialEq)]
pub struct Term {
    /// The singular value.
    pub sigma: f64,
    /// The column (vertical) vector: K's rows.
    pub u: Vec<f64>,
    /// The row (horizontal) vector: K's columns.
    pub v: Vec<f64>,
}

/// The SVD of `k` as N rank-1 terms, largest singular value first; each term's sign is
/// chosen so that the largest-magnitude entry of u is positive.
pub fn factor(k: &Kernel) -> Vec<Term> {
    let n = k.n;
    let m = DMatrix::from_row_slice(n, n, &k.values);
    let svd = m.svd(true, true);
    let (u, vt) = (
        svd.u.expect("u was requested"),
        svd.v_t.expect("v_t was requested"),
    );
    let mut terms: Vec<Term> = (0..n)
        .map(|r| {
            let mut tu: Vec<f64> = u.column(r).iter().copied().collect();
            let mut tv: Vec<f64> = vt.row(r).iter().copied().collect();
            let big = tu
                .iter()
                .copied()
                .fold(0.0f64, |a, x| if x.abs() > a.abs() { x } else { a });
            if big < 0.0 {
                tu.iter_mut().for_each(|x| *x = -*x);
                tv.iter_mut().for_each(|x| *x = -*x);
            }
            Term {
                sigma: svd.singular_values[r],
                u: tu,
                v: tv,
            }
        })
        .collect();
    terms.sort_by(|a, b| b.sigma.total_cmp(&a.sigma));
    terms
}

/// The relative Frobenius error of the best rank-k approximation (the float SVD
/// truncated to `rank` terms): sqrt(Σ_{r ≥ k} σᵣ²) / ‖K‖.
pub fn truncation_error(terms: &[Term], rank: usize) -> f64 {
    let all: f64 = terms.iter().map(|t| t.sigma * t.sigma).sum();
    // + 0.0: the empty sum is -0.0
    let rest: f64 = terms
        .iter()
        .skip(rank)
        .map(|t| t.sigma * t.sigma)
        .sum::<f64>()
        + 0.0;
    if all > 0.0 {
        (rest / all).sqrt()
    } else {
        0.0
    }
}

/// Rank-k taps in `conv_factored`'s format: K ≈ 2^-shift · Σᵣ Uᵣ ⊗ Vᵣ.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Quantised {
    /// Tap bits (signed), `conv_factored`'s TW.
    pub tw: u32,
    /// The kernel's scale: K ≈ 2^-shift · K_int (may be negative).
    pub shift: i32,
    /// `U[r][j]`: term r, tap j (row j of the window, 0 the top).
    pub u: Vec<Vec<i32>>,
    /// `V[r][k]`: term r, tap k (column k, 0 the left).
    pub v: Vec<Vec<i32>>,
}

/// The first `rank` terms of `terms` (from [`factor`] of `k`) as `tw`-bit taps: √σᵣ goes
/// to each side, and each side gets the largest power-of-two scale (one for all the U
/// taps, one for all the V taps) that keeps every tap within ±(2^(tw-1) - 1).
pub fn quantise(
    k: &Kernel,
    terms: &[Term],
    rank: usize,
    tw: u32,
) -> Result<Quantised, KernelError> {
    if !(2..=MAX_TAP_BITS).contains(&tw) {
        return Err(KernelError::Format(format!(
            "tap bits {tw} outside 2..={MAX_TAP_BITS}"
        )));
    }
    if rank < 1 || rank > k.n || rank > terms.len() {
        return Err(KernelError::Format(format!(
            "rank {rank} outside 1..={}",
            k.n
        )));
    }
    let top = f64::from((1u32 << (tw - 1)) - 1);
    let side = |pick: &dyn Fn(&Term) -> &Vec<f64>| -> (i32, Vec<Vec<i32>>) {
        let scaled: Vec<Vec<f64>> = terms[..rank]
            .iter()
            .map(|t| pick(t).iter().map(|x| x * t.sigma.sqrt()).collect())
            .collect();
        let big = scaled.iter().flatten().fold(0.0f64, |a, x| a.max(x.abs()));
        // the largest e with big * 2^e <= top
        let e = if big > 0.0 {
            (top / big).log2().floor() as i32
        } else {
            0
        };
        let taps = scaled
            .iter()
            .map(|s| {
                s.iter()
                    .map(|x| ((x * 2f64.powi(e)).round()).clamp(-top, top) as i32)
                    .collect()
            })
            .collect();
        (e, taps)
    };
    let (eu, u) = side(&|t: &Term| &t.u);
    let (ev, v) = side(&|t: &Term| &t.v);
    Ok(Quantised {
        tw,
        shift: eu + ev,
        u,
        v,
    })
}

impl Quantised {
    /// Terms (RANK).
    pub fn rank(&self) -> usize {
        self.u.len()
    }

    /// The side N.
    pub fn side(&self) -> usize {
        self.u.first().map_or(0, Vec::len)
    }

    /// `conv_factored`'s U and V parameters as Verilog literals (term r tap j at
    /// [(r*N + j)*TW +: TW]).
    pub fn verilog(&self) -> (String, String) {
        let tw = self.tw as usize;
        let lit = |taps: &[Vec<i32>]| {
            let bits: String = taps
                .iter()
                .rev()
                .flat_map(|t| t.iter().rev())
                .map(|&x| format!("{:0tw$b}", (x as u32) & ((1u32 << tw) - 1)))
                .collect();
            format!("{}'b{bits}", bits.len())
        };
        (lit(&self.u), lit(&self.v))
    }

    /// The integer kernel Σᵣ Uᵣ ⊗ Vᵣ, row-major.
    pub fn integer_kernel(&self) -> Vec<i64> {
        let n = self.side();
        let mut k = vec![0i64; n * n];
        for (u, v) in self.u.iter().zip(&self.v) {
            for j in 0..n {
                for c in 0..n {
                    k[j * n + c] += i64::from(u[j]) * i64::from(v[c]);
                }
            }
        }
        k
    }

    /// The kernel the taps stand for: 2^-shift · Σᵣ Uᵣ ⊗ Vᵣ.
    pub fn approximation(&self) -> Vec<f64> {
        let s = 2f64.powi(-self.shift);
        self.integer_kernel()
            .into_iter()
            .map(|x| x as f64 * s)
            .collect()
    }

    /// ‖K − approximation‖ / ‖K‖ (Frobenius).
    pub fn error(&self, k: &Kernel) -> f64 {
        let d: f64 = self
            .approximation()
            .iter()
            .zip(&k.values)
            .map(|(a, b)| (a - b) * (a - b))
            .sum();
        d.sqrt() / k.norm()
    }

    /// The largest |K − approximation| over the taps.
    pub fn max_abs_error(&self, k: &Kernel) -> f64 {
        self.approximation()
            .iter()
            .zip(&k.values)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    /// What `conv_factored` with these taps outputs for every slot of a pixel stream of
    /// rows of `width` pixels: for slot s (its newest pixel), `Σ_{j,k} K[j][k]` ·
    /// pix[s − (N−1−j)·width − (N−1−k)], computed the RTL's way (each term's vertical
    /// sums, then its horizontal pass, then the sum of the terms); `None` until the window
    /// lies inside the stream. Exact: every intermediate fits i64 for N ≤ 31, tw ≤ 18.
    pub fn convolve(&self, pixels: &[u8], width: usize) -> Vec<Option<i64>> {
        let n = self.side();
        let first = (n - 1) * width + n - 1;
        let mut out = vec![None; pixels.len()];
        let vertical: Vec<Vec<i64>> = self
            .u
            .iter()
            .map(|u| {
                (0..pixels.len())
                    .map(|s| {
                        if s < (n - 1) * width {
                            return 0;
                        }
                        (0..n)
                            .map(|j| i64::from(u[j]) * i64::from(pixels[s - (n - 1 - j) * width]))
                            .sum()
                    })
                    .collect()
            })
            .collect();
        for (s, o) in out.iter_mut().enumerate().skip(first) {
            let mut total = 0i64;
            for (vs, v) in vertical.iter().zip(&self.v) {
                total += (0..n)
                    .map(|c| vs[s - (n - 1 - c)] * i64::from(v[c]))
                    .sum::<i64>();
            }
            *o = Some(total);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn direct(q: &Quantised, pixels: &[u8], width: usize, s: usize) -> i64 {
        let n = q.side();
        let k = q.integer_kernel();
        let mut acc = 0i64;
        for j in 0..n {
            for c in 0..n {
                acc += k[j * n + c] * i64::from(pixels[s - (n - 1 - j) * width - (n - 1 - c)]);
            }
        }
        acc
    }

    #[test]
    fn the_factored_order_is_the_direct_convolution() {
        let k = Kernel::rotated_derivative(7, 1.5, 30.0);
        let terms = factor(&k);
        let q = quantise(&k, &terms, 3, 12).unwrap();
        let pixels: Vec<u8> = (0..40 * 20u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8)
            .collect();
        let out = q.convolve(&pixels, 40);
        assert!(out[..6 * 40 + 6].iter().all(Option::is_none));
        for (s, o) in out.iter().enumerate().skip(6 * 40 + 6) {
            assert_eq!(o.unwrap(), direct(&q, &pixels, 40, s), "slot {s}");
        }
    }

    #[test]
    fn svd_ranks_of_the_test_kernels() {
        // the zero-sum LoG is rank 3, a derivative rotated by 30° rank 2
        for (k, rank) in [
            (Kernel::laplacian_of_gaussian(7, 1.2), 3),
            (Kernel::rotated_derivative(7, 1.5, 30.0), 2),
        ] {
            let t = factor(&k);
            assert!(t[rank - 1].sigma > 1e-3 * t[0].sigma, "{t:?}");
            assert!(t[rank].sigma < 1e-9 * t[0].sigma, "{t:?}");
            assert!(truncation_error(&t, 1) > 0.05);
            assert!(truncation_error(&t, rank) < 1e-9);
            let q = quantise(&k, &t, rank, 12).unwrap();
            assert!(q.error(&k) < 2e-3, "{}", q.error(&k));
            let top = (1 << 11) - 1;
            assert!(q.u.iter().chain(&q.v).flatten().all(|x| x.abs() <= top));
            assert!(q.u.iter().flatten().any(|x| x.abs() > top / 2));
        }
    }

    #[test]
    fn bad_kernels_are_refused() {
        assert!(matches!(
            Kernel::new(vec![vec![1.0, 2.0], vec![3.0, 4.0]]),
            Err(KernelError::Side { .. })
        ));
        assert!(matches!(
            Kernel::new(vec![vec![1.0; 3], vec![1.0; 2], vec![1.0; 3]]),
            Err(KernelError::NotSquare { row: 1, .. })
        ));
        assert!(matches!(
            Kernel::new(vec![vec![0.0; 3]; 3]),
            Err(KernelError::Zero)
        ));
        let mut rows = vec![vec![1.0; 3]; 3];
        rows[2][1] = f64::NAN;
        assert_eq!(
            Kernel::new(rows),
            Err(KernelError::NotFinite { row: 2, col: 1 })
        );
        let k = Kernel::laplacian_of_gaussian(5, 1.0);
        assert!(quantise(&k, &factor(&k), 6, 12).is_err());
        assert!(quantise(&k, &factor(&k), 1, 19).is_err());
    }
}
