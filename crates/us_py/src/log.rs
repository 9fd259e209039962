//! `us_py.read_log`: a `us` MCAP recording as per-episode numpy arrays, and
//! `us_py.write_synthetic_log` for tests and benchmarks of the reader.
//!
//! The columns come from `us_log::read_episodes` already sample-major; each
//! becomes a numpy array that takes ownership of the Rust buffer (no copy,
//! no per-sample Python object), so the reader is bounded by MCAP decoding.

use std::path::PathBuf;

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use us_log::{EpisodeData, LogError};

use crate::errors::{io_error, runtime_error, value_error};

/// Maps a log error: missing/unreadable file is `FileNotFoundError`/`OSError`,
/// bad writer input is `ValueError`, a file with nothing readable is `RuntimeError`.
pub fn log_error(e: LogError) -> PyErr {
    match &e {
        LogError::Io { path, source } => io_error(path, source),
        LogError::InvalidInput(_) => value_error(e.to_string()),
        LogError::Mcap { .. } | LogError::NotMcap(_) | LogError::Unreadable(_) => runtime_error(e),
    }
}

/// Reshapes a flat column to `(n, k)`; the lengths come from the reader, so a
/// mismatch is a reader bug reported as `RuntimeError`.
fn rows(name: &str, data: Vec<f64>, n: usize, k: usize) -> PyResult<Array2<f64>> {
    let len = data.len();
    Array2::from_shape_vec((n, k), data).map_err(|_| {
        runtime_error(format!(
            "log column {name} has {len} values, expected {n} x {k}"
        ))
    })
}

/// One episode as a dict of numpy arrays (see `read_log`).
fn episode_dict<'py>(py: Python<'py>, ep: EpisodeData) -> PyResult<Bound<'py, PyDict>> {
    let n = ep.n;
    let (h, w) = (ep.height as usize, ep.width as usize);
    let nj = ep
        .joints
        .len()
        .checked_div(n)
        .unwrap_or(ep.joint_names.len());
    let d = PyDict::new(py);
    let images_len = ep.images.len();
    let images = Array3::from_shape_vec((n, h, w), ep.images).map_err(|_| {
        runtime_error(format!(
            "log images have {images_len} bytes, expected {n} x {h} x {w}"
        ))
    })?;
    d.set_item("images", images.into_pyarray(py))?;
    d.set_item(
        "orientation",
        rows("orientation", ep.orientation, n, 4)?.into_pyarray(py),
    )?;
    d.set_item("wrench", rows("wrench", ep.wrench, n, 6)?.into_pyarray(py))?;
    d.set_item(
        "position",
        rows("position", ep.position, n, 3)?.into_pyarray(py),
    )?;
    d.set_item("action", rows("action", ep.action, n, 7)?.into_pyarray(py))?;
    d.set_item("joints", rows("joints", ep.joints, n, nj)?.into_pyarray(py))?;
    d.set_item(
        "joint_velocities",
        rows("joint_velocities", ep.joint_velocities, n, nj)?.into_pyarray(py),
    )?;
    let label: Vec<u8> = ep.label.iter().map(|&b| u8::from(b)).collect();
    d.set_item("label", Array1::from_vec(label).into_pyarray(py))?;
    let executed: Vec<bool> = ep.action_executed;
    d.set_item(
        "action_executed",
        Array1::from_vec(executed).into_pyarray(py),
    )?;
    // Sim time stays far below i64::MAX (292 years), so the cast is exact.
    let time_ns: Vec<i64> = ep.time_ns.iter().map(|&t| t as i64).collect();
    d.set_item("time_ns", Array1::from_vec(time_ns).into_pyarray(py))?;
    d.set_item(
        "distance_m",
        Array1::from_vec(ep.label_distance_m).into_pyarray(py),
    )?;
    d.set_item(
        "angle_rad",
        Array1::from_vec(ep.label_angle_rad).into_pyarray(py),
    )?;
    d.set_item(
        "centroid_offset_mm",
        Array1::from_vec(ep.label_centroid_offset_mm).into_pyarray(py),
    )?;
    d.set_item("quality", Array1::from_vec(ep.quality).into_pyarray(py))?;
    d.set_item("phantom_seed", ep.phantom_seed)?;
    d.set_item("index", ep.index)?;
    d.set_item("start_time_ns", ep.start_time_ns)?;
    d.set_item("end_time_ns", ep.end_time_ns)?;
    d.set_item("outcome", ep.outcome)?;
    d.set_item(
        "start_position",
        ep.start_position.to_vec().into_pyarray(py),
    )?;
    d.set_item(
        "start_orientation",
        ep.start_orientation.to_vec().into_pyarray(py),
    )?;
    d.set_item("joint_names", ep.joint_names)?;
    d.set_item("num_samples", n)?;
    Ok(d)
}

/// Reads a `us` MCAP recording: one dict per episode with `images` uint8
/// (N, H, W) C-contiguous, `orientation` (N, 4) `[w,x,y,z]`, `wrench` (N, 6),
/// `position` (N, 3), `action` (N, 7), `joints` (N, 6), `label` uint8 (N,),
/// `time_ns` int64 (N,), `phantom_seed` int, and the label errors,
/// `quality`, `joint_velocities`, `action_executed`, `outcome`, `index`.
/// Damaged or unfinished files give what could be recovered.
#[pyfunction]
pub fn read_log<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Vec<Bound<'py, PyDict>>> {
    if !path.exists() {
        return Err(io_error(
            &path.display().to_string(),
            &std::io::Error::from(std::io::ErrorKind::NotFound),
        ));
    }
    let episodes = py
        .detach(|| us_log::read_episodes(&path))
        .map_err(log_error)?;
    episodes
        .into_iter()
        .map(|ep| episode_dict(py, ep))
        .collect()
}

/// Writes a deterministic synthetic recording (every field a closed-form
/// function of episode and sample index, see `us_log::synthetic`) and returns
/// its path: for testing and benchmarking readers without running the sim.
#[pyfunction]
#[pyo3(signature = (path, episodes = 2, samples = 20, compression = "zstd"))]
pub fn write_synthetic_log(
    py: Python<'_>,
    path: PathBuf,
    episodes: u32,
    samples: u32,
    compression: &str,
) -> PyResult<String> {
    let compression = us_log::Compression::parse(compression).map_err(log_error)?;
    let spec = us_log::synthetic::SyntheticSpec {
        episodes,
        samples,
        ..Default::default()
    };
    let options = us_log::synthetic::options(compression, 4 * 1024 * 1024);
    py.detach(|| us_log::synthetic::write_synthetic(&path, &spec, &options))
        .map_err(log_error)?;
    Ok(path.display().to_string())
}

/// Records `num_demos` simulated-sonographer demonstrations into the MCAP
/// file `out_path` (the sonographer acts every sample; actions logged are the
/// executed per-sample motions) and returns the path. `config_toml` is the
/// run config as TOML text (defaults when None); `seed` draws start poses and
/// sonographers; demo k scans phantom (phantom.seed + k) mod 1000.
#[pyfunction]
#[pyo3(signature = (out_path, num_demos, config_toml = None, seed = 0))]
pub fn record_demos(
    py: Python<'_>,
    out_path: PathBuf,
    num_demos: u32,
    config_toml: Option<&str>,
    seed: i128,
) -> PyResult<String> {
    let seed = crate::convert::check_seed("seed", seed).map_err(value_error)?;
    let cfg = crate::env::load_config(config_toml, None)?;
    if let Some(dir) = out_path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            return Err(io_error(
                &format!("output directory {}", dir.display()),
                &std::io::Error::from(std::io::ErrorKind::NotFound),
            ));
        }
    }
    let stats = py
        .detach(|| us_record::record_demos(&cfg, &out_path, num_demos, seed))
        .map_err(record_error)?;
    Ok(stats.path.display().to_string())
}

/// Maps a recording error to the exception of its cause.
fn record_error(e: us_record::RecordError) -> PyErr {
    use us_record::RecordError;
    match e {
        RecordError::Log(l) => log_error(l),
        RecordError::Env { source, .. } => crate::env::env_error(source),
        RecordError::InvalidInput(m) => value_error(m),
    }
}
