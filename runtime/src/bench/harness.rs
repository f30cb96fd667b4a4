//! The benchmark harness (`harrier bench --input ... --backends ...`): each backend's
//! throughput (a warm-up, then repeats: median and spread) and its compute and queueing
//! latency through the scheduler, its corners on every frame against the float reference
//! and against real OpenCV (when python3 has it), its repeatability under known warps and
//! its sub-pixel shift error on a synthetic scene; the hardware backends' cycle counts and,
//! labelled as such, what five cores at the PL clock would give. Every figure says how many
//! samples it comes from; where nothing was counted it is null, never a perfect score.

use std::collections::{BTreeMap, HashMap};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use indicatif::ProgressBar;
use serde::Serialize;

use harrier_sim::{polygons, reference, Config, Locator};

use super::cv2;
use super::limits::{self, BoardDdr, HostCounts, Limits};
use super::opencv::{self, OpencvStyle};
use super::warp::{self, Warp};
use crate::backend::{self, Backend, BackendKind, OpenOptions};
use crate::detection::Detection;
use crate::frame::Frame;
use crate::queue::Policy;
use crate::result::Outcome;
use crate::scheduler::{Job, Scheduler, SchedulerConfig, Settings};

/// The PL clock of the five-core design (bitstreams/manifest*.toml's `pl_clock_hz`), Hz.
pub const PL_CLOCK_HZ: f64 = harrier_driver::manifest::MODEL_PL_CLOCK_HZ as f64;
/// Harris cores in the PL.
pub const PL_CORES: usize = 5;
/// Repeatability: a corner is repeated when one lies within this distance of its image.
pub const REPEAT_RADIUS: f64 = 1.5;
/// Precision and recall: matched within this distance.
pub const MATCH_RADIUS: f64 = 1.0;
/// A 99th percentile needs at least this many samples (below, it would be the maximum).
pub const MIN_P99_SAMPLES: usize = 100;

/// A backend of the bench: one of the runtime's, or the OpenCV-style baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Which {
    /// `sim`, `cpu`, `fpga`, `rtl`.
    Kind(BackendKind),
    /// `opencv-style`.
    OpencvStyle,
}

impl Which {
    /// The name in the JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Which::Kind(k) => k.name(),
            Which::OpencvStyle => "opencv-style",
        }
    }
}

/// Parses `sim,cpu,opencv-style,...`.
pub fn parse_list(s: &str) -> Result<Vec<Which>> {
    let mut out = Vec::new();
    for name in s.split(',').map(str::trim).filter(|n| !n.is_empty()) {
        let w = match name {
            "sim" => Which::Kind(BackendKind::Sim),
            "cpu" => Which::Kind(BackendKind::Cpu),
            "fpga" => Which::Kind(BackendKind::Fpga),
            #[cfg(feature = "rtl")]
            "rtl" => Which::Kind(BackendKind::Rtl),
            #[cfg(not(feature = "rtl"))]
            "rtl" => bail!("backend rtl needs a build with --features rtl"),
            "opencv-style" => Which::OpencvStyle,
            _ => bail!(
                "unknown backend '{name}': expected a list of sim, cpu, fpga, rtl, opencv-style"
            ),
        };
        if !out.contains(&w) {
            out.push(w);
        }
    }
    if out.is_empty() {
        bail!("--backends is empty");
    }
    Ok(out)
}

/// What the bench runs with.
#[derive(Debug, Clone)]
pub struct Options {
    /// The larger thread count (rows at 1 and at this).
    pub threads: usize,
    /// Fewer warps, shifts and thresholds.
    pub quick: bool,
    /// The core registers.
    pub settings: Settings,
    /// opencv-style: `R > quality · max R`.
    pub quality: f64,
    /// fpga: the device model.
    pub device_model: bool,
    /// Untimed passes over the frames before the timed ones.
    pub warmup: usize,
    /// Timed passes (frames/s is their median).
    pub repeats: usize,
    /// Also run real OpenCV through python3 (skipped with a note when it is missing).
    pub opencv: bool,
    /// The board of the projection's DDR and host limits.
    pub projection_board: &'static BoardDdr,
    /// The host's counted work (`docs/bench/host-arm.json`), if measured.
    pub host_counts: Option<HostCounts>,
}

/// The machine the figures come from.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// CPU model (from /proc/cpuinfo).
    pub cpu: String,
    /// Hardware threads available.
    pub threads: usize,
    /// `x86_64`, `arm`, ...
    pub arch: String,
    /// Kernel release.
    pub kernel: String,
    /// The harrier version.
    pub harrier: String,
    /// The git commit harrier was built from (`unknown` outside a checkout).
    pub commit: String,
    /// The fast path's instruction set on this CPU (`portable`, `avx2`, `avx512`).
    pub simd: String,
    /// /proc/loadavg's 1, 5 and 15 minute load averages when the bench started.
    pub load_average: Option<[f64; 3]>,
}

impl Machine {
    /// This machine.
    pub fn this() -> Self {
        let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let cpu = info
            .lines()
            .find(|l| l.starts_with("model name") || l.starts_with("Hardware"))
            .and_then(|l| l.split(':').nth(1))
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|| "unknown".into());
        Machine {
            cpu,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            arch: std::env::consts::ARCH.into(),
            kernel: std::fs::read_to_string("/proc/sys/kernel/osrelease")
                .map(|s| s.trim().to_string())
                .unwrap_or_default(),
            harrier: env!("CARGO_PKG_VERSION").into(),
            commit: env!("HARRIER_COMMIT").into(),
            simd: format!("{:?}", harrier_sim::fast::Level::best()).to_lowercase(),
            load_average: load_average(),
        }
    }
}

fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut v = text.split_whitespace().map(|t| t.parse::<f64>().ok());
    Some([v.next()??, v.next()??, v.next()??])
}

/// Common / missed / extra against real OpenCV's corners (Vitis Vision's form), matched
/// within [`MATCH_RADIUS`], summed over the frames.
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq, Eq)]
pub struct Agreement {
    /// Corners both have.
    pub common: usize,
    /// OpenCV's corners this backend does not have.
    pub missed: usize,
    /// This backend's corners OpenCV does not have.
    pub extra: usize,
}

impl Agreement {
    fn of(got: &[(f64, f64)], cv: &[(f64, f64)]) -> Self {
        let common = match_points(got, cv, MATCH_RADIUS).len();
        Agreement {
            common,
            missed: cv.len() - common,
            extra: got.len() - common,
        }
    }
    fn add(&mut self, o: Agreement) {
        self.common += o.common;
        self.missed += o.missed;
        self.extra += o.extra;
    }
}

/// One measured row: a backend at a thread count. A figure with nothing behind it (no
/// corners to score, too few samples for a p99) is null.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Backend.
    pub name: String,
    /// Threads (cores) it ran on.
    pub threads: usize,
    /// Frames in the input (every one is timed and scored).
    pub frames: usize,
    /// Frames timed in all: `frames · repeats`.
    pub frames_timed: usize,
    /// Untimed passes before the timed ones.
    pub warmup: usize,
    /// Timed passes.
    pub repeats: usize,
    /// Frames per second, wall clock: the median of the repeats.
    pub fps: f64,
    /// The slowest repeat's frames/s.
    pub fps_min: f64,
    /// The fastest repeat's frames/s.
    pub fps_max: f64,
    /// Megapixels per second (at the median frames/s).
    pub mpix_s: f64,
    /// Submit-to-result latency (queueing and compute), median, ms.
    pub latency_ms_p50: f64,
    /// ... its 99th percentile (null below [`MIN_P99_SAMPLES`] samples).
    pub latency_ms_p99: Option<f64>,
    /// Time on the core (compute, with the frame's hand-over), median, ms.
    pub compute_ms_p50: f64,
    /// ... its 99th percentile (null below [`MIN_P99_SAMPLES`] samples).
    pub compute_ms_p99: Option<f64>,
    /// Time waiting in the scheduler's queue for a core (the bench submits every frame at
    /// once, so this grows with the frame count: it is not a camera's latency), median, ms.
    pub queue_ms_p50: Option<f64>,
    /// Latency samples behind the percentiles.
    pub latency_samples: usize,
    /// Share of its corners with a float-reference corner within 1 px.
    pub precision: Option<f64>,
    /// Share of the reference's corners it has within 1 px.
    pub recall: Option<f64>,
    /// Precision at the same integer pixel.
    pub precision_same_pixel: Option<f64>,
    /// Recall at the same integer pixel.
    pub recall_same_pixel: Option<f64>,
    /// RMS distance of matched (within 1 px) corners to the reference's, px.
    pub subpixel_rms: Option<f64>,
    /// Corners found and reference corners, over every frame.
    pub corners: usize,
    /// The float reference's corners over every frame.
    pub reference_corners: usize,
    /// Against real OpenCV's corners (null when it did not run).
    pub opencv_agreement: Option<Agreement>,
    /// Repeatability per warp (`rotate_10`, ...) and `mean` (of the warps that had corners).
    pub repeatability: BTreeMap<String, Option<f64>>,
    /// Frames behind each repeatability figure (every input frame, warped).
    pub repeatability_frames: usize,
    /// Frames behind the precision/recall-against-threshold curve of the report.
    pub pr_curve_frames: usize,
    /// Synthetic scene at known sub-pixel shifts: mean displacement error, px.
    pub shift_error_px: Option<f64>,
    /// ... its 95th percentile, px.
    pub shift_error_p95_px: Option<f64>,
    /// Matched corners behind the shift error.
    pub shift_matches: usize,
    /// What the shift error is measured on (not the input frames).
    pub shift_scene: String,
    /// Mean cycles per frame, where the backend counts them (sim: the model's count; rtl:
    /// the Verilated core's; fpga: the CYCLES register).
    pub cycles_per_frame: Option<f64>,
    /// One core's frame rate at the PL clock from those cycles (derived, not timed).
    pub pl_fps_one_core_derived: Option<f64>,
}

/// One frame of one backend (the CSV beside the JSON).
#[derive(Debug, Clone, Serialize)]
pub struct ImageRow {
    /// The frame's source (file name, `synthetic:...`).
    pub image: String,
    /// Backend.
    pub backend: String,
    /// Frame size.
    pub width: u32,
    /// Frame size.
    pub height: u32,
    /// Corners found.
    pub corners: usize,
    /// The float reference's corners.
    pub reference_corners: usize,
    /// Of them, matched within 1 px.
    pub matched: usize,
    /// Precision against the reference (null without corners).
    pub precision: Option<f64>,
    /// Recall against the reference (null when the reference has none).
    pub recall: Option<f64>,
    /// Against real OpenCV's corners on this frame.
    pub opencv: Option<Agreement>,
}

/// A projection from a cycle count: never a measurement.
#[derive(Debug, Clone, Serialize)]
pub struct Projection {
    /// `PROJECTION: 5 cores at 166 MHz (from rtl cycles)`.
    pub name: String,
    /// Always true.
    pub projected: bool,
    /// The backend whose cycle count it uses.
    pub from: String,
    /// Cores.
    pub cores: usize,
    /// Clock, Hz.
    pub clock_hz: f64,
    /// Mean cycles per frame.
    pub cycles_per_frame: f64,
    /// The least of the counted limits (`limits`): `cores · f / cycles` when the PL binds.
    pub fps: f64,
    /// `fps · mean pixels per frame / 1e6`.
    pub mpix_s: f64,
    /// The arithmetic, written out.
    pub arithmetic: String,
    /// The three limits: PL, DDR and host, each with its arithmetic (null: not counted).
    pub limits: Limits,
    /// Which limit `fps` is: `pl`, `ddr` or `host`.
    pub bound_by: String,
    /// The board whose DDR and A9 the DDR and host limits use (`--projection-board`).
    pub board: String,
    /// The corners a frame the records are counted from (the backend's mean).
    pub corners_per_frame: f64,
}

/// One point of a precision/recall curve: (threshold, precision, recall).
pub type PrPoint = (u32, Option<f64>, Option<f64>);

/// Plot data the JSON does not carry.
#[derive(Debug, Clone, Default)]
pub struct Extra {
    /// Per backend and thread count: each repeat's frames/s.
    pub fps_runs: Vec<(String, usize, Vec<f64>)>,
    /// Per backend: (threshold, precision, recall).
    pub pr_curve: Vec<(String, Vec<PrPoint>)>,
    /// Per backend: every matched corner's shift error, px.
    pub shift_errors: Vec<(String, Vec<f64>)>,
    /// The first frame's corners, per backend.
    pub first_frame: Vec<(String, Detection)>,
    /// Warps, in order.
    pub warps: Vec<Warp>,
}

/// What the bench found.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Where.
    pub machine: Machine,
    /// With what.
    pub settings: BTreeMap<String, serde_json::Value>,
    /// Measured rows.
    pub backends: Vec<Row>,
    /// Projected rows (labelled; never in `backends`).
    pub projections: Vec<Projection>,
    /// Per frame and backend (also written as CSV beside the JSON).
    pub images: Vec<ImageRow>,
    /// What did not run, and why (OpenCV missing, ...).
    pub notes: Vec<String>,
    /// Where the corners are against the true vertices of rendered polygon scenes.
    pub corner_accuracy: CornerAccuracy,
    /// For the report's plots.
    #[serde(skip)]
    pub extra: Extra,
}

/// One detector on the polygon scenes ([`CornerAccuracy`]).
#[derive(Debug, Clone, Serialize)]
pub struct AccuracyRow {
    /// `sim` (with `locator`), `cpu` (the float fit), `opencv-style`, `opencv`.
    pub name: String,
    /// `fit`, `forstner` or `cornerSubPix`.
    pub locator: String,
    /// True vertices with a detection within the gate.
    pub matched: usize,
    /// True vertices with none (counted apart, not in the mean).
    pub misses: usize,
    /// Mean distance of each matched vertex to its nearest detection, px.
    pub mean_abs_error_px: Option<f64>,
    /// Its 95th percentile, px.
    pub p95_error_px: Option<f64>,
}

/// The corner-location accuracy (issue 20): polygon scenes rendered by
/// `harrier_sim::polygons` (known vertices, 8x8 supersampled, blur σ 0.8, noise σ 2, fixed
/// seeds), each true vertex's distance to the nearest detection within `gate_px`.
#[derive(Debug, Clone, Serialize, Default)]
pub struct CornerAccuracy {
    /// What the scenes are.
    pub scene: String,
    /// Scenes rendered.
    pub scenes: usize,
    /// True vertices in them.
    pub vertices: usize,
    /// Matching gate, px.
    pub gate_px: f64,
    /// One row per detector.
    pub rows: Vec<AccuracyRow>,
    /// The sub-pixel shift error (the backends' `shift_error_px` scene) of `sim` with
    /// `locator = forstner`, px.
    pub forstner_shift_error_px: Option<f64>,
    /// Matched corners behind it.
    pub forstner_shift_matches: usize,
}

/// A detector of the accuracy section: a scene (and it as a frame) to its corners.
type SceneDetector<'a> = dyn Fn(&polygons::Scene, &Frame) -> Result<Vec<(f64, f64)>> + 'a;

/// Scenes of the accuracy section (4x3 cells each).
fn accuracy_scenes(quick: bool) -> u64 {
    if quick {
        2
    } else {
        12
    }
}

fn accuracy_row(name: &str, locator: &str, e: &polygons::VertexErrors) -> AccuracyRow {
    let mut sorted = e.errors.clone();
    sorted.sort_by(f64::total_cmp);
    AccuracyRow {
        name: name.into(),
        locator: locator.into(),
        matched: e.errors.len(),
        misses: e.misses,
        mean_abs_error_px: e.mean(),
        p95_error_px: (!sorted.is_empty()).then(|| pct(&sorted, 0.95)),
    }
}

/// Runs the accuracy section: sim (fit, forstner), the float reference, the OpenCV-style
/// baseline and, when python3 has it, real OpenCV's cornerSubPix on its Harris peaks.
fn corner_accuracy(o: &Options, report: &mut Report) -> Result<CornerAccuracy> {
    let s = o.settings;
    let k = s.k as f64 / 65536.0;
    let scenes: Vec<polygons::Scene> = (1..=accuracy_scenes(o.quick))
        .map(|seed| polygons::scene(1000 + seed, 4, 3))
        .collect();
    let frames: Vec<Frame> = scenes
        .iter()
        .map(|sc| Frame::new(sc.width as u32, sc.height as u32, sc.pixels.clone()))
        .collect::<Result<_, _>>()?;
    let score = |dets: &SceneDetector| -> Result<polygons::VertexErrors> {
        let mut all = polygons::VertexErrors::default();
        for (sc, f) in scenes.iter().zip(&frames) {
            all.add(&polygons::VertexErrors::of(
                &sc.vertices,
                &dets(sc, f)?,
                polygons::GATE,
            ));
        }
        Ok(all)
    };
    let sim = |locator: Locator| {
        move |_: &polygons::Scene, f: &Frame| -> Result<Vec<(f64, f64)>> {
            let cfg = config(f, &s, s.threshold).with_locator(locator);
            Ok(points(&backend::detect_sim(f, &cfg, 0)))
        }
    };
    let mut rows =
        vec![
            accuracy_row("sim", "fit", &score(&sim(Locator::Fit))?),
            accuracy_row("sim", "forstner", &score(&sim(Locator::Forstner))?),
            accuracy_row(
                "cpu",
                "fit",
                &score(&|_, f: &Frame| {
                    Ok(points(&backend::detect_cpu(
                        f,
                        &config(f, &s, s.threshold),
                        0,
                    )))
                })?,
            ),
            accuracy_row(
                "opencv-style",
                "cornerSubPix",
                &score(&|sc: &polygons::Scene, _| {
                    Ok(harrier_sim::opencv_style::detect(
                        &sc.pixels, sc.width, sc.height, k, o.quality,
                    )
                    .iter()
                    .map(|c| (c.x, c.y))
                    .collect())
                })?,
            ),
        ];
    if o.opencv {
        match cv2::run(&frames, k, o.quality, &[1], 0, 1) {
            Ok(cv) => {
                let mut all = polygons::VertexErrors::default();
                for (sc, c) in scenes.iter().zip(&cv.corners) {
                    let pts: Vec<(f64, f64)> = c.iter().map(|p| (p.0, p.1)).collect();
                    all.add(&polygons::VertexErrors::of(
                        &sc.vertices,
                        &pts,
                        polygons::GATE,
                    ));
                }
                rows.push(accuracy_row(cv2::NAME, "cornerSubPix", &all));
            }
            Err(e) => report
                .notes
                .push(format!("no opencv row in the corner accuracy: {e:#}")),
        }
    }
    // The shift error of the forstner locator on the backends' shift scene.
    let (sw, sh, n) = shift_scene(o.quick);
    let det = |f: &Frame| {
        let cfg = config(f, &s, s.threshold).with_locator(Locator::Forstner);
        points(&backend::detect_sim(f, &cfg, 0))
    };
    let d0 = det(&warp::scene(sw, sh, (0.0, 0.0)));
    let mut errs = Vec::new();
    for &sh_ in shifts(o.quick) {
        let d1 = det(&warp::scene(sw, sh, sh_));
        let moved: Vec<(f64, f64)> = d0.iter().map(|p| (p.0 + sh_.0, p.1 + sh_.1)).collect();
        errs.extend(match_points(&moved, &d1, REPEAT_RADIUS).iter().map(|m| m.2));
    }
    let (w0, h0) = (scenes[0].width, scenes[0].height);
    Ok(CornerAccuracy {
        scene: format!(
            "{} polygon scenes {w0}x{h0} (harrier_sim::polygons, seeds 1001..): 8x8 supersampled, blur sigma {} px, noise sigma {}; shift error on the synthetic {sw}x{sh}, {n} shifts",
            scenes.len(),
            polygons::BLUR_SIGMA,
            polygons::NOISE_SIGMA
        ),
        scenes: scenes.len(),
        vertices: scenes.iter().map(|s| s.vertices.len()).sum(),
        gate_px: polygons::GATE,
        rows,
        forstner_shift_error_px: (!errs.is_empty())
            .then(|| errs.iter().sum::<f64>() / errs.len() as f64),
        forstner_shift_matches: errs.len(),
    })
}

fn open(w: Which, o: &Options) -> Result<Box<dyn Backend>> {
    Ok(match w {
        Which::Kind(k) => backend::open(
            k,
            &OpenOptions {
                device_model: o.device_model,
                ..Default::default()
            },
        )?,
        Which::OpencvStyle => Box::new(OpencvStyle { quality: o.quality }),
    })
}

fn config(f: &Frame, s: &Settings, threshold: u32) -> Config {
    Config::new(f.width, f.height)
        .with_threshold(threshold)
        .with_k(s.k)
        .with_max_corners(s.max_corners)
}

fn pct(sorted: &[f64], q: f64) -> f64 {
    sorted
        .get(((sorted.len() as f64 - 1.0) * q).round() as usize)
        .copied()
        .unwrap_or(0.0)
}

/// The 99th percentile, or null when there are too few samples for one.
fn p99(sorted: &[f64]) -> Option<f64> {
    (sorted.len() >= MIN_P99_SAMPLES).then(|| pct(sorted, 0.99))
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    pct(&v, 0.5)
}

/// Timed passes: each repeat's frames/s and every frame's latencies, ms (sorted).
#[derive(Debug, Default)]
pub(super) struct Timed {
    pub fps_runs: Vec<f64>,
    pub mpix_per_frame: f64,
    pub total: Vec<f64>,
    pub compute: Vec<f64>,
    pub queue: Option<Vec<f64>>,
    pub cycles: Option<f64>,
}

impl Timed {
    fn sort(&mut self) {
        for v in [&mut self.total, &mut self.compute]
            .into_iter()
            .chain(self.queue.as_mut())
        {
            v.sort_by(f64::total_cmp);
        }
    }
}

/// One pass of the frames through a scheduler of `threads` cores of `b`, as `harrier run`
/// does; the latencies are appended to `t`, the pass's frames/s returned.
fn pass(
    b: &dyn Backend,
    frames: &[Frame],
    threads: usize,
    s: Settings,
    t: &mut Timed,
) -> Result<f64> {
    let mut cfg = SchedulerConfig::with_cores(threads);
    cfg.policy = Policy::Block;
    cfg.settings = s;
    let owned = frames.to_vec();
    let (submit, results, handle) = Scheduler::start(b, cfg)?;
    let start = Instant::now();
    let feeder = std::thread::spawn(move || {
        for (i, f) in owned.into_iter().enumerate() {
            if submit.submit(Job::new(0, i as u64, f)).is_err() {
                break;
            }
        }
    });
    let (mut n, mut cycles, mut err) = (0usize, Vec::new(), None);
    let queue = t.queue.get_or_insert_with(Vec::new);
    for r in results {
        n += 1;
        t.total.push(r.timings.total.as_secs_f64() * 1e3);
        t.compute.push(r.timings.on_core.as_secs_f64() * 1e3);
        queue.push(r.timings.queued.as_secs_f64() * 1e3);
        match &r.outcome {
            Outcome::Corners(d) => cycles.extend(d.frame.cycles.map(|c| c as f64)),
            Outcome::Error(e) => err = Some(e.clone()),
            Outcome::Dropped(_) => err = Some("a frame was dropped".into()),
        }
    }
    let elapsed = start.elapsed().max(Duration::from_nanos(1)).as_secs_f64();
    feeder.join().ok();
    handle.join();
    if let Some(e) = err {
        bail!("{}: {e}", b.name());
    }
    t.cycles = (cycles.len() == n && n > 0).then(|| cycles.iter().sum::<f64>() / n as f64);
    Ok(n as f64 / elapsed)
}

/// `o.warmup` untimed passes, then `o.repeats` timed ones, each on a freshly opened
/// backend (the fpga backend hands each of its cores out once).
fn throughput(which: Which, frames: &[Frame], threads: usize, o: &Options) -> Result<Timed> {
    let mut t = Timed::default();
    for _ in 0..o.warmup {
        let b = open(which, o)?;
        pass(
            b.as_ref(),
            frames,
            threads,
            o.settings,
            &mut Timed::default(),
        )?;
    }
    for _ in 0..o.repeats.max(1) {
        let b = open(which, o)?;
        let fps = pass(b.as_ref(), frames, threads, o.settings, &mut t)?;
        t.fps_runs.push(fps);
    }
    t.mpix_per_frame =
        frames.iter().map(|f| f.pixels.len()).sum::<usize>() as f64 / frames.len() as f64 / 1e6;
    t.sort();
    Ok(t)
}

/// Greedy nearest matching of `a` to `b` within `r`: `(i, j, distance)`.
pub fn match_points(a: &[(f64, f64)], b: &[(f64, f64)], r: f64) -> Vec<(usize, usize, f64)> {
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (j, p) in b.iter().enumerate() {
        grid.entry((p.0.floor() as i64, p.1.floor() as i64))
            .or_default()
            .push(j);
    }
    let reach = r.ceil() as i64;
    let mut used = vec![false; b.len()];
    let mut out = Vec::new();
    for (i, p) in a.iter().enumerate() {
        let (gx, gy) = (p.0.floor() as i64, p.1.floor() as i64);
        let mut best: Option<(usize, f64)> = None;
        for cy in gy - reach..=gy + reach {
            for cx in gx - reach..=gx + reach {
                for &j in grid.get(&(cx, cy)).into_iter().flatten() {
                    let d = (b[j].0 - p.0).hypot(b[j].1 - p.1);
                    if !used[j] && d <= r && best.is_none_or(|(_, e)| d < e) {
                        best = Some((j, d));
                    }
                }
            }
        }
        if let Some((j, d)) = best {
            used[j] = true;
            out.push((i, j, d));
        }
    }
    out
}

fn points(d: &Detection) -> Vec<(f64, f64)> {
    d.corners.iter().map(|c| (c.x, c.y)).collect()
}

/// Precision, recall (within 1 px and at the same pixel) and the matched distances.
#[derive(Debug, Default, Clone, Copy)]
struct Quality {
    found: usize,
    truth: usize,
    matched: usize,
    same_pixel: usize,
    sq: f64,
}

impl Quality {
    fn merge(&mut self, o: &Quality) {
        self.found += o.found;
        self.truth += o.truth;
        self.matched += o.matched;
        self.same_pixel += o.same_pixel;
        self.sq += o.sq;
    }
    fn add(&mut self, got: &[(f64, f64)], truth: &[reference::FloatCorner]) {
        let t: Vec<(f64, f64)> = truth.iter().map(|c| (c.x, c.y)).collect();
        let m = match_points(got, &t, MATCH_RADIUS);
        let pix: std::collections::HashSet<(i64, i64)> =
            truth.iter().map(|c| (c.xi as i64, c.yi as i64)).collect();
        self.found += got.len();
        self.truth += truth.len();
        self.matched += m.len();
        self.sq += m.iter().map(|x| x.2 * x.2).sum::<f64>();
        // The same integer maximum: a sub-pixel position within half a pixel of it (the
        // fit's offset is clamped to ±0.5, so rounding alone would miss +0.5).
        self.same_pixel += got
            .iter()
            .filter(|p| {
                let (x, y) = (p.0.round() as i64, p.1.round() as i64);
                (-1..=1).any(|dy| {
                    (-1..=1).any(|dx| {
                        let (i, j) = (x + dx, y + dy);
                        pix.contains(&(i, j))
                            && (p.0 - i as f64).abs() <= 0.5
                            && (p.1 - j as f64).abs() <= 0.5
                    })
                })
            })
            .count();
    }
    /// `a / b`, or null when there was nothing to count (`b == 0`): an empty detection is
    /// not a perfect one.
    fn ratio(a: usize, b: usize) -> Option<f64> {
        (b > 0).then(|| a as f64 / b as f64)
    }
}

/// Repeatability of `d0` (on `f`) in `d1` (on `w.apply(f)`): corners whose image lies at
/// least `margin` inside the other frame, matched within [`REPEAT_RADIUS`]:
/// `(matched, min(n0, n1))`.
fn repeat(f: &Frame, w: &Warp, d0: &Detection, d1: &Detection) -> (usize, usize) {
    let margin = harrier_sim::spec::CORNER_MARGIN as f64 + 2.0;
    let inside = |p: (f64, f64)| {
        p.0 >= margin
            && p.1 >= margin
            && p.0 <= f.width as f64 - 1.0 - margin
            && p.1 <= f.height as f64 - 1.0 - margin
    };
    let a: Vec<(f64, f64)> = points(d0)
        .into_iter()
        .map(|p| w.map(f, p))
        .filter(|&p| inside(p))
        .collect();
    let b: Vec<(f64, f64)> = points(d1)
        .into_iter()
        .filter(|&p| inside(w.unmap(f, p)))
        .collect();
    (
        match_points(&a, &b, REPEAT_RADIUS).len(),
        a.len().min(b.len()),
    )
}

/// What scoring one backend's corners gave, over every frame.
#[derive(Debug, Default)]
struct Scored {
    q: Quality,
    agreement: Option<Agreement>,
    repeatability: BTreeMap<String, Option<f64>>,
    shift_errors: Vec<f64>,
}

fn row(name: &str, threads: usize, frames: usize, t: &Timed, sc: &Scored, o: &Options) -> Row {
    let q = &sc.q;
    let fps = median(&t.fps_runs);
    let errs = &sc.shift_errors;
    let (sw, sh, n) = shift_scene(o.quick);
    Row {
        name: name.into(),
        threads,
        frames,
        frames_timed: frames * t.fps_runs.len(),
        warmup: o.warmup,
        repeats: t.fps_runs.len(),
        fps,
        fps_min: t.fps_runs.iter().copied().fold(f64::INFINITY, f64::min),
        fps_max: t.fps_runs.iter().copied().fold(0.0, f64::max),
        mpix_s: fps * t.mpix_per_frame,
        latency_ms_p50: pct(&t.total, 0.5),
        latency_ms_p99: p99(&t.total),
        compute_ms_p50: pct(&t.compute, 0.5),
        compute_ms_p99: p99(&t.compute),
        queue_ms_p50: t.queue.as_ref().map(|v| pct(v, 0.5)),
        latency_samples: t.total.len(),
        precision: Quality::ratio(q.matched, q.found),
        recall: Quality::ratio(q.matched, q.truth),
        precision_same_pixel: Quality::ratio(q.same_pixel, q.found),
        recall_same_pixel: Quality::ratio(q.same_pixel, q.truth),
        subpixel_rms: (q.matched > 0).then(|| (q.sq / q.matched as f64).sqrt()),
        corners: q.found,
        reference_corners: q.truth,
        opencv_agreement: sc.agreement,
        repeatability: sc.repeatability.clone(),
        repeatability_frames: if sc.repeatability.is_empty() {
            0
        } else {
            frames
        },
        pr_curve_frames: if sc.repeatability.is_empty() {
            0
        } else {
            frames
        },
        shift_error_px: (!errs.is_empty()).then(|| errs.iter().sum::<f64>() / errs.len() as f64),
        shift_error_p95_px: (!errs.is_empty()).then(|| pct(errs, 0.95)),
        shift_matches: errs.len(),
        shift_scene: if errs.is_empty() && sc.repeatability.is_empty() {
            "not measured".into()
        } else {
            format!("synthetic {sw}x{sh}, {n} shifts")
        },
        cycles_per_frame: t.cycles,
        pl_fps_one_core_derived: t.cycles.map(|c| PL_CLOCK_HZ / c),
    }
}

/// The shift-error scene's size and the shifts.
fn shift_scene(quick: bool) -> (u32, u32, usize) {
    let (w, h) = if quick { (160, 128) } else { (320, 240) };
    (w, h, shifts(quick).len())
}

fn shifts(quick: bool) -> &'static [(f64, f64)] {
    if quick {
        &[(0.25, 0.5), (0.5, 0.0), (0.75, 0.25)]
    } else {
        &[
            (0.1, 0.3),
            (0.25, 0.5),
            (0.5, 0.0),
            (0.5, 0.5),
            (0.75, 0.25),
            (0.9, 0.6),
            (0.33, 0.67),
            (0.0, 0.8),
        ]
    }
}

/// Runs the bench on `frames` (named by `names`): every frame is timed, scored, warped and
/// thresholded.
pub fn run(
    frames: &[Frame],
    names: &[String],
    list: &[Which],
    o: &Options,
    pb: &ProgressBar,
) -> Result<Report> {
    if frames.is_empty() || frames.len() != names.len() {
        bail!("no frames to bench");
    }
    let s = o.settings;
    let k = s.k as f64 / 65536.0;
    let warps = Warp::set(o.quick);
    let thresholds: Vec<u32> = if o.quick {
        vec![s.threshold / 2, s.threshold, s.threshold * 2]
    } else {
        [0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0, 8.0]
            .iter()
            .map(|m| (s.threshold as f64 * m) as u32)
            .collect()
    };
    let (sw, sh, _) = shift_scene(o.quick);
    let truth: Vec<Vec<reference::FloatCorner>> = frames
        .iter()
        .map(|f| {
            reference::detect(
                &f.pixels,
                f.width as usize,
                f.height as usize,
                s.threshold as f64,
                k,
            )
        })
        .collect();
    let pixels = frames.iter().map(|f| f.pixels.len()).sum::<usize>() as f64 / frames.len() as f64;
    let mut counts = vec![1, o.threads.max(1)];
    counts.dedup();
    let mut report = Report {
        machine: Machine::this(),
        settings: BTreeMap::from([
            ("threshold".into(), s.threshold.into()),
            ("k".into(), k.into()),
            ("max_corners".into(), s.max_corners.into()),
            ("opencv_quality".into(), o.quality.into()),
            ("quick".into(), o.quick.into()),
            ("match_radius_px".into(), MATCH_RADIUS.into()),
            ("repeat_radius_px".into(), REPEAT_RADIUS.into()),
            ("warmup".into(), o.warmup.into()),
            ("repeats".into(), o.repeats.into()),
        ]),
        backends: Vec::new(),
        projections: Vec::new(),
        images: Vec::new(),
        notes: Vec::new(),
        corner_accuracy: CornerAccuracy::default(),
        extra: Extra {
            warps: warps.clone(),
            ..Default::default()
        },
    };
    let cv = if o.opencv {
        pb.set_message("OpenCV (python3)");
        match cv2::run(frames, k, o.quality, &counts, o.warmup, o.repeats) {
            Ok(cv) => Some(cv),
            Err(e) => {
                report.notes.push(format!("no opencv row: {e:#}"));
                None
            }
        }
    } else {
        None
    };
    let cv_points: Option<Vec<Vec<(f64, f64)>>> = cv.as_ref().map(|c| {
        c.corners
            .iter()
            .map(|f| f.iter().map(|p| (p.0, p.1)).collect())
            .collect()
    });
    let score = |name: &str, dets: &[Detection], report: &mut Report| -> Scored {
        let mut sc = Scored {
            agreement: cv_points.as_ref().map(|_| Agreement::default()),
            ..Default::default()
        };
        for (i, (d, t)) in dets.iter().zip(&truth).enumerate() {
            let mut q = Quality::default();
            let got = points(d);
            q.add(&got, t);
            let ag = cv_points.as_ref().map(|cv| Agreement::of(&got, &cv[i]));
            if let (Some(all), Some(ag)) = (sc.agreement.as_mut(), ag) {
                all.add(ag);
            }
            sc.q.merge(&q);
            report.images.push(ImageRow {
                image: names[i].clone(),
                backend: name.into(),
                width: frames[i].width,
                height: frames[i].height,
                corners: q.found,
                reference_corners: q.truth,
                matched: q.matched,
                precision: Quality::ratio(q.matched, q.found),
                recall: Quality::ratio(q.matched, q.truth),
                opencv: ag,
            });
        }
        sc
    };
    for &which in list {
        let name = which.name();
        let max_cores = open(which, o)?.max_cores();
        let mut timed = Vec::new();
        for &t in &counts {
            let t = max_cores.map_or(t, |m| t.min(m));
            pb.set_message(format!("{name}: throughput at {t} thread(s)"));
            timed.push((t, throughput(which, frames, t, o)?));
            pb.inc(1);
        }
        let b = open(which, o)?;
        let mut core = b.open(1)?.remove(0);
        let mut det = |f: &Frame, threshold: u32| -> Result<Detection> {
            let cfg = config(f, &s, threshold);
            Ok(match which {
                Which::OpencvStyle => opencv::detect(f, &cfg, o.quality, 0),
                Which::Kind(_) => core.detect(f, &cfg, 0).context(name)?,
            })
        };
        pb.set_message(format!("{name}: corners against the float reference"));
        let first = frames
            .iter()
            .map(|f| det(f, s.threshold))
            .collect::<Result<Vec<_>>>()?;
        let mut sc = score(name, &first, &mut report);
        report
            .extra
            .first_frame
            .push((name.into(), first[0].clone()));
        pb.inc(1);
        if which != Which::OpencvStyle {
            pb.set_message(format!("{name}: precision/recall against the threshold"));
            let mut curve = Vec::new();
            for &th in &thresholds {
                let mut qq = Quality::default();
                for (f, t) in frames.iter().zip(&truth) {
                    qq.add(&points(&det(f, th)?), t);
                }
                curve.push((
                    th,
                    Quality::ratio(qq.matched, qq.found),
                    Quality::ratio(qq.matched, qq.truth),
                ));
            }
            report.extra.pr_curve.push((name.into(), curve));
        }
        pb.inc(1);
        pb.set_message(format!("{name}: repeatability under {} warps", warps.len()));
        let mut all = Vec::new();
        for (wi, w) in warps.iter().enumerate() {
            let (mut m, mut n) = (0, 0);
            for (fi, f) in frames.iter().enumerate() {
                let d1 = det(&w.apply(f, (wi * 1000 + fi) as u64), s.threshold)?;
                let (a, b) = repeat(f, w, &first[fi], &d1);
                m += a;
                n += b;
            }
            let r = Quality::ratio(m, n);
            all.extend(r);
            sc.repeatability.insert(w.key(), r);
        }
        sc.repeatability.insert(
            "mean".into(),
            (!all.is_empty()).then(|| all.iter().sum::<f64>() / all.len() as f64),
        );
        pb.inc(1);
        pb.set_message(format!("{name}: sub-pixel shift error"));
        let base = warp::scene(sw, sh, (0.0, 0.0));
        let d0 = points(&det(&base, s.threshold)?);
        for &sh_ in shifts(o.quick) {
            let d1 = points(&det(&warp::scene(sw, sh, sh_), s.threshold)?);
            let moved: Vec<(f64, f64)> = d0.iter().map(|p| (p.0 + sh_.0, p.1 + sh_.1)).collect();
            sc.shift_errors
                .extend(match_points(&moved, &d1, REPEAT_RADIUS).iter().map(|m| m.2));
        }
        sc.shift_errors.sort_by(f64::total_cmp);
        pb.inc(1);
        for (t, tm) in &timed {
            report
                .backends
                .push(row(name, *t, frames.len(), tm, &sc, o));
            report
                .extra
                .fps_runs
                .push((name.into(), *t, tm.fps_runs.clone()));
        }
        report
            .extra
            .shift_errors
            .push((name.into(), sc.shift_errors));
        if let Some(c) = timed[0].1.cycles {
            let corners =
                first.iter().map(|d| d.corners.len()).sum::<usize>() as f64 / first.len() as f64;
            let (limits, fps, bound_by) = limits::project(
                PL_CORES,
                PL_CLOCK_HZ,
                c,
                pixels,
                corners,
                o.projection_board,
                o.host_counts.as_ref(),
            );
            let show = |l: &limits::Limit| l.fps.map_or("null".into(), |f| format!("{f:.1}"));
            report.projections.push(Projection {
                name: format!(
                    "PROJECTION: {PL_CORES} cores at {:.2} MHz (from {name} cycles)",
                    PL_CLOCK_HZ / 1e6
                ),
                projected: true,
                from: name.into(),
                cores: PL_CORES,
                clock_hz: PL_CLOCK_HZ,
                cycles_per_frame: c,
                fps,
                mpix_s: fps * pixels / 1e6,
                arithmetic: format!(
                    "min(pl {}, ddr {}, host {}) = {fps:.1} frames/s, bound by {bound_by} (pl: {})",
                    show(&limits.pl),
                    show(&limits.ddr),
                    show(&limits.host),
                    limits.pl.arithmetic
                ),
                bound_by: bound_by.into(),
                board: o.projection_board.name.into(),
                corners_per_frame: corners,
                limits,
            });
        }
    }
    pb.set_message("corner accuracy on polygon scenes");
    report.corner_accuracy = corner_accuracy(o, &mut report)?;
    if let Some(cv) = cv {
        let dets: Vec<Detection> = cv
            .corners
            .iter()
            .zip(frames)
            .map(|(c, f)| cv2::detection(f, c))
            .collect();
        let sc = score(cv2::NAME, &dets, &mut report);
        for (t, tm) in &cv.timed {
            report
                .backends
                .push(row(cv2::NAME, *t, frames.len(), tm, &sc, o));
            report
                .extra
                .fps_runs
                .push((cv2::NAME.into(), *t, tm.fps_runs.clone()));
        }
        report
            .extra
            .first_frame
            .push((cv2::NAME.into(), dets[0].clone()));
        report
            .settings
            .insert("opencv_version".into(), cv.version.into());
    }
    Ok(report)
}

/// Progress steps per backend (for the bar's length).
pub fn steps(list: &[Which], threads: usize) -> u64 {
    list.len() as u64 * (4 + if threads > 1 { 2 } else { 1 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matching_is_one_to_one_nearest_and_bounded() {
        let a = [(10.0, 10.0), (10.4, 10.0), (50.0, 50.0)];
        let b = [(10.3, 10.0), (11.2, 10.0), (52.0, 50.0)];
        let m = match_points(&a, &b, 1.0);
        // (10,10) takes (10.3,10); (10.4,10) the next one, 0.8 away; (50,50) none.
        assert_eq!(m.len(), 2);
        assert_eq!((m[0].0, m[0].1), (0, 0));
        assert_eq!((m[1].0, m[1].1), (1, 1));
        assert!((m[1].2 - 0.8).abs() < 1e-9);
    }

    #[test]
    fn the_list_parses_and_refuses_unknown_names() {
        assert_eq!(
            parse_list("sim, opencv-style,sim").unwrap(),
            [Which::Kind(BackendKind::Sim), Which::OpencvStyle]
        );
        assert!(parse_list("sim,gpu").is_err());
        assert!(parse_list(",").is_err());
    }
}
