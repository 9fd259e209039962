//! `scan_metrics`: the evaluation's per-scan metrics (`us_sim::metrics`), so that Python's
//! evaluation and the Rust loop's summary use one definition.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use us_sim::metrics::{Judgement, ScanMetrics, ScanTrace};

use crate::convert::{f64_array, f64_vector};

fn trace(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    Ok(f64_array(obj, name, &[None])?.0)
}

/// The metrics as the dict Python's evaluation stores per scan.
pub fn metrics_dict<'py>(py: Python<'py>, m: &ScanMetrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("success", m.success)?;
    d.set_item("judgement", m.judgement)?;
    d.set_item("tracking_rms_m", m.tracking_rms_m)?;
    d.set_item("overshoot", m.overshoot)?;
    d.set_item("steps_to_target", m.steps_to_target)?;
    d.set_item("first_acceptable_step", m.first_acceptable_step)?;
    d.set_item("final_distance_m", m.final_distance_m)?;
    d.set_item("final_angle_rad", m.final_angle_rad)?;
    d.set_item("final_centroid_offset_mm", m.final_centroid_offset_mm)?;
    d.set_item("peak_force_n", m.peak_force_n)?;
    d.set_item("steps", m.steps)?;
    d.set_item("failure", m.failure.map(|f| f.as_str()))?;
    d.set_item("start_direction", m.start_direction)?;
    d.set_item("start_side", m.start_side)?;
    Ok(d)
}

/// Success, overshoot, steps to target, final errors, peak force, failure mode and start
/// direction of one scan (``us_sim::metrics``): ``acceptable``, ``force_n``, ``distance_m``,
/// ``visible`` and ``contact`` hold one value per executed step, ``q`` one per observation
/// the policy saw (may be empty). ``breath_held`` (one per step, or empty) and
/// ``judgement`` = ``(name, steps)`` (``Env.judgement()``; ``("held_to_end", 0)`` by default)
/// say how success is judged on a breathing patient.
#[pyfunction]
#[pyo3(signature = (
    acceptable, q, force_n, distance_m, visible, contact, start_distance_m,
    start_target_in_probe_m, final_distance_m, final_angle_rad, final_centroid_offset_mm,
    breath_held = Vec::new(), judgement = ("held_to_end".to_string(), 0)
))]
#[allow(clippy::too_many_arguments)]
pub fn scan_metrics<'py>(
    py: Python<'py>,
    acceptable: Vec<bool>,
    q: &Bound<'py, PyAny>,
    force_n: &Bound<'py, PyAny>,
    distance_m: &Bound<'py, PyAny>,
    visible: &Bound<'py, PyAny>,
    contact: &Bound<'py, PyAny>,
    start_distance_m: f64,
    start_target_in_probe_m: &Bound<'py, PyAny>,
    final_distance_m: f64,
    final_angle_rad: f64,
    final_centroid_offset_mm: f64,
    breath_held: Vec<bool>,
    judgement: (String, usize),
) -> PyResult<Bound<'py, PyDict>> {
    let judgement = Judgement::from_parts(&judgement.0, judgement.1).ok_or_else(|| {
        PyValueError::new_err(format!(
            "scan_metrics: judgement {judgement:?}: expected (\"held_to_end\", 0), \
             (\"last_cycle\", steps > 0) or (\"during_hold\", steps > 0)"
        ))
    })?;
    let t = ScanTrace {
        q: trace(q, "q")?,
        force_n: trace(force_n, "force_n")?,
        distance_m: trace(distance_m, "distance_m")?,
        visible: trace(visible, "visible")?,
        contact: trace(contact, "contact")?,
        acceptable,
        start_distance_m,
        start_target_in_probe_m: f64_vector(start_target_in_probe_m, "start_target_in_probe_m")?,
        final_distance_m,
        final_angle_rad,
        final_centroid_offset_mm,
        breath_held,
        judgement,
    };
    let n = t.acceptable.len();
    for (name, len) in [
        ("force_n", t.force_n.len()),
        ("distance_m", t.distance_m.len()),
        ("visible", t.visible.len()),
        ("contact", t.contact.len()),
        (
            "breath_held",
            if t.breath_held.is_empty() {
                n
            } else {
                t.breath_held.len()
            },
        ),
    ] {
        if len != n {
            return Err(PyValueError::new_err(format!(
                "scan_metrics: {name} has {len} values, acceptable {n}: expected one per executed step"
            )));
        }
    }
    metrics_dict(py, &us_sim::metrics::scan_metrics(&t))
}
