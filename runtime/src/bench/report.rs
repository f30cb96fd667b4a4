//! `harrier bench --report DIR`: a Markdown page with SVG plots (plotters, its SVG backend
//! only: no fonts or system libraries) and the first frame's corners per backend (JPEG).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use plotters::prelude::*;

use super::harness::Report;
use crate::frame::Frame;
use crate::overlay;

type Plot = Result<(), Box<dyn std::error::Error>>;

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn throughput(r: &Report, path: &Path) -> Plot {
    let root = SVGBackend::new(path, (720, 360)).into_drawing_area();
    root.fill(&WHITE)?;
    let rows: Vec<(String, f64, bool)> = r
        .backends
        .iter()
        .map(|b| (format!("{} x{}", b.name, b.threads), b.fps, false))
        .chain(
            r.projections
                .iter()
                .map(|p| (format!("PROJ. {}", p.from), p.fps, true)),
        )
        .collect();
    let max = rows.iter().map(|x| x.1).fold(1.0, f64::max) * 1.15;
    let mut c = ChartBuilder::on(&root)
        .caption(
            "throughput, frames/s (log scale; grey: PROJECTION, not measured)",
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(60)
        .y_label_area_size(60)
        .build_cartesian_2d(0..rows.len(), (0.1f64..max).log_scale())?;
    c.configure_mesh()
        .disable_x_mesh()
        .x_labels(rows.len())
        .x_label_formatter(&|i| rows.get(*i).map(|r| r.0.clone()).unwrap_or_default())
        .y_desc("frames/s")
        .draw()?;
    c.draw_series(rows.iter().enumerate().map(|(i, (_, v, proj))| {
        let col = if *proj {
            RGBColor(170, 170, 170)
        } else {
            colour(i)
        };
        Rectangle::new([(i, 0.1), (i + 1, v.max(0.1))], col.filled())
    }))?;
    root.present()?;
    Ok(())
}

fn pr_curve(r: &Report, path: &Path) -> Plot {
    let root = SVGBackend::new(path, (720, 360)).into_drawing_area();
    root.fill(&WHITE)?;
    let tmax = r
        .extra
        .pr_curve
        .iter()
        .flat_map(|c| c.1.iter().map(|p| p.0))
        .max()
        .unwrap_or(1) as f64;
    let tmin = r
        .extra
        .pr_curve
        .iter()
        .flat_map(|c| c.1.iter().map(|p| p.0))
        .min()
        .unwrap_or(1)
        .max(1) as f64;
    let mut c = ChartBuilder::on(&root)
        .caption(
            "precision (solid) and recall (dashed) vs threshold, against the float reference at the run's threshold",
            ("sans-serif", 13),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((tmin..tmax * 1.05).log_scale(), 0f64..1.05)?;
    c.configure_mesh()
        .x_desc("threshold (score units)")
        .draw()?;
    for (i, (name, pts)) in r.extra.pr_curve.iter().enumerate() {
        let col = colour(i);
        c.draw_series(LineSeries::new(
            pts.iter().map(|p| (p.0.max(1) as f64, p.1)),
            col.stroke_width(2),
        ))?
        .label(name.clone())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], col));
        c.draw_series(DashedLineSeries::new(
            pts.iter().map(|p| (p.0.max(1) as f64, p.2)),
            6,
            4,
            col.into(),
        ))?;
    }
    c.configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()?;
    root.present()?;
    Ok(())
}

fn repeatability(r: &Report, path: &Path) -> Plot {
    let fams: Vec<&str> = {
        let mut v: Vec<&str> = r.extra.warps.iter().map(|w| w.family).collect();
        v.dedup();
        v
    };
    let root =
        SVGBackend::new(path, (960, 300 * fams.len().div_ceil(3) as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let cells = root.split_evenly((fams.len().div_ceil(3), 3));
    let names: Vec<String> = {
        let mut v: Vec<String> = r.backends.iter().map(|b| b.name.clone()).collect();
        v.dedup();
        v
    };
    for (fam, cell) in fams.iter().zip(&cells) {
        let ws: Vec<_> = r.extra.warps.iter().filter(|w| w.family == *fam).collect();
        let lo = ws.iter().map(|w| w.strength).fold(f64::INFINITY, f64::min);
        let hi = ws
            .iter()
            .map(|w| w.strength)
            .fold(f64::NEG_INFINITY, f64::max);
        let pad = ((hi - lo) * 0.1).max(0.05);
        let mut c = ChartBuilder::on(cell)
            .caption(format!("repeatability: {fam}"), ("sans-serif", 14))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d(lo - pad..hi + pad, 0f64..1.05)?;
        c.configure_mesh().draw()?;
        for (i, name) in names.iter().enumerate() {
            let Some(row) = r.backends.iter().find(|b| &b.name == name) else {
                continue;
            };
            let pts: Vec<(f64, f64)> = ws
                .iter()
                .filter_map(|w| row.repeatability.get(&w.key()).map(|v| (w.strength, *v)))
                .collect();
            let col = colour(i);
            c.draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))?
                .label(name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], col));
            c.draw_series(pts.iter().map(|p| Circle::new(*p, 3, col.filled())))?;
        }
        c.configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE)
            .draw()?;
    }
    root.present()?;
    Ok(())
}

fn histogram(r: &Report, path: &Path) -> Plot {
    const BINS: usize = 20;
    let hi = r
        .extra
        .shift_errors
        .iter()
        .flat_map(|e| e.1.iter().copied())
        .fold(0.05, f64::max)
        .min(1.5);
    let step = hi / BINS as f64;
    let root = SVGBackend::new(path, (720, 360)).into_drawing_area();
    root.fill(&WHITE)?;
    let hists: Vec<(String, Vec<f64>)> = r
        .extra
        .shift_errors
        .iter()
        .map(|(n, e)| {
            let mut h = vec![0f64; BINS];
            for v in e {
                h[((v / step) as usize).min(BINS - 1)] += 1.0;
            }
            let total = e.len().max(1) as f64;
            (n.clone(), h.into_iter().map(|c| c / total).collect())
        })
        .collect();
    let ymax = hists
        .iter()
        .flat_map(|h| h.1.iter().copied())
        .fold(0.01, f64::max)
        * 1.1;
    let mut c = ChartBuilder::on(&root)
        .caption(
            "sub-pixel shift error on the synthetic scene (share of matched corners)",
            ("sans-serif", 14),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..hi, 0f64..ymax)?;
    c.configure_mesh()
        .x_desc("|detected - true shift|, px")
        .draw()?;
    for (i, (name, h)) in hists.iter().enumerate() {
        let col = colour(i);
        // A step outline per backend, so that several stay readable.
        let mut pts = vec![(0.0, 0.0)];
        for (b, v) in h.iter().enumerate() {
            pts.push((b as f64 * step, *v));
            pts.push(((b + 1) as f64 * step, *v));
        }
        pts.push((hi, 0.0));
        c.draw_series(LineSeries::new(pts, col.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], col));
    }
    c.configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()?;
    root.present()?;
    Ok(())
}

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// Writes `DIR/README.md`, its SVG plots and the corner overlays of `first` (the first
/// frame) per backend; `command` is quoted in the page.
pub fn write(r: &Report, first: &Frame, dir: &Path, command: &str) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let plot = |name: &str, f: fn(&Report, &Path) -> Plot| -> Result<()> {
        f(r, &dir.join(name)).map_err(|e| anyhow::anyhow!("cannot draw {name}: {e}"))
    };
    plot("throughput.svg", throughput)?;
    plot("pr_threshold.svg", pr_curve)?;
    plot("repeatability.svg", repeatability)?;
    plot("subpixel_hist.svg", histogram)?;
    let mut md = String::new();
    let m = &r.machine;
    writeln!(md, "# harrier bench report\n")?;
    writeln!(
        md,
        "Made by `{command}` on {} ({} threads, {}, Linux {}), harrier {}.",
        m.cpu, m.threads, m.arch, m.kernel, m.harrier
    )?;
    writeln!(md, "Settings: {}.\n", serde_json::to_string(&r.settings)?)?;
    writeln!(md, "## Measured\n")?;
    writeln!(md, "| backend | threads | frames | frames/s | Mpixel/s | latency p50 ms | p99 ms | precision | recall | same-pixel P / R | sub-pixel RMS px | repeatability (mean) | shift error mean / p95 px | cycles/frame |")?;
    writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )?;
    for b in &r.backends {
        writeln!(
            md,
            "| {} | {} | {} | {:.1} | {:.2} | {:.2} | {:.2} | {:.4} | {:.4} | {:.4} / {:.4} | {:.4} | {:.3} | {:.3} / {:.3} | {} |",
            b.name, b.threads, b.frames, b.fps, b.mpix_s, b.latency_ms_p50, b.latency_ms_p99,
            b.precision, b.recall, b.precision_same_pixel, b.recall_same_pixel, b.subpixel_rms,
            b.repeatability.get("mean").copied().unwrap_or(f64::NAN), b.shift_error_px,
            b.shift_error_p95_px, fmt(b.cycles_per_frame, 0)
        )?;
    }
    writeln!(md, "\nPrecision and recall are against the float reference (`cpu`) at the same threshold and k, matched within 1 px (and at the same integer pixel); `opencv-style` thresholds at {} of its largest response, so its figures compare a different detector with the reference; its frames/s are those of the baseline's plain Rust (written to be read against OpenCV's source, not for speed), not OpenCV's own (`scripts/speed-vs-opencv.py` times OpenCV). Repeatability: corners mapped through the warp and matched within 1.5 px, over min(corners in both). `cycles/frame`: sim, the model's count; rtl, the Verilated core's; fpga, the CYCLES register. `fpga` with `--device-model` times the real driver against the device model, an emulation of the board on this CPU: not the PL's speed.\n", r.settings.get("opencv_quality").map(|v| v.to_string()).unwrap_or_default())?;
    if !r.projections.is_empty() {
        writeln!(md, "## PROJECTION (not measured)\n")?;
        writeln!(md, "Frames/s that {} cores at the PL clock would give, from a cycle count: frames/s = cores x f / cycles. No board ran these.\n", super::harness::PL_CORES)?;
        writeln!(
            md,
            "| row | cycles/frame | frames/s | Mpixel/s | arithmetic |\n|---|---|---|---|---|"
        )?;
        for p in &r.projections {
            writeln!(
                md,
                "| {} | {:.0} | {:.1} | {:.1} | {} |",
                p.name, p.cycles_per_frame, p.fps, p.mpix_s, p.arithmetic
            )?;
        }
        writeln!(md)?;
    }
    writeln!(md, "## Plots\n")?;
    writeln!(md, "![throughput](throughput.svg)\n\n![precision and recall against threshold](pr_threshold.svg)\n\n![repeatability](repeatability.svg)\n\n![sub-pixel error](subpixel_hist.svg)\n")?;
    writeln!(md, "## The first frame's corners\n")?;
    for (name, det) in &r.extra.first_frame {
        // JPEG: a photo-sized overlay per backend stays small enough to commit.
        let file = format!("corners_{name}.jpg");
        overlay::render(first, det)
            .save_with_format(dir.join(&file), image::ImageFormat::Jpeg)
            .with_context(|| format!("cannot write {file}"))?;
        writeln!(
            md,
            "**{name}** ({} corners)\n\n![{name}]({file})\n",
            det.corners.len()
        )?;
    }
    std::fs::write(dir.join("README.md"), md).context("cannot write the report")?;
    Ok(())
}
