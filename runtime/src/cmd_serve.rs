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

/// SIGTERM and SIGINT.
struct Signals {
    term: tokio::signal::unix::Signal,
    int: tokio::signal::unix::Signal,
}

impl Signals {
    fn new() -> Result<Self> {
        use tokio::signal::unix::{signal, SignalKind};
        Ok(Signals {
            term: signal(SignalKind::terminate()).context("SIGTERM handler")?,
            int: signal(SignalKind::interrupt()).context("SIGINT handler")?,
        })
    }

    async fn next(&mut self) -> &'static str {
        tokio::select! {
            _ = self.term.recv() => "SIGTERM",
            _ = self.int.recv() => "SIGINT",
        }
    }

    /// Completes at the first signal (a graceful stop); a second one ends the process at
    /// once, removing the socket file first.
    async fn first_then_force(mut self, socket: PathBuf) {
        eprintln!("harrier serve: {}", self.next().await);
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
