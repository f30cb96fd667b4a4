//! `harrier bench`: the benchmark harness against CPU Harris (`--input ... --backends ...`,
//! or `--quick`), and the runtime's own cost per frame (`--runtime-cost`, also what a bare
//! `harrier bench` measures, as before).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::ArgGroup;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::harness::{self, Options};
use crate::{measure, report};
use harrier_runtime::backend::{self, BackendKind, OpenOptions};
use harrier_runtime::frame::Frame;
use harrier_runtime::scheduler::Settings;
use harrier_runtime::source::{self, parse_size, Pattern};
use harrier_sim::{spec, Config};

/// Two modes in one command; each refuses the other's flags (clap's conflict message).
#[derive(clap::Args, Debug)]
#[command(
    group(ArgGroup::new("harness").multiple(true).conflicts_with("cost").args([
        "input", "raw", "limit", "backends", "threads", "json", "report", "quick",
        "threshold", "k", "opencv_quality", "no_progress", "repeats", "warmup", "no_opencv",
        "projection_board", "host_counts", "vo_frames", "vo_size",
    ])),
    group(ArgGroup::new("cost").multiple(true).args([
        "runtime_cost", "backend", "cores", "cameras", "frames", "size",
    ])),
)]
pub struct BenchArgs {
    /// The runtime's own cost per frame (the default when no --input and no --quick).
    #[arg(long)]
    pub runtime_cost: bool,
    /// Frames to bench, as `harrier run --input` takes them (images, folders, KITTI, globs,
    /// raw video with --raw, synthetic:...): several after one --input (a shell glob), and
    /// repeatable.
    #[arg(long, num_args = 1..)]
    pub input: Vec<String>,
    /// The inputs are raw 8-bit frames of this size, `WxH`.
    #[arg(long)]
    pub raw: Option<String>,
    /// At most this many frames per input.
    #[arg(long)]
    pub limit: Option<u64>,
    /// Comma-separated: sim, cpu, fpga (with --device-model without a board), rtl (built
    /// with --features rtl), opencv-style.
    #[arg(long, default_value = "sim,cpu,opencv-style")]
    pub backends: String,
    /// Threads for the second throughput row (the first is at 1); default: the machine's.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write the results as JSON here (`-`: stdout), and the per-image figures as CSV
    /// beside it (`OUT.json` → `OUT.csv`).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a Markdown report with SVG plots into this folder.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Two small frames (the first two inputs, centre-cropped to 256x192; synthetic ones
    /// without --input), one warp of each kind, three shifts: for CI.
    #[arg(long)]
    pub quick: bool,
    /// The board whose DDR bandwidth and A9 clock the PROJECTION's DDR and host limits use:
    /// pynq-z2 (16-bit DDR3), zedboard, zybo-z7-20, zc706, mini-itx.
    #[arg(long, default_value = "pynq-z2")]
    pub projection_board: String,
    /// The host's counted work per frame on the A9 (the PROJECTION's host limit); absent:
    /// the host limit is null, "not counted".
    #[arg(long, default_value = "docs/bench/host-arm.json")]
    pub host_counts: PathBuf,
    /// Score threshold in score units (hw/SPEC.md §4).
    #[arg(long, allow_hyphen_values = true, default_value_t = spec::DEFAULT_THRESHOLD.to_string())]
    pub threshold: String,
    /// Harris k, a real number in [0, 0.25).
    #[arg(long, default_value_t = 0.04)]
    pub k: f64,
    /// opencv-style: a corner where R > QUALITY · max R (OpenCV's usual 0.01).
    #[arg(long, default_value_t = 0.01)]
    pub opencv_quality: f64,
    /// Timed passes over the frames (frames/s is their median; default 5, --quick 3).
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Untimed passes first.
    #[arg(long, default_value_t = 1)]
    pub warmup: usize,
    /// No real-OpenCV row (by default it runs when python3 has opencv-python).
    #[arg(long)]
    pub no_opencv: bool,
    /// Also run the VO front ends on a rendered corridor of this many frames, textured with
    /// the first five inputs (the `vo` section; --quick: 6 frames of 256x144).
    #[arg(long)]
    pub vo_frames: Option<usize>,
    /// The corridor's frame size, `WxH`.
    #[arg(long, default_value = "640x360")]
    pub vo_size: String,
    /// Never draw a progress bar.
    #[arg(long)]
    pub no_progress: bool,
    /// --runtime-cost: the backend (`null` answers at once: the figure is the runtime's own cost).
    #[arg(long, value_enum, default_value = "null")]
    pub backend: BackendKind,
    /// --runtime-cost: cores.
    #[arg(long, default_value_t = 5)]
    pub cores: usize,
    /// --runtime-cost: cameras (frames are spread over them).
    #[arg(long, default_value_t = 1)]
    pub cameras: u32,
    /// --runtime-cost: frames.
    #[arg(long, default_value_t = 20_000)]
    pub frames: u64,
    /// --runtime-cost: frame size.
    #[arg(long, default_value = "640x480")]
    pub size: String,
    /// fpga: the device model.
    #[arg(long)]
    pub device_model: bool,
}

/// The most pixels the vo section renders (frames x width x height, one byte each).
const VO_MAX_BYTES: u64 = 1 << 30;

pub fn bench(a: &BenchArgs) -> Result<()> {
    if a.runtime_cost || (a.input.is_empty() && !a.quick) {
        return runtime_cost(a);
    }
    let list = harness::parse_list(&a.backends)?;
    let threshold = harrier_runtime::config::parse_threshold(&a.threshold)?;
    let Some(k) = Config::k_from_f64(a.k) else {
        bail!("invalid k {}: expected a real number in [0, 0.25)", a.k);
    };
    if !(a.opencv_quality > 0.0 && a.opencv_quality < 1.0) {
        bail!(
            "invalid --opencv-quality {}: expected a share in (0, 1)",
            a.opencv_quality
        );
    }
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if threads == 0 || threads > harrier_runtime::config::MAX_CORES {
        bail!(
            "invalid --threads {threads}: expected 1 to {}",
            harrier_runtime::config::MAX_CORES
        );
    }
    let repeats = a.repeats.unwrap_or(if a.quick { 3 } else { 5 });
    if repeats == 0 {
        bail!("invalid --repeats 0: at least one timed pass is needed");
    }
    let (names, frames): (Vec<String>, Vec<Frame>) = load(a)?.into_iter().unzip();
    let opts = Options {
        warmup: a.warmup,
        repeats,
        opencv: !a.no_opencv,
        threads,
        quick: a.quick,
        settings: Settings {
            threshold,
            k,
            max_corners: spec::DEFAULT_MAX_CORNERS,
            ..Settings::default()
        },
        quality: a.opencv_quality,
        device_model: a.device_model,
        projection_board: crate::limits::board(&a.projection_board)?,
        host_counts: crate::limits::HostCounts::load(&a.host_counts)?,
    };
    let pb = if a.no_progress || a.quick {
        ProgressBar::hidden()
    } else {
        let pb = ProgressBar::with_draw_target(
            Some(harness::steps(&list, threads)),
            ProgressDrawTarget::stderr(),
        );
        pb.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} {msg}",
            )
            .expect("template"),
        );
        pb
    };
    let vo_size = match parse_size(&a.vo_size) {
        Some(s) if s.0 >= 64 && s.1 >= 48 => s,
        _ => bail!(
            "invalid --vo-size '{}': expected WxH of at least 64x48",
            a.vo_size
        ),
    };
    let vo_frames = match (a.vo_frames, a.quick) {
        (Some(n), _) if n < 2 => bail!("invalid --vo-frames {n}: at least 2 (one frame pair)"),
        // The corridor is rendered in memory before the front ends run.
        (Some(n), _) if n as u64 * vo_size.0 as u64 * vo_size.1 as u64 > VO_MAX_BYTES => bail!(
            "invalid --vo-frames {n}: {n} frames of {}x{} are more than {} MiB of pixels",
            vo_size.0,
            vo_size.1,
            VO_MAX_BYTES >> 20
        ),
        (Some(n), _) => Some((n, vo_size)),
        (None, true) => Some((6, (256, 144))),
        (None, false) => None,
    };
    let mut r = harness::run(&frames, &names, &list, &opts, &pb)?;
    if let Some((n, size)) = vo_frames {
        pb.set_message(format!("vo: {n} corridor frames"));
        r.vo = Some(crate::vo::run(
            &frames,
            &names,
            n,
            size,
            opts.opencv,
            &mut r.notes,
        )?);
    }
    pb.finish_and_clear();
    // The table goes to stderr when the JSON takes stdout.
    let to_stdout = a.json.as_ref().is_none_or(|p| p.as_os_str() != "-");
    print_table(&r, to_stdout);
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&r)? + "\n";
        if path.as_os_str() == "-" {
            std::io::stdout().lock().write_all(text.as_bytes())?;
        } else {
            std::fs::write(path, text)
                .with_context(|| format!("cannot write {}", path.display()))?;
            let csv = path.with_extension("csv");
            std::fs::write(&csv, report::images_csv(&r))
                .with_context(|| format!("cannot write {}", csv.display()))?;
        }
    }
    if let Some(dir) = &a.report {
        let cmd = std::iter::once("harrier".to_string())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" ");
        report::write(&r, &frames[0], dir, &cmd)?;
        eprintln!(
            "harrier bench: report in {}",
            dir.join("README.md").display()
        );
    }
    Ok(())
}

/// The frames and their names, as `harrier run` opens its inputs (quick: two, cropped small).
fn load(a: &BenchArgs) -> Result<Vec<(String, Frame)>> {
    let raw = match &a.raw {
        Some(s) => {
            Some(parse_size(s).with_context(|| format!("invalid --raw '{s}': expected WxH"))?)
        }
        None => None,
    };
    let mut frames = Vec::new();
    for spec in &a.input {
        let src = source::open(spec, raw)?;
        let limit = if a.quick { Some(2) } else { a.limit };
        for sf in src.frames.take(limit.map_or(usize::MAX, |l| l as usize)) {
            let sf = sf?;
            let f = match sf.input.into_frame() {
                Ok(f) => f,
                Err(e) => bail!("{}: {e}", sf.source),
            };
            frames.push((sf.source, f));
        }
    }
    if a.quick {
        if frames.is_empty() {
            frames = vec![
                (
                    "synthetic:squares".into(),
                    source::pattern_frame(Pattern::Squares, 256, 192, 0),
                ),
                (
                    "synthetic:checker".into(),
                    source::pattern_frame(Pattern::Checker, 256, 192, 3),
                ),
            ];
        }
        frames.truncate(2);
        frames = frames
            .into_iter()
            .map(|(n, f)| (n, crop(&f, 256, 192)))
            .collect();
    }
    if frames.is_empty() {
        bail!("no frames in the inputs");
    }
    Ok(frames)
}

fn crop(f: &Frame, w: u32, h: u32) -> Frame {
    let (w, h) = (w.min(f.width), h.min(f.height));
    let (x0, y0) = ((f.width - w) / 2, (f.height - h) / 2);
    let mut px = Vec::with_capacity((w * h) as usize);
    for y in y0..y0 + h {
        let row = (y * f.width + x0) as usize;
        px.extend_from_slice(&f.pixels[row..row + w as usize]);
    }
    Frame {
        width: w,
        height: h,
        pixels: px,
    }
}

fn print_table(r: &harness::Report, to_stdout: bool) {
    let mut out: Box<dyn Write> = if to_stdout {
        Box::new(std::io::stdout().lock())
    } else {
        Box::new(std::io::stderr().lock())
    };
    let _ = writeln!(out, "{}", report::machine_line(&r.machine));
    let _ = writeln!(
        out,
        "{:<14} {:>3} {:>9} {:>15} {:>8} {:>9} {:>8} {:>8} {:>6} {:>6} {:>7} {:>6} {:>7} {:>15}",
        "backend",
        "thr",
        "frames",
        "frames/s (min-max)",
        "Mpix/s",
        "compute",
        "p99 ms",
        "queue",
        "prec",
        "recall",
        "sub rms",
        "repeat",
        "shift",
        "cv common/miss/extra"
    );
    let f = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |v| format!("{v:.d$}"));
    for b in &r.backends {
        let _ = writeln!(
            out,
            "{:<14} {:>3} {:>9} {:>15} {:>8.2} {:>9} {:>8} {:>8} {:>6} {:>6} {:>7} {:>6} {:>7} {:>15}",
            b.name,
            b.threads,
            format!("{}x{}", b.frames, b.repeats),
            format!("{:.1} ({:.0}-{:.0})", b.fps, b.fps_min, b.fps_max),
            b.mpix_s,
            f(Some(b.compute_ms_p50), 2),
            f(b.compute_ms_p99, 2),
            f(b.queue_ms_p50, 1),
            f(b.precision, 3),
            f(b.recall, 3),
            f(b.subpixel_rms, 4),
            f(b.repeatability.get("mean").copied().flatten(), 3),
            f(b.shift_error_px, 4),
            b.opencv_agreement
                .map_or("-".into(), |a| format!("{}/{}/{}", a.common, a.missed, a.extra)),
        );
    }
    let _ = writeln!(
        out,
        "frames: input frames x timed repeats (each scored, warped and thresholded; the shift \
         error is on a synthetic scene); compute and p99: ms on the core (p99 needs {} samples); \
         queue: median ms waiting for a core",
        harness::MIN_P99_SAMPLES
    );
    for p in &r.projections {
        let _ = writeln!(out, "{} (not measured): {}", p.name, p.arithmetic);
    }
    if let Some(vo) = &r.vo {
        let _ = writeln!(
            out,
            "vo: {} ({} frames of {}x{}): median rotation error deg/frame, translation-direction \
             error deg [its 95% interval], that over OpenCV's [interval] (pairs solved)",
            vo.sequence, vo.frames, vo.width, vo.height
        );
        for row in &vo.rows {
            let _ = writeln!(
                out,
                "  {:<24} {:<52} {:<8} {:>8} {:>8} {:<15} {:>6} {:<15} ({}/{})",
                row.detector,
                row.selection,
                row.front_end,
                f(row.rotation_deg_median, 4),
                f(row.direction_deg_median, 3),
                super::report::interval(row.direction_deg_ci95, 3),
                f(row.direction_ratio, 3),
                super::report::interval(row.direction_ratio_ci95, 3),
                row.solved,
                row.frame_pairs
            );
        }
    }
    for n in &r.notes {
        let _ = writeln!(out, "note: {n}");
    }
}

fn runtime_cost(a: &BenchArgs) -> Result<()> {
    let Some((w, h)) = parse_size(&a.size) else {
        bail!("invalid --size '{}': expected WxH", a.size);
    };
    if a.cores == 0 || a.cameras == 0 || a.frames == 0 {
        bail!("--cores, --cameras and --frames must be at least 1");
    }
    if a.cores > harrier_runtime::config::MAX_CORES {
        bail!(
            "invalid --cores {}: at most {}",
            a.cores,
            harrier_runtime::config::MAX_CORES
        );
    }
    let b = backend::open(
        a.backend,
        &OpenOptions {
            device_model: a.device_model,
            ..Default::default()
        },
    )?;
    let r = measure(b.as_ref(), a.cores, a.cameras, a.frames, w, h);
    println!(
        "{} frames of {w}x{h} from {} camera(s) on {} x{}: {:.0} frames/s, {:.2} us/frame \
         (latency p50 {:.1} us, p99 {:.1} us)",
        r.frames,
        a.cameras,
        b.name(),
        a.cores,
        r.fps(),
        r.per_frame().as_secs_f64() * 1e6,
        r.latency_p50.as_secs_f64() * 1e6,
        r.latency_p99.as_secs_f64() * 1e6,
    );
    Ok(())
}
