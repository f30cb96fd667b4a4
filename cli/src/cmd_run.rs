//! `harrier run`: a dataset, offline, at full speed.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use harrier_runtime::backend::{self, BackendKind, OpenOptions};
use harrier_runtime::output::{OutputFormat, ResultWriter};
use harrier_runtime::pipeline::{self, Feed, Plan};
use harrier_runtime::queue::Policy;
use harrier_runtime::result::{FrameResult, Outcome};
use harrier_runtime::scheduler::{Assignment, SchedulerConfig, Settings, Stats};
use harrier_runtime::source;
use harrier_runtime::vo::{AdaptiveConfig, Bucket, Selection};
use harrier_sim::{spec, Config};

/// Options shared by `run`, `serve` and `bench` for the core registers and the VO selection.
#[derive(clap::Args, Debug, Clone)]
pub struct TuneArgs {
    /// Score threshold in score units (hw/SPEC.md §4).
    #[arg(long, allow_hyphen_values = true, default_value_t = spec::DEFAULT_THRESHOLD.to_string())]
    pub threshold: String,
    /// Harris k, a real number in [0, 0.25).
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.04)]
    pub k: f64,
    /// The hardware cap on corners per frame (the rest set `overflow`).
    #[arg(long, default_value_t = spec::DEFAULT_MAX_CORNERS)]
    pub max_corners: u32,
    /// The core's per-cell grid, `CxR` (up to 16x16): the strongest corners of each cell,
    /// with a threshold per cell that adapts from frame to frame (sim, rtl, and fpga on a
    /// grid build; the cpu backend refuses it).
    #[arg(long, value_name = "CxR")]
    pub cells: Option<String>,
    /// Corners kept per cell with --cells, 1..=8 (default 4).
    #[arg(long, value_name = "K")]
    pub per_cell: Option<u32>,
    /// The sub-pixel estimator: the RTL's 3x3 fit of the score peak, or Förstner's estimate
    /// of where the edges meet (on rtl and fpga the host locates the core's fit; the cpu
    /// backend refuses it).
    #[arg(long, value_enum, default_value = "fit")]
    pub locator: crate::LocatorArg,
    /// VO: keep at most this many corners per frame (the strongest).
    #[arg(long)]
    pub keep: Option<usize>,
    /// VO: keep at most N corners per WxH bucket, as `WxH:N` (libviso2: 50x50:2).
    #[arg(long)]
    pub bucket: Option<String>,
    /// VO: steer the threshold from frame to frame toward this many corners.
    #[arg(long)]
    pub target_corners: Option<u32>,
}

impl TuneArgs {
    /// The core registers.
    pub fn settings(&self) -> Result<Settings> {
        let threshold = crate::parse_threshold(&self.threshold)?;
        let Some(k) = Config::k_from_f64(self.k) else {
            bail!("invalid k {}: expected a real number in [0, 0.25)", self.k);
        };
        let grid = harrier_runtime::config::parse_grid(self.cells.as_deref(), self.per_cell)
            .map_err(|e| anyhow::anyhow!("invalid --cells/--per-cell: {e}"))?;
        Ok(Settings {
            threshold,
            k,
            max_corners: self.max_corners,
            grid,
            locator: self.locator.into(),
        })
    }
    /// The VO selection.
    pub fn selection(&self) -> Result<Selection> {
        let bucket =
            match &self.bucket {
                Some(b) => Some(Bucket::parse(b).with_context(|| {
                    format!("invalid bucket '{b}': expected WxH:N, e.g. 50x50:2")
                })?),
                None => None,
            };
        Ok(Selection {
            max_corners: self.keep,
            bucket,
        })
    }
    /// The adaptive threshold.
    pub fn adaptive(&self) -> Option<AdaptiveConfig> {
        self.target_corners.map(|target| AdaptiveConfig {
            target,
            ..Default::default()
        })
    }
}

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The frames: an image, a folder (KITTI `image_0/` layout or images in name order), a
    /// glob, a raw video file or `-` (with --raw), or `synthetic:PATTERN:WxH:N`. Repeat for
    /// several cameras (camera ids 0, 1, ...).
    #[arg(long, required = true)]
    pub input: Vec<String>,
    /// The pipeline.
    #[arg(long, value_enum, default_value = "sim")]
    pub backend: BackendKind,
    /// Where to write the results (`-`: stdout).
    #[arg(long)]
    pub out: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "jsonl")]
    pub format: OutputFormat,
    /// Cores (worker threads for sim/cpu; default: the machine's threads, or 5 for fpga).
    #[arg(long, alias = "cores")]
    pub threads: Option<usize>,
    /// The inputs are raw 8-bit frames of this size, `WxH`.
    #[arg(long)]
    pub raw: Option<String>,
    /// At most this many frames per camera.
    #[arg(long)]
    pub limit: Option<u64>,
    /// Shared pool of cores, or one core per camera.
    #[arg(long, value_enum, default_value = "pool")]
    pub assignment: Assignment,
    /// fpga backend: use the device model instead of /dev (no board needed).
    #[arg(long)]
    pub device_model: bool,
    /// Never draw a progress bar (it is drawn only on a terminal anyway).
    #[arg(long)]
    pub no_progress: bool,
    #[command(flatten)]
    pub tune: TuneArgs,
}

pub fn run(args: &RunArgs) -> Result<()> {
    let settings = args.tune.settings()?;
    let selection = args.tune.selection()?;
    let raw = match &args.raw {
        Some(s) => Some(
            source::parse_size(s)
                .with_context(|| format!("invalid --raw '{s}': expected WxH, e.g. 640x480"))?,
        ),
        None => None,
    };
    if args.format == OutputFormat::Bin
        && settings.max_corners as usize > harrier_runtime::protocol::MAX_FRAME_CORNERS
    {
        bail!(
            "invalid --max-corners {} with --format bin: a corner-file record holds at most {} corners",
            settings.max_corners,
            harrier_runtime::protocol::MAX_FRAME_CORNERS
        );
    }
    let mut feeds = Vec::new();
    let mut notes = Vec::new();
    let mut total = Some(0u64);
    for (i, spec) in args.input.iter().enumerate() {
        let mut src = source::open(spec, raw)?;
        notes.append(&mut src.notes);
        total = match (total, src.len) {
            (Some(t), Some(n)) => Some(t + args.limit.map_or(n as u64, |l| l.min(n as u64))),
            _ => None,
        };
        feeds.push(Feed {
            camera: i as u32,
            source: src,
            limit: args.limit,
            fps: None,
        });
    }
    let backend = backend::open(
        args.backend,
        &OpenOptions {
            device_model: args.device_model,
            ..Default::default()
        },
    )?;
    let cores = args
        .threads
        .unwrap_or_else(|| backend::default_cores(backend.as_ref(), true));
    if cores == 0 || cores > harrier_runtime::config::MAX_CORES {
        bail!(
            "invalid --threads {cores}: expected 1 to {}",
            harrier_runtime::config::MAX_CORES
        );
    }
    let mut cfg = SchedulerConfig::with_cores(cores);
    cfg.assignment = args.assignment;
    cfg.policy = Policy::Block;
    cfg.settings = settings;
    cfg.selection = selection;
    cfg.adaptive = args.tune.adaptive();
    refuse_output_among_inputs(&args.out, &args.input)?;
    // A regular file is written beside itself and renamed at the end: a run that fails
    // leaves what was there.
    let tmp = OutFile::new(&args.out);
    let out: Box<dyn Write> = match &tmp {
        None => Box::new(std::io::stdout().lock()),
        Some(t) => Box::new(
            std::fs::File::create(&t.writing)
                .with_context(|| format!("cannot create {}", t.writing.display()))?,
        ),
    };
    let mut writer =
        ResultWriter::new(std::io::BufWriter::with_capacity(1 << 20, out), args.format)
            .context("cannot write the output")?;

    let started = Instant::now();
    let pipeline::Parts {
        results,
        handle,
        stop,
        feeders,
    } = pipeline::start(Plan {
        backend: backend.as_ref(),
        scheduler: cfg,
        feeds,
    })?
    .into_parts();

    let pb = if args.no_progress {
        ProgressBar::hidden()
    } else {
        let pb = match total {
            Some(n) => ProgressBar::with_draw_target(Some(n), ProgressDrawTarget::stderr()),
            None => ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr()),
        };
        pb.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} frames ({per_sec}, eta {eta})",
            )
            .expect("template"),
        );
        pb
    };
    let mut write_err = None;
    let mut failed = Vec::new();
    let mut emit = |r: FrameResult| {
        if let Outcome::Error(e) = &r.outcome {
            if failed.len() < 5 {
                failed.push(format!("{}: {e}", r.source));
            }
        }
        if write_err.is_none() {
            if let Err(e) = writer.write(&r) {
                write_err = Some(e);
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        }
        pb.inc(1);
    };
    // Several cameras: interleaved by (seq, camera), so that the file is the same for any
    // thread count (the scheduler keeps order within a camera only).
    let mut merge = Interleave::new(args.input.len());
    let mut feeders: Vec<Option<std::thread::JoinHandle<u64>>> =
        feeders.into_iter().map(|(_, f)| Some(f)).collect();
    let mut panicked = Vec::new();
    let mut joined = |cam: usize, h: std::thread::JoinHandle<u64>| match h.join() {
        Ok(n) => n,
        Err(_) => {
            panicked.push(cam);
            0
        }
    };
    for r in results {
        merge.push(r);
        for (cam, f) in feeders.iter_mut().enumerate() {
            if f.as_ref().is_some_and(|h| h.is_finished()) {
                let n = joined(cam, f.take().expect("handle"));
                merge.end(cam, n);
            }
        }
        merge.drain(&mut emit);
    }
    for (cam, f) in feeders.iter_mut().enumerate() {
        if let Some(h) = f.take() {
            let n = joined(cam, h);
            merge.end(cam, n);
        }
    }
    merge.drain(&mut emit);
    merge.flush(&mut emit);
    let stats = handle.join();
    pb.finish_and_clear();
    if let Some(e) = write_err {
        return Err(e).with_context(|| format!("cannot write {}", args.out.display()));
    }
    writer
        .finish()
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    if let Some(t) = tmp {
        t.commit()
            .with_context(|| format!("cannot write {}", args.out.display()))?;
    }
    summary(&stats, started.elapsed(), backend.name(), cores);
    for n in &notes {
        eprintln!("harrier run: {n}");
    }
    if !panicked.is_empty() {
        bail!("the source of camera(s) {panicked:?} failed (panicked); their frames are missing");
    }
    if stats.errors > 0 {
        for f in &failed {
            eprintln!("  {f}");
        }
        bail!(
            "{} of {} frames failed (their error records are in the output)",
            stats.errors,
            stats.submitted
        );
    }
    Ok(())
}

fn summary(s: &Stats, elapsed: std::time::Duration, backend: &str, cores: usize) {
    let secs = elapsed.as_secs_f64().max(1e-9);
    let done = s.completed.max(1);
    eprintln!(
        "harrier run: {} frames on {backend} x{cores} in {:.2} s ({:.1} frames/s): {} with corners \
         ({:.1} corners/frame), {} dropped, {} errors",
        s.submitted,
        secs,
        s.accounted() as f64 / secs,
        s.completed,
        s.corners as f64 / done as f64,
        s.dropped_queue + s.dropped_consumer,
        s.errors
    );
    for c in &s.cores {
        if let Some(why) = &c.retired {
            eprintln!(
                "harrier run: core {} was taken out of the pool after {} frames: {why}",
                c.id, c.frames
            );
        }
        if c.cleared > 0 {
            eprintln!(
                "harrier run: core {} failed {} frame(s) that failed the same way on another \
                 core: the frames' fault, the core stayed in the pool",
                c.id, c.cleared
            );
        }
    }
}

/// Orders results of several cameras by (seq, camera).
struct Interleave {
    queues: Vec<std::collections::VecDeque<FrameResult>>,
    ended: Vec<Option<u64>>,
    seq: u64,
    cam: usize,
}

impl Interleave {
    fn new(cameras: usize) -> Self {
        Interleave {
            queues: (0..cameras).map(|_| Default::default()).collect(),
            ended: vec![None; cameras],
            seq: 0,
            cam: 0,
        }
    }
    fn push(&mut self, r: FrameResult) {
        let c = r.camera as usize;
        self.queues[c].push_back(r);
    }
    fn end(&mut self, cam: usize, frames: u64) {
        self.ended[cam] = Some(frames);
    }
    fn advance(&mut self) {
        self.cam += 1;
        if self.cam == self.queues.len() {
            self.cam = 0;
            self.seq += 1;
        }
    }
    /// Emits what is next in order, as far as it is there.
    fn drain(&mut self, emit: &mut impl FnMut(FrameResult)) {
        let n = self.queues.len();
        let mut skipped = 0;
        while skipped < n {
            let c = self.cam;
            if self.ended[c].is_some_and(|e| self.seq >= e) {
                self.advance();
                skipped += 1;
                continue;
            }
            match self.queues[c].front() {
                Some(r) if r.seq == self.seq => {
                    let r = self.queues[c].pop_front().expect("front");
                    emit(r);
                    self.advance();
                    skipped = 0;
                }
                _ => return,
            }
        }
    }
    /// Emits everything left (the run is over).
    fn flush(&mut self, emit: &mut impl FnMut(FrameResult)) {
        let mut rest: Vec<FrameResult> = self.queues.iter_mut().flat_map(|q| q.drain(..)).collect();
        rest.sort_by_key(|r| (r.seq, r.camera));
        rest.into_iter().for_each(emit);
    }
}

/// The output file: written under a temporary name beside it, renamed at the end (or
/// removed if the run fails). Devices and FIFOs (`/dev/null`) are written in place.
struct OutFile {
    writing: PathBuf,
    target: Option<PathBuf>,
}

impl OutFile {
    /// `None` for stdout (`-`).
    fn new(out: &std::path::Path) -> Option<OutFile> {
        if out.as_os_str() == "-" {
            return None;
        }
        let special = std::fs::metadata(out).is_ok_and(|m| !m.is_file());
        if special {
            return Some(OutFile {
                writing: out.to_path_buf(),
                target: None,
            });
        }
        let mut name = out.file_name().unwrap_or_default().to_owned();
        name.push(format!(".harrier-{}.tmp", std::process::id()));
        Some(OutFile {
            writing: out.with_file_name(name),
            target: Some(out.to_path_buf()),
        })
    }

    fn commit(mut self) -> std::io::Result<()> {
        match self.target.take() {
            Some(t) => std::fs::rename(&self.writing, t),
            None => Ok(()),
        }
    }
}

impl Drop for OutFile {
    fn drop(&mut self) {
        if self.target.is_some() {
            let _ = std::fs::remove_file(&self.writing);
        }
    }
}

/// `--out` naming one of the inputs (the same file: device and inode, whatever the path)
/// would destroy it: refused.
fn refuse_output_among_inputs(out: &std::path::Path, inputs: &[String]) -> Result<()> {
    use std::os::unix::fs::MetadataExt;
    let Ok(o) = std::fs::metadata(out) else {
        return Ok(()); // a new file is nobody's input
    };
    if !o.is_file() {
        return Ok(());
    }
    let id = (o.dev(), o.ino());
    let same = |p: &std::path::Path| std::fs::metadata(p).is_ok_and(|m| (m.dev(), m.ino()) == id);
    for spec in inputs {
        let p = std::path::Path::new(spec);
        let mut hit = same(p);
        if p.is_dir() {
            // A folder's images, and a KITTI sequence's image_0/.
            for d in [p.to_path_buf(), p.join("image_0")] {
                if let Ok(rd) = std::fs::read_dir(&d) {
                    hit |= rd.flatten().any(|e| same(&e.path()));
                }
            }
        } else if !p.exists() {
            if let Ok(g) = glob::glob(spec) {
                hit |= g.flatten().any(|q| same(&q));
            }
        }
        if hit {
            bail!(
                "--out {} is also an input ({spec}); writing it would destroy the input",
                out.display()
            );
        }
    }
    Ok(())
}
