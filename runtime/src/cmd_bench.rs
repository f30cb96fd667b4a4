//! `harrier bench`: the runtime's own cost per frame.

use anyhow::{bail, Result};

use harrier_runtime::backend::{self, BackendKind, OpenOptions};
use harrier_runtime::bench::measure;
use harrier_runtime::source::parse_size;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// The backend (`null` answers at once: the figure is the runtime's own cost).
    #[arg(long, value_enum, default_value = "null")]
    pub backend: BackendKind,
    /// Cores.
    #[arg(long, default_value_t = 5)]
    pub cores: usize,
    /// Cameras (frames are spread over them).
    #[arg(long, default_value_t = 1)]
    pub cameras: u32,
    /// Frames.
    #[arg(long, default_value_t = 20_000)]
    pub frames: u64,
    /// Frame size.
    #[arg(long, default_value = "640x480")]
    pub size: String,
    /// fpga: the device model.
    #[arg(long)]
    pub device_model: bool,
}

pub fn bench(a: &BenchArgs) -> Result<()> {
    let Some((w, h)) = parse_size(&a.size) else {
        bail!("invalid --size '{}': expected WxH", a.size);
    };
    if a.cores == 0 || a.cameras == 0 || a.frames == 0 {
        bail!("--cores, --cameras and --frames must be at least 1");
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
