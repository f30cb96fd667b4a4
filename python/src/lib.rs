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

mod client;
mod detect;
mod files;

use client::{Client, Ring};
use detect::Model;
use files::{frame_dict, read_corners, read_image};

/// The fields of a corner record, in order: name and numpy type (little-endian). New
/// fields go at the end, with their bytes in [`push_corner`].
pub(crate) const CORNER_FIELDS: [(&str, &str); 3] = [("x", "<f8"), ("y", "<f8"), ("score", "<f8")];

/// One corner's bytes in the layout of [`CORNER_FIELDS`].
pub(crate) fn push_corner(buf: &mut Vec<u8>, c: &Corner) {
    for v in [c.x, c.y, c.score] {
        buf.extend_from_slice(&v.to_le_bytes());
    }
}

pub(crate) static CORNER_DTYPE: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// `numpy.dtype(CORNER_FIELDS)`, made once.
pub(crate) fn corner_dtype(py: Python<'_>) -> PyResult<&Bound<'_, PyAny>> {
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
pub(crate) fn corner_array<'py>(
    py: Python<'py>,
    corners: &[Corner],
) -> PyResult<Bound<'py, PyAny>> {
    let mut buf = Vec::with_capacity(corners.len() * 8 * CORNER_FIELDS.len());
    for c in corners {
        push_corner(&mut buf, c);
    }
    PyArray1::from_vec(py, buf).call_method1("view", (corner_dtype(py)?,))
}

/// A JSON value (the runtime's serialised structs: the same names as `harrier detect`'s
/// JSON) as Python objects.
pub(crate) fn json_to_py<'py>(
    py: Python<'py>,
    v: &serde_json::Value,
) -> PyResult<Bound<'py, PyAny>> {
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
pub(crate) static CLOCK: OnceLock<(Instant, u64)> = OnceLock::new();

pub(crate) fn monotonic_ns(t: Instant) -> u64 {
    let (i0, ns0) = CLOCK.get().copied().expect("set when the module loads");
    match t.checked_duration_since(i0) {
        Some(d) => ns0 + d.as_nanos() as u64,
        None => ns0.saturating_sub(i0.duration_since(t).as_nanos() as u64),
    }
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
    m.add_class::<Ring>()?;
    m.add_function(wrap_pyfunction!(read_image, m)?)?;
    m.add_function(wrap_pyfunction!(read_corners, m)?)?;
    Ok(())
}
