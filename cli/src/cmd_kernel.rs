//! `harrier kernel MATRIX`: the paper's method as a tool. Factors a 2-D kernel into rank-k
//! separable terms by SVD, quantises each rank to `conv_factored`'s coefficient format
//! (signed TW-bit taps, one power-of-two scale) and prints the approximation error of
//! every k. The factoring and the model are `harrier_sim::kernel` (the bit-exact model of
//! `hw/study/conv_factored.v` lives with the other models).

use std::io::{Read, Write};
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use harrier_sim::kernel::{factor, quantise, truncation_error, Kernel, Quantised};

/// The largest kernel file read (a 31 x 31 kernel is a few kB).
const MAX_INPUT: u64 = 1 << 20;
/// `conv_factored`'s RANK bound.
const RTL_MAX_RANK: usize = 4;
/// The kernel's largest magnitude is taken within 2^-MAX_EXP ..= 2^MAX_EXP: the taps are
/// TW-bit integers under one power-of-two scale, which the 48-bit output's consumer
/// applies; beyond it the scale is absurd (and f64 squares overflow or go subnormal).
const MAX_EXP: i32 = 64;

#[derive(clap::Args, Debug)]
pub struct KernelArgs {
    /// The kernel, square with an odd side 3..=31: rows of numbers (separated by spaces or
    /// commas, `#` starts a comment) or a JSON array of rows; `-` reads stdin.
    pub matrix: PathBuf,
    /// Tap bits (signed) of conv_factored's coefficients (its TW parameter).
    #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u32).range(2..=18))]
    pub tw: u32,
    /// Also print the quantised taps of this rank (U and V, and as Verilog parameters).
    #[arg(long)]
    pub rank: Option<usize>,
    /// Print JSON: every rank's errors and taps.
    #[arg(long)]
    pub json: bool,
}

fn read_input(path: &std::path::Path) -> Result<String> {
    let mut text = String::new();
    let what = if path.as_os_str() == "-" {
        std::io::stdin()
            .take(MAX_INPUT + 1)
            .read_to_string(&mut text)
            .context("cannot read the kernel from stdin")?;
        "stdin".to_string()
    } else {
        text = harrier_runtime::config::read_bounded(path, MAX_INPUT)
            .with_context(|| format!("cannot open {}", path.display()))?;
        path.display().to_string()
    };
    if text.len() as u64 > MAX_INPUT {
        bail!("{what}: larger than {MAX_INPUT} bytes, not a kernel");
    }
    Ok(text)
}

/// A kernel from text: a JSON array of rows, or rows of numbers one a line.
pub fn parse(text: &str) -> Result<Kernel> {
    let rows: Vec<Vec<f64>> = if text.trim_start().starts_with('[') {
        serde_json::from_str(text).context("not a JSON array of rows of numbers")?
    } else {
        let mut rows = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("");
            let row = line
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|t| !t.is_empty())
                .map(|t| {
                    t.parse::<f64>()
                        .with_context(|| format!("line {}: '{t}' is not a number", i + 1))
                })
                .collect::<Result<Vec<f64>>>()?;
            if !row.is_empty() {
                rows.push(row);
            }
        }
        if rows.is_empty() {
            bail!("no kernel values (empty input)");
        }
        rows
    };
    Ok(Kernel::new(rows)?)
}

/// The kernel scaled by an even power of two (exact) so that its largest magnitude is in
/// [0.25, 1), and that power: the factoring and the norm never see huge or subnormal
/// values. Even, so that each term's sigma splits between its two vectors by an exact
/// power of two too (sqrt(2^-p)), and the quantised taps are those of the unscaled kernel.
/// A kernel whose largest magnitude is outside 2^-MAX_EXP ..= 2^MAX_EXP is refused.
fn normalised(k: &Kernel) -> Result<(Kernel, i32)> {
    let n = k.side();
    let big = (0..n * n).fold(0.0f64, |a, i| a.max(k.at(i / n, i % n).abs()));
    let p = big.log2().floor() as i32 + 1;
    let p = p + p.rem_euclid(2);
    if !(-MAX_EXP..=MAX_EXP).contains(&p) {
        bail!(
            "the kernel's largest magnitude {big:e} is outside 2^-{MAX_EXP} ..= 2^{MAX_EXP}: \
             the taps' one power-of-two scale would be absurd; scale the kernel"
        );
    }
    let s = 2f64.powi(-p);
    let rows = (0..n)
        .map(|r| (0..n).map(|c| k.at(r, c) * s).collect())
        .collect();
    Ok((Kernel::new(rows)?, p))
}

pub fn kernel(args: &KernelArgs) -> Result<()> {
    let k = parse(&read_input(&args.matrix)?)?;
    let (unit, p) = normalised(&k)?;
    let n = k.side();
    if let Some(r) = args.rank {
        if r < 1 || r > n {
            bail!("--rank {r} is outside 1..={n} for a {n}x{n} kernel");
        }
    }
    // Factored at unit scale; the scale goes back into the shift and the sigmas.
    let mut terms = factor(&unit);
    let ranks: Vec<Quantised> = (1..=n)
        .map(|r| {
            quantise(&unit, &terms, r, args.tw).map(|mut q| {
                q.shift -= p;
                q
            })
        })
        .collect::<Result<_, _>>()?;
    let up = 2f64.powi(p);
    for t in &mut terms {
        t.sigma *= up;
    }
    let mut out = std::io::stdout().lock();
    if args.json {
        let list: Vec<serde_json::Value> = ranks
            .iter()
            .zip(&terms)
            .map(|(q, t)| {
                serde_json::json!({
                    "rank": q.rank(),
                    "sigma": t.sigma,
                    "svd_error": truncation_error(&terms, q.rank()),
                    "error": q.error(&k),
                    "max_abs_error": q.max_abs_error(&k),
                    "shift": q.shift,
                    "u": q.u,
                    "v": q.v,
                })
            })
            .collect();
        let doc = serde_json::json!({
            "n": n,
            "tw": args.tw,
            "norm": k.norm(),
            "rtl_max_rank": RTL_MAX_RANK,
            "ranks": list,
        });
        writeln!(out, "{}", serde_json::to_string(&doc)?).context("cannot write to stdout")?;
        return Ok(());
    }
    let mut text = format!(
        "kernel {n}x{n}, Frobenius norm {:.6}; taps {}-bit signed, K ~ 2^-shift * sum_r U_r (x) V_r\n\
         errors relative to the norm; conv_factored takes RANK 1..={RTL_MAX_RANK}\n\
         rank  sigma         svd_error     error         max_abs_error  shift\n",
        k.norm(),
        args.tw
    );
    for (q, t) in ranks.iter().zip(&terms) {
        text += &format!(
            "{:>4}  {:<12.6e}  {:<12.6e}  {:<12.6e}  {:<13.6e}  {}\n",
            q.rank(),
            t.sigma,
            truncation_error(&terms, q.rank()),
            q.error(&k),
            q.max_abs_error(&k),
            q.shift
        );
    }
    if let Some(r) = args.rank {
        let q = &ranks[r - 1];
        text += &format!("\nrank {r} taps (shift {}):\n", q.shift);
        for (i, (u, v)) in q.u.iter().zip(&q.v).enumerate() {
            text += &format!("U{i} = {u:?}\nV{i} = {v:?}\n");
        }
        if r <= RTL_MAX_RANK {
            let (u, v) = q.verilog();
            text += &format!(
                "conv_factored #(.N({n}), .RANK({r}), .TW({}), .U({u}), .V({v}))\n",
                q.tw
            );
        } else {
            text += &format!("(conv_factored takes RANK 1..={RTL_MAX_RANK})\n");
        }
    }
    out.write_all(text.as_bytes())
        .context("cannot write to stdout")?;
    Ok(())
}
