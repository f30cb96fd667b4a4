//! `harrier.Model`: the bit-exact model on numpy frames, its settings and row buffers.

use crate::*;

/// The settings of `harrier detect`: threshold, k, max_corners, the grid, the locator and the
/// backend.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Settings {
    threshold: u32,
    k: u32,
    max_corners: u32,
    grid: Option<harrier_sim::Grid>,
    locator: harrier_sim::Locator,
    backend: BackendKind,
}

pub(crate) const SETTING_NAMES: &str =
    "threshold, k, max_corners, cells, per_cell, locator, backend";

impl Settings {
    /// From mappings of setting names to values (later ones win), checked as the command
    /// line checks them, with the same messages.
    fn from_dicts(dicts: &[Option<&Bound<'_, PyDict>>]) -> PyResult<Self> {
        let mut s = Settings {
            threshold: spec::DEFAULT_THRESHOLD,
            k: spec::DEFAULT_K,
            max_corners: spec::DEFAULT_MAX_CORNERS,
            grid: None,
            locator: harrier_sim::Locator::Fit,
            backend: BackendKind::Sim,
        };
        let (mut cells, mut per_cell) = (None::<String>, None::<u32>);
        for (key, value) in dicts.iter().flatten().flat_map(|d| d.iter()) {
            let key: String = key.extract().map_err(|_| {
                PyTypeError::new_err(format!("setting names are strings ({SETTING_NAMES})"))
            })?;
            match key.as_str() {
                "threshold" => {
                    s.threshold = int_setting(&value).ok_or_else(|| {
                        PyValueError::new_err(format!(
                            "invalid threshold {}: expected an integer from 0 to {}",
                            repr(&value),
                            u32::MAX
                        ))
                    })?
                }
                "k" => {
                    let k = value.extract::<f64>().ok().filter(|_| !is_bool(&value));
                    s.k = k.and_then(Config::k_from_f64).ok_or_else(|| {
                        PyValueError::new_err(format!(
                            "invalid k {}: expected a real number in [0, 0.25)",
                            repr(&value)
                        ))
                    })?
                }
                "max_corners" => {
                    s.max_corners = int_setting(&value).ok_or_else(|| {
                        PyValueError::new_err(format!(
                            "invalid max_corners {}: expected an integer from 0 to {}",
                            repr(&value),
                            u32::MAX
                        ))
                    })?
                }
                "cells" => {
                    cells = Some(value.extract::<String>().map_err(|_| {
                        PyValueError::new_err(format!(
                            "invalid cells {}: expected a string 'CxR', e.g. '8x6'",
                            repr(&value)
                        ))
                    })?)
                }
                "per_cell" => {
                    per_cell = Some(int_setting(&value).ok_or_else(|| {
                        PyValueError::new_err(format!(
                            "invalid per_cell {}: expected an integer from 1 to {}",
                            repr(&value),
                            harrier_sim::grid::MAX_PER_CELL
                        ))
                    })?)
                }
                "locator" => {
                    s.locator = value
                        .extract::<String>()
                        .ok()
                        .and_then(|v| v.parse().ok())
                        .ok_or_else(|| {
                            PyValueError::new_err(format!(
                                "invalid locator {}: expected 'fit' (the 3x3 fit of the score, \
                                 the RTL's) or 'forstner' (where the edges meet)",
                                repr(&value)
                            ))
                        })?
                }
                "backend" => {
                    s.backend = match value.extract::<String>().as_deref() {
                        Ok("sim") => BackendKind::Sim,
                        Ok("cpu") => BackendKind::Cpu,
                        _ => {
                            return Err(PyValueError::new_err(format!(
                                "invalid backend {}: expected 'sim' (the bit-exact model) or \
                                 'cpu' (the float reference)",
                                repr(&value)
                            )))
                        }
                    }
                }
                other => {
                    return Err(PyTypeError::new_err(format!(
                        "unknown setting '{other}': the settings are {SETTING_NAMES}"
                    )))
                }
            }
        }
        s.grid = harrier_runtime::config::parse_grid(cells.as_deref(), per_cell)
            .map_err(|e| PyValueError::new_err(format!("invalid cells/per_cell: {e}")))?;
        if s.grid.is_some() && s.backend == BackendKind::Cpu {
            return Err(PyValueError::new_err(
                "cells is in the bit-exact model only (backend 'sim'); the cpu backend has no grid",
            ));
        }
        if s.locator != harrier_sim::Locator::Fit && s.backend == BackendKind::Cpu {
            return Err(PyValueError::new_err(
                "locator 'forstner' is in the bit-exact model only (backend 'sim'); the cpu \
                 backend has the fit only",
            ));
        }
        Ok(s)
    }

    fn config(&self, width: u32, height: u32) -> Config {
        Config::new(width, height)
            .with_threshold(self.threshold)
            .with_k(self.k)
            .with_max_corners(self.max_corners)
            .with_grid(self.grid)
            .with_locator(self.locator)
    }
}

pub(crate) fn is_bool(v: &Bound<'_, PyAny>) -> bool {
    v.is_instance_of::<pyo3::types::PyBool>()
}

/// A Python int in 0..=u32::MAX (not a bool, not a float).
pub(crate) fn int_setting(v: &Bound<'_, PyAny>) -> Option<u32> {
    if is_bool(v) || !v.is_instance_of::<pyo3::types::PyInt>() {
        return None;
    }
    v.extract::<u32>().ok()
}

pub(crate) fn repr(v: &Bound<'_, PyAny>) -> String {
    v.repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// The frame of a 2-D uint8 array, copied into `pixels` (kept between frames), or why not.
pub(crate) fn take_image(img: &Bound<'_, PyAny>, pixels: &mut Vec<u8>) -> PyResult<(u32, u32)> {
    let Ok(arr) = img.cast::<PyArray2<u8>>() else {
        let what = match (img.getattr("dtype"), img.getattr("shape")) {
            (Ok(d), Ok(s)) => format!("an array of {} with shape {}", d, s),
            _ => format!("a {}", img.get_type().name()?),
        };
        return Err(PyTypeError::new_err(format!(
            "img must be a 2-D numpy array of uint8 (H x W grey levels), got {what}"
        )));
    };
    let ro = arr.try_readonly()?;
    let (h, w) = (arr.shape()[0], arr.shape()[1]);
    let legal = spec::MIN_SIDE as usize..=spec::MAX_SIDE as usize;
    if !legal.contains(&w) || !legal.contains(&h) {
        return Err(PyValueError::new_err(format!(
            "frame is {w}x{h} (W x H); the pipeline takes {min}x{min} up to {max}x{max}",
            min = spec::MIN_SIDE,
            max = spec::MAX_SIDE
        )));
    }
    pixels.clear();
    match ro.as_slice() {
        // (a Fortran-order array is contiguous too, but column by column)
        Ok(s) if arr.is_c_contiguous() => pixels.extend_from_slice(s),
        _ => pixels.extend(ro.as_array().iter()), // logical order: row-major
    }
    Ok((w as u32, h as u32))
}

/// The model's state between frames: its buffers and the grid's per-cell thresholds.
#[derive(Debug, Default)]
pub(crate) struct Buffers {
    pixels: Vec<u8>,
    scratch: fast::Scratch,
    grid: harrier_sim::GridState,
}

/// Runs one frame (no GIL needed).
pub(crate) fn run(settings: &Settings, buf: &mut Buffers, w: u32, h: u32, frame: u32) -> Detection {
    let cfg = settings.config(w, h);
    match settings.backend {
        BackendKind::Sim => {
            let out = model::run_stream_in_adaptive(
                &mut buf.scratch,
                &mut buf.grid,
                &buf.pixels,
                &cfg,
                frame,
            );
            let records = FrameRecords {
                corners: out.corners,
                end: out.end,
            };
            backend::detection_from_records("sim", w, h, &records, out.detected)
        }
        _ => {
            let f = Frame {
                width: w,
                height: h,
                pixels: std::mem::take(&mut buf.pixels),
            };
            let det = backend::detect_cpu(&f, &cfg, frame);
            buf.pixels = f.pixels;
            det
        }
    }
}

/// The harrier model with fixed settings, for many frames: its buffers are kept between
/// frames (only the returned corner array is new). One model runs one frame at a time: give
/// each thread its own.
///
/// Model(config=None, /, **settings): `config` a dict of settings, `settings` override it.
/// The settings (as `harrier detect`'s flags): threshold (int, score units, default 5000),
/// k (float in [0, 0.25), default 0.04), max_corners (int, default 8192), cells ('CxR', the
/// per-cell grid, its thresholds carried from frame to frame by the model; default none),
/// per_cell (int 1..=8, default 4 with cells), locator ('fit', the 3x3 fit of the score,
/// default; or 'forstner', where the edges meet, the model only), backend ('sim', the
/// bit-exact model, default; or 'cpu', the float reference).
#[pyclass(module = "harrier")]
#[derive(Debug)]
pub(crate) struct Model {
    settings: Settings,
    buffers: Buffers,
    frames: u32,
    last: Option<Py<PyDict>>,
}

#[pymethods]
impl Model {
    #[new]
    #[pyo3(signature = (config=None, /, **settings))]
    fn new(
        config: Option<&Bound<'_, PyDict>>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        Ok(Model {
            settings: Settings::from_dicts(&[config, settings])?,
            buffers: Buffers::default(),
            frames: 0,
            last: None,
        })
    }

    /// The corners of one frame (a 2-D uint8 array, H x W) as a structured array of
    /// `harrier.CORNER_DTYPE` (x, y, score), in raster order of their integer pixel. The GIL
    /// is released while the model runs.
    fn detect<'py>(
        &mut self,
        py: Python<'py>,
        img: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (w, h) = take_image(img, &mut self.buffers.pixels)?;
        let (settings, buffers, frame) = (&self.settings, &mut self.buffers, self.frames);
        let (det, t0, t1) = py.detach(|| {
            let t0 = Instant::now();
            let det = run(settings, buffers, w, h, frame);
            (det, t0, Instant::now())
        });
        self.frames = self.frames.wrapping_add(1);
        let info = serde_json::to_value(det.frame).expect("FrameInfo serialises");
        let last = json_to_py(py, &info)?.cast_into::<PyDict>()?;
        last.set_item("width", w)?;
        last.set_item("height", h)?;
        last.set_item("backend", &det.backend)?;
        last.set_item("started_ns", monotonic_ns(t0))?;
        last.set_item("finished_ns", monotonic_ns(t1))?;
        self.last = Some(last.unbind());
        corner_array(py, &det.corners)
    }

    /// The last frame's end-of-frame record (`harrier detect`'s "frame" object: frame,
    /// corners, detected, cycles, status, overflow, ...), with width, height, backend and
    /// when the model started and finished it (`started_ns`, `finished_ns`, on the clock of
    /// `time.monotonic_ns()`); None before the first frame.
    #[getter]
    fn last_frame(&self, py: Python<'_>) -> Option<Py<PyDict>> {
        self.last.as_ref().map(|d| d.clone_ref(py))
    }

    /// The settings, as a dict (k as the real number its Q0.16 register value stands for).
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("threshold", self.settings.threshold)?;
        d.set_item("k", self.settings.k as f64 / 65536.0)?;
        d.set_item("max_corners", self.settings.max_corners)?;
        if let Some(g) = self.settings.grid {
            d.set_item("cells", format!("{}x{}", g.cols, g.rows))?;
            d.set_item("per_cell", g.per_cell)?;
        }
        d.set_item("locator", self.settings.locator.name())?;
        d.set_item("backend", self.settings.backend.name())?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let grid = match self.settings.grid {
            Some(g) => format!(", cells='{}x{}', per_cell={}", g.cols, g.rows, g.per_cell),
            None => String::new(),
        };
        format!(
            "harrier.Model(threshold={}, k={}, max_corners={}{grid}, locator='{}', backend='{}')",
            self.settings.threshold,
            self.settings.k as f64 / 65536.0,
            self.settings.max_corners,
            self.settings.locator.name(),
            self.settings.backend.name()
        )
    }
}
