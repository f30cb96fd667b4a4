//! `harrier serve`: the feature service.

use std::path::PathBuf;

use anyhow::{Context, Result};

use harrier_runtime::config::ServiceConfig;
use harrier_runtime::service::{self, Listeners};

#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// The configuration file (see runtime/harrier.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// Listen on this Unix socket instead of the configured one.
    #[arg(long)]
    pub socket: Option<PathBuf>,
    /// Also listen on TCP at this loopback address (e.g. 127.0.0.1:7878).
    #[arg(long)]
    pub tcp: Option<std::net::SocketAddr>,
    /// The core's per-cell grid, `CxR`, instead of the configured `pipeline.cells`.
    #[arg(long, value_name = "CxR")]
    pub cells: Option<String>,
    /// Corners kept per cell, instead of the configured `pipeline.per_cell`.
    #[arg(long, value_name = "K")]
    pub per_cell: Option<u32>,
    /// The sub-pixel estimator, instead of the configured `pipeline.locator`.
    #[arg(long, value_enum)]
    pub locator: Option<crate::LocatorArg>,
}

pub fn serve(args: &ServeArgs) -> Result<()> {
    let mut cfg =
        ServiceConfig::load(&args.config).with_context(|| format!("{}", args.config.display()))?;
    if let Some(s) = &args.socket {
        cfg.service.socket = s.clone();
    }
    if let Some(t) = args.tcp {
        cfg.service.tcp = Some(t);
    }
    if args.cells.is_some() {
        cfg.pipeline.cells = args.cells.clone();
    }
    if args.per_cell.is_some() {
        cfg.pipeline.per_cell = args.per_cell;
    }
    if let Some(l) = args.locator {
        cfg.pipeline.locator = Some(harrier_sim::Locator::from(l).name().into());
    }
    cfg.check()?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let socket = cfg.service.socket.clone();
    let res = rt.block_on(async move {
        let listeners = Listeners::bind(&cfg).await?;
        if !cfg.service.socket.as_os_str().is_empty() {
            eprintln!("harrier serve: listening on {}", cfg.service.socket.display());
        }
        if let Some(a) = listeners.tcp_addr() {
            eprintln!("harrier serve: listening on tcp {a}");
        }
        let signals = Signals::new()?;
        let report = service::run(cfg, listeners, signals.first_then_force(socket)).await?;
        let s = &report.stats;
        eprintln!(
            "harrier serve: stopped; {} frames ({} with corners, {} dropped, {} errors), {} clients",
            s.submitted,
            s.completed,
            s.dropped_queue + s.dropped_consumer,
            s.errors,
            report.clients
        );
        if !report.faults.is_empty() {
            anyhow::bail!("the service had faults: {}", report.faults.join("; "));
        }
        anyhow::Ok(())
    });
    // Threads stuck in a read (a silent camera) are not waited for.
    rt.shutdown_background();
    res
}

/// Every signal whose default would end the process at once (losing the frames in
/// flight, the clients' Shutdown and the socket file): each is a graceful stop.
const STOP_SIGNALS: [(&str, nix::libc::c_int); 13] = [
    ("SIGTERM", nix::libc::SIGTERM),
    ("SIGINT", nix::libc::SIGINT),
    ("SIGHUP", nix::libc::SIGHUP),
    ("SIGQUIT", nix::libc::SIGQUIT),
    ("SIGUSR1", nix::libc::SIGUSR1),
    ("SIGUSR2", nix::libc::SIGUSR2),
    ("SIGALRM", nix::libc::SIGALRM),
    ("SIGVTALRM", nix::libc::SIGVTALRM),
    ("SIGPROF", nix::libc::SIGPROF),
    ("SIGXCPU", nix::libc::SIGXCPU),
    ("SIGXFSZ", nix::libc::SIGXFSZ),
    ("SIGIO", nix::libc::SIGIO),
    ("SIGPWR", nix::libc::SIGPWR),
];

/// The stop signals' handlers.
struct Signals(Vec<(&'static str, tokio::signal::unix::Signal)>);

impl Signals {
    fn new() -> Result<Self> {
        use tokio::signal::unix::{signal, SignalKind};
        STOP_SIGNALS
            .iter()
            .map(|&(name, n)| {
                signal(SignalKind::from_raw(n))
                    .map(|s| (name, s))
                    .with_context(|| format!("{name} handler"))
            })
            .collect::<Result<_>>()
            .map(Signals)
    }

    async fn next(&mut self) -> &'static str {
        let waits = self.0.iter_mut().map(|(name, s)| {
            Box::pin(async move {
                s.recv().await;
                *name
            })
        });
        futures::future::select_all(waits).await.0
    }

    /// Completes at the first signal (a graceful stop); a second one ends the process at
    /// once, removing the socket file first.
    async fn first_then_force(mut self, socket: PathBuf) {
        eprintln!("harrier serve: {}; stopping", self.next().await);
        tokio::spawn(async move {
            let sig = self.next().await;
            eprintln!("harrier serve: {sig} again; exiting now");
            if !socket.as_os_str().is_empty() {
                let _ = std::fs::remove_file(&socket);
            }
            std::process::exit(1);
        });
    }
}
