//! The backends that turn a frame into a [`Detection`], behind one trait.
//!
//! A [`Backend`] opens a number of [`Core`]s; the [scheduler](crate::scheduler) runs each
//! core on its own worker thread. The backends:
//!
//! | kind | what a core is |
//! |---|---|
//! | `sim` | the bit-exact model ([`harrier_sim::model`]) on a CPU thread: N emulated cores |
//! | `cpu` | the float reference ([`harrier_sim::reference`]) |
//! | `fpga` | one Harris core and its AXI DMA, through `harrier-driver` (a board or the device model) |
//! | `null` | answers at once with no corners: measures the runtime's own cost |
//! | `rtl` | the Verilated RTL (cargo feature `rtl`: one more file in this folder) |
//!
//! Adding a backend is one file: implement [`Backend`] and [`Core`], and add a
//! [`BackendKind`] variant and an arm in [`open`].

use std::fmt::Debug;

use harrier_sim::{model, record::FrameRecords, reference, Config, GridState};

use crate::detection::{Corner, Detection, FrameInfo};
use crate::dma_frame::DmaFrame;
use crate::frame::Frame;

pub mod fpga;
mod host_locator;
#[cfg(feature = "rtl")]
pub mod rtl;

/// Which pipeline computes the corners.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// The bit-exact software model of the PL pipeline.
    Sim,
    /// The float CPU reference (same algorithm, no quantisation).
    Cpu,
    /// The Harris cores on the FPGA, through the driver (`--device-model` for the model).
    Fpga,
    /// No pipeline: every frame answered at once with no corners (runtime cost).
    Null,
    /// The Verilated RTL of the Harris core (built with `--features rtl`).
    #[cfg(feature = "rtl")]
    Rtl,
}

impl BackendKind {
    /// The name used in JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Sim => "sim",
            BackendKind::Cpu => "cpu",
            BackendKind::Fpga => "fpga",
            BackendKind::Null => "null",
            #[cfg(feature = "rtl")]
            BackendKind::Rtl => "rtl",
        }
    }
}

/// Why a core could not process a frame. The scheduler resets the core and retries once,
/// then takes the core out of the pool.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CoreError {
    /// The core did not finish in time (a hung core, a lost interrupt).
    #[error("core {core}: timed out after {ms} ms")]
    Timeout {
        /// Core index.
        core: usize,
        /// How long it was given.
        ms: u64,
    },
    /// The frame cannot run on this backend (its size, say): the frame gets an error
    /// record, the core is not at fault and stays in the pool.
    #[error("core {core}: {message}")]
    BadFrame {
        /// Core index.
        core: usize,
        /// Why.
        message: String,
    },
    /// The device reported an error (DMA error, bad records, ...).
    #[error("core {core}: {message}")]
    Device {
        /// Core index.
        core: usize,
        /// What failed.
        message: String,
    },
    /// The driver reported an error (the `fpga` backend): its typed kind travels with it,
    /// so that two cores that fail alike are seen to, whatever their messages say.
    #[error("core {core}: {message}")]
    Driver {
        /// Core index.
        core: usize,
        /// The driver error's kind, without the core's name or figures.
        kind: harrier_driver::ErrorKind,
        /// The driver's message.
        message: String,
    },
}

/// How a core failed, without which core it was: two cores that fail a frame alike give
/// equal kinds (the scheduler's test of a frame at fault).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FailureKind {
    /// The core did not finish in the time it was given.
    Timeout {
        /// The time it was given.
        ms: u64,
    },
    /// The driver's typed error kind.
    Driver(harrier_driver::ErrorKind),
    /// A backend's own message (no typed kind), with `core N` for the core's id.
    Message(String),
}

impl CoreError {
    /// How the core failed, without its id.
    pub fn kind(&self) -> FailureKind {
        match self {
            CoreError::Timeout { ms, .. } => FailureKind::Timeout { ms: *ms },
            CoreError::Driver { kind, .. } => FailureKind::Driver(*kind),
            CoreError::BadFrame { core, message } | CoreError::Device { core, message } => {
                FailureKind::Message(message.replace(&format!("core {core}"), "core N"))
            }
        }
    }
}

impl std::fmt::Display for FailureKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FailureKind::Timeout { ms } => write!(f, "timed out after {ms} ms"),
            FailureKind::Driver(kind) => write!(f, "driver error {kind:?}"),
            FailureKind::Message(m) => f.write_str(m),
        }
    }
}

/// Why a backend could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// The backend needs something this machine or build lacks.
    #[error("backend {backend} is not available: {reason}")]
    Unavailable {
        /// The backend.
        backend: &'static str,
        /// Why.
        reason: String,
    },
    /// More cores were asked for than the backend has.
    #[error("backend {backend} has {available} cores, {requested} asked for")]
    TooManyCores {
        /// The backend.
        backend: &'static str,
        /// Cores it has.
        available: usize,
        /// Cores asked for.
        requested: usize,
    },
    /// The cores cannot run with the configured registers.
    #[error("backend {backend} cannot run this configuration: {message}")]
    Settings {
        /// The backend.
        backend: &'static str,
        /// Why.
        message: String,
    },
    /// Opening the device failed.
    #[error("backend {backend}: {message}")]
    Open {
        /// The backend.
        backend: &'static str,
        /// What failed.
        message: String,
    },
    /// The OS refused a thread (a limit on threads or on memory).
    #[error("cannot start thread {thread}")]
    Thread {
        /// The thread's name.
        thread: String,
        /// The OS error.
        source: std::io::Error,
    },
}

/// One core: takes a frame, gives its corners. The scheduler owns it on one worker thread.
/// A core holds one frame at a time ([`Core::detect`]) or, if its [`Core::depth`] is more
/// than one, up to that many ([`Core::submit`], then [`Core::complete`] oldest first).
pub trait Core: Send + Debug {
    /// The core's index within its backend (0-based).
    fn id(&self) -> usize;
    /// Runs one frame. `frame_number` is the sequence number the runtime gives the frame
    /// (hardware cores report their own FRAMES counter instead).
    fn detect(
        &mut self,
        frame: &Frame,
        cfg: &Config,
        frame_number: u32,
    ) -> Result<Detection, CoreError>;
    /// Runs several frames and returns their results in order: one by one, or with
    /// [`Core::depth`] frames in flight (the fpga backend: the next frame's input is ready
    /// and armed while the core computes the current one). A frame's error is its own.
    fn detect_batch(
        &mut self,
        frames: &[(&Frame, Config, u32)],
    ) -> Vec<Result<Detection, CoreError>> {
        let depth = self.depth();
        if depth <= 1 {
            return frames
                .iter()
                .map(|(f, cfg, n)| self.detect(f, cfg, *n))
                .collect();
        }
        let mut out: Vec<Option<Result<Detection, CoreError>>> =
            (0..frames.len()).map(|_| None).collect();
        let mut flying = std::collections::VecDeque::new();
        for (i, (frame, cfg, n)) in frames.iter().enumerate() {
            // New registers wait for the frames in flight under the old ones.
            let new_cfg = flying.back().is_some_and(|&j: &usize| frames[j].1 != *cfg);
            let room = self.depth_for(cfg).clamp(1, depth);
            while !flying.is_empty() && (new_cfg || flying.len() >= room) {
                let j = flying.pop_front().expect("not empty");
                out[j] = Some(self.complete());
            }
            match self.submit(frame, cfg, *n) {
                Ok(()) => flying.push_back(i),
                Err(e) => out[i] = Some(Err(e)),
            }
        }
        for j in flying {
            out[j] = Some(self.complete());
        }
        out.into_iter()
            .map(|r| r.expect("every frame has a result"))
            .collect()
    }
    /// True if the core reads a frame a camera captured into DMA memory where it is
    /// ([`Core::detect_dma`], [`Core::submit_dma`]: the fpga backend's MM2S); any other
    /// core is given a copy of it in host memory.
    fn reads_dma_frames(&self) -> bool {
        false
    }
    /// [`Core::detect`] on a frame in DMA memory (asked only if
    /// [`Core::reads_dma_frames`]).
    fn detect_dma(
        &mut self,
        _frame: &DmaFrame,
        _cfg: &Config,
        _frame_number: u32,
    ) -> Result<Detection, CoreError> {
        Err(CoreError::Device {
            core: self.id(),
            message: "this core reads frames in host memory only".into(),
        })
    }
    /// [`Core::submit`] of a frame in DMA memory (asked only if
    /// [`Core::reads_dma_frames`]); the frame stays with the caller until its
    /// [`Core::complete`].
    fn submit_dma(
        &mut self,
        _frame: &DmaFrame,
        _cfg: &Config,
        _frame_number: u32,
    ) -> Result<(), CoreError> {
        Err(CoreError::Device {
            core: self.id(),
            message: "this core reads frames in host memory only".into(),
        })
    }
    /// How many frames the core can hold at once: with more than one, the scheduler hands
    /// it frames with [`Core::submit`] and takes their results with [`Core::complete`].
    fn depth(&self) -> usize {
        1
    }
    /// How many frames with these registers it holds at once (at most [`Core::depth`]; the
    /// fpga backend: one where a frame does not fit half its input buffer).
    fn depth_for(&self, _cfg: &Config) -> usize {
        self.depth()
    }
    /// Queues a frame behind those in flight (at most [`Core::depth`] in all, with the
    /// same registers: the scheduler completes the others before a frame with new ones).
    /// Only a core whose depth is more than one is asked.
    fn submit(
        &mut self,
        _frame: &Frame,
        _cfg: &Config,
        _frame_number: u32,
    ) -> Result<(), CoreError> {
        Err(CoreError::Device {
            core: self.id(),
            message: "this core takes one frame at a time (depth 1): use detect".into(),
        })
    }
    /// The result of the oldest submitted frame (its error is its own: the frames behind
    /// it stay queued).
    fn complete(&mut self) -> Result<Detection, CoreError> {
        Err(CoreError::Device {
            core: self.id(),
            message: "complete with no frame submitted".into(),
        })
    }
    /// Puts the core back into a known state after an error (frames still in flight are
    /// lost: the scheduler completes them first).
    fn reset(&mut self) -> Result<(), CoreError> {
        Ok(())
    }
    /// Checks, once before the first frame, that the core takes these registers (a
    /// `max_corners` its output buffer cannot hold, say): a configuration error is the
    /// run's fault, reported at the start, never a core failure.
    fn check(&mut self, _cfg: &Config) -> Result<(), CoreError> {
        Ok(())
    }
}

/// A source of cores.
pub trait Backend: Send + Sync + Debug {
    /// `sim`, `cpu`, `fpga`, ...
    fn name(&self) -> &'static str;
    /// How many cores it has, if it has a fixed number (the FPGA has 5).
    fn max_cores(&self) -> Option<usize>;
    /// Opens `n` cores.
    fn open(&self, n: usize) -> Result<Vec<Box<dyn Core>>, BackendError>;
}

/// Builds a [`Detection`] from a frame's decoded records (the sim and fpga backends).
pub fn detection_from_records(
    backend: &str,
    width: u32,
    height: u32,
    records: &FrameRecords,
    detected: u32,
) -> Detection {
    let info = FrameInfo::from_end(&records.end, detected);
    Detection {
        width,
        height,
        backend: backend.into(),
        corners: records
            .corners
            .iter()
            .map(|c| Corner {
                x: c.x_subpixel(),
                y: c.y_subpixel(),
                score: c.score as f64,
            })
            .collect(),
        overflow: info.overflow,
        frame: info,
    }
}

/// Runs one frame through the bit-exact model (a grid's cells at THRESHOLD: a first frame).
pub fn detect_sim(frame: &Frame, cfg: &Config, frame_number: u32) -> Detection {
    detect_sim_adaptive(&mut GridState::default(), frame, cfg, frame_number)
}

/// [`detect_sim`] with a grid's per-cell thresholds carried in `state` from frame to frame,
/// as one core of the PL carries them.
pub fn detect_sim_adaptive(
    state: &mut GridState,
    frame: &Frame,
    cfg: &Config,
    frame_number: u32,
) -> Detection {
    let out = model::run_stream_adaptive(state, &frame.pixels, cfg, frame_number);
    let records = FrameRecords {
        corners: out.corners,
        end: out.end,
    };
    detection_from_records(
        BackendKind::Sim.name(),
        frame.width,
        frame.height,
        &records,
        out.detected,
    )
}

/// Runs one frame through the float reference, with the same threshold, k and cap.
pub fn detect_cpu(frame: &Frame, cfg: &Config, frame_number: u32) -> Detection {
    let all = reference::detect(
        &frame.pixels,
        frame.width as usize,
        frame.height as usize,
        cfg.threshold as f64,
        cfg.k as f64 / 65536.0,
    );
    let detected = all.len() as u32;
    let keep = all.len().min(cfg.max_corners as usize);
    let overflow = keep < all.len();
    Detection {
        width: frame.width,
        height: frame.height,
        backend: BackendKind::Cpu.name().into(),
        corners: all[..keep]
            .iter()
            .map(|c| Corner {
                x: c.x,
                y: c.y,
                score: c.score,
            })
            .collect(),
        overflow,
        frame: FrameInfo::software(frame_number, keep as u32, detected),
    }
}

/// A frame answered at once with no corners.
pub fn detect_null(frame: &Frame, _cfg: &Config, frame_number: u32) -> Detection {
    Detection {
        width: frame.width,
        height: frame.height,
        backend: BackendKind::Null.name().into(),
        corners: Vec::new(),
        overflow: false,
        frame: FrameInfo::software(frame_number, 0, 0),
    }
}

/// Runs one frame on a software backend (`sim`, `cpu`, `null`) on the calling thread;
/// `None` for a backend that has devices to open (`fpga`, `rtl`): use [`open`] for those.
pub fn detect(
    kind: BackendKind,
    frame: &Frame,
    cfg: &Config,
    frame_number: u32,
) -> Option<Detection> {
    match kind {
        BackendKind::Sim => Some(detect_sim(frame, cfg, frame_number)),
        BackendKind::Cpu => Some(detect_cpu(frame, cfg, frame_number)),
        BackendKind::Null => Some(detect_null(frame, cfg, frame_number)),
        _ => None,
    }
}

/// A software backend: any number of cores, each a plain function of the frame.
#[derive(Debug, Clone, Copy)]
pub struct SoftwareBackend {
    kind: BackendKind,
}

impl SoftwareBackend {
    /// The bit-exact model.
    pub fn sim() -> Self {
        SoftwareBackend {
            kind: BackendKind::Sim,
        }
    }
    /// The float reference.
    pub fn cpu() -> Self {
        SoftwareBackend {
            kind: BackendKind::Cpu,
        }
    }
    /// The instant backend.
    pub fn null() -> Self {
        SoftwareBackend {
            kind: BackendKind::Null,
        }
    }
}

/// One core of a [`SoftwareBackend`].
#[derive(Debug)]
pub struct SoftwareCore {
    kind: BackendKind,
    id: usize,
    /// The grid's per-cell thresholds of this core (sim only).
    grid: GridState,
}

impl Core for SoftwareCore {
    fn id(&self) -> usize {
        self.id
    }
    fn detect(
        &mut self,
        frame: &Frame,
        cfg: &Config,
        frame_number: u32,
    ) -> Result<Detection, CoreError> {
        if self.kind == BackendKind::Cpu && cfg.locator != harrier_sim::Locator::Fit {
            return Err(CoreError::BadFrame {
                core: self.id,
                message: format!(
                    "locator = {} is in the bit-exact model only (the sim backend); the cpu \
                     backend (the float reference) has the fit only",
                    cfg.locator
                ),
            });
        }
        if self.kind == BackendKind::Sim {
            return Ok(detect_sim_adaptive(
                &mut self.grid,
                frame,
                cfg,
                frame_number,
            ));
        }
        if let (BackendKind::Cpu, Some(grid)) = (self.kind, cfg.grid) {
            return Err(CoreError::BadFrame {
                core: self.id,
                message: format!(
                    "cells = {grid} is in the bit-exact model only (the sim backend); the cpu \
                     backend (the float reference) has no grid"
                ),
            });
        }
        // A SoftwareCore is only ever made with a software kind (sim, cpu, null).
        detect(self.kind, frame, cfg, frame_number).ok_or_else(|| CoreError::BadFrame {
            core: self.id,
            message: format!("{} is not a software backend", self.kind.name()),
        })
    }
}

impl Backend for SoftwareBackend {
    fn name(&self) -> &'static str {
        self.kind.name()
    }
    fn max_cores(&self) -> Option<usize> {
        None
    }
    fn open(&self, n: usize) -> Result<Vec<Box<dyn Core>>, BackendError> {
        Ok((0..n)
            .map(|id| {
                Box::new(SoftwareCore {
                    kind: self.kind,
                    id,
                    grid: GridState::default(),
                }) as Box<dyn Core>
            })
            .collect())
    }
}

/// How to open a backend.
#[derive(Debug, Clone, Default)]
pub struct OpenOptions {
    /// For `fpga`: run on the device model instead of `/dev` (no board needed).
    pub device_model: bool,
    /// For `fpga`: the bitstream manifest (default: the driver's search).
    pub manifest: Option<std::path::PathBuf>,
}

/// Opens a backend by kind.
pub fn open(kind: BackendKind, opts: &OpenOptions) -> Result<Box<dyn Backend>, BackendError> {
    match kind {
        BackendKind::Sim => Ok(Box::new(SoftwareBackend::sim())),
        BackendKind::Cpu => Ok(Box::new(SoftwareBackend::cpu())),
        BackendKind::Null => Ok(Box::new(SoftwareBackend::null())),
        BackendKind::Fpga => fpga::open(opts),
        #[cfg(feature = "rtl")]
        BackendKind::Rtl => Ok(Box::new(rtl::RtlBackend)),
    }
}

/// The number of cores to use when none is asked for: the backend's own count, or else 5
/// (the FPGA's) for a pipeline, or the machine's threads for an offline run.
pub fn default_cores(backend: &dyn Backend, offline: bool) -> usize {
    match backend.max_cores() {
        Some(n) => n,
        None if offline => std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        None => 5,
    }
}
