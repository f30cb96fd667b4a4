//! `harrier._harrier`: the native half of the Python package `harrier` (python/README.md).
//!
//! Everything here is a thin layer over the project's own code: the model is
//! `harrier_sim::model` (the fast path, its row buffers kept in a [`Model`]), a corner is a
//! `harrier_runtime::detection::Corner` made by `backend::detection_from_records`, corner
//! files are read by `harrier_runtime::output::read_corner_file` and the feature service is
//! spoken to through `harrier_runtime::client::Client` and the runtime's protocol types.
//! The GIL is released while a frame runs and while the client waits for the server.

use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyConnectionError, PyTimeoutError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList};

use harrier_runtime::backend::{self, BackendKind};
use harrier_runtime::client::{Client as RustClient, ClientError};
use harrier_runtime::detection::{Corner, Detection};
use harrier_runtime::frame::Frame;
use harrier_runtime::output;
use harrier_runtime::protocol::{FrameMsg, Message, WireOutcome};
use harrier_sim::{fast, model, record::FrameRecords, spec, Config};

/// The fields of a corner record, in order: name and numpy type (little-endian). New
/// fields go at the end, with their bytes in [`push_corner`].
const CORNER_FIELDS: [(&str, &str); 3] = [("x", "<f8"), ("y", "<f8"), ("score", "<f8")];

/// One corner's bytes in the layout of [`CORNER_FIELDS`].
fn push_corner(buf: &mut Vec<u8>, c: &Corner) {
    for v in [c.x, c.y, c.score] {
        buf.extend_from_slice(&v.to_le_bytes());
    }
}

static CORNER_DTYPE: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// `numpy.dtype(CORNER_FIELDS)`, made once.
fn corner_dtype(py: Python<'_>) -> PyResult<&Bound<'_, PyAny>> {
    CORNER_DTYPE
        .get_or_try_init(py, || {
            let fields = PyList::new(py, CORNER_FIELDS)?;
            Ok(py
                .import("numpy")?
                .call_method1("dtype", (fields,))?
                .unbind())
        })
        .map(|d| d.bind(py))
}

/// A structured array of `CORNER_DTYPE` holding these corners (one copy: bytes to array).
fn corner_array<'py>(py: Python<'py>, corners: &[Corner]) -> PyResult<Bound<'py, PyAny>> {
    let mut buf = Vec::with_capacity(corners.len() * 8 * CORNER_FIELDS.len());
    for c in corners {
        push_corner(&mut buf, c);
    }
    PyArray1::from_vec(py, buf).call_method1("view", (corner_dtype(py)?,))
}

/// A JSON value (the runtime's serialised structs: the same names as `harrier detect`'s
/// JSON) as Python objects.
fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => match (n.as_u64(), n.as_i64()) {
            (Some(u), _) => u.into_pyobject(py)?.into_any(),
            (None, Some(i)) => i.into_pyobject(py)?.into_any(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| json_to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// Python's `time.monotonic_ns()` and the `Instant` of the same moment: the model's start
/// and end times are given on Python's clock.
static CLOCK: OnceLock<(Instant, u64)> = OnceLock::new();

fn monotonic_ns(t: Instant) -> u64 {
    let (i0, ns0) = CLOCK.get().copied().expect("set when the module loads");
    match t.checked_duration_since(i0) {
        Some(d) => ns0 + d.as_nanos() as u64,
        None => ns0.saturating_sub(i0.duration_since(t).as_nanos() as u64),
    }
}

/// The settings of `harrier detect`: threshold, k, max_corners, and the backend.
#[derive(Debug, Clone, Copy)]
struct Settings {
    threshold: u32,
    k: u32,
    max_corners: u32,
    backend: BackendKind,
}

const SETTING_NAMES: &str = "threshold, k, max_corners, backend";

impl Settings {
    /// From mappings of setting names to values (later ones win), checked as the command
    /// line checks them, with the same messages.
    fn from_dicts(dicts: &[Option<&Bound<'_, PyDict>>]) -> PyResult<Self> {
        let mut s = Settings {
            threshold: spec::DEFAULT_THRESHOLD,
            k: spec::DEFAULT_K,
            max_corners: spec::DEFAULT_MAX_CORNERS,
            backend: BackendKind::Sim,
        };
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
        Ok(s)
    }

    fn config(&self, width: u32, height: u32) -> Config {
        Config::new(width, height)
            .with_threshold(self.threshold)
            .with_k(self.k)
            .with_max_corners(self.max_corners)
    }
}

fn is_bool(v: &Bound<'_, PyAny>) -> bool {
    v.is_instance_of::<pyo3::types::PyBool>()
}

/// A Python int in 0..=u32::MAX (not a bool, not a float).
fn int_setting(v: &Bound<'_, PyAny>) -> Option<u32> {
    if is_bool(v) || !v.is_instance_of::<pyo3::types::PyInt>() {
        return None;
    }
    v.extract::<u32>().ok()
}

fn repr(v: &Bound<'_, PyAny>) -> String {
    v.repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// The frame of a 2-D uint8 array, copied into `pixels` (kept between frames), or why not.
fn take_image(img: &Bound<'_, PyAny>, pixels: &mut Vec<u8>) -> PyResult<(u32, u32)> {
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

/// The model's state between frames.
#[derive(Debug, Default)]
struct Buffers {
    pixels: Vec<u8>,
    scratch: fast::Scratch,
}

/// Runs one frame (no GIL needed).
fn run(settings: &Settings, buf: &mut Buffers, w: u32, h: u32, frame: u32) -> Detection {
    let cfg = settings.config(w, h);
    match settings.backend {
        BackendKind::Sim => {
            let out = model::run_stream_in(&mut buf.scratch, &buf.pixels, &cfg, frame);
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
/// k (float in [0, 0.25), default 0.04), max_corners (int, default 8192), backend ('sim',
/// the bit-exact model, default; or 'cpu', the float reference).
#[pyclass(module = "harrier")]
#[derive(Debug)]
struct Model {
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
        d.set_item("backend", self.settings.backend.name())?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "harrier.Model(threshold={}, k={}, max_corners={}, backend='{}')",
            self.settings.threshold,
            self.settings.k as f64 / 65536.0,
            self.settings.max_corners,
            self.settings.backend.name()
        )
    }
}

/// An image file as `harrier detect` reads it (PNG, JPEG, PGM/PPM; colour converted to
/// luma the same way): a 2-D uint8 array, H x W.
#[pyfunction]
fn read_image<'py>(py: Python<'py>, path: std::path::PathBuf) -> PyResult<Bound<'py, PyAny>> {
    let f = py
        .detach(|| Frame::load(&path))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let (w, h) = (f.width as usize, f.height as usize);
    PyArray1::from_vec(py, f.pixels).call_method1("reshape", ((h, w),))
}

/// A Frame message (or a corner file's record) as a dict: the fields of docs/protocol.md,
/// `corners` a structured array of `CORNER_DTYPE`.
fn frame_dict<'py>(
    py: Python<'py>,
    f: &FrameMsg,
    source: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("type", "frame")?;
    if let Some(s) = source {
        d.set_item("source", s)?;
    }
    d.set_item("camera", f.camera)?;
    d.set_item("seq", f.seq)?;
    d.set_item("capture_ns", f.capture_ns)?;
    d.set_item("width", f.width)?;
    d.set_item("height", f.height)?;
    d.set_item("threshold", f.threshold)?;
    d.set_item("status", f.status)?;
    let outcome = match f.outcome {
        WireOutcome::Corners => "corners",
        WireOutcome::Dropped => "dropped",
        WireOutcome::Error => "error",
    };
    d.set_item("outcome", outcome)?;
    d.set_item("core", (f.core != 255).then_some(f.core))?;
    d.set_item("detected", f.detected)?;
    d.set_item("queued_us", f.queued_us)?;
    d.set_item("core_us", f.core_us)?;
    d.set_item("total_us", f.total_us)?;
    let corners: Vec<Corner> = f
        .corners
        .iter()
        .map(|&(x, y, score)| Corner {
            x: x as f64,
            y: y as f64,
            score: score as f64,
        })
        .collect();
    d.set_item("corners", corner_array(py, &corners)?)?;
    d.set_item("note", &f.note)?;
    Ok(d)
}

/// Every frame of a `harrier run --format bin` file, in order: a list of dicts (source,
/// camera, seq, width, height, threshold, status, outcome, detected, corners, note, ...).
#[pyfunction]
fn read_corners<'py>(py: Python<'py>, path: std::path::PathBuf) -> PyResult<Bound<'py, PyList>> {
    let frames = py.detach(|| -> PyResult<_> {
        let bytes = std::fs::read(&path)?;
        output::read_corner_file(&bytes).map_err(|e| {
            PyValueError::new_err(format!(
                "{}: not a readable harrier corner file: {e}",
                path.display()
            ))
        })
    })?;
    let items = frames
        .iter()
        .map(|(src, f)| frame_dict(py, f, Some(src)))
        .collect::<PyResult<Vec<_>>>()?;
    PyList::new(py, items)
}

/// Any server message as a dict with a "type".
fn message_dict<'py>(py: Python<'py>, m: &Message) -> PyResult<Bound<'py, PyDict>> {
    let d = match m {
        Message::Frame(f) => return frame_dict(py, f, None),
        Message::Stats(s) => {
            let d = PyDict::new(py);
            d.set_item("type", "stats")?;
            d.set_item("submitted", s.submitted)?;
            d.set_item("completed", s.completed)?;
            d.set_item("dropped_queue", s.dropped_queue)?;
            d.set_item("dropped_consumer", s.dropped_consumer)?;
            d.set_item("errors", s.errors)?;
            d.set_item("client_dropped", s.client_dropped)?;
            d.set_item("client_sent", s.client_sent)?;
            let cores = s
                .cores
                .iter()
                .map(|c| {
                    let cd = PyDict::new(py);
                    cd.set_item("id", c.id)?;
                    cd.set_item("frames", c.frames)?;
                    cd.set_item("failures", c.failures)?;
                    cd.set_item("retired", c.retired)?;
                    Ok(cd)
                })
                .collect::<PyResult<Vec<_>>>()?;
            d.set_item("cores", cores)?;
            d
        }
        Message::Lagged { dropped, total } => {
            let d = PyDict::new(py);
            d.set_item("type", "lagged")?;
            d.set_item("dropped", dropped)?;
            d.set_item("total", total)?;
            d
        }
        Message::Error { code, message } => {
            let d = PyDict::new(py);
            d.set_item("type", "error")?;
            d.set_item("code", code)?;
            d.set_item("message", message)?;
            d
        }
        Message::Shutdown { reason } => {
            let d = PyDict::new(py);
            d.set_item("type", "shutdown")?;
            d.set_item("reason", reason)?;
            d
        }
        other => {
            // Client-to-server messages: a server does not send them.
            let d = PyDict::new(py);
            d.set_item("type", "unexpected")?;
            d.set_item("message", format!("{other:?}"))?;
            d
        }
    };
    Ok(d)
}

fn client_err(e: ClientError) -> PyErr {
    match e {
        ClientError::Io(io) => PyConnectionError::new_err(format!("harrier service: {io}")),
        other => PyConnectionError::new_err(format!("harrier service: {other}")),
    }
}

/// The connection and the runtime that drives it.
#[derive(Debug)]
struct Connection {
    rt: tokio::runtime::Runtime,
    client: RustClient,
}

/// How long the GIL is let go of at a time while waiting: Ctrl-C is seen this often.
const WAIT_SLICE: Duration = Duration::from_millis(100);

/// A client of the feature service (`harrier serve`), speaking docs/protocol.md through
/// the runtime's own client.
///
/// Client(socket=None, *, tcp=None, name="harrier-python", timeout=5.0): a Unix socket
/// path, or a loopback TCP address "host:port"; `timeout` bounds the connection and the
/// server's Welcome.
#[pyclass(module = "harrier")]
#[derive(Debug)]
struct Client {
    conn: Mutex<Option<Connection>>,
    /// The server's name and version.
    #[pyo3(get)]
    server: String,
    cameras: Vec<(u32, u32, u32, String)>,
}

#[pymethods]
impl Client {
    #[new]
    #[pyo3(signature = (socket=None, *, tcp=None, token=None, name="harrier-python", timeout=5.0))]
    fn new(
        py: Python<'_>,
        socket: Option<std::path::PathBuf>,
        tcp: Option<String>,
        token: Option<String>,
        name: &str,
        timeout: f64,
    ) -> PyResult<Self> {
        if token.is_some() && tcp.is_none() {
            return Err(PyTypeError::new_err(
                "token= is for tcp= (the Unix socket's access is its file mode)",
            ));
        }
        let limit = positive_seconds(timeout, "timeout")?
            .ok_or_else(|| PyValueError::new_err("timeout must be a number of seconds"))?;
        let addr = match (&socket, &tcp) {
            (Some(_), None) => None,
            (None, Some(t)) => Some(t.parse::<std::net::SocketAddr>().map_err(|_| {
                PyValueError::new_err(format!(
                    "tcp={t:?}: expected an address like 127.0.0.1:7878"
                ))
            })?),
            _ => {
                return Err(PyTypeError::new_err(
                    "give the service's Unix socket path, or tcp=\"host:port\" (one of them)",
                ))
            }
        };
        let conn = py.detach(|| -> PyResult<Connection> {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()?;
            let connect = async {
                match (&socket, addr) {
                    (Some(path), _) => RustClient::connect_unix(path, name).await,
                    (None, Some(a)) => match &token {
                        Some(t) => RustClient::connect_tcp_token(a, name, t.trim()).await,
                        None => RustClient::connect_tcp(a, name).await,
                    },
                    (None, None) => unreachable!("checked above"),
                }
            };
            let client = rt
                .block_on(async { tokio::time::timeout(limit, connect).await })
                .map_err(|_| {
                    PyTimeoutError::new_err(format!(
                        "harrier service: no Welcome within {timeout} s"
                    ))
                })?
                .map_err(client_err)?;
            Ok(Connection { rt, client })
        })?;
        Ok(Client {
            server: conn.client.server.clone(),
            cameras: conn
                .client
                .cameras
                .iter()
                .map(|c| (c.id, c.width, c.height, c.name.clone()))
                .collect(),
            conn: Mutex::new(Some(conn)),
        })
    }

    /// The cameras the service offers: dicts of id, width, height (0 if not known in
    /// advance) and name.
    #[getter]
    fn cameras<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.cameras
            .iter()
            .map(|(id, w, h, name)| {
                let d = PyDict::new(py);
                d.set_item("id", id)?;
                d.set_item("width", w)?;
                d.set_item("height", h)?;
                d.set_item("name", name)?;
                Ok(d)
            })
            .collect()
    }

    /// Receive these cameras from now on (None or []: every camera).
    #[pyo3(signature = (cameras=None))]
    fn subscribe(&self, py: Python<'_>, cameras: Option<Vec<u32>>) -> PyResult<()> {
        let cameras = cameras.unwrap_or_default();
        self.with_conn(py, |c| c.rt.block_on(c.client.subscribe(&cameras)))
    }

    /// Ask for a Stats message (it comes among the frames).
    fn request_stats(&self, py: Python<'_>) -> PyResult<()> {
        self.with_conn(py, |c| c.rt.block_on(c.client.request_stats()))
    }

    /// The next message from the server, as a dict with a "type" ("frame", "stats",
    /// "lagged", "error", "shutdown"); None when the server has closed the connection.
    /// Waits at most `timeout` seconds (None: as long as it takes), then raises TimeoutError;
    /// nothing is lost by a timeout.
    #[pyo3(signature = (timeout=None))]
    fn next<'py>(
        &self,
        py: Python<'py>,
        timeout: Option<f64>,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        let limit = match timeout {
            Some(t) => positive_seconds(t, "timeout")?,
            None => None,
        };
        let start = Instant::now();
        loop {
            let slice = match limit {
                Some(l) => l.saturating_sub(start.elapsed()).min(WAIT_SLICE),
                None => WAIT_SLICE,
            };
            let got = self.with_conn(py, |c| {
                c.rt.block_on(async { tokio::time::timeout(slice, c.client.next()).await })
                    .map_or(Ok(None), |r| r.map(Some))
            })?;
            match got {
                Some(Some(m)) => return message_dict(py, &m).map(Some),
                Some(None) => return Ok(None),
                None => {
                    py.check_signals()?;
                    if limit.is_some_and(|l| start.elapsed() >= l) {
                        return Err(PyTimeoutError::new_err(format!(
                            "no message from the harrier service within {} s",
                            timeout.unwrap_or_default()
                        )));
                    }
                }
            }
        }
    }

    /// Says goodbye and closes the connection (again: nothing).
    fn close(&self, py: Python<'_>) -> PyResult<()> {
        let conn = self.conn.lock().map_err(poisoned)?.take();
        match conn {
            Some(Connection { rt, client }) => py
                .detach(|| rt.block_on(client.bye()))
                .or_else(|e| match e {
                    // The server may have gone first.
                    ClientError::Io(_) => Ok(()),
                    other => Err(other),
                })
                .map_err(client_err),
            None => Ok(()),
        }
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_exc))]
    fn __exit__(&self, py: Python<'_>, _exc: &Bound<'_, pyo3::types::PyTuple>) -> PyResult<()> {
        self.close(py)
    }

    fn __iter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    /// Iterating gives every message until the server closes the connection.
    fn __next__<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.next(py, None)
    }

    fn __repr__(&self) -> String {
        format!(
            "harrier.Client(server={:?}, cameras={})",
            self.server,
            self.cameras.len()
        )
    }
}

impl Client {
    /// Runs `f` on the open connection with the GIL released.
    fn with_conn<T>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut Connection) -> Result<T, ClientError> + Send,
    ) -> PyResult<T>
    where
        T: Send,
    {
        py.detach(|| {
            let mut guard = self.conn.lock().map_err(poisoned)?;
            let conn = guard
                .as_mut()
                .ok_or_else(|| PyConnectionError::new_err("the client is closed"))?;
            f(conn).map_err(client_err)
        })
    }
}

fn poisoned<T>(_: T) -> PyErr {
    PyConnectionError::new_err("the client failed in another thread")
}

/// A number of seconds > 0 as a Duration (None for infinity), or a clear error.
fn positive_seconds(t: f64, name: &str) -> PyResult<Option<Duration>> {
    if t.is_nan() || t <= 0.0 {
        return Err(PyValueError::new_err(format!(
            "{name}={t}: expected a positive number of seconds"
        )));
    }
    Ok(Duration::try_from_secs_f64(t).ok())
}

#[pymodule]
fn _harrier(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let now: u64 = py.import("time")?.call_method0("monotonic_ns")?.extract()?;
    CLOCK.get_or_init(|| (Instant::now(), now));
    m.add("CORNER_DTYPE", corner_dtype(py)?)?;
    m.add("DEFAULT_THRESHOLD", spec::DEFAULT_THRESHOLD)?;
    m.add("DEFAULT_MAX_CORNERS", spec::DEFAULT_MAX_CORNERS)?;
    m.add_class::<Model>()?;
    m.add_class::<Client>()?;
    m.add_function(wrap_pyfunction!(read_image, m)?)?;
    m.add_function(wrap_pyfunction!(read_corners, m)?)?;
    Ok(())
}
