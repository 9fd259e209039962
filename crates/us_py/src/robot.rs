//! `us_py.Robot`: the UR5e + F/T sensor + probe model of `us_core::robot`
//! (forward and inverse kinematics, Jacobian) for Python.

use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use us_core::robot::{IkError, Robot, RobotError};

use crate::convert::{f64_array, f64_vector};
use crate::errors::{io_error, runtime_error, value_error};

/// IK seed when the caller gives none: the UR "ready" posture with the tool
/// pointing straight down, a configuration in the middle of the workspace
/// the probe works in (IK restarts cover other basins).
pub const DEFAULT_IK_SEED: [f64; 6] = [
    0.0,
    -std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    0.0,
];

/// A pose at the Python boundary: (position (3,), orientation (4,) `[w,x,y,z]`).
pub type PosePair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// Maps a robot error: a bad argument is a `ValueError`, an unreadable URDF an `OSError`.
pub fn robot_error(e: RobotError) -> PyErr {
    match &e {
        RobotError::Io { path, source } => io_error(path, source),
        RobotError::UnknownLink { .. }
        | RobotError::JointCount { .. }
        | RobotError::NonFiniteJoint { .. }
        | RobotError::Parse { .. }
        | RobotError::InvalidTree { .. }
        | RobotError::NotSerialChain { .. }
        | RobotError::UnsupportedJoint { .. }
        | RobotError::InvalidJoint { .. }
        | RobotError::TooDeep { .. }
        | RobotError::TooLarge { .. }
        | RobotError::WrongRoot { .. } => value_error(e.to_string()),
    }
}

/// Maps an IK error; an unreachable target is a `ValueError` (the input
/// asks for a pose the arm cannot take), with the residuals in the message.
pub fn ik_error(e: IkError) -> PyErr {
    match e {
        IkError::Robot(r) => robot_error(r),
        IkError::Unreachable { .. } | IkError::InvalidTarget(_) => value_error(e.to_string()),
    }
}

/// The UR5e with F/T sensor and ultrasound probe (or any serial-chain URDF);
/// every pose is expressed in the URDF root frame (`base`).
#[pyclass(name = "Robot", module = "us_py", frozen)]
pub struct PyRobot {
    inner: Robot,
}

impl PyRobot {
    /// The wrapped model.
    pub fn inner(&self) -> &Robot {
        &self.inner
    }
}

#[pymethods]
impl PyRobot {
    /// Loads `urdf_path`, or the shipped UR5e + F/T sensor + probe when None.
    #[new]
    #[pyo3(signature = (urdf_path = None))]
    fn new(urdf_path: Option<&str>) -> PyResult<Self> {
        let inner = match urdf_path {
            None => Robot::ur5e_probe(),
            Some(p) => Robot::from_urdf_file(p).map_err(robot_error)?,
        };
        Ok(Self { inner })
    }

    /// Robot name from the URDF.
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    /// Number of actuated joints.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// Actuated joint names in joint-vector order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.joint_names().to_vec()
    }

    /// Every link (frame) name, root first.
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.inner.link_names().to_vec()
    }

    /// Frame every pose is expressed in (`base`).
    #[getter]
    fn root_frame(&self) -> String {
        self.inner.root_frame().to_string()
    }

    /// Joint limits as an array (dof, 2) of `[lower, upper]`, rad.
    #[getter]
    fn joint_limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<Vec<f64>> = self
            .inner
            .joint_limits()
            .iter()
            .map(|l| vec![l.lower, l.upper])
            .collect();
        PyArray2::from_vec2(py, &rows).map_err(runtime_error)
    }

    /// Pose of `link` at joints `q` (dof,): (position (3,) m, orientation (4,) `[w,x,y,z]`, w >= 0) in base.
    #[pyo3(signature = (q, link = "probe"))]
    fn fk<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        link: &str,
    ) -> PyResult<PosePair<'py>> {
        let (q, _) = f64_array(q, "q", &[Some(self.inner.dof())])?;
        let iso = self.inner.fk(&q, link).map_err(robot_error)?;
        let p = iso.translation.vector;
        Ok((
            PyArray1::from_slice(py, &[p.x, p.y, p.z]),
            PyArray1::from_slice(py, &us_core::quat::to_wxyz(&iso.rotation)),
        ))
    }

    /// Geometric Jacobian (6, dof) of `link` at `q`: rows vx, vy, vz, wx, wy, wz in base.
    #[pyo3(signature = (q, link = "probe"))]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        link: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (q, _) = f64_array(q, "q", &[Some(self.inner.dof())])?;
        let j = self.inner.jacobian(&q, link).map_err(robot_error)?;
        let rows: Vec<Vec<f64>> = (0..6)
            .map(|r| (0..j.ncols()).map(|c| j[(r, c)]).collect())
            .collect();
        PyArray2::from_vec2(py, &rows).map_err(runtime_error)
    }

    /// Yoshikawa manipulability sqrt(det(J J^T)) of `link` at `q` (0 at a singularity).
    #[pyo3(signature = (q, link = "probe"))]
    fn manipulability(&self, q: &Bound<'_, PyAny>, link: &str) -> PyResult<f64> {
        let (q, _) = f64_array(q, "q", &[Some(self.inner.dof())])?;
        self.inner.manipulability(&q, link).map_err(robot_error)
    }

    /// Joints (dof,) that put `link` at `position` (3,) m and `orientation`
    /// (4,) `[w,x,y,z]` in base, within limits and closest to `seed` (default:
    /// tool-down ready posture). Raises ValueError when unreachable.
    #[pyo3(signature = (position, orientation, seed = None, link = "probe"))]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        position: &Bound<'py, PyAny>,
        orientation: &Bound<'py, PyAny>,
        seed: Option<&Bound<'py, PyAny>>,
        link: &str,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = f64_vector::<3>(position, "position")?;
        let o = f64_vector::<4>(orientation, "orientation")?;
        let target = us_core::quat::pose(p, o).ok_or_else(|| {
            value_error(format!(
                "position {p:?} / orientation {o:?}: expected a finite position and a non-zero \
                 [w, x, y, z] quaternion"
            ))
        })?;
        let seed = match seed {
            Some(s) => f64_array(s, "seed", &[Some(self.inner.dof())])?.0,
            None if self.inner.dof() == DEFAULT_IK_SEED.len() => DEFAULT_IK_SEED.to_vec(),
            None => vec![0.0; self.inner.dof()],
        };
        let robot = &self.inner;
        let link = link.to_string();
        let q = py
            .detach(move || robot.ik(&target, &link, &seed))
            .map_err(ik_error)?;
        Ok(PyArray1::from_vec(py, q))
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot(name={:?}, dof={}, root_frame={:?})",
            self.inner.name(),
            self.inner.dof(),
            self.inner.root_frame()
        )
    }
}
