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
    rt.block_on(async move {
        let listeners = Listeners::bind(&cfg).await?;
        if !cfg.service.socket.as_os_str().is_empty() {
            eprintln!("harrier serve: listening on {}", cfg.service.socket.display());
        }
        if let Some(a) = listeners.tcp_addr() {
            eprintln!("harrier serve: listening on tcp {a}");
        }
        let report = service::run(cfg, listeners, shutdown_signal()).await?;
        let s = &report.stats;
        eprintln!(
            "harrier serve: stopped; {} frames ({} with corners, {} dropped, {} errors), {} clients",
            s.submitted,
            s.completed,
            s.dropped_queue + s.dropped_consumer,
            s.errors,
            report.clients
        );
        anyhow::Ok(())
    })
}

/// SIGTERM or SIGINT.
async fn shutdown_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate()).expect("SIGTERM handler");
    let mut int = signal(SignalKind::interrupt()).expect("SIGINT handler");
    tokio::select! {
        _ = term.recv() => eprintln!("harrier serve: SIGTERM"),
        _ = int.recv() => eprintln!("harrier serve: SIGINT"),
    }
}
