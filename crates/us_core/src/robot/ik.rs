//! Inverse kinematics: damped least squares (Levenberg-Marquardt) on the
//! geometric Jacobian, warm-started from the seed, with deterministic restarts.
//!
//! Why this method: it needs nothing but FK and the Jacobian, so it works for
//! any chain a URDF describes (no closed form tied to the UR5e's geometry);
//! from a seed close to the answer, which is what the 500 Hz controller passes
//! (the previous joint vector), the undamped Gauss-Newton step converges
//! quadratically in 1-3 iterations; near singularities the adaptive damping
//! keeps steps bounded instead of exploding. Gradient methods converge
//! locally, so a seed in the wrong basin fails: then a fixed, seed-independent
//! sequence of pseudo-random starts is tried (so results are reproducible),
//! and among the converged solutions the one closest to the seed is returned,
//! each revolute joint shifted by the multiple of 2 pi nearest to the seed
//! within its limits. If nothing converges, the error reports the best
//! residual instead of returning a wrong answer.
//!
//! The warm-start path allocates only its small workspace (a few vectors and
//! two 6 x dof matrices); the 6 x 6 system is solved on the stack.

use nalgebra::{Isometry3, Matrix6, Matrix6xX, Vector6};

use super::{JointKind, Robot, RobotError};

/// Why inverse kinematics gave no answer.
#[derive(Debug, thiserror::Error)]
pub enum IkError {
    /// No start converged; the best attempt stayed this far from the target.
    #[error(
        "target pose is unreachable within joint limits: the best attempt is {position_error:.3e} m \
         and {orientation_error:.3e} rad away from it"
    )]
    Unreachable {
        /// Remaining position error of the best attempt, metres.
        position_error: f64,
        /// Remaining orientation error of the best attempt, radians.
        orientation_error: f64,
    },
    /// The target pose has a non-finite component.
    #[error("IK target pose is not finite: {0}")]
    InvalidTarget(String),
    /// Bad link name or seed.
    #[error(transparent)]
    Robot(#[from] RobotError),
}

/// Tuning of [`Robot::ik_with`]; [`Default`] is what [`Robot::ik`] uses.
#[derive(Clone, Debug, PartialEq)]
pub struct IkOptions {
    /// Most damped-least-squares iterations per start.
    pub max_iterations: usize,
    /// Converged when the position error is below this, metres.
    pub position_tolerance: f64,
    /// Converged when the orientation error (rotation angle) is below this, radians.
    pub orientation_tolerance: f64,
    /// Restarts tried when the seed itself does not converge.
    pub max_restarts: usize,
    /// Restarts stop early once this many distinct solutions have been found.
    pub solutions_wanted: usize,
    /// Largest change of any joint in one iteration (rad or m), so a far seed
    /// cannot jump across the workspace on a linearisation.
    pub max_step: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            position_tolerance: 1e-10,
            orientation_tolerance: 1e-10,
            max_restarts: 32,
            // A 6R arm like the UR5e has at most 8 solutions modulo 2 pi.
            solutions_wanted: 8,
            max_step: 0.5,
        }
    }
}

/// Scratch space of one IK call, allocated once and reused by every start.
struct Workspace {
    q: Vec<f64>,
    q_new: Vec<f64>,
    jac: Matrix6xX<f64>,
    jac_new: Matrix6xX<f64>,
}

/// Outcome of one start: converged or not, and the final residuals.
struct Attempt {
    converged: bool,
    position_error: f64,
    orientation_error: f64,
}

/// Position error (target - current) on top, rotation vector of target * current^-1 below.
fn pose_error(target: &Isometry3<f64>, t: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - t.translation.vector;
    let dr = (target.rotation * t.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// SplitMix64: a tiny, well-mixed generator so the restart sequence is fixed
/// without pulling a random-number crate into the core library.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Uniform in [0, 1) from the top 53 bits.
fn unit_f64(state: &mut u64) -> f64 {
    (splitmix64(state) >> 11) as f64 / (1u64 << 53) as f64
}

const TAU: f64 = std::f64::consts::TAU;

impl Robot {
    /// Inverse kinematics of `link` to `target` (in the root frame) with default
    /// [`IkOptions`]: the joint vector within limits closest to `seed`.
    pub fn ik(
        &self,
        target: &Isometry3<f64>,
        link: &str,
        seed: &[f64],
    ) -> Result<Vec<f64>, IkError> {
        self.ik_with(target, link, seed, &IkOptions::default())
    }

    /// [`Robot::ik`] with explicit options.
    pub fn ik_with(
        &self,
        target: &Isometry3<f64>,
        link: &str,
        seed: &[f64],
        opts: &IkOptions,
    ) -> Result<Vec<f64>, IkError> {
        self.check_joints(seed)?;
        let idx = self.link_index(link)?;
        let finite = target.translation.vector.iter().all(|v| v.is_finite())
            && target.rotation.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(IkError::InvalidTarget(format!("{target:?}")));
        }
        let n = self.dof();
        let mut ws = Workspace {
            q: vec![0.0; n],
            q_new: vec![0.0; n],
            jac: Matrix6xX::zeros(n),
            jac_new: Matrix6xX::zeros(n),
        };

        // Warm start: the common case at servo rate.
        let first = self.solve_from(target, idx, seed, opts, &mut ws);
        if first.converged {
            let mut q = ws.q.clone();
            self.nearest_to_seed(&mut q, seed);
            return Ok(q);
        }

        let mut best_residual = (first.position_error, first.orientation_error);
        let mut solutions: Vec<Vec<f64>> = Vec::new();
        let mut rng = 0x7573_5f69_6b5f_7331_u64; // fixed: restarts do not depend on the call
        let mut start = vec![0.0; n];
        for _ in 0..opts.max_restarts {
            for (i, s) in start.iter_mut().enumerate() {
                let l = &self.limits[i];
                let u = unit_f64(&mut rng);
                *s = if self.joint_kinds[i].is_rotational() {
                    // One turn covers every orientation of a rotational joint.
                    let lo = l.lower.max(-std::f64::consts::PI);
                    let hi = l.upper.min(std::f64::consts::PI);
                    lo + u * (hi - lo)
                } else if l.lower.is_finite() && l.upper.is_finite() {
                    l.lower + u * (l.upper - l.lower)
                } else {
                    seed[i] + 2.0 * (u - 0.5)
                };
            }
            let a = self.solve_from(target, idx, &start, opts, &mut ws);
            if a.converged {
                let mut q = ws.q.clone();
                self.nearest_to_seed(&mut q, seed);
                let duplicate = solutions
                    .iter()
                    .any(|s| s.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-6));
                if !duplicate {
                    solutions.push(q);
                    if solutions.len() >= opts.solutions_wanted {
                        break;
                    }
                }
            } else if a.position_error.hypot(a.orientation_error)
                < best_residual.0.hypot(best_residual.1)
            {
                best_residual = (a.position_error, a.orientation_error);
            }
        }
        let dist2 = |q: &[f64]| -> f64 { q.iter().zip(seed).map(|(a, b)| (a - b).powi(2)).sum() };
        solutions
            .into_iter()
            .min_by(|a, b| dist2(a).total_cmp(&dist2(b)))
            .ok_or(IkError::Unreachable {
                position_error: best_residual.0,
                orientation_error: best_residual.1,
            })
    }

    /// Maps `q` into the joint limits: rotational joints whose range spans a
    /// full turn are wrapped by 2 pi (same pose), everything else is clamped.
    fn to_limits(&self, q: &mut [f64]) {
        for (i, v) in q.iter_mut().enumerate() {
            let l = &self.limits[i];
            if self.joint_kinds[i] == JointKind::Continuous {
                continue;
            }
            if self.joint_kinds[i].is_rotational() && l.upper - l.lower >= TAU {
                if *v < l.lower {
                    *v += TAU * ((l.lower - *v) / TAU).ceil();
                } else if *v > l.upper {
                    *v -= TAU * ((*v - l.upper) / TAU).ceil();
                }
            }
            *v = v.clamp(l.lower, l.upper);
        }
    }

    /// Shifts each rotational joint by the multiple of 2 pi that brings it
    /// nearest to `seed` while staying within limits (FK is unchanged).
    fn nearest_to_seed(&self, q: &mut [f64], seed: &[f64]) {
        for (i, v) in q.iter_mut().enumerate() {
            if !self.joint_kinds[i].is_rotational() {
                continue;
            }
            let l = &self.limits[i];
            let k = ((seed[i] - *v) / TAU).round();
            let mut best = *v;
            for dk in [-1.0, 0.0, 1.0] {
                let c = *v + TAU * (k + dk);
                if l.contains(c) && (c - seed[i]).abs() < (best - seed[i]).abs() {
                    best = c;
                }
            }
            *v = best;
        }
    }

    /// Levenberg-Marquardt from `start`; the result is left in `ws.q`.
    fn solve_from(
        &self,
        target: &Isometry3<f64>,
        idx: usize,
        start: &[f64],
        opts: &IkOptions,
        ws: &mut Workspace,
    ) -> Attempt {
        ws.q.copy_from_slice(start);
        self.to_limits(&mut ws.q);
        let t = self.fk_jacobian_into(&ws.q, idx, &mut ws.jac);
        let mut e = pose_error(target, &t);
        let mut cost = e.norm_squared();
        // Damping in units of J J^T (m^2 and 1); tiny = Gauss-Newton, grown on failure.
        let mut lambda = 1e-9;
        let done = |e: &Vector6<f64>| {
            e.fixed_rows::<3>(0).norm() < opts.position_tolerance
                && e.fixed_rows::<3>(3).norm() < opts.orientation_tolerance
        };
        for _ in 0..opts.max_iterations {
            if done(&e) {
                break;
            }
            let mut a = Matrix6::identity() * lambda;
            for k in 0..ws.jac.ncols() {
                let c = ws.jac.fixed_view::<6, 1>(0, k);
                a += c * c.transpose();
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let y = chol.solve(&e);
            let mut largest: f64 = 0.0;
            for k in 0..ws.jac.ncols() {
                let d = ws.jac.column(k).dot(&y);
                ws.q_new[k] = d;
                largest = largest.max(d.abs());
            }
            let scale = if largest > opts.max_step {
                opts.max_step / largest
            } else {
                1.0
            };
            for (qn, q) in ws.q_new.iter_mut().zip(&ws.q) {
                *qn = q + scale * *qn;
            }
            self.to_limits(&mut ws.q_new);
            let t_new = self.fk_jacobian_into(&ws.q_new, idx, &mut ws.jac_new);
            let e_new = pose_error(target, &t_new);
            let cost_new = e_new.norm_squared();
            if cost_new < cost {
                std::mem::swap(&mut ws.q, &mut ws.q_new);
                std::mem::swap(&mut ws.jac, &mut ws.jac_new);
                e = e_new;
                cost = cost_new;
                lambda = (lambda * 0.1).max(1e-12);
            } else {
                lambda *= 10.0;
                if lambda > 1e6 {
                    // Stuck in a local minimum or against a limit: let a restart try.
                    break;
                }
            }
        }
        Attempt {
            converged: done(&e),
            position_error: e.fixed_rows::<3>(0).norm(),
            orientation_error: e.fixed_rows::<3>(3).norm(),
        }
    }
}
