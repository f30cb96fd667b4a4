//! `harrier bench --report DIR`: a Markdown page with SVG plots (plotters, its SVG backend
//! only: no fonts or system libraries), the per-image CSV and the first frame's corners per
//! backend (JPEG). A backend keeps its colour in every plot; legends stand beside the plots,
//! never over their lines.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::harness::{Machine, Report, Row, MIN_P99_SAMPLES, PL_CORES};
use harrier_runtime::frame::Frame;
use harrier_runtime::overlay;

type Plot = Result<(), Box<dyn std::error::Error>>;

/// The backends' colours, by name (the same in every plot).
fn colour(name: &str) -> RGBColor {
    match name {
        "sim" => RGBColor(31, 119, 180),
        "cpu" => RGBColor(255, 127, 14),
        "opencv-style" => RGBColor(44, 160, 44),
        "fpga" => RGBColor(214, 39, 40),
        "rtl" => RGBColor(148, 103, 189),
        "opencv" => RGBColor(140, 86, 75),
        _ => RGBColor(23, 190, 207),
    }
}

const GREY: RGBColor = RGBColor(170, 170, 170);

/// Backend names in the report's order, once each.
fn names(r: &Report) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for b in &r.backends {
        if !v.contains(&b.name) {
            v.push(b.name.clone());
        }
    }
    v
}

/// A legend in its own area: a line (solid, or dashed as well when `dashed`) and a name per
/// entry, top to bottom.
fn legend(
    area: &DrawingArea<SVGBackend, Shift>,
    entries: &[(String, RGBColor)],
    notes: &[&str],
) -> Plot {
    let style = ("sans-serif", 13).into_font().color(&BLACK);
    for (i, (name, col)) in entries.iter().enumerate() {
        let y = 30 + 20 * i as i32;
        area.draw(&PathElement::new(
            vec![(4, y), (28, y)],
            col.stroke_width(3),
        ))?;
        area.draw(&Text::new(name.clone(), (34, y - 7), style.clone()))?;
    }
    for (i, n) in notes.iter().enumerate() {
        let y = 40 + 20 * (entries.len() + i) as i32;
        area.draw(&Text::new(n.to_string(), (4, y - 7), style.clone()))?;
    }
    Ok(())
}

/// Frames/s per row as horizontal bars (log scale), each labelled at its end, with the
/// repeats' min-max as an error bar; projections grey, below the measured rows.
fn throughput(r: &Report, path: &Path) -> Plot {
    struct Bar {
        label: String,
        fps: f64,
        spread: Option<(f64, f64)>,
        col: RGBColor,
    }
    let mut bars: Vec<Bar> = r
        .backends
        .iter()
        .map(|b| Bar {
            label: format!("{} x{}: {:.1}", b.name, b.threads, b.fps),
            fps: b.fps,
            spread: Some((b.fps_min, b.fps_max)),
            col: colour(&b.name),
        })
        .collect();
    bars.extend(r.projections.iter().map(|p| Bar {
        label: format!(
            "PROJECTION {} cores from {} cycles: {:.0}",
            p.cores, p.from, p.fps
        ),
        fps: p.fps,
        spread: None,
        col: GREY,
    }));
    let n = bars.len().max(1);
    let root = SVGBackend::new(path, (820, 60 + 28 * n as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let lo = bars
        .iter()
        .map(|b| b.fps)
        .fold(f64::INFINITY, f64::min)
        .max(0.1)
        / 3.0;
    let hi = bars.iter().map(|b| b.fps).fold(1.0, f64::max) * 400.0;
    let mut c = ChartBuilder::on(&root)
        .caption(
            "throughput, frames/s (log scale; bar: median of the repeats, whisker: min-max; grey: PROJECTION, not measured)",
            ("sans-serif", 13),
        )
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(10)
        .build_cartesian_2d((lo..hi).log_scale(), 0f64..n as f64)?;
    c.configure_mesh()
        .disable_y_mesh()
        .disable_y_axis()
        .x_labels(8)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .x_desc("frames/s")
        .draw()?;
    let font = ("sans-serif", 12).into_font();
    for (i, b) in bars.iter().enumerate() {
        // Top to bottom in the report's order; a gap between bars.
        let y = (n - 1 - i) as f64;
        c.draw_series(std::iter::once(Rectangle::new(
            [(lo, y + 0.15), (b.fps.max(lo), y + 0.85)],
            b.col.filled(),
        )))?;
        let mut end = b.fps;
        if let Some((min, max)) = b.spread {
            let m = y + 0.5;
            c.draw_series(std::iter::once(PathElement::new(
                vec![(min.max(lo), m), (max.max(lo), m)],
                BLACK.stroke_width(1),
            )))?;
            for x in [min, max] {
                c.draw_series(std::iter::once(PathElement::new(
                    vec![(x.max(lo), y + 0.3), (x.max(lo), y + 0.7)],
                    BLACK.stroke_width(1),
                )))?;
            }
            end = end.max(max);
        }
        c.draw_series(std::iter::once(Text::new(
            b.label.clone(),
            (end * 1.15, y + 0.72),
            font.clone(),
        )))?;
    }
    root.present()?;
    Ok(())
}

fn pr_curve(r: &Report, path: &Path) -> Plot {
    let root = SVGBackend::new(path, (820, 380)).into_drawing_area();
    root.fill(&WHITE)?;
    let (plot, side) = root.split_horizontally(660);
    let ths = || {
        r.extra
            .pr_curve
            .iter()
            .flat_map(|c| c.1.iter().map(|p| p.0.max(1)))
    };
    let tmax = ths().max().unwrap_or(2) as f64;
    let tmin = ths().min().unwrap_or(1) as f64;
    let frames = r.backends.first().map_or(0, |b| b.pr_curve_frames);
    let mut c = ChartBuilder::on(&plot)
        .caption(
            format!("precision and recall against the float reference at the run's threshold ({frames} frames)"),
            ("sans-serif", 13),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        // log10 of the threshold on a linear axis: ticks at any range, labelled in units.
        .build_cartesian_2d((tmin / 1.1).log10()..(tmax * 1.1).log10(), 0f64..1.05)?;
    c.configure_mesh()
        .x_labels(8)
        .x_label_formatter(&|v| format!("{:.0}", 10f64.powf(*v)))
        .x_desc("threshold (score units, log scale)")
        .y_desc("share")
        .draw()?;
    let mut entries = Vec::new();
    for (name, pts) in &r.extra.pr_curve {
        let col = colour(name);
        let p = |f: fn(&super::harness::PrPoint) -> Option<f64>| -> Vec<(f64, f64)> {
            pts.iter()
                .filter_map(|q| f(q).map(|v| ((q.0.max(1) as f64).log10(), v)))
                .collect()
        };
        c.draw_series(LineSeries::new(p(|q| q.1), col.stroke_width(2)))?;
        c.draw_series(DashedLineSeries::new(p(|q| q.2), 6, 4, col.stroke_width(2)))?;
        entries.push((name.clone(), col));
    }
    legend(&side, &entries, &["solid: precision", "dashed: recall"])?;
    root.present()?;
    Ok(())
}

fn repeatability(r: &Report, path: &Path) -> Plot {
    let fams: Vec<&str> = {
        let mut v: Vec<&str> = r.extra.warps.iter().map(|w| w.family).collect();
        v.dedup();
        v
    };
    let rows = fams.len().div_ceil(3) as u32;
    let root = SVGBackend::new(path, (1000, 50 + 300 * rows)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, grid) = root.split_vertically(50);
    // The backends that were warped (not the opencv row).
    let names: Vec<String> = names(r)
        .into_iter()
        .filter(|n| {
            r.backends
                .iter()
                .any(|b| &b.name == n && b.repeatability_frames > 0)
        })
        .collect();
    let frames = r.backends.first().map_or(0, |b| b.repeatability_frames);
    // The legend as one row above the grid.
    let font = ("sans-serif", 13).into_font();
    top.draw(&Text::new(
        format!(
            "repeatability: corners found again within 1.5 px after a known warp ({frames} frames)"
        ),
        (10, 6),
        font.clone(),
    ))?;
    for (i, name) in names.iter().enumerate() {
        let x = 10 + 150 * i as i32;
        top.draw(&PathElement::new(
            vec![(x, 36), (x + 24, 36)],
            colour(name).stroke_width(3),
        ))?;
        top.draw(&Text::new(name.clone(), (x + 30, 29), font.clone()))?;
    }
    let cells = grid.split_evenly((rows as usize, 3));
    for (fam, cell) in fams.iter().zip(&cells) {
        let ws: Vec<_> = r.extra.warps.iter().filter(|w| w.family == *fam).collect();
        let lo = ws.iter().map(|w| w.strength).fold(f64::INFINITY, f64::min);
        let hi = ws
            .iter()
            .map(|w| w.strength)
            .fold(f64::NEG_INFINITY, f64::max);
        let pad = ((hi - lo) * 0.1).max(0.05);
        let unit = match *fam {
            "shift" => "shift, px",
            "rotate" => "rotation, degrees",
            "scale" => "scale factor",
            "affine" => "shear",
            "brightness" => "brightness gain",
            "noise" => "noise sigma, grey levels",
            _ => "strength",
        };
        let mut c = ChartBuilder::on(cell)
            .caption(fam, ("sans-serif", 14))
            .margin(8)
            .x_label_area_size(38)
            .y_label_area_size(48)
            .build_cartesian_2d(lo - pad..hi + pad, 0f64..1.05)?;
        c.configure_mesh()
            .x_labels(5)
            .y_labels(6)
            .x_desc(unit)
            .y_desc("repeatability")
            .draw()?;
        for name in &names {
            let Some(row) = r.backends.iter().find(|b| &b.name == name) else {
                continue;
            };
            let pts: Vec<(f64, f64)> = ws
                .iter()
                .filter_map(|w| {
                    row.repeatability
                        .get(&w.key())
                        .copied()
                        .flatten()
                        .map(|v| (w.strength, v))
                })
                .collect();
            let col = colour(name);
            c.draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))?;
            c.draw_series(pts.iter().map(|p| Circle::new(*p, 3, col.filled())))?;
        }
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
    let root = SVGBackend::new(path, (820, 380)).into_drawing_area();
    root.fill(&WHITE)?;
    let (plot, side) = root.split_horizontally(660);
    let hists: Vec<(String, Vec<f64>, usize)> = r
        .extra
        .shift_errors
        .iter()
        .map(|(n, e)| {
            let mut h = vec![0f64; BINS];
            for v in e {
                h[((v / step) as usize).min(BINS - 1)] += 1.0;
            }
            let total = e.len().max(1) as f64;
            (
                n.clone(),
                h.into_iter().map(|c| c / total).collect(),
                e.len(),
            )
        })
        .collect();
    let ymax = hists
        .iter()
        .flat_map(|h| h.1.iter().copied())
        .fold(0.01, f64::max)
        * 1.1;
    let scene = r
        .backends
        .first()
        .map_or(String::new(), |b| b.shift_scene.clone());
    let mut c = ChartBuilder::on(&plot)
        .caption(
            format!("sub-pixel shift error on the {scene} (not the input frames)"),
            ("sans-serif", 13),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..hi, 0f64..ymax)?;
    c.configure_mesh()
        .x_labels(8)
        .x_desc("|detected - true shift|, px")
        .y_desc("share of matched corners")
        .draw()?;
    let mut entries = Vec::new();
    for (name, h, n) in &hists {
        let col = colour(name);
        // A step outline per backend, so that several stay readable.
        let mut pts = vec![(0.0, 0.0)];
        for (b, v) in h.iter().enumerate() {
            pts.push((b as f64 * step, *v));
            pts.push(((b + 1) as f64 * step, *v));
        }
        pts.push((hi, 0.0));
        c.draw_series(LineSeries::new(pts, col.stroke_width(2)))?;
        entries.push((format!("{name} ({n})"), col));
    }
    legend(&side, &entries, &["(matched corners)"])?;
    root.present()?;
    Ok(())
}

/// A median's 95% interval as `[low, high]` (`[null]`: too few pairs to bootstrap).
pub(crate) fn interval(v: Option<[f64; 2]>, digits: usize) -> String {
    match v {
        Some([lo, hi]) => format!("[{lo:.digits$}, {hi:.digits$}]"),
        None => "[null]".into(),
    }
}

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The machine line of the table and the report.
pub fn machine_line(m: &Machine) -> String {
    let load = m.load_average.map_or("-".into(), |l| {
        format!("{:.2} {:.2} {:.2}", l[0], l[1], l[2])
    });
    format!(
        "{} ({} threads, {}, SIMD {}, Linux {}), load average {load}, harrier {} at commit {}",
        m.cpu, m.threads, m.arch, m.simd, m.kernel, m.harrier, m.commit
    )
}

/// The per-image figures as CSV: one line per frame and backend.
pub fn images_csv(r: &Report) -> String {
    let mut s = String::from(
        "image,backend,width,height,corners,reference_corners,matched,precision,recall,opencv_common,opencv_missed,opencv_extra\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
    for i in &r.images {
        let ag = |f: fn(&super::harness::Agreement) -> usize| {
            i.opencv
                .as_ref()
                .map_or(String::new(), |a| f(a).to_string())
        };
        // A name with a comma or a quote is quoted (RFC 4180).
        let name = if i.image.contains([',', '"', '\n']) {
            format!("\"{}\"", i.image.replace('"', "\"\""))
        } else {
            i.image.clone()
        };
        let _ = writeln!(
            s,
            "{name},{},{},{},{},{},{},{},{},{},{},{}",
            i.backend,
            i.width,
            i.height,
            i.corners,
            i.reference_corners,
            i.matched,
            opt(i.precision),
            opt(i.recall),
            ag(|a| a.common),
            ag(|a| a.missed),
            ag(|a| a.extra),
        );
    }
    s
}

fn table_row(b: &Row) -> String {
    format!(
        "| {} | {} | {} x {} | {:.1} ({:.1}–{:.1}) | {:.2} | {:.2} / {} | {} | {} | {} | {} / {} | {} | {} | {} / {} | {} | {} |",
        b.name,
        b.threads,
        b.frames,
        b.repeats,
        b.fps,
        b.fps_min,
        b.fps_max,
        b.mpix_s,
        b.compute_ms_p50,
        fmt(b.compute_ms_p99, 2),
        fmt(b.queue_ms_p50, 1),
        fmt(b.precision, 4),
        fmt(b.recall, 4),
        fmt(b.precision_same_pixel, 4),
        fmt(b.recall_same_pixel, 4),
        fmt(b.subpixel_rms, 4),
        fmt(b.repeatability.get("mean").copied().flatten(), 3),
        fmt(b.shift_error_px, 3),
        fmt(b.shift_error_p95_px, 3),
        b.opencv_agreement
            .map_or("-".into(), |a| format!("{} / {} / {}", a.common, a.missed, a.extra)),
        fmt(b.cycles_per_frame, 0)
    )
}

/// Writes `DIR/README.md`, its SVG plots, `DIR/images.csv` and the corner overlays of
/// `first` (the first frame) per backend; `command` is quoted in the page.
pub fn write(r: &Report, first: &Frame, dir: &Path, command: &str) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let plot = |name: &str, f: fn(&Report, &Path) -> Plot| -> Result<()> {
        f(r, &dir.join(name)).map_err(|e| anyhow::anyhow!("cannot draw {name}: {e}"))
    };
    plot("throughput.svg", throughput)?;
    plot("pr_threshold.svg", pr_curve)?;
    plot("repeatability.svg", repeatability)?;
    plot("subpixel_hist.svg", histogram)?;
    std::fs::write(dir.join("images.csv"), images_csv(r)).context("cannot write images.csv")?;
    let mut md = String::new();
    writeln!(md, "# harrier bench report\n")?;
    writeln!(md, "Made by `{command}` on {}.", machine_line(&r.machine))?;
    writeln!(md, "Settings: {}.\n", serde_json::to_string(&r.settings)?)?;
    for n in &r.notes {
        writeln!(md, "Note: {n}.\n")?;
    }
    writeln!(md, "## Measured\n")?;
    writeln!(md, "| backend | threads | frames x repeats | frames/s median (min–max) | Mpixel/s | compute ms p50 / p99 | queue ms p50 | precision | recall | same-pixel P / R | sub-pixel RMS px | repeatability (mean) | shift error mean / p95 px | OpenCV common / missed / extra | cycles/frame |")?;
    writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )?;
    for b in &r.backends {
        writeln!(md, "{}", table_row(b))?;
    }
    let b0 = r.backends.first();
    writeln!(md, "\nEvery input frame is timed (after {} untimed pass(es), {} timed ones: frames/s is their median, min–max their spread), scored against the float reference (`cpu`) at the same threshold and k, matched within 1 px (and at the same integer pixel), warped for repeatability ({} frames per warp) and thresholded for the precision/recall curve ({} frames). The shift error is measured on a {} (not the input frames). Compute is the time on the core; the bench submits every frame at once, so the queue column is waiting for a core, not a camera's latency; a p99 needs {MIN_P99_SAMPLES} samples (else `-`, null in the JSON). A figure with nothing to count (no corners) is `-`, null in the JSON. `opencv-style` (the Rust baseline of OpenCV's recipe) and `opencv` (real OpenCV through python3, timed in Python around `cornerHarris` + dilate + `cornerSubPix`) threshold at {} of their largest response, so their precision and recall compare a different detector with the reference; OpenCV common / missed / extra: each backend's corners against real OpenCV's, within 1 px, over every frame (Vitis Vision's form). Repeatability: corners mapped through the warp and matched within 1.5 px, over min(corners in both). `cycles/frame`: sim, the model's count; rtl, the Verilated core's; fpga, the CYCLES register. `fpga` with `--device-model` times the real driver against the device model, an emulation of the board on this CPU: not the PL's speed. Per image: [images.csv](images.csv).\n",
        b0.map_or(0, |b| b.warmup), b0.map_or(0, |b| b.repeats), b0.map_or(0, |b| b.repeatability_frames),
        b0.map_or(0, |b| b.pr_curve_frames), b0.map_or("-", |b| b.shift_scene.as_str()),
        r.settings.get("opencv_quality").map(|v| v.to_string()).unwrap_or_default())?;
    let a = &r.corner_accuracy;
    writeln!(md, "## Where the corners are\n")?;
    writeln!(
        md,
        "Each true vertex of {} ({} vertices) against the nearest detection within {} px; the misses are counted apart, not in the mean.\n",
        a.scene, a.vertices, a.gate_px
    )?;
    writeln!(md, "| detector | locator | matched | missed | mean abs error px | p95 px |\n|---|---|---|---|---|---|")?;
    for row in &a.rows {
        writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} |",
            row.name,
            row.locator,
            row.matched,
            row.misses,
            fmt(row.mean_abs_error_px, 3),
            fmt(row.p95_error_px, 3)
        )?;
    }
    writeln!(
        md,
        "\nThe shift error of `sim` with `locator = forstner`: {} px over {} matches.\n",
        fmt(a.forstner_shift_error_px, 3),
        a.forstner_shift_matches
    )?;
    if let Some(vo) = &r.vo {
        writeln!(md, "## A VO front end on it\n")?;
        let references = if vo.ratio_reference.is_empty() {
            "OpenCV (not run here: null)".to_string()
        } else {
            let r: Vec<String> = vo
                .ratio_reference
                .iter()
                .map(|(front_end, row)| format!("`{row}` for {front_end}"))
                .collect();
            r.join(", ")
        };
        writeln!(
            md,
            "The {} of {} frames of {}x{} ({}° across), textured with {}, at a model threshold of {}. KLT: the first frame's corners tracked by pyramidal Lucas-Kanade (kept when tracking back lands near the start), the pose by RANSAC on the essential matrix; re-detection: the second frame's own corners associated through the KLT predictions, the pose solved on them. Medians over the frame pairs with a pose, with their 95% intervals (a bootstrap over blocks of 10 consecutive pairs: null below 20 pairs); errors against the rendered poses. \"Over OpenCV's\": the median over that of {}, on the pairs both solved and resampled by the same blocks (paired). The front end's settings: {}.\n",
            vo.sequence, vo.frames, vo.width, vo.height, vo.fov_deg, vo.textures.join(", "), vo.threshold,
            references,
            serde_json::to_string(&vo.front_end)?
        )?;
        writeln!(md, "| detector | selection | front end | rotation deg/frame | translation direction deg [95% interval] | over OpenCV's [95% interval] | pairs solved | corners a frame | point pairs a frame pair |\n|---|---|---|---|---|---|---|---|---|")?;
        for row in &vo.rows {
            writeln!(
                md,
                "| {} | {} | {} | {} | {} {} | {} {} | {} / {} | {:.0} | {:.0} |",
                row.detector,
                row.selection,
                row.front_end,
                fmt(row.rotation_deg_median, 4),
                fmt(row.direction_deg_median, 3),
                interval(row.direction_deg_ci95, 3),
                fmt(row.direction_ratio, 3),
                interval(row.direction_ratio_ci95, 3),
                row.solved,
                row.frame_pairs,
                row.mean_corners,
                row.mean_point_pairs
            )?;
        }
        writeln!(md)?;
    }
    if !r.projections.is_empty() {
        writeln!(md, "## PROJECTION (not measured)\n")?;
        writeln!(md, "Frames/s that {PL_CORES} cores at the PL clock would give: the least of three limits, PL (cores x f / cycles), DDR (the board's peak bandwidth, bus width x transfer rate, x efficiency {} / the bytes a frame moves: MM2S input, S2MM records, the host's share on the counted path: the pixels it copies in, read and written, and the records it reads) and host (the A9's counted work per frame from docs/bench/host-arm.json with named cycle costs; null, not counted, without it) (bench/src/limits.rs). No board ran these.\n", super::limits::DDR_EFFICIENCY)?;
        writeln!(
            md,
            "| row | board | cycles/frame | PL frames/s | DDR frames/s | host frames/s | frames/s | bound by | Mpixel/s |\n|---|---|---|---|---|---|---|---|---|"
        )?;
        let show = |l: &super::limits::Limit| {
            l.fps.map_or_else(
                || format!("- ({})", l.reason.as_deref().unwrap_or("null")),
                |f| format!("{f:.1}"),
            )
        };
        for p in &r.projections {
            writeln!(
                md,
                "| {} | {} | {:.0} | {} | {} | {} | {:.1} | **{}** | {:.1} |",
                p.name,
                p.board,
                p.cycles_per_frame,
                show(&p.limits.pl),
                show(&p.limits.ddr),
                show(&p.limits.host),
                p.fps,
                p.bound_by,
                p.mpix_s
            )?;
        }
        writeln!(md)?;
        for p in &r.projections {
            writeln!(
                md,
                "- {}: PL {}; DDR {}; host {}",
                p.name, p.limits.pl.arithmetic, p.limits.ddr.arithmetic, p.limits.host.arithmetic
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
