//! What the bench's JSON holds: the machine, a row per backend and thread count, the
//! per-image rows, the projection, the accuracy section.

use super::*;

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

pub(super) fn load_average() -> Option<[f64; 3]> {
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
    pub(super) fn of(got: &[(f64, f64)], cv: &[(f64, f64)]) -> Self {
        let common = match_points(got, cv, MATCH_RADIUS).len();
        Agreement {
            common,
            missed: cv.len() - common,
            extra: got.len() - common,
        }
    }
    pub(super) fn add(&mut self, o: Agreement) {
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
    /// The VO front ends on a rendered corridor (`--vo-frames`; null when not run).
    pub vo: Option<crate::vo::Vo>,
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
