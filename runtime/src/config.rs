//! `harrier.toml`: the configuration of `harrier serve`.
//!
//! ```
//! let cfg = harrier_runtime::config::ServiceConfig::parse(r#"
//! [service]
//! socket = "/tmp/harrier-doc.sock"
//!
//! [pipeline]
//! backend = "sim"
//! cores = 2
//!
//! [[camera]]
//! source = "synthetic:squares:64x48:10"
//! fps = 30
//! "#).unwrap();
//! assert_eq!(cfg.cameras.len(), 1);
//! assert_eq!(cfg.pipeline.cores, Some(2));
//! ```

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use harrier_sim::{spec, Config};

use crate::backend::BackendKind;
use crate::queue::Policy;
use crate::scheduler::{Assignment, Settings};
use crate::vo::{AdaptiveConfig, Bucket, Selection};

/// The whole file.
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceConfig {
    /// Where clients connect.
    #[serde(default)]
    pub service: Listen,
    /// The backend and the scheduler.
    #[serde(default)]
    pub pipeline: PipelineConfig,
    /// What a VO consumer asks of the corners.
    #[serde(default)]
    pub vo: VoConfig,
    /// The cameras.
    #[serde(default, rename = "camera")]
    pub cameras: Vec<CameraConfig>,
}

/// `[service]`.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Listen {
    /// The Unix socket (default `/run/harrier/harrier.sock`); `""` for none.
    pub socket: PathBuf,
    /// Its permission bits, as an octal string (default `"0660"`).
    pub socket_mode: String,
    /// Also listen on TCP at this loopback address, e.g. `127.0.0.1:7878`.
    pub tcp: Option<SocketAddr>,
    /// Frames queued per client before that client's frames are dropped (and counted).
    pub client_queue: usize,
    /// Seconds from the stop signal to the exit, at most: the frames in flight, the
    /// clients reading what they were sent (sources or cores that do not stop are left).
    pub shutdown_grace_s: f64,
    /// Clients connected at once, at most (more are told BUSY and closed).
    pub max_clients: usize,
    /// Seconds a new connection has to send its Hello.
    pub hello_timeout_s: f64,
    /// Seconds a client has to finish a message once its first byte has arrived.
    pub message_timeout_s: f64,
    /// Seconds a write to a client may take; a client that does not read is dropped.
    pub write_timeout_s: f64,
    /// The file holding the token TCP clients must give in Hello (required with `tcp`).
    pub tcp_token_file: Option<PathBuf>,
    /// The Unix socket's group (a name or a number; default: the service's own group).
    pub socket_group: Option<String>,
    /// Seconds from Welcome to the first Subscribe, at most.
    pub subscribe_timeout_s: f64,
    /// Clients of one uid (Unix socket) connected at once, at most.
    pub max_clients_per_uid: usize,
    /// Clients of one address (TCP) connected at once, at most.
    pub max_clients_per_address: usize,
    /// Client slots only the Unix socket may use (TCP gets `max_clients` minus these).
    pub unix_reserved_clients: usize,
    /// Bytes of frames queued for one client, at most (its further frames drop, counted).
    pub client_queue_bytes: usize,
    /// Bytes of frames queued for all clients together, at most.
    pub queue_bytes: usize,
    /// Messages per second one client may send (bursts of twice as many); past it the
    /// client is told TOO_FAST and closed.
    pub client_messages_per_s: f64,
    /// The largest pixel patch around each corner a client may ask for (PatchRequest; an
    /// odd side in pixels, at most 63); 0 offers none. The service keeps each frame's
    /// pixels until its result is sent when this is not 0.
    pub max_patch: u8,
    /// Frames of each camera kept in its frame ring (a memfd local clients get with
    /// RingRequest, protocol 3); 0 makes none. The service keeps each frame's pixels until
    /// its result is sent when this is not 0.
    pub ring_slots: u16,
    /// The most pixel bytes a ring slot holds (a larger frame is left out of the ring):
    /// the ring is `ring_slots` x this, in a memfd whose pages are taken as frames are
    /// written.
    pub ring_frame_bytes: u32,
}

impl Default for Listen {
    fn default() -> Self {
        Listen {
            socket: PathBuf::from("/run/harrier/harrier.sock"),
            socket_mode: "0660".into(),
            tcp: None,
            client_queue: 64,
            shutdown_grace_s: 2.0,
            max_clients: 64,
            hello_timeout_s: 5.0,
            message_timeout_s: 5.0,
            write_timeout_s: 5.0,
            tcp_token_file: None,
            socket_group: None,
            subscribe_timeout_s: 5.0,
            max_clients_per_uid: 16,
            max_clients_per_address: 16,
            unix_reserved_clients: 16,
            client_queue_bytes: 4 << 20,
            queue_bytes: 32 << 20,
            client_messages_per_s: 100.0,
            max_patch: 31,
            ring_slots: 8,
            ring_frame_bytes: 2048 * 2048,
        }
    }
}

/// `[pipeline]`.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// `sim`, `cpu`, `fpga`, `null`.
    pub backend: BackendKind,
    /// Cores (default: the backend's count, or 5).
    pub cores: Option<usize>,
    /// `pool` or `per-camera`.
    pub assignment: Assignment,
    /// `drop-oldest` (default for a live service) or `block`.
    pub policy: Policy,
    /// Frames waiting for a core, at most (default 2 per core).
    pub queue_depth: Option<usize>,
    /// fpga: the device model instead of the board.
    pub device_model: bool,
    /// fpga: the bitstream manifest.
    pub manifest: Option<PathBuf>,
    /// Score threshold.
    pub threshold: u32,
    /// Harris k (real).
    pub k: f64,
    /// Hardware corner cap.
    pub max_corners: u32,
    /// The per-cell grid's cells, `CxR` (hw/SPEC.md §5b; sim, rtl, and fpga on a grid build).
    pub cells: Option<String>,
    /// Corners kept per cell (default 4; needs `cells`).
    pub per_cell: Option<u32>,
    /// The sub-pixel locator, `fit` (default) or `forstner` (hw/SPEC.md §5a; on rtl and fpga
    /// the host locates the core's fit).
    pub locator: Option<String>,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            backend: BackendKind::Sim,
            cores: None,
            assignment: Assignment::Pool,
            policy: Policy::DropOldest,
            queue_depth: None,
            device_model: false,
            manifest: None,
            threshold: spec::DEFAULT_THRESHOLD,
            k: 0.04,
            max_corners: spec::DEFAULT_MAX_CORNERS,
            cells: None,
            per_cell: None,
            locator: None,
        }
    }
}

/// `[vo]`.
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VoConfig {
    /// Keep at most this many corners per frame.
    pub keep: Option<usize>,
    /// `WxH:N` buckets.
    pub bucket: Option<String>,
    /// Adaptive threshold toward this count.
    pub target_corners: Option<u32>,
}

/// `[[camera]]`.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Id (default: its index).
    pub id: Option<u32>,
    /// A source spec (see [`crate::source`]).
    pub source: String,
    /// Raw frame size `WxH`, for raw video.
    pub raw: Option<String>,
    /// Frame rate to pace a recorded source at.
    pub fps: Option<f64>,
    /// Stop after this many frames.
    pub limit: Option<u64>,
}

/// The most cores (worker threads) any command runs: `pipeline.cores`, `run --threads`,
/// `bench --cores`.
pub const MAX_CORES: usize = 256;
/// The largest `service.client_queue`.
pub const MAX_CLIENT_QUEUE: usize = 4096;
/// The largest `service.max_clients`.
pub const MAX_CLIENTS: usize = 4096;
/// The largest `service.client_queue_bytes` (1 GiB).
pub const MAX_CLIENT_QUEUE_BYTES: usize = 1 << 30;
/// The largest `service.queue_bytes` (4 GiB).
pub const MAX_QUEUE_BYTES: usize = 4 << 30;
/// The largest configuration file read (harrier.toml), in bytes.
pub const MAX_CONFIG_FILE: u64 = 1 << 20;
/// The largest token file, in bytes.
pub const MAX_TOKEN_FILE: u64 = 4096;
/// The shortest TCP token, in bytes (after trimming whitespace).
pub const MIN_TOKEN: usize = 16;
/// The slowest camera `fps` (one frame in 1000 s).
pub const MIN_FPS: f64 = 0.001;
/// The fastest camera `fps`.
pub const MAX_FPS: f64 = 100_000.0;

/// `lo <= v <= hi` (and not NaN), or an error naming the key.
fn in_range(name: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::Invalid(format!(
            "{name} = {v}: expected a number from {lo} to {hi}"
        )))
    }
}

pub use harrier_driver::file::read_bounded;

/// Why the configuration is unusable.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Not valid TOML for this schema.
    #[error("line {line}: {message}")]
    Toml {
        /// 1-based line of the problem.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A value is wrong.
    #[error("{0}")]
    Invalid(String),
}

impl ServiceConfig {
    /// Parses and checks a configuration.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let c: ServiceConfig = toml::from_str(text).map_err(|e| ConfigError::Toml {
            line: e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
                .unwrap_or(0),
            message: e.message().to_string(),
        })?;
        c.check()?;
        Ok(c)
    }

    /// Reads a file (a regular file of at most [`MAX_CONFIG_FILE`] bytes).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = read_bounded(path, MAX_CONFIG_FILE).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text)
    }

    /// The TCP clients' token, read from `service.tcp_token_file` (`None` without TCP).
    pub fn tcp_token(&self) -> Result<Option<String>, ConfigError> {
        let Some(addr) = self.service.tcp else {
            return Ok(None);
        };
        let Some(p) = &self.service.tcp_token_file else {
            return Err(ConfigError::Invalid(format!(
                "service.tcp = {addr} needs service.tcp_token_file: any local user can reach a \
                 loopback port, so TCP clients must give a token"
            )));
        };
        let text = read_bounded(p, MAX_TOKEN_FILE).map_err(|source| ConfigError::Io {
            path: p.display().to_string(),
            source,
        })?;
        let token = text.trim();
        if token.len() < MIN_TOKEN || token.len() > crate::protocol::MAX_TOKEN {
            return Err(ConfigError::Invalid(format!(
                "service.tcp_token_file {}: the token must be {MIN_TOKEN} to {} bytes, not {}",
                p.display(),
                crate::protocol::MAX_TOKEN,
                token.len()
            )));
        }
        Ok(Some(token.to_string()))
    }

    /// Checks the values; what the pipeline is derived from them (so that it is derived
    /// once, by the check that vouches for it).
    pub fn check(&self) -> Result<Derived, ConfigError> {
        self.socket_mode()?;
        self.socket_gid()?;
        let derived = Derived {
            settings: self.settings()?,
            selection: self.selection()?,
            adaptive: self.adaptive(),
        };
        if let Some(a) = self.service.tcp {
            if !a.ip().is_loopback() {
                return Err(ConfigError::Invalid(format!(
                    "service.tcp = {a}: only loopback addresses are served (the token is sent in the clear)"
                )));
            }
            if self.service.tcp_token_file.is_none() {
                return Err(ConfigError::Invalid(format!(
                    "service.tcp = {a} needs service.tcp_token_file: any local user can reach a \
                     loopback port, so TCP clients must give a token"
                )));
            }
        }
        if self.cameras.is_empty() {
            return Err(ConfigError::Invalid("no [[camera]] configured".into()));
        }
        let mut ids = std::collections::HashSet::new();
        for (i, c) in self.cameras.iter().enumerate() {
            if !ids.insert(c.id.unwrap_or(i as u32)) {
                return Err(ConfigError::Invalid(format!(
                    "camera id {} used twice",
                    c.id.unwrap_or(i as u32)
                )));
            }
        }
        let s = &self.service;
        in_range(
            "service.client_queue",
            s.client_queue as f64,
            1.0,
            MAX_CLIENT_QUEUE as f64,
        )?;
        in_range(
            "service.max_clients",
            s.max_clients as f64,
            1.0,
            MAX_CLIENTS as f64,
        )?;
        for (name, v) in [
            ("service.max_clients_per_uid", s.max_clients_per_uid),
            ("service.max_clients_per_address", s.max_clients_per_address),
        ] {
            in_range(name, v as f64, 1.0, MAX_CLIENTS as f64)?;
        }
        if s.tcp.is_some() {
            // TCP must have at least one slot of its own.
            in_range(
                "service.unix_reserved_clients",
                s.unix_reserved_clients as f64,
                0.0,
                s.max_clients as f64 - 1.0,
            )?;
        } else {
            in_range(
                "service.unix_reserved_clients",
                s.unix_reserved_clients as f64,
                0.0,
                MAX_CLIENTS as f64,
            )?;
        }
        in_range(
            "service.client_queue_bytes",
            s.client_queue_bytes as f64,
            crate::protocol::MAX_MESSAGE as f64,
            MAX_CLIENT_QUEUE_BYTES as f64,
        )?;
        in_range(
            "service.queue_bytes",
            s.queue_bytes as f64,
            s.client_queue_bytes as f64,
            MAX_QUEUE_BYTES as f64,
        )?;
        in_range(
            "service.client_messages_per_s",
            s.client_messages_per_s,
            1.0,
            100_000.0,
        )?;
        if s.max_patch != 0 && (s.max_patch % 2 == 0 || s.max_patch > crate::protocol::MAX_PATCH) {
            return Err(ConfigError::Invalid(format!(
                "service.max_patch = {}: an odd side of 1..={} pixels, or 0 for no patches",
                s.max_patch,
                crate::protocol::MAX_PATCH
            )));
        }
        if s.ring_slots > crate::ring::MAX_SLOTS {
            return Err(ConfigError::Invalid(format!(
                "service.ring_slots = {}: at most {}, or 0 for no frame ring",
                s.ring_slots,
                crate::ring::MAX_SLOTS
            )));
        }
        let side = harrier_sim::spec::MAX_SIDE;
        let min_side = harrier_sim::spec::MIN_SIDE;
        if s.ring_slots > 0 && !(min_side * min_side..=side * side).contains(&s.ring_frame_bytes) {
            return Err(ConfigError::Invalid(format!(
                "service.ring_frame_bytes = {}: {}..={} (a {min_side}x{min_side} to a \
                 {side}x{side} frame)",
                s.ring_frame_bytes,
                min_side * min_side,
                side * side
            )));
        }
        in_range("service.shutdown_grace_s", s.shutdown_grace_s, 0.0, 60.0)?;
        for (name, v) in [
            ("service.subscribe_timeout_s", s.subscribe_timeout_s),
            ("service.hello_timeout_s", s.hello_timeout_s),
            ("service.message_timeout_s", s.message_timeout_s),
            ("service.write_timeout_s", s.write_timeout_s),
        ] {
            in_range(name, v, 0.001, 3600.0)?;
        }
        if self.pipeline.max_corners as usize > crate::protocol::MAX_FRAME_CORNERS {
            return Err(ConfigError::Invalid(format!(
                "pipeline.max_corners = {}: a Frame message carries at most {} corners",
                self.pipeline.max_corners,
                crate::protocol::MAX_FRAME_CORNERS
            )));
        }
        if let Some(d) = self.pipeline.queue_depth {
            in_range("pipeline.queue_depth", d as f64, 1.0, 4096.0)?;
        }
        if let Some(c) = self.pipeline.cores {
            in_range("pipeline.cores", c as f64, 1.0, MAX_CORES as f64)?;
        }
        for (i, c) in self.cameras.iter().enumerate() {
            if let Some(f) = c.fps {
                in_range(&format!("camera {i} fps"), f, MIN_FPS, MAX_FPS)?;
            }
        }
        Ok(derived)
    }

    /// The socket's group id, if `service.socket_group` names one.
    pub fn socket_gid(&self) -> Result<Option<u32>, ConfigError> {
        let Some(g) = &self.service.socket_group else {
            return Ok(None);
        };
        if let Ok(n) = g.parse::<u32>() {
            return Ok(Some(n));
        }
        match nix::unistd::Group::from_name(g) {
            Ok(Some(gr)) => Ok(Some(gr.gid.as_raw())),
            _ => Err(ConfigError::Invalid(format!(
                "service.socket_group = {g:?}: no such group"
            ))),
        }
    }

    /// The socket's permission bits.
    pub fn socket_mode(&self) -> Result<u32, ConfigError> {
        u32::from_str_radix(self.service.socket_mode.trim_start_matches("0o"), 8)
            .ok()
            .filter(|m| *m <= 0o777)
            .ok_or_else(|| {
                ConfigError::Invalid(format!(
                    "service.socket_mode = {:?}: expected octal like \"0660\"",
                    self.service.socket_mode
                ))
            })
    }

    /// The core registers.
    fn settings(&self) -> Result<Settings, ConfigError> {
        let k = Config::k_from_f64(self.pipeline.k).ok_or_else(|| {
            ConfigError::Invalid(format!(
                "pipeline.k = {}: expected [0, 0.25)",
                self.pipeline.k
            ))
        })?;
        let grid = parse_grid(self.pipeline.cells.as_deref(), self.pipeline.per_cell)
            .map_err(|e| ConfigError::Invalid(format!("pipeline.cells/per_cell: {e}")))?;
        let locator = match self.pipeline.locator.as_deref() {
            None => harrier_sim::Locator::Fit,
            Some(l) => l
                .parse()
                .map_err(|e| ConfigError::Invalid(format!("pipeline.locator: {e}")))?,
        };
        Ok(Settings {
            threshold: self.pipeline.threshold,
            k,
            max_corners: self.pipeline.max_corners,
            grid,
            locator,
        })
    }

    /// The VO selection.
    fn selection(&self) -> Result<Selection, ConfigError> {
        let bucket = match &self.vo.bucket {
            Some(b) => Some(Bucket::parse(b).ok_or_else(|| {
                ConfigError::Invalid(format!("vo.bucket = {b:?}: expected \"WxH:N\""))
            })?),
            None => None,
        };
        Ok(Selection {
            max_corners: self.vo.keep,
            bucket,
        })
    }

    /// The adaptive threshold.
    fn adaptive(&self) -> Option<AdaptiveConfig> {
        self.vo.target_corners.map(|target| AdaptiveConfig {
            target,
            ..Default::default()
        })
    }
}

/// What [`ServiceConfig::check`] derives for the scheduler from `[pipeline]` and `[vo]`.
#[derive(Debug, Clone)]
pub struct Derived {
    /// The core registers.
    pub settings: Settings,
    /// The VO selection.
    pub selection: Selection,
    /// The adaptive threshold.
    pub adaptive: Option<AdaptiveConfig>,
}

/// A `--threshold` that is not a score (hw/SPEC.md §4: an integer 0..=4294967295).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid threshold '{0}': expected an integer from 0 to 4294967295")]
pub struct InvalidThreshold(pub String);

/// Corners per cell when the cells are given and the count is not.
pub const DEFAULT_PER_CELL: u32 = 4;

/// The grid of `cells` (`CxR`) and `per_cell` (default [`DEFAULT_PER_CELL`]), or none
/// when neither is given; a count without cells is an error.
pub fn parse_grid(
    cells: Option<&str>,
    per_cell: Option<u32>,
) -> Result<Option<harrier_sim::Grid>, String> {
    match (cells, per_cell) {
        (None, None) => Ok(None),
        (None, Some(k)) => Err(format!("per_cell = {k} needs cells (CxR, e.g. 8x6)")),
        (Some(c), k) => harrier_sim::Grid::parse(c, k.unwrap_or(DEFAULT_PER_CELL))
            .map(Some)
            .map_err(|e| e.to_string()),
    }
}

/// Parses a score threshold as the command line gives it (surrounding blanks allowed).
pub fn parse_threshold(s: &str) -> Result<u32, InvalidThreshold> {
    s.trim()
        .parse::<u32>()
        .map_err(|_| InvalidThreshold(s.to_string()))
}
