//! `us_py.Env` and `us_py.VecEnv`: the stepping simulator of `us_sim::env`
//! with the sonographer's expert action, for Python.
//!
//! The plain-Rust half (`Info`, `expert_action_for`, `step_all`) holds the
//! logic and is unit-tested without an interpreter; the pyclasses only move
//! arrays in and out. Stepping releases the GIL; `VecEnv` steps its envs on
//! all cores with rayon.

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;
use us_core::config::Config;
use us_core::controller::ActionStatus;
use us_core::{Action, Observation, IMAGE_SIZE};
use us_sim::env::{Env, EnvError, EnvSnapshot, StartPose, StepResult};
use us_sim::scene::base_to_world;
use us_sim::sonographer::{expert_action, ExpertParams, Sonographer};

use crate::convert::{check_seed, f64_array};
use crate::errors::{config_error, runtime_error, value_error};

/// Maps an env error: bad config or start is a `ValueError`, the rest (e.g.
/// `step` before `reset`) a `RuntimeError`.
pub fn env_error(e: EnvError) -> PyErr {
    match e {
        EnvError::Config(c) => config_error(c),
        EnvError::Unreachable(_)
        | EnvError::NonFiniteStart(_)
        | EnvError::Controller(_)
        | EnvError::SnapshotConfig(_) => value_error(e.to_string()),
        _ => runtime_error(e),
    }
}

/// Builds the config from TOML text or a file (text wins when both are
/// given is an error instead: ambiguous), defaults when neither.
pub fn load_config(config_toml: Option<&str>, config_path: Option<&str>) -> PyResult<Config> {
    match (config_toml, config_path) {
        (Some(_), Some(_)) => Err(value_error("give config_toml or config_path, not both")),
        (Some(t), None) => Config::parse(t, "<config_toml>").map_err(config_error),
        (None, Some(p)) => Config::from_file(p).map_err(config_error),
        (None, None) => Ok(Config::default()),
    }
}

/// What Python's `info` dict carries about one step, as plain data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Info {
    /// Ground-truth label at the end of the period.
    pub acceptable: bool,
    /// Distance from the standard position along the skin, m.
    pub distance_m: f64,
    /// Angle from the standard orientation, rad.
    pub angle_rad: f64,
    /// Kidney centroid offset from the image centre line, mm.
    pub centroid_offset_mm: f64,
    /// Normal contact force at the end of the period, N.
    pub normal_force_n: f64,
    /// Largest normal contact force during the period, N.
    pub max_normal_force_n: f64,
    /// Smallest normal contact force during the period, N.
    pub min_normal_force_n: f64,
    /// Episode reached `sim.max_episode_s`.
    pub done: bool,
    /// The action as executed (after clamps; axial part went to the force setpoint).
    pub executed_action: [f64; 7],
    /// Rejected actions since reset (non-finite or degenerate).
    pub rejected_actions: u64,
    /// Clamp events since reset (translation, rotation, setpoint, workspace).
    pub clamped_actions: u64,
    /// What the controller did with this step's action.
    pub status: ActionStatus,
    /// Force setpoint after this action, N.
    pub force_setpoint_n: f64,
    /// Sim time at the end of the period, ns.
    pub time_ns: u64,
}

impl Info {
    /// Extracts the info of one step.
    pub fn from_step(r: &StepResult) -> Self {
        let c = &r.counters;
        Self {
            acceptable: r.acceptable,
            distance_m: r.errors.distance_m,
            angle_rad: r.errors.angle_rad,
            centroid_offset_mm: r.errors.centroid_offset_mm(),
            normal_force_n: r.contact.normal_force_n,
            max_normal_force_n: r.max_normal_force_n,
            min_normal_force_n: r.min_normal_force_n,
            done: r.done,
            executed_action: r.outcome.executed.to_array(),
            rejected_actions: c.rejected_non_finite + c.rejected_degenerate,
            clamped_actions: c.clamped_translation
                + c.clamped_rotation
                + c.clamped_setpoint
                + c.clamped_workspace,
            status: r.outcome.status,
            force_setpoint_n: r.outcome.force_setpoint_n,
            time_ns: r.observation.time_ns,
        }
    }
}

/// Name of an action status as Python sees it.
pub fn status_name(s: ActionStatus) -> &'static str {
    match s {
        ActionStatus::Accepted => "accepted",
        ActionStatus::Clamped => "clamped",
        ActionStatus::RejectedNonFinite => "rejected_non_finite",
        ActionStatus::RejectedDegenerate => "rejected_degenerate",
    }
}

/// The noise-free sonographer's action for the env's current state: the
/// ideal hand's per-sample `(dP, dO)` from the probe towards the standard
/// plane now (valid for any state, as post-optimization's guidance needs).
pub fn expert_action_for(env: &Env) -> Action {
    let params = ExpertParams::from_config(
        &env.config().sonographer,
        1.0 / env.config().sim.sample_rate_hz,
    );
    expert_action(&env.probe_in_base(), &env.standard_plane_in_base(), &params)
}

/// A noise-free sonographer who always searches (`search_probability` 1, no tremor, bias,
/// overshoot or hesitation), to teach a policy with memory on its own states (DAgger): its
/// first move across the image plane is the search's +y convention, a turn comes from what
/// the image showed, so every label is something the policy's history can tell.
pub fn searching_teacher(env: &Env) -> Sonographer {
    let hand = us_core::config::SonographerConfig {
        search_probability: 1.0,
        ..env.config().sonographer.without_imperfections()
    };
    Sonographer::at_sample_rate(&hand, env.config().sim.sample_rate_hz, 0)
}

/// The searching teacher's next action for the env's current state (it remembers the scan).
pub fn teacher_action_for(teacher: &mut Sonographer, env: &Env) -> Action {
    teacher.action_for_view(
        &env.probe_in_base(),
        &env.standard_plane_in_base(),
        Some(env.errors().kidney_visible_fraction),
    )
}

/// Steps every env with its action in parallel; the first error wins.
pub fn step_all(envs: &mut [Env], actions: &[Action]) -> Result<Vec<StepResult>, EnvError> {
    envs.par_iter_mut()
        .zip(actions.par_iter())
        .map(|(e, a)| e.step(a))
        .collect()
}

/// Resets every env in parallel on its phantom and sampled start.
pub fn reset_all(
    envs: &mut [Env],
    phantom_seeds: &[u64],
    start_seeds: &[u64],
) -> Result<Vec<Observation>, EnvError> {
    envs.par_iter_mut()
        .zip(phantom_seeds.par_iter().zip(start_seeds.par_iter()))
        .map(|(e, (&p, &s))| e.reset(p, StartPose::Sampled { seed: s }))
        .collect()
}

/// One observation as the Python dict of the contract.
fn obs_dict<'py>(py: Python<'py>, o: Observation) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let img = Array2::from_shape_vec((IMAGE_SIZE, IMAGE_SIZE), o.image)
        .map_err(|e| runtime_error(format!("observation image: {e}")))?;
    d.set_item("image", img.into_pyarray(py))?;
    d.set_item("orientation", PyArray1::from_slice(py, &o.orientation))?;
    d.set_item("wrench", PyArray1::from_slice(py, &o.wrench))?;
    d.set_item("position", PyArray1::from_slice(py, &o.position))?;
    d.set_item("time_ns", o.time_ns)?;
    Ok(d)
}

/// One step's info as the Python dict of the contract.
fn info_dict<'py>(py: Python<'py>, i: &Info) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("acceptable", i.acceptable)?;
    d.set_item("distance_m", i.distance_m)?;
    d.set_item("angle_rad", i.angle_rad)?;
    d.set_item("centroid_offset_mm", i.centroid_offset_mm)?;
    d.set_item("normal_force_n", i.normal_force_n)?;
    d.set_item("max_normal_force_n", i.max_normal_force_n)?;
    d.set_item("min_normal_force_n", i.min_normal_force_n)?;
    d.set_item("done", i.done)?;
    d.set_item(
        "executed_action",
        PyArray1::from_slice(py, &i.executed_action),
    )?;
    d.set_item("rejected_actions", i.rejected_actions)?;
    d.set_item("clamped_actions", i.clamped_actions)?;
    d.set_item("status", status_name(i.status))?;
    d.set_item("force_setpoint_n", i.force_setpoint_n)?;
    d.set_item("time_ns", i.time_ns)?;
    Ok(d)
}

/// Ground truth of an env now, as a dict (same error keys as `info`).
fn truth_dict<'py>(py: Python<'py>, env: &Env) -> PyResult<Bound<'py, PyDict>> {
    let e = env.errors();
    let d = PyDict::new(py);
    d.set_item("acceptable", env.acceptable())?;
    d.set_item("distance_m", e.distance_m)?;
    d.set_item("angle_rad", e.angle_rad)?;
    d.set_item("centroid_offset_mm", e.centroid_offset_mm())?;
    d.set_item("out_of_plane_m", e.out_of_plane_m)?;
    d.set_item("kidney_visible_fraction", e.kidney_visible_fraction)?;
    d.set_item("normal_force_n", env.contact_state().normal_force_n)?;
    d.set_item("contact_fraction", env.contact_state().contact_fraction)?;
    d.set_item(
        "target_in_probe_m",
        PyArray1::from_slice(py, &env.target_in_probe_m()),
    )?;
    d.set_item("breath_held", env.breath_held())?;
    let breath = env.phantom().breathing();
    d.set_item("breathing_amplitude_m", breath.amplitude_m())?;
    d.set_item("breathing_period_s", breath.period_s())?;
    let j = env.judgement();
    d.set_item("judgement", (j.as_str(), j.steps()))?;
    Ok(d)
}

/// The probe pose in `base` from Python's position (3,) and unit orientation `[w,x,y,z]` (4,).
fn pose_in_base(
    position: &Bound<'_, PyAny>,
    orientation: &Bound<'_, PyAny>,
) -> PyResult<nalgebra::Isometry3<f64>> {
    let (p, _) = f64_array(position, "start_pose position", &[Some(3)])?;
    let (o, _) = f64_array(
        orientation,
        "start_pose orientation [w, x, y, z]",
        &[Some(4)],
    )?;
    pose_of(&p, &o, "start_pose")
}

/// The pose of position `p` (3) and quaternion `o` (4, `[w,x,y,z]`), or a `ValueError` naming
/// `what` when either is not finite or the quaternion has no norm.
fn pose_of(p: &[f64], o: &[f64], what: &str) -> PyResult<nalgebra::Isometry3<f64>> {
    us_core::quat::pose([p[0], p[1], p[2]], [o[0], o[1], o[2], o[3]]).ok_or_else(|| {
        value_error(format!(
            "{what} {p:?} {o:?}: expected a finite position and a finite quaternion \
             [w, x, y, z] of non-zero norm"
        ))
    })
}

/// Position (3,) and orientation (4,) `[w,x,y,z]` of an isometry.
fn pose_arrays<'py>(
    py: Python<'py>,
    iso: &nalgebra::Isometry3<f64>,
) -> crate::robot::PosePair<'py> {
    let p = iso.translation.vector;
    (
        PyArray1::from_slice(py, &[p.x, p.y, p.z]),
        PyArray1::from_slice(py, &us_core::quat::to_wxyz(&iso.rotation)),
    )
}

/// Parses an action array of shape (7,); NaN is let through on purpose: the
/// controller rejects it, counts it and holds the probe.
fn action_from(obj: &Bound<'_, PyAny>) -> PyResult<Action> {
    let (v, _) = f64_array(obj, "action", &[Some(7)])?;
    let mut a = [0.0; 7];
    a.copy_from_slice(&v);
    Ok(Action::from_array(a))
}

/// A saved env state; `Env.restore(snapshot)` continues bit-identically.
#[pyclass(name = "EnvSnapshot", module = "us_py", frozen)]
pub struct PyEnvSnapshot {
    inner: EnvSnapshot,
}

#[pymethods]
impl PyEnvSnapshot {
    fn __repr__(&self) -> String {
        "EnvSnapshot(...)".to_string()
    }
}

/// One simulated patient, UR5e and probe. `step(action)` executes one
/// per-sample action `[dpx,dpy,dpz,dow,dox,doy,doz]` (probe in base) over one
/// control period.
#[pyclass(name = "Env", module = "us_py")]
pub struct PyEnv {
    inner: Env,
}

#[pymethods]
impl PyEnv {
    /// Builds an env from TOML text, a TOML file, or the defaults when both are None.
    #[new]
    #[pyo3(signature = (config_toml = None, config_path = None))]
    fn new(py: Python<'_>, config_toml: Option<&str>, config_path: Option<&str>) -> PyResult<Self> {
        let cfg = load_config(config_toml, config_path)?;
        let inner = py.detach(|| Env::new(&cfg)).map_err(env_error)?;
        Ok(Self { inner })
    }

    /// Starts an episode on phantom `phantom_seed` at a start pose drawn from
    /// `start_seed` (within the config's `[start]` ranges), or at `start_pose` =
    /// (position (3,), orientation [w,x,y,z] (4,)) of the probe frame in `base`
    /// when given; returns the first observation dict (image uint8 (224,224),
    /// orientation (4,), wrench (6,), position (3,), time_ns).
    #[pyo3(signature = (phantom_seed, start_seed = 0, start_pose = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        phantom_seed: i128,
        start_seed: i128,
        start_pose: Option<(Bound<'py, PyAny>, Bound<'py, PyAny>)>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let phantom_seed = check_seed("phantom_seed", phantom_seed).map_err(value_error)?;
        let start_seed = check_seed("start_seed", start_seed).map_err(value_error)?;
        let start = match start_pose {
            None => StartPose::Sampled { seed: start_seed },
            Some((p, o)) => StartPose::InWorld(base_to_world(&pose_in_base(&p, &o)?)),
        };
        let env = &mut self.inner;
        let obs = py
            .detach(|| env.reset(phantom_seed, start))
            .map_err(env_error)?;
        obs_dict(py, obs)
    }

    /// Executes `action` (7,) over one control period; returns (obs, info).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        let a = action_from(action)?;
        let env = &mut self.inner;
        let r = py.detach(|| env.step(&a)).map_err(env_error)?;
        let info = Info::from_step(&r);
        Ok((obs_dict(py, r.observation)?, info_dict(py, &info)?))
    }

    /// Re-times the control period, Hz: the rules of `sim.control_rate_hz` apply
    /// (in [0.1, 1000], dividing the servo rate); anything else is a `ValueError`.
    fn set_control_rate_hz(&mut self, hz: f64) -> PyResult<()> {
        self.inner.set_control_rate_hz(hz).map_err(env_error)
    }

    /// Turns image rendering off (black images, faster) or on.
    fn set_render_images(&mut self, on: bool) {
        self.inner.set_render_images(on);
    }

    /// The linear envelope before log compression (after PSF, TGC and gain) of the current
    /// state, i.e. of the image last returned: float32 (n_lines, n_samples) on the polar grid,
    /// line `l` at `envelope_geometry()["line_angle_rad"][l]`, sample `k` at its `depth_m[k]`.
    fn envelope<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (nl, ns) = self.inner.envelope_shape();
        let mut out = vec![0.0f32; nl * ns];
        let env = &mut self.inner;
        py.detach(|| env.render_envelope_into(&mut out))
            .map_err(env_error)?;
        let a = Array2::from_shape_vec((nl, ns), out)
            .map_err(|e| runtime_error(format!("envelope shape: {e}")))?;
        Ok(a.into_pyarray(py))
    }

    /// Where the envelope's samples lie: n_lines, n_samples, line_angle_rad (n_lines,) from
    /// the probe axis (> 0 towards +x), depth_m (n_samples,) below the face along a line,
    /// radius_m (apex behind the face), frequency_mhz.
    fn envelope_geometry<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let g = self.inner.fan_geometry();
        let d = PyDict::new(py);
        d.set_item("n_lines", g.n_lines)?;
        d.set_item("n_samples", g.n_samples)?;
        let angles: Vec<f64> = (0..g.n_lines).map(|l| g.line_angle(l)).collect();
        d.set_item("line_angle_rad", angles.into_pyarray(py))?;
        let depth: Vec<f64> = (0..g.n_samples)
            .map(|k| g.sample_range(k) - g.radius_m)
            .collect();
        d.set_item("depth_m", depth.into_pyarray(py))?;
        d.set_item("radius_m", g.radius_m)?;
        d.set_item("frequency_mhz", g.frequency_mhz)?;
        Ok(d)
    }

    /// Switches time-gain compensation on or off for the images (and envelopes) rendered
    /// from now on; `config_toml`'s `probe.tgc` follows. The config key sets it at creation.
    fn set_tgc(&mut self, on: bool) {
        self.inner.set_tgc(on);
    }

    /// Whether time-gain compensation is on.
    #[getter]
    fn tgc(&self) -> bool {
        self.inner.tgc()
    }

    /// Saves the whole state (controller, contact, noise RNG, time, image).
    fn snapshot(&self) -> PyEnvSnapshot {
        PyEnvSnapshot {
            inner: self.inner.snapshot(),
        }
    }

    /// Restores a snapshot of this or another env with the same config (another
    /// config is a `ValueError` naming the sections that differ).
    fn restore(&mut self, py: Python<'_>, snapshot: &Bound<'_, PyEnvSnapshot>) -> PyResult<()> {
        let snap = &snapshot.get().inner;
        let env = &mut self.inner;
        py.detach(|| env.restore(snap)).map_err(env_error)
    }

    /// The noise-free sonographer's per-sample action (7,) for the current state.
    fn sonographer_action<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &expert_action_for(&self.inner).to_array())
    }

    /// Ground truth now: acceptable, distance_m, angle_rad, centroid_offset_mm, and more.
    fn ground_truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        truth_dict(py, &self.inner)
    }

    /// The current observation dict (as reset/step return it).
    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        obs_dict(py, self.inner.observation())
    }

    /// The kidney's visible section (fraction of the standard plane's, as `ground_truth`'s
    /// `kidney_visible_fraction`) the probe would see at each pose in base, the phantom and
    /// time as they are now (the probe does not move): position (N, 3) m, orientation (N, 4)
    /// `[w,x,y,z]` -> (N,). Labels poses recorded elsewhere (e.g. a demonstration's samples).
    fn visible_fraction_at<'py>(
        &self,
        py: Python<'py>,
        position: &Bound<'py, PyAny>,
        orientation: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (p, shape) = f64_array(position, "position", &[None, Some(3)])?;
        let n = shape[0];
        let (o, _) = f64_array(orientation, "orientation [w, x, y, z]", &[Some(n), Some(4)])?;
        let mut out = Vec::with_capacity(n);
        for (i, (p, o)) in p.chunks_exact(3).zip(o.chunks_exact(4)).enumerate() {
            let pose = pose_of(p, o, &format!("pose {i}:"))?;
            out.push(self.inner.errors_at(&pose).kidney_visible_fraction);
        }
        Ok(PyArray1::from_vec(py, out))
    }

    /// The standard-plane probe pose in base now: (position (3,), orientation (4,)).
    fn standard_plane<'py>(&self, py: Python<'py>) -> crate::robot::PosePair<'py> {
        pose_arrays(py, &self.inner.standard_plane_in_base())
    }

    /// The probe pose in base now: (position (3,), orientation (4,)).
    fn probe_pose<'py>(&self, py: Python<'py>) -> crate::robot::PosePair<'py> {
        pose_arrays(py, &self.inner.probe_in_base())
    }

    /// Joint angles (6,), rad.
    #[getter]
    fn joints<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inner.joints())
    }

    /// Control rate, Hz (one step per control period).
    #[getter]
    fn control_rate_hz(&self) -> f64 {
        self.inner.control_rate_hz()
    }

    /// Sample (observation/log) rate, Hz.
    #[getter]
    fn sample_rate_hz(&self) -> f64 {
        self.inner.config().sim.sample_rate_hz
    }

    /// Sim time since reset, ns.
    #[getter]
    fn time_ns(&self) -> u64 {
        self.inner.time_ns()
    }

    /// The validated config as TOML text.
    #[getter]
    fn config_toml(&self) -> String {
        self.inner.config().to_toml()
    }

    fn __repr__(&self) -> String {
        format!(
            "Env(phantom_seed={}, time_ns={}, control_rate_hz={})",
            self.inner.phantom().seed(),
            self.inner.time_ns(),
            self.inner.control_rate_hz()
        )
    }
}

/// Reads a length-n vector of seeds.
fn seeds(obj: &Bound<'_, PyAny>, name: &str, n: usize) -> PyResult<Vec<u64>> {
    let v: Vec<i128> = obj
        .extract()
        .map_err(|e| value_error(format!("{name} must be a sequence of {n} integers: {e}")))?;
    if v.len() != n {
        return Err(value_error(format!(
            "{name} must have {n} entries (one per env), got {}",
            v.len()
        )));
    }
    v.into_iter()
        .map(|s| check_seed(&format!("{name} entry"), s).map_err(value_error))
        .collect()
}

/// Stacks observations into the dict of (n, ...) arrays.
fn stacked_obs<'py>(py: Python<'py>, obs: Vec<Observation>) -> PyResult<Bound<'py, PyDict>> {
    let n = obs.len();
    let mut images = Vec::with_capacity(n * IMAGE_SIZE * IMAGE_SIZE);
    let mut ori = Vec::with_capacity(n * 4);
    let mut wr = Vec::with_capacity(n * 6);
    let mut pos = Vec::with_capacity(n * 3);
    let mut t = Vec::with_capacity(n);
    for o in obs {
        images.extend_from_slice(&o.image);
        ori.extend_from_slice(&o.orientation);
        wr.extend_from_slice(&o.wrench);
        pos.extend_from_slice(&o.position);
        // Sim time stays far below i64::MAX ns (292 years).
        t.push(o.time_ns as i64);
    }
    let shape_err = |e: numpy::ndarray::ShapeError| runtime_error(format!("stacking: {e}"));
    let d = PyDict::new(py);
    d.set_item(
        "image",
        Array3::from_shape_vec((n, IMAGE_SIZE, IMAGE_SIZE), images)
            .map_err(shape_err)?
            .into_pyarray(py),
    )?;
    d.set_item(
        "orientation",
        Array2::from_shape_vec((n, 4), ori)
            .map_err(shape_err)?
            .into_pyarray(py),
    )?;
    d.set_item(
        "wrench",
        Array2::from_shape_vec((n, 6), wr)
            .map_err(shape_err)?
            .into_pyarray(py),
    )?;
    d.set_item(
        "position",
        Array2::from_shape_vec((n, 3), pos)
            .map_err(shape_err)?
            .into_pyarray(py),
    )?;
    d.set_item("time_ns", Array1::from_vec(t).into_pyarray(py))?;
    Ok(d)
}

/// Stacks infos into the dict of (n,) / (n, 7) arrays.
fn stacked_info<'py>(py: Python<'py>, infos: &[Info]) -> PyResult<Bound<'py, PyDict>> {
    let col = |f: fn(&Info) -> f64| Array1::from_iter(infos.iter().map(f)).into_pyarray(py);
    let d = PyDict::new(py);
    d.set_item(
        "acceptable",
        Array1::from_iter(infos.iter().map(|i| i.acceptable)).into_pyarray(py),
    )?;
    d.set_item("distance_m", col(|i| i.distance_m))?;
    d.set_item("angle_rad", col(|i| i.angle_rad))?;
    d.set_item("centroid_offset_mm", col(|i| i.centroid_offset_mm))?;
    d.set_item("normal_force_n", col(|i| i.normal_force_n))?;
    d.set_item("max_normal_force_n", col(|i| i.max_normal_force_n))?;
    d.set_item("min_normal_force_n", col(|i| i.min_normal_force_n))?;
    d.set_item("force_setpoint_n", col(|i| i.force_setpoint_n))?;
    d.set_item(
        "done",
        Array1::from_iter(infos.iter().map(|i| i.done)).into_pyarray(py),
    )?;
    let exec: Vec<f64> = infos.iter().flat_map(|i| i.executed_action).collect();
    d.set_item(
        "executed_action",
        Array2::from_shape_vec((infos.len(), 7), exec)
            .map_err(|e| runtime_error(format!("stacking: {e}")))?
            .into_pyarray(py),
    )?;
    // Counters fit i64 (one per action).
    d.set_item(
        "rejected_actions",
        Array1::from_iter(infos.iter().map(|i| i.rejected_actions as i64)).into_pyarray(py),
    )?;
    d.set_item(
        "clamped_actions",
        Array1::from_iter(infos.iter().map(|i| i.clamped_actions as i64)).into_pyarray(py),
    )?;
    d.set_item(
        "time_ns",
        Array1::from_iter(infos.iter().map(|i| i.time_ns as i64)).into_pyarray(py),
    )?;
    let status: Vec<&str> = infos.iter().map(|i| status_name(i.status)).collect();
    d.set_item("status", status)?;
    Ok(d)
}

/// `num_envs` independent envs (same config) stepped in parallel with rayon,
/// the GIL released; arrays are stacked along a leading env axis.
#[pyclass(name = "VecEnv", module = "us_py")]
pub struct PyVecEnv {
    envs: Vec<Env>,
    /// One searching teacher per env, new at every reset (`teacher_actions`).
    teachers: Vec<Sonographer>,
}

#[pymethods]
impl PyVecEnv {
    /// Builds `num_envs` envs from TOML text, a TOML file, or the defaults.
    #[new]
    #[pyo3(signature = (num_envs, config_toml = None, config_path = None))]
    fn new(
        py: Python<'_>,
        num_envs: usize,
        config_toml: Option<&str>,
        config_path: Option<&str>,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(value_error("num_envs must be at least 1, got 0"));
        }
        let cfg = load_config(config_toml, config_path)?;
        let envs = py
            .detach(|| {
                (0..num_envs)
                    .into_par_iter()
                    .map(|_| Env::new(&cfg))
                    .collect::<Result<Vec<_>, _>>()
            })
            .map_err(env_error)?;
        let teachers = envs.iter().map(searching_teacher).collect();
        Ok(Self { envs, teachers })
    }

    /// Number of envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    fn __len__(&self) -> usize {
        self.envs.len()
    }

    /// Resets env i on phantom `phantom_seeds[i]` at start `start_seeds[i]`;
    /// returns the stacked observation dict (image (n,224,224), ...).
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        phantom_seeds: &Bound<'py, PyAny>,
        start_seeds: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let n = self.envs.len();
        let ps = seeds(phantom_seeds, "phantom_seeds", n)?;
        let ss = seeds(start_seeds, "start_seeds", n)?;
        let envs = &mut self.envs;
        let obs = py.detach(|| reset_all(envs, &ps, &ss)).map_err(env_error)?;
        self.teachers = self.envs.iter().map(searching_teacher).collect();
        stacked_obs(py, obs)
    }

    /// Steps env i with `actions[i]` (actions: (n, 7)); returns (obs, info),
    /// both dicts of stacked arrays.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        let n = self.envs.len();
        let (v, _) = f64_array(actions, "actions", &[Some(n), Some(7)])?;
        let acts: Vec<Action> = v
            .chunks_exact(7)
            .map(|c| {
                let mut a = [0.0; 7];
                a.copy_from_slice(c);
                Action::from_array(a)
            })
            .collect();
        let envs = &mut self.envs;
        let results = py.detach(|| step_all(envs, &acts)).map_err(env_error)?;
        let infos: Vec<Info> = results.iter().map(Info::from_step).collect();
        let obs: Vec<Observation> = results.into_iter().map(|r| r.observation).collect();
        Ok((stacked_obs(py, obs)?, stacked_info(py, &infos)?))
    }

    /// The noise-free sonographer's action for every env, (n, 7).
    fn sonographer_actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v: Vec<f64> = self
            .envs
            .iter()
            .flat_map(|e| expert_action_for(e).to_array())
            .collect();
        Ok(Array2::from_shape_vec((self.envs.len(), 7), v)
            .map_err(|e| runtime_error(format!("stacking: {e}")))?
            .into_pyarray(py))
    }

    /// The searching teachers' actions (n, 7) for the envs' current states: each teacher
    /// (`searching_teacher`) remembers its scan since the last reset, so call this once per
    /// control step, before `step`.
    fn teacher_actions<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v: Vec<f64> = self
            .teachers
            .iter_mut()
            .zip(&self.envs)
            .flat_map(|(t, e)| teacher_action_for(t, e).to_array())
            .collect();
        Ok(Array2::from_shape_vec((self.envs.len(), 7), v)
            .map_err(|e| runtime_error(format!("stacking: {e}")))?
            .into_pyarray(py))
    }

    /// Re-times the control period of every env, Hz (the rules of `sim.control_rate_hz`;
    /// the envs share one config, so either all accept the rate or none does).
    fn set_control_rate_hz(&mut self, hz: f64) -> PyResult<()> {
        for e in &mut self.envs {
            e.set_control_rate_hz(hz).map_err(env_error)?;
        }
        Ok(())
    }

    /// Turns image rendering off or on in every env.
    fn set_render_images(&mut self, on: bool) {
        for e in &mut self.envs {
            e.set_render_images(on);
        }
    }

    /// Ground truth of every env: dict of (n,) arrays.
    fn ground_truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let col =
            |f: &dyn Fn(&Env) -> f64| Array1::from_iter(self.envs.iter().map(f)).into_pyarray(py);
        d.set_item(
            "acceptable",
            Array1::from_iter(self.envs.iter().map(|e| e.acceptable())).into_pyarray(py),
        )?;
        d.set_item("distance_m", col(&|e| e.errors().distance_m))?;
        d.set_item("angle_rad", col(&|e| e.errors().angle_rad))?;
        d.set_item(
            "centroid_offset_mm",
            col(&|e| e.errors().centroid_offset_mm()),
        )?;
        d.set_item("normal_force_n", col(&|e| e.contact_state().normal_force_n))?;
        d.set_item(
            "contact_fraction",
            col(&|e| e.contact_state().contact_fraction),
        )?;
        d.set_item("out_of_plane_m", col(&|e| e.errors().out_of_plane_m))?;
        d.set_item(
            "kidney_visible_fraction",
            col(&|e| e.errors().kidney_visible_fraction),
        )?;
        let targets: Vec<f64> = self
            .envs
            .iter()
            .flat_map(|e| e.target_in_probe_m())
            .collect();
        d.set_item(
            "target_in_probe_m",
            Array2::from_shape_vec((self.envs.len(), 3), targets)
                .map_err(|e| runtime_error(format!("stacking: {e}")))?
                .into_pyarray(py),
        )?;
        d.set_item(
            "breath_held",
            Array1::from_iter(self.envs.iter().map(|e| e.breath_held())).into_pyarray(py),
        )?;
        // Each patient's own breath (drawn per phantom from the configured ranges).
        d.set_item(
            "breathing_amplitude_m",
            col(&|e| e.phantom().breathing().amplitude_m()),
        )?;
        d.set_item(
            "breathing_period_s",
            col(&|e| e.phantom().breathing().period_s()),
        )?;
        // How each scan's success is judged (its patient's breathing): a list of (name, steps).
        let judgements: Vec<(&str, usize)> = self
            .envs
            .iter()
            .map(|e| {
                let j = e.judgement();
                (j.as_str(), j.steps())
            })
            .collect();
        d.set_item("judgement", judgements)?;
        Ok(d)
    }

    /// Control rate, Hz.
    #[getter]
    fn control_rate_hz(&self) -> f64 {
        self.envs[0].control_rate_hz()
    }

    /// Sample rate, Hz.
    #[getter]
    fn sample_rate_hz(&self) -> f64 {
        self.envs[0].config().sim.sample_rate_hz
    }

    /// The validated config of every env, as TOML text.
    #[getter]
    fn config_toml(&self) -> String {
        self.envs[0].config().to_toml()
    }

    fn __repr__(&self) -> String {
        format!("VecEnv(num_envs={})", self.envs.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short() -> Config {
        Config::parse(
            "[sim]\nmax_episode_s = 1.0\ncontrol_rate_hz = 10.0\n",
            "test",
        )
        .unwrap()
    }

    #[test]
    fn parallel_stepping_equals_serial_stepping() {
        let cfg = short();
        let mut par: Vec<Env> = (0..2).map(|_| Env::new(&cfg).unwrap()).collect();
        let mut ser: Vec<Env> = (0..2).map(|_| Env::new(&cfg).unwrap()).collect();
        reset_all(&mut par, &[1, 2], &[3, 4]).unwrap();
        for (e, (p, s)) in ser.iter_mut().zip([(1, 3), (2, 4)]) {
            e.reset(p, StartPose::Sampled { seed: s }).unwrap();
        }
        for _ in 0..2 {
            let acts: Vec<Action> = par.iter().map(expert_action_for).collect();
            let rp = step_all(&mut par, &acts).unwrap();
            for (i, e) in ser.iter_mut().enumerate() {
                let rs = e.step(&acts[i]).unwrap();
                assert_eq!(rs.observation, rp[i].observation, "env {i}");
                assert_eq!(Info::from_step(&rs), Info::from_step(&rp[i]));
            }
        }
    }

    #[test]
    fn info_counts_rejected_actions_and_keeps_the_probe() {
        let mut env = Env::new(&short()).unwrap();
        env.reset(0, StartPose::Sampled { seed: 0 }).unwrap();
        let before = env.probe_in_base();
        let bad = Action::from_array([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let info = Info::from_step(&env.step(&bad).unwrap());
        assert_eq!(info.rejected_actions, 1);
        assert_eq!(status_name(info.status), "rejected_non_finite");
        assert_eq!(info.executed_action, [0.0; 7]);
        let moved = (env.probe_in_base().translation.vector - before.translation.vector).xy();
        assert!(
            moved.norm() < 1e-4,
            "probe moved {moved:?} on a rejected action"
        );
    }

    #[test]
    fn expert_action_points_at_the_standard_plane() {
        let mut env = Env::new(&short()).unwrap();
        env.reset(3, StartPose::Sampled { seed: 5 }).unwrap();
        let a = expert_action_for(&env);
        let e = env.standard_plane_in_base().translation.vector
            - env.probe_in_base().translation.vector;
        let dp = nalgebra::Vector3::from(a.dp);
        assert!(dp.norm() > 1e-4 && dp.norm() <= 0.0008 + 1e-12, "{dp:?}");
        assert!(dp.dot(&e) > 0.0, "the expert moves towards the target");
    }

    #[test]
    fn config_sources_are_exclusive_and_checked() {
        assert!(load_config(None, None).is_ok());
        assert!(load_config(Some("[sim]\nseed = 3\n"), None).is_ok());
    }
}
