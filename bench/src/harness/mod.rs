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

use crate::cv2;
use crate::limits::{self, BoardDdr, HostCounts, Limits};
use crate::opencv::{self, OpencvStyle};
use crate::warp::{self, Warp};
use harrier_runtime::backend::{self, Backend, BackendKind, OpenOptions};
use harrier_runtime::detection::Detection;
use harrier_runtime::frame::Frame;
use harrier_runtime::pipeline::{self, Feed, Plan};
use harrier_runtime::queue::Policy;
use harrier_runtime::result::Outcome;
use harrier_runtime::scheduler::{SchedulerConfig, Settings};
use harrier_runtime::source;

mod accuracy;
mod output;
mod quality;
mod timing;

use accuracy::*;
pub use output::*;
use quality::*;
pub use quality::{match_points, shifts};
pub(crate) use timing::Timed;
use timing::*;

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
        vo: None,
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
