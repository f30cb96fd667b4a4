//! `harrier.Client`: the feature service's client, its messages as dicts.

use crate::*;

/// Any server message as a dict with a "type".
pub(crate) fn message_dict<'py>(py: Python<'py>, m: &Message) -> PyResult<Bound<'py, PyDict>> {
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
        Message::Patches(p) => {
            let d = PyDict::new(py);
            d.set_item("type", "patches")?;
            d.set_item("camera", p.camera)?;
            d.set_item("seq", p.seq)?;
            let s = p.size as usize;
            let arr = PyArray1::from_slice(py, &p.pixels[..p.count() * s * s])
                .call_method1("reshape", ((p.count(), s, s),))?;
            d.set_item("patches", arr)?;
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

pub(crate) fn client_err(e: ClientError) -> PyErr {
    match e {
        ClientError::Io(io) => PyConnectionError::new_err(format!("harrier service: {io}")),
        other => PyConnectionError::new_err(format!("harrier service: {other}")),
    }
}

/// The connection and the runtime that drives it.
#[derive(Debug)]
pub(crate) struct Connection {
    rt: tokio::runtime::Runtime,
    client: RustClient,
}

/// How long the GIL is let go of at a time while waiting: Ctrl-C is seen this often.
pub(crate) const WAIT_SLICE: Duration = Duration::from_millis(100);

/// A client of the feature service (`harrier serve`), speaking docs/protocol.md through
/// the runtime's own client.
///
/// Client(socket=None, *, tcp=None, name="harrier-python", timeout=5.0): a Unix socket
/// path, or a loopback TCP address "host:port"; `timeout` bounds the connection and the
/// server's Welcome.
#[pyclass(module = "harrier")]
#[derive(Debug)]
pub(crate) struct Client {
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

    /// Ask for the `size` x `size` pixels around each corner: a "patches" message (its
    /// "patches" an N x size x size uint8 array, one a corner of the frame before it)
    /// after each frame with corners. `size` odd, at most the server's `max_patch`; 0 stops.
    fn request_patches(&self, py: Python<'_>, size: u8) -> PyResult<()> {
        self.with_conn(py, |c| c.rt.block_on(c.client.request_patches(size)))
    }

    /// The frame ring of `camera` (Unix socket only, protocol 3): a Ring whose
    /// `read(seq)` gives that frame's pixels as an H x W uint8 array (None once the ring no
    /// longer holds it), read from shared memory, not through the socket. Raises
    /// ConnectionError when the server offers none (over TCP, `ring_slots = 0`, an unknown
    /// camera). Messages that arrive meanwhile are kept for `next()`.
    fn open_ring(&self, py: Python<'_>, camera: u32) -> PyResult<Ring> {
        let ring = self.with_conn(py, |c| c.rt.block_on(c.client.open_ring(camera)))?;
        Ok(Ring { ring })
    }

    /// Ask for a Stats message (it comes among the frames).
    fn request_stats(&self, py: Python<'_>) -> PyResult<()> {
        self.with_conn(py, |c| c.rt.block_on(c.client.request_stats()))
    }

    /// The next message from the server, as a dict with a "type" ("frame", "patches",
    /// "stats", "lagged", "error", "shutdown"); None when the server has closed the connection.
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

pub(crate) fn poisoned<T>(_: T) -> PyErr {
    PyConnectionError::new_err("the client failed in another thread")
}

/// A number of seconds > 0 as a Duration (None for infinity), or a clear error.
pub(crate) fn positive_seconds(t: f64, name: &str) -> PyResult<Option<Duration>> {
    if t.is_nan() || t <= 0.0 {
        return Err(PyValueError::new_err(format!(
            "{name}={t}: expected a positive number of seconds"
        )));
    }
    Ok(Duration::try_from_secs_f64(t).ok())
}

/// A camera's frame ring from `Client.open_ring`: its last frames' pixels by sequence
/// number, in shared memory.
#[pyclass(module = "harrier")]
#[derive(Debug)]
pub(crate) struct Ring {
    ring: harrier_runtime::ring::FrameRing,
}

#[pymethods]
impl Ring {
    /// The camera whose frames it holds.
    #[getter]
    fn camera(&self) -> u32 {
        self.ring.shape().camera
    }

    /// How many frames it holds: frame `seq` until frame `seq + slots` replaces it.
    #[getter]
    fn slots(&self) -> u16 {
        self.ring.shape().slots
    }

    /// Frame `seq` as a dict: "seq", "capture_ns", "clock", "pixels" (an H x W uint8
    /// array); None if the ring no longer holds it (read too late), or never did.
    fn read<'py>(&self, py: Python<'py>, seq: u64) -> PyResult<Option<Bound<'py, PyDict>>> {
        let f = py
            .detach(|| self.ring.read(seq))
            .map_err(|e| PyConnectionError::new_err(format!("harrier service: {e}")))?;
        let Some(f) = f else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("seq", f.seq)?;
        d.set_item("capture_ns", f.capture_ns)?;
        d.set_item("clock", f.clock.name())?;
        let arr = PyArray1::from_vec(py, f.pixels)
            .call_method1("reshape", ((f.height as usize, f.width as usize),))?;
        d.set_item("pixels", arr)?;
        Ok(Some(d))
    }

    fn __repr__(&self) -> String {
        let s = self.ring.shape();
        format!("harrier.Ring(camera={}, slots={})", s.camera, s.slots)
    }
}
