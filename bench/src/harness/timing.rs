//! Throughput and latency: timed passes of the frames through `pipeline::start`, and the
//! percentiles of what they measured.

use super::*;

pub(super) fn pct(sorted: &[f64], q: f64) -> f64 {
    sorted
        .get(((sorted.len() as f64 - 1.0) * q).round() as usize)
        .copied()
        .unwrap_or(0.0)
}

/// The 99th percentile, or null when there are too few samples for one.
pub(super) fn p99(sorted: &[f64]) -> Option<f64> {
    (sorted.len() >= MIN_P99_SAMPLES).then(|| pct(sorted, 0.99))
}

pub(super) fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    pct(&v, 0.5)
}

/// Timed passes: each repeat's frames/s and every frame's latencies, ms (sorted).
#[derive(Debug, Default)]
pub(crate) struct Timed {
    pub fps_runs: Vec<f64>,
    pub mpix_per_frame: f64,
    pub total: Vec<f64>,
    pub compute: Vec<f64>,
    pub queue: Option<Vec<f64>>,
    pub cycles: Option<f64>,
}

impl Timed {
    pub(super) fn sort(&mut self) {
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
pub(super) fn pass(
    b: &dyn Backend,
    frames: &[Frame],
    threads: usize,
    s: Settings,
    t: &mut Timed,
) -> Result<f64> {
    let mut cfg = SchedulerConfig::with_cores(threads);
    cfg.policy = Policy::Block;
    cfg.settings = s;
    let feed = Feed {
        camera: 0,
        source: source::frames_source("bench".into(), frames.to_vec()),
        limit: None,
        fps: None,
    };
    let (results, finish) = pipeline::start(Plan::new(b, cfg).feed(feed))?.split();
    let start = Instant::now();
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
    finish.join();
    if let Some(e) = err {
        bail!("{}: {e}", b.name());
    }
    t.cycles = (cycles.len() == n && n > 0).then(|| cycles.iter().sum::<f64>() / n as f64);
    Ok(n as f64 / elapsed)
}

/// `o.warmup` untimed passes, then `o.repeats` timed ones, each on a freshly opened
/// backend (the fpga backend hands each of its cores out once).
pub(super) fn throughput(
    which: Which,
    frames: &[Frame],
    threads: usize,
    o: &Options,
) -> Result<Timed> {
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
