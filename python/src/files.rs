//! `harrier.read_image` and `harrier.read_corners`: images and the corner files of
//! `harrier run`.

use crate::*;

/// An image file as `harrier detect` reads it (PNG, JPEG, PGM/PPM; colour converted to
/// luma the same way): a 2-D uint8 array, H x W.
#[pyfunction]
pub(crate) fn read_image<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
) -> PyResult<Bound<'py, PyAny>> {
    let f = py
        .detach(|| Frame::load(&path))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let (w, h) = (f.width as usize, f.height as usize);
    PyArray1::from_vec(py, f.pixels).call_method1("reshape", ((h, w),))
}

/// A Frame message (or a corner file's record) as a dict: the fields of docs/protocol.md,
/// `corners` a structured array of `CORNER_DTYPE`.
pub(crate) fn frame_dict<'py>(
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
    d.set_item("clock", f.clock.name())?;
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
pub(crate) fn read_corners<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
) -> PyResult<Bound<'py, PyList>> {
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
