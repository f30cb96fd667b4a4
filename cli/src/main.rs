//! `harrier`: the command line of the harrier runtime (a thin layer over the
//! `harrier-runtime` library; `harrier bench` is the `harrier-bench` crate, behind the
//! default `bench` feature).

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};

use harrier_runtime::backend::{self, BackendKind};
use harrier_runtime::frame::Frame;
use harrier_runtime::overlay;
use harrier_sim::{spec, Config};

mod cmd_hw;
mod cmd_kernel;
mod cmd_run;
mod cmd_serve;

/// Exit code for bad input or a failed run.
const EXIT_FAILURE: u8 = 1;
/// Exit code for a command line that does not parse.
const EXIT_USAGE: u8 = 2;

#[derive(Parser, Debug)]
#[command(
    name = "harrier",
    version,
    about = "Harris corners on the harrier pipeline (FPGA, bit-exact model or CPU)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Detect the corners of one image and print them.
    Detect(DetectArgs),
    /// Run a dataset offline (folders, globs, raw video, synthetic) and write every
    /// frame's corners.
    Run(cmd_run::RunArgs),
    /// The feature service: cameras to corners, for clients on a Unix socket or loopback TCP.
    Serve(cmd_serve::ServeArgs),
    /// Benchmark backends on images (throughput, latency, quality against the float
    /// reference and OpenCV, repeatability), or with --runtime-cost the runtime's own cost
    /// per frame.
    #[cfg(feature = "bench")]
    Bench(harrier_bench::cli::BenchArgs),
    /// Benchmark backends (this harrier was built without the `bench` feature: it says how
    /// to get it).
    #[cfg(not(feature = "bench"))]
    #[command(disable_help_flag = true)]
    Bench {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
        rest: Vec<String>,
    },
    /// Look for the harrier devices (UIO, u-dma-buf, FPGA manager) and check them.
    Probe(cmd_hw::ProbeArgs),
    /// Load a bitstream through the Linux FPGA manager.
    Load(cmd_hw::LoadArgs),
    /// Run a built-in frame through every core and compare its records with harrier-sim.
    Selftest(cmd_hw::SelftestArgs),
    /// Factor a 2-D kernel into rank-k separable terms (SVD), quantised to conv_factored's
    /// taps, with the approximation error of every k.
    Kernel(cmd_kernel::KernelArgs),
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    Json,
    Csv,
}

#[derive(clap::Args, Debug)]
struct DetectArgs {
    /// The image: PNG, JPEG or PGM/PPM (colour is converted to luma).
    image: PathBuf,
    /// The pipeline that computes the corners.
    #[arg(long, value_enum, default_value = "sim")]
    backend: BackendKind,
    /// Output format on stdout.
    #[arg(long, value_enum, default_value = "json")]
    format: Format,
    /// Score threshold in score units (hw/SPEC.md §4): an integer 0..=4294967295.
    #[arg(long, allow_hyphen_values = true, default_value_t = spec::DEFAULT_THRESHOLD.to_string())]
    threshold: String,
    /// Harris k, a real number in [0, 0.25).
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.04)]
    k: f64,
    /// At most this many corners (the rest set `overflow`).
    #[arg(long, default_value_t = spec::DEFAULT_MAX_CORNERS)]
    max_corners: u32,
    /// Also write the image with the corners drawn on it to this file (`.png`, or `.jpg` /
    /// `.jpeg` for a JPEG).
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// fpga backend: use the driver's device model instead of /dev (no board needed).
    #[arg(long)]
    device_model: bool,
    /// The sub-pixel estimator: the RTL's 3x3 fit of the score peak, or Förstner's estimate
    /// of where the edges meet (on rtl and fpga the host locates the core's fit; the cpu
    /// backend refuses it).
    #[arg(long, value_enum, default_value = "fit")]
    locator: LocatorArg,
    /// The core's per-cell grid, `CxR` (up to 16x16): the strongest corners of each cell
    /// (sim, rtl, and fpga on a grid build; one image is a first frame: every cell at
    /// --threshold).
    #[arg(long, value_name = "CxR")]
    cells: Option<String>,
    /// Corners kept per cell with --cells, 1..=8 (default 4).
    #[arg(long, value_name = "K")]
    per_cell: Option<u32>,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum LocatorArg {
    Fit,
    Forstner,
}

impl From<LocatorArg> for harrier_sim::Locator {
    fn from(l: LocatorArg) -> Self {
        match l {
            LocatorArg::Fit => harrier_sim::Locator::Fit,
            LocatorArg::Forstner => harrier_sim::Locator::Forstner,
        }
    }
}

pub(crate) fn parse_threshold(s: &str) -> Result<u32> {
    Ok(harrier_runtime::config::parse_threshold(s)?)
}

fn detect(args: &DetectArgs) -> Result<()> {
    let threshold = parse_threshold(&args.threshold)?;
    let overlay_format = args
        .overlay
        .as_deref()
        .map(overlay::format_for)
        .transpose()?;
    let Some(k) = Config::k_from_f64(args.k) else {
        bail!("invalid k {}: expected a real number in [0, 0.25)", args.k);
    };
    let grid = harrier_runtime::config::parse_grid(args.cells.as_deref(), args.per_cell)
        .map_err(|e| anyhow::anyhow!("invalid --cells/--per-cell: {e}"))?;
    let frame = Frame::load(&args.image)?;
    let cfg = Config::new(frame.width, frame.height)
        .with_threshold(threshold)
        .with_k(k)
        .with_max_corners(args.max_corners)
        .with_locator(args.locator.into())
        .with_grid(grid);
    if args.backend == BackendKind::Cpu && cfg.grid.is_some() {
        bail!(
            "--cells is in the bit-exact model only (--backend sim); the cpu backend has no grid"
        );
    }
    if args.backend == BackendKind::Cpu && cfg.locator != harrier_sim::Locator::Fit {
        bail!(
            "locator = {} is in the bit-exact model only (--backend sim); the cpu backend \
             (the float reference) has the fit only",
            cfg.locator
        );
    }
    let det = match backend::detect(args.backend, &frame, &cfg, 0) {
        Some(det) => det,
        None => {
            let b = backend::open(
                args.backend,
                &backend::OpenOptions {
                    device_model: args.device_model,
                    ..Default::default()
                },
            )?;
            let mut cores = b.open(1)?;
            cores[0].detect(&frame, &cfg, 0)?
        }
    };
    let text = match args.format {
        Format::Json => serde_json::to_string(&det)? + "\n",
        Format::Csv => det.to_csv(),
    };
    if let (Some(path), Some(format)) = (&args.overlay, overlay_format) {
        overlay::render(&frame, &det)
            .save_with_format(path, format)
            .with_context(|| format!("cannot write overlay {}", path.display()))?;
    }
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .context("cannot write to stdout")?;
    Ok(())
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn"))
        .format_timestamp_millis()
        .init();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help, --version
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            // clap's whole message: what is missing, "did you mean", the valid values, usage.
            let _ = e.print();
            return ExitCode::from(EXIT_USAGE);
        }
    };
    let result = match &cli.command {
        Command::Detect(args) => detect(args),
        Command::Run(args) => cmd_run::run(args),
        Command::Serve(args) => cmd_serve::serve(args),
        #[cfg(feature = "bench")]
        Command::Bench(args) => harrier_bench::cli::bench(args),
        #[cfg(not(feature = "bench"))]
        Command::Bench { .. } => Err(anyhow::anyhow!(
            "this harrier was built without the benchmark harness (the `bench` feature, on by \
             default; the Zynq build leaves it out): build it with `cargo build -p harrier \
             --features bench`, or run `harrier bench` on the host"
        )),
        Command::Probe(args) => cmd_hw::probe(args),
        Command::Load(args) => cmd_hw::load(args),
        Command::Selftest(args) => cmd_hw::selftest(args),
        Command::Kernel(args) => cmd_kernel::kernel(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader went away (`harrier detect ... | head`): what it wanted, it has.
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("harrier: error: {e:#}");
            ExitCode::from(EXIT_FAILURE)
        }
    }
}
