//! `us_py`: the pyo3 module that exposes the simulator, the sonographer, the
//! robot model and the MCAP log reader to Python.
//!
//! Python never re-implements what Rust does: every class here is a thin
//! wrapper that checks and converts arrays at the boundary (`convert`) and
//! calls the Rust crates. Arrays cross as numpy `float64`/`uint8`;
//! quaternions are `[w, x, y, z]` with `w >= 0`.
//!
//! - [`robot`]: `Robot` (FK, IK, Jacobian of the UR5e + probe URDF).
//! - [`env`](mod@env): `Env`, `EnvSnapshot`, `VecEnv` (rayon, GIL released) and the
//!   noise-free sonographer action for any state.
//! - [`log`]: `read_log` (episodes as numpy arrays, no per-sample objects),
//!   `write_synthetic_log`, `record_demos`.
//! - [`metrics`]: `scan_metrics`, the evaluation's per-scan metrics (one definition, Rust's).
//! - [`convert`], [`errors`]: array checks and the Rust-error-to-exception map.

use pyo3::prelude::*;

pub mod convert;
pub mod env;
pub mod errors;
pub mod log;
pub mod metrics;
pub mod robot;

/// Robotic-ultrasound simulator, UR5e robot model, sonographer and MCAP log
/// reader of the `us` project (Rust, via pyo3).
#[pymodule]
fn us_py(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<robot::PyRobot>()?;
    m.add_class::<env::PyEnv>()?;
    m.add_class::<env::PyEnvSnapshot>()?;
    m.add_class::<env::PyVecEnv>()?;
    m.add_function(wrap_pyfunction!(log::read_log, m)?)?;
    m.add_function(wrap_pyfunction!(log::write_synthetic_log, m)?)?;
    m.add_function(wrap_pyfunction!(log::record_demos, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::scan_metrics, m)?)?;
    // The one training / held-out boundary: phantom seeds from here on are evaluation patients.
    m.add(
        "EVALUATION_SEED_START",
        us_sim::phantom::EVALUATION_SEED_START,
    )?;
    // The attenuation TGC undoes, dB/cm/MHz (us_sim::ultrasound, cited there).
    m.add("TGC_DB_PER_CM_MHZ", us_sim::ultrasound::TGC_DB_PER_CM_MHZ)?;
    m.add(
        "FAILURE_MODES",
        us_sim::metrics::FailureMode::ALL
            .map(|f| f.as_str())
            .to_vec(),
    )?;
    Ok(())
}
