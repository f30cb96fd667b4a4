//! The benchmark harness (`harrier bench --input ... --backends ...`): each backend's
//! throughput and latency through the scheduler, its corners against the float reference,
//! its repeatability under known warps and its sub-pixel shift error on a synthetic scene;
//! the hardware backends' cycle counts and, labelled as such, what five cores at the PL
//! clock would give.

use std::collections::{BTreeMap, HashMap};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use indicatif::ProgressBar;
use serde::Serialize;

use harrier_sim::{reference, Config};

use super::opencv::{self, OpencvStyle};
use super::warp::{self, Warp};
use crate::backend::{self, Backend, BackendKind, OpenOptions};
use crate::detection::Detection;
use crate::frame::Frame;
use crate::queue::Policy;
use crate::result::Outcome;
use crate::scheduler::{Job, Scheduler, SchedulerConfig, Settings};

/// The PL clock of the five-core design (bitstreams/), Hz.
pub const PL_CLOCK_HZ: f64 = 166e6;
/// Harris cores in the PL.
pub const PL_CORES: usize = 5;
/// Repeatability: a corner is repeated when one lies within this distance of its image.
pub const REPEAT_RADIUS: f64 = 1.5;
/// Precision and recall: matched within this distance.
pub const MATCH_RADIUS: f64 = 1.0;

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
        }
    }
}

/// One measured row: a backend at a thread count.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Backend.
    pub name: String,
    /// Threads (cores) it ran on.
    pub threads: usize,
    /// Frames timed.
    pub frames: usize,
    /// Frames per second, wall clock.
    pub fps: f64,
    /// Megapixels per second.
    pub mpix_s: f64,
    /// Submit-to-result latency, median, ms.
    pub latency_ms_p50: f64,
    /// 99th percentile, ms.
    pub latency_ms_p99: f64,
    /// Share of its corners with a float-reference corner within 1 px.
    pub precision: f64,
    /// Share of the reference's corners it has within 1 px.
    pub recall: f64,
    /// Precision at the same integer pixel.
    pub precision_same_pixel: f64,
    /// Recall at the same integer pixel.
    pub recall_same_pixel: f64,
    /// RMS distance of matched (within 1 px) corners to the reference's, px.
    pub subpixel_rms: f64,
    /// Repeatability per warp (`rotate_10`, ...) and `mean`.
    pub repeatability: BTreeMap<String, f64>,
    /// Synthetic scene at known sub-pixel shifts: mean displacement error, px.
    pub shift_error_px: f64,
    /// ... its 95th percentile, px.
    pub shift_error_p95_px: f64,
    /// Matched corners behind the shift error.
    pub shift_matches: usize,
    /// Mean cycles per frame, where the backend counts them (sim: the model's count; rtl:
    /// the Verilated core's; fpga: the CYCLES register).
    pub cycles_per_frame: Option<f64>,
    /// One core's frame rate at the PL clock from those cycles (derived, not timed).
    pub pl_fps_one_core_derived: Option<f64>,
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
    /// `cores · f / cycles`.
    pub fps: f64,
    /// `fps · mean pixels per frame / 1e6`.
    pub mpix_s: f64,
    /// The arithmetic, written out.
    pub arithmetic: String,
}

/// One point of a precision/recall curve: (threshold, precision, recall).
pub type PrPoint = (u32, f64, f64);

/// Plot data the JSON does not carry.
#[derive(Debug, Clone, Default)]
pub struct Extra {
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
    /// For the report's plots.
    #[serde(skip)]
    pub extra: Extra,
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

struct Timed {
    fps: f64,
    mpix_s: f64,
    p50: f64,
    p99: f64,
    cycles: Option<f64>,
}

/// The frames through a scheduler of `threads` cores of `b`, as `harrier run` does.
fn throughput(b: &dyn Backend, frames: &[Frame], threads: usize, s: Settings) -> Result<Timed> {
    let mut cfg = SchedulerConfig::with_cores(threads);
    cfg.policy = Policy::Block;
    cfg.settings = s;
    let owned = frames.to_vec();
    let pixels: usize = frames.iter().map(|f| f.pixels.len()).sum();
    let (submit, results, handle) = Scheduler::start(b, cfg)?;
    let start = Instant::now();
    let feeder = std::thread::spawn(move || {
        for (i, f) in owned.into_iter().enumerate() {
            if submit.submit(Job::new(0, i as u64, f)).is_err() {
                break;
            }
        }
    });
    let (mut lat, mut cycles, mut err) = (Vec::new(), Vec::new(), None);
    for r in results {
        lat.push(r.timings.total.as_secs_f64() * 1e3);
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
    lat.sort_by(f64::total_cmp);
    Ok(Timed {
        fps: lat.len() as f64 / elapsed,
        mpix_s: pixels as f64 / elapsed / 1e6,
        p50: pct(&lat, 0.5),
        p99: pct(&lat, 0.99),
        cycles: (cycles.len() == lat.len() && !cycles.is_empty())
            .then(|| cycles.iter().sum::<f64>() / cycles.len() as f64),
    })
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
    fn ratio(a: usize, b: usize) -> f64 {
        if b == 0 {
            1.0
        } else {
            a as f64 / b as f64
        }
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

/// Runs the bench: `frames` for throughput and quality (the first few for the warps).
pub fn run(frames: &[Frame], list: &[Which], o: &Options, pb: &ProgressBar) -> Result<Report> {
    if frames.is_empty() {
        bail!("no frames to bench");
    }
    let s = o.settings;
    let k = s.k as f64 / 65536.0;
    let warps = Warp::set(o.quick);
    let rep_frames = &frames[..frames.len().min(if o.quick { 2 } else { 6 })];
    let thresholds: Vec<u32> = if o.quick {
        vec![s.threshold / 2, s.threshold, s.threshold * 2]
    } else {
        [0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0, 8.0]
            .iter()
            .map(|m| (s.threshold as f64 * m) as u32)
            .collect()
    };
    let shifts: &[(f64, f64)] = if o.quick {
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
    };
    let (sw, sh) = if o.quick { (160, 128) } else { (320, 240) };
    let pr_frames = &frames[..frames.len().min(if o.quick { 2 } else { 4 })];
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
        ]),
        backends: Vec::new(),
        projections: Vec::new(),
        extra: Extra {
            warps: warps.clone(),
            ..Default::default()
        },
    };
    for &which in list {
        let name = which.name();
        let b = open(which, o)?;
        let mut timed = Vec::new();
        for &t in &counts {
            let t = b.max_cores().map_or(t, |m| t.min(m));
            pb.set_message(format!("{name}: throughput at {t} thread(s)"));
            timed.push((t, throughput(b.as_ref(), frames, t, s)?));
            pb.inc(1);
        }
        let mut core = b.open(1)?.remove(0);
        let mut det = |f: &Frame, threshold: u32| -> Result<Detection> {
            let cfg = config(f, &s, threshold);
            Ok(match which {
                Which::OpencvStyle => opencv::detect(f, &cfg, o.quality, 0),
                Which::Kind(_) => core.detect(f, &cfg, 0).context(name)?,
            })
        };
        pb.set_message(format!("{name}: corners against the float reference"));
        let mut q = Quality::default();
        let mut first = Vec::new();
        for (f, t) in frames.iter().zip(&truth) {
            let d = det(f, s.threshold)?;
            q.add(&points(&d), t);
            first.push(d);
        }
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
                for (f, t) in pr_frames.iter().zip(&truth) {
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
        let mut rep = BTreeMap::new();
        let mut all = Vec::new();
        for (wi, w) in warps.iter().enumerate() {
            let (mut m, mut n) = (0, 0);
            for (fi, f) in rep_frames.iter().enumerate() {
                let d1 = det(&w.apply(f, (wi * 1000 + fi) as u64), s.threshold)?;
                let (a, b) = repeat(f, w, &first[fi], &d1);
                m += a;
                n += b;
            }
            let r = Quality::ratio(m, n);
            all.push(r);
            rep.insert(w.key(), r);
        }
        rep.insert("mean".into(), all.iter().sum::<f64>() / all.len() as f64);
        pb.inc(1);
        pb.set_message(format!("{name}: sub-pixel shift error"));
        let base = warp::scene(sw, sh, (0.0, 0.0));
        let d0 = points(&det(&base, s.threshold)?);
        let mut errs = Vec::new();
        for &sh_ in shifts {
            let d1 = points(&det(&warp::scene(sw, sh, sh_), s.threshold)?);
            let moved: Vec<(f64, f64)> = d0.iter().map(|p| (p.0 + sh_.0, p.1 + sh_.1)).collect();
            errs.extend(match_points(&moved, &d1, REPEAT_RADIUS).iter().map(|m| m.2));
        }
        errs.sort_by(f64::total_cmp);
        pb.inc(1);
        let shift_mean = if errs.is_empty() {
            f64::NAN
        } else {
            errs.iter().sum::<f64>() / errs.len() as f64
        };
        for (t, tm) in &timed {
            report.backends.push(Row {
                name: name.into(),
                threads: *t,
                frames: frames.len(),
                fps: tm.fps,
                mpix_s: tm.mpix_s,
                latency_ms_p50: tm.p50,
                latency_ms_p99: tm.p99,
                precision: Quality::ratio(q.matched, q.found),
                recall: Quality::ratio(q.matched, q.truth),
                precision_same_pixel: Quality::ratio(q.same_pixel, q.found),
                recall_same_pixel: Quality::ratio(q.same_pixel, q.truth),
                subpixel_rms: if q.matched == 0 {
                    0.0
                } else {
                    (q.sq / q.matched as f64).sqrt()
                },
                repeatability: rep.clone(),
                shift_error_px: shift_mean,
                shift_error_p95_px: pct(&errs, 0.95),
                shift_matches: errs.len(),
                cycles_per_frame: tm.cycles,
                pl_fps_one_core_derived: tm.cycles.map(|c| PL_CLOCK_HZ / c),
            });
        }
        report.extra.shift_errors.push((name.into(), errs));
        if let Some(c) = timed[0].1.cycles {
            let fps = PL_CORES as f64 * PL_CLOCK_HZ / c;
            report.projections.push(Projection {
                name: format!(
                    "PROJECTION: {PL_CORES} cores at {:.0} MHz (from {name} cycles)",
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
                    "{PL_CORES} x {PL_CLOCK_HZ:.0} Hz / {c:.0} cycles = {fps:.1} frames/s"
                ),
            });
        }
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
