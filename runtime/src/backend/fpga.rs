//! The `fpga` backend: the Harris cores through `harrier-driver`, on a board (UIO and
//! u-dma-buf under `/dev`) or on the driver's device model (no board: the same register
//! protocol, the pipeline computed by the bit-exact model, faults injectable).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use harrier_driver::{Board, CoreOptions, DeviceModel, DriverError, LentRange, Manifest};
use harrier_sim::Config;

use super::host_locator::{self, Plan};
use super::{detection_from_records, Backend, BackendError, Core, CoreError, OpenOptions};
use crate::detection::Detection;
use crate::dma_frame::{CaptureBuffer, DmaFrame};
use crate::frame::Frame;

/// Where the manifest is looked for when none is given (or `$HARRIER_MANIFEST`).
pub const DEFAULT_MANIFEST: &str = "/etc/harrier/manifest.toml";

/// The manifest a user named: `given` (an option, `pipeline.manifest`), else
/// `$HARRIER_MANIFEST`, else none.
pub fn named_manifest(given: Option<&Path>) -> Option<PathBuf> {
    given
        .map(Path::to_path_buf)
        .or_else(|| std::env::var_os("HARRIER_MANIFEST").map(PathBuf::from))
}

/// The manifest of the board: [`named_manifest`], else [`DEFAULT_MANIFEST`].
pub fn manifest_path(given: Option<&Path>) -> PathBuf {
    named_manifest(given).unwrap_or_else(|| PathBuf::from(DEFAULT_MANIFEST))
}

/// The cores of a board, handed out once.
#[derive(Debug)]
pub struct FpgaBackend {
    cores: Mutex<Vec<harrier_driver::Core>>,
    total: usize,
    /// The device model, when running on it (a clone shares its devices).
    model: Option<DeviceModel>,
}

impl FpgaBackend {
    /// Every core of an opened board.
    pub fn from_board(mut board: Board, model: Option<DeviceModel>) -> Self {
        let cores = board.take_all();
        FpgaBackend {
            total: cores.len(),
            cores: Mutex::new(cores),
            model,
        }
    }

    /// `n` cores on the device model; the model is returned too, to inject faults.
    pub fn model(n: usize, options: CoreOptions) -> Result<(Self, DeviceModel), BackendError> {
        Self::model_of(&Manifest::model(n), options)
    }

    /// The device model of the build a manifest describes: its cores and their CAPS.
    pub fn model_of(
        manifest: &Manifest,
        options: CoreOptions,
    ) -> Result<(Self, DeviceModel), BackendError> {
        let (board, model) = Board::open_model_of(manifest, options).map_err(open_err)?;
        Ok((Self::from_board(board, Some(model.clone())), model))
    }

    /// The board described by a manifest.
    pub fn linux(manifest: &Path) -> Result<Self, BackendError> {
        if !manifest.exists() {
            return Err(BackendError::Unavailable {
                backend: "fpga",
                reason: format!(
                    "no bitstream manifest at {} (is this a Zynq with the harrier bitstream loaded? \
                     point HARRIER_MANIFEST or pipeline.manifest at one, or use --device-model)",
                    manifest.display()
                ),
            });
        }
        let m = Manifest::load(manifest).map_err(open_err)?;
        let board = Board::open_linux(&m).map_err(open_err)?;
        Ok(Self::from_board(board, None))
    }

    /// The device model, if this runs on it.
    pub fn device_model(&self) -> Option<&DeviceModel> {
        self.model.as_ref()
    }
}

fn open_err(e: DriverError) -> BackendError {
    BackendError::Open {
        backend: "fpga",
        message: e.to_string(),
    }
}

/// Opens the fpga backend as the options say.
pub fn open(opts: &OpenOptions) -> Result<Box<dyn Backend>, BackendError> {
    let named = named_manifest(opts.manifest.as_deref());
    if opts.device_model {
        let options = CoreOptions {
            timeout: Duration::from_millis(250),
            ..CoreOptions::default()
        };
        // A manifest named (pipeline.manifest, HARRIER_MANIFEST) is the build modelled:
        // its cores and CAPS (a grid on a build without CAPS.GRID is refused as on the
        // board). Without one, five cores of the grid build.
        let manifest = match named {
            Some(path) => Manifest::load(&path).map_err(open_err)?,
            None => Manifest::model(5),
        };
        let (b, _model) = FpgaBackend::model_of(&manifest, options)?;
        return Ok(Box::new(b));
    }
    let path = manifest_path(opts.manifest.as_deref());
    Ok(Box::new(FpgaBackend::linux(&path)?))
}

impl Backend for FpgaBackend {
    fn name(&self) -> &'static str {
        "fpga"
    }
    fn max_cores(&self) -> Option<usize> {
        Some(self.total)
    }
    fn open(&self, n: usize) -> Result<Vec<Box<dyn Core>>, BackendError> {
        let mut cores = self.cores.lock().expect("fpga cores");
        if n > cores.len() {
            return Err(BackendError::TooManyCores {
                backend: "fpga",
                available: cores.len(),
                requested: n,
            });
        }
        Ok(cores
            .drain(..n)
            .enumerate()
            .map(|(id, core)| {
                Box::new(FpgaCore {
                    id,
                    core,
                    flights: Default::default(),
                }) as Box<dyn Core>
            })
            .collect())
    }
}

/// One Harris core and its DMA.
#[derive(Debug)]
pub struct FpgaCore {
    id: usize,
    core: harrier_driver::Core,
    /// The submitted frames, oldest first.
    flights: std::collections::VecDeque<InFlight>,
}

/// A submitted frame: its size (its detection's width and height), for a frame read where
/// a camera captured it the range lent to MM2S until its report, and for `locator =
/// forstner` the plan and a copy of the pixels the host locates the records in.
#[derive(Debug)]
struct InFlight {
    size: (u32, u32),
    lent: Option<(Arc<CaptureBuffer>, LentRange)>,
    located: Option<(Plan, Vec<u8>)>,
}

impl InFlight {
    /// Gives a captured frame's range back to its buffer (the transfer is over).
    fn land(self) {
        if let Some((buf, lent)) = self.lent {
            if let Err(e) = buf.with(|b| b.reclaim_range(lent, 0)) {
                log::warn!("{}: reclaim: {e}", buf.name());
            }
        }
    }
}

impl FpgaCore {
    fn err(&self, e: DriverError) -> CoreError {
        match e {
            DriverError::Timeout { timeout, .. } => CoreError::Timeout {
                core: self.id,
                ms: timeout.as_millis() as u64,
            },
            // The registers do not fit the buffers: the configuration's fault, not the core's.
            e @ DriverError::BufferTooSmall { .. } => CoreError::BadFrame {
                core: self.id,
                message: e.to_string(),
            },
            e => CoreError::Driver {
                core: self.id,
                kind: e.kind(),
                message: e.to_string(),
            },
        }
    }
}

impl FpgaCore {
    /// The checks [`Core::detect`] makes before a frame reaches the driver.
    fn admit(&mut self, frame: &Frame, cfg: &Config) -> Result<(), CoreError> {
        self.check_rtl(cfg)?;
        if frame.pixels.len() > self.core.max_frame_bytes() {
            return Err(CoreError::BadFrame {
                core: self.id,
                message: format!(
                    "a {}-byte frame is larger than the {}-byte DMA buffer",
                    frame.pixels.len(),
                    self.core.max_frame_bytes()
                ),
            });
        }
        Ok(())
    }

    /// Registers the RTL cannot run are a bad frame, not a hardware fault.
    fn check_rtl(&self, cfg: &Config) -> Result<(), CoreError> {
        cfg.validate_for_rtl().map_err(|e| CoreError::BadFrame {
            core: self.id,
            message: e.to_string(),
        })
    }

    /// [`FpgaCore::admit`] for a frame in DMA memory, and the registers set.
    fn admit_dma(&mut self, frame: &DmaFrame, cfg: &Config) -> Result<(), CoreError> {
        self.check_rtl(cfg)?;
        if (frame.width(), frame.height()) != (cfg.width, cfg.height) {
            return Err(CoreError::BadFrame {
                core: self.id,
                message: format!(
                    "a {}x{} frame with registers for {}x{}",
                    frame.width(),
                    frame.height(),
                    cfg.width,
                    cfg.height
                ),
            });
        }
        if self.core.config() != Some(cfg) {
            self.core.configure(cfg).map_err(|e| self.err(e))?;
        }
        Ok(())
    }

    /// Lends a captured frame and submits it from where it is.
    fn submit_from(&mut self, frame: &DmaFrame, plan: &Plan) -> Result<(), CoreError> {
        // The host locates in a copy: the range goes back to the camera at the report.
        let located = match plan.host_cap {
            Some(_) => Some((*plan, self.pixels_of(frame)?)),
            None => None,
        };
        let lent = frame.lend().map_err(|e| self.err(e))?;
        match self.core.submit_from(&lent) {
            Ok(_) => {
                self.flights.push_back(InFlight {
                    size: (frame.width(), frame.height()),
                    lent: Some((frame.buffer().clone(), lent)),
                    located,
                });
                Ok(())
            }
            Err(e) => {
                let _ = frame.reclaim(lent);
                Err(self.err(e))
            }
        }
    }

    fn pixels_of(&self, frame: &DmaFrame) -> Result<Vec<u8>, CoreError> {
        frame
            .to_frame()
            .map(|f| f.pixels)
            .map_err(|e| CoreError::Device {
                core: self.id,
                message: format!("reading the frame to locate its corners: {e}"),
            })
    }

    /// The detection of a report, its records located on the host first if the plan says.
    fn detection(
        &self,
        (width, height): (u32, u32),
        rep: harrier_driver::FrameReport,
        located: Option<(&Plan, &[u8])>,
    ) -> Result<Detection, CoreError> {
        let (records, detected) = match located {
            Some((plan, px)) => plan.finish(self.id, px, rep.records, rep.counters.detected)?,
            None => (rep.records, rep.counters.detected),
        };
        Ok(detection_from_records(
            "fpga", width, height, &records, detected,
        ))
    }
}

impl Core for FpgaCore {
    fn id(&self) -> usize {
        self.id
    }

    fn detect(
        &mut self,
        frame: &Frame,
        cfg: &Config,
        _frame_number: u32,
    ) -> Result<Detection, CoreError> {
        // Förstner: the core runs the fit, the host locates its records.
        let plan = host_locator::plan(cfg);
        let cfg = &plan.core;
        self.admit(frame, cfg)?;
        if self.core.config() != Some(cfg) {
            self.core.configure(cfg).map_err(|e| self.err(e))?;
        }
        // The one copy: the frame into the core's input DMA buffer.
        let rep = self
            .core
            .run_frame_report(&frame.pixels)
            .map_err(|e| self.err(e))?;
        let located = plan.host_cap.map(|_| (&plan, frame.pixels.as_slice()));
        self.detection((frame.width, frame.height), rep, located)
    }

    fn depth(&self) -> usize {
        harrier_driver::Core::MAX_DEPTH
    }

    fn depth_for(&self, cfg: &Config) -> usize {
        self.core.depth_for(&host_locator::plan(cfg).core)
    }

    /// The frame is copied into its half of the input buffer and cleaned; its MM2S starts
    /// now or at the IOC of the frame ahead.
    fn submit(&mut self, frame: &Frame, cfg: &Config, _frame_number: u32) -> Result<(), CoreError> {
        let plan = host_locator::plan(cfg);
        let cfg = &plan.core;
        self.admit(frame, cfg)?;
        if self.core.config() != Some(cfg) {
            self.core.configure(cfg).map_err(|e| self.err(e))?;
        }
        self.core.submit(&frame.pixels).map_err(|e| self.err(e))?;
        self.flights.push_back(InFlight {
            size: (frame.width, frame.height),
            lent: None,
            // Förstner: the host keeps a copy of the pixels until the records come back.
            located: plan.host_cap.map(|_| (plan, frame.pixels.clone())),
        });
        Ok(())
    }

    fn reads_dma_frames(&self) -> bool {
        true
    }

    /// No copy: MM2S reads the frame where the camera put it.
    fn detect_dma(
        &mut self,
        frame: &DmaFrame,
        cfg: &Config,
        _frame_number: u32,
    ) -> Result<Detection, CoreError> {
        let plan = host_locator::plan(cfg);
        self.admit_dma(frame, &plan.core)?;
        if self.core.in_flight() > 0 {
            return Err(CoreError::Device {
                core: self.id,
                message: "detect with frames in flight".into(),
            });
        }
        self.submit_from(frame, &plan)?;
        self.complete()
    }

    fn submit_dma(
        &mut self,
        frame: &DmaFrame,
        cfg: &Config,
        _frame_number: u32,
    ) -> Result<(), CoreError> {
        let plan = host_locator::plan(cfg);
        self.admit_dma(frame, &plan.core)?;
        self.submit_from(frame, &plan)
    }

    fn complete(&mut self) -> Result<Detection, CoreError> {
        let Some(mut flight) = self.flights.pop_front() else {
            return Err(CoreError::Device {
                core: self.id,
                message: "complete with no frame submitted".into(),
            });
        };
        let rep = self.core.complete();
        let (size, located) = (flight.size, flight.located.take());
        flight.land();
        let rep = rep.map_err(|e| self.err(e))?;
        self.detection(
            size,
            rep,
            located.as_ref().map(|(p, px)| (p, px.as_slice())),
        )
    }

    fn reset(&mut self) -> Result<(), CoreError> {
        let r = self.core.recover().map_err(|e| self.err(e));
        // Frames still in flight were abandoned by the recovery: their reports go.
        while self.core.in_flight() > 0 {
            let _ = self.core.complete();
        }
        for f in self.flights.drain(..) {
            f.land();
        }
        r
    }

    fn check(&mut self, cfg: &Config) -> Result<(), CoreError> {
        let cfg = &host_locator::plan(cfg).core;
        cfg.validate_for_rtl().map_err(|e| CoreError::BadFrame {
            core: self.id,
            message: e.to_string(),
        })?;
        self.core.configure(cfg).map_err(|e| self.err(e))
    }
}
