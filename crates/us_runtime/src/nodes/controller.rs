//! The controller node: the action gate between the policy and the sim.
//!
//! Per control tick it waits (wall time) one control period plus
//! [`DEADLINE_MARGIN`] (in `policy.lockstep`: as long as a peer may take) for the policy's
//! action that answers this tick's observation, validates it and commands the sim.
//! Nothing the policy sends reaches the arm unchecked: a non-finite action
//! is rejected and counted, a late one is replaced; in both cases the probe
//! holds (zero action), or backs off along the beam when the measured force
//! is above the hard limit. The servo-rate force limit inside the sim still
//! applies to whatever is commanded (see the [`super`] docs).

use std::time::{Duration, Instant};

use anyhow::Context;
use nalgebra::Vector3;
use us_core::config::{Config, ControllerConfig};
use us_core::{quat, Action};

use super::{
    CommandKind, CommandMsg, EpisodeEvent, EpisodeMsg, NodeKind, RoleLock, StopFlag, TickMsg,
    DEADLINE_MARGIN, PEER_TIMEOUT, POLL,
};
use crate::ipc::{
    ActionMsg, IpcConfig, IpcNode, ProbePoseMsg, TopicPublisher, TopicSubscriber, WrenchMsg,
};

/// Counters of the gate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct GateCounters {
    /// Actions forwarded as given.
    pub fresh: u64,
    /// Actions rejected for a NaN or infinite component.
    pub rejected_non_finite: u64,
    /// Ticks with no action within the deadline.
    pub deadline_misses: u64,
    /// Retract commands (no valid action while the force was above the limit).
    pub retracts: u64,
}

/// The gate's pure decision logic (no I/O; see the module docs).
#[derive(Clone, Debug)]
pub struct ActionGate {
    force_limit_n: f64,
    retract_m: f64,
    counters: GateCounters,
}

impl ActionGate {
    /// A gate for the controller limits of the run.
    pub fn new(cfg: &ControllerConfig) -> Self {
        Self {
            force_limit_n: cfg.force_limit_n,
            // The largest step the controller accepts; along the beam it lowers
            // the force setpoint by force_nudge_n_per_m times this.
            retract_m: cfg.max_translation_m,
            counters: GateCounters::default(),
        }
    }

    /// Counters so far.
    pub fn counters(&self) -> GateCounters {
        self.counters
    }

    /// The command for one tick: `action` is the policy's answer (`None`:
    /// none within the deadline), `force_n` the magnitude of the latest
    /// measured contact force, `orientation` the latest probe orientation
    /// in `base` (`[w, x, y, z]`).
    pub fn decide(
        &mut self,
        action: Option<[f64; 7]>,
        force_n: f64,
        orientation: [f64; 4],
    ) -> (Action, CommandKind) {
        let fallback = match action {
            Some(a) if a.iter().all(|v| v.is_finite()) => {
                self.counters.fresh += 1;
                return (Action::from_array(a), CommandKind::Fresh);
            }
            Some(_) => {
                self.counters.rejected_non_finite += 1;
                CommandKind::HoldRejected
            }
            None => {
                self.counters.deadline_misses += 1;
                CommandKind::HoldLate
            }
        };
        // A non-finite force reading is treated as over the limit: backing off is the safe side.
        if !force_n.is_finite() || force_n > self.force_limit_n {
            self.counters.retracts += 1;
            return (self.retract(orientation), CommandKind::Retract);
        }
        (Action::default(), fallback)
    }

    /// Back off along the beam (probe -z, in `base`) by the largest accepted step.
    fn retract(&self, orientation: [f64; 4]) -> Action {
        let beam = quat::from_wxyz(orientation)
            .map(|q| q * Vector3::z())
            // Unknown orientation: straight up in `base` is away from the patient.
            .unwrap_or_else(|| -Vector3::z());
        let dp = -beam * self.retract_m;
        Action {
            dp: [dp.x, dp.y, dp.z],
            d_o: [0.0; 4],
        }
    }
}

/// What the controller node did over the session.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ControllerReport {
    /// Ticks answered.
    pub ticks: u64,
    /// The gate's counters.
    pub gate: GateCounters,
    /// Largest measured force magnitude seen on the wrench topic, N.
    pub peak_measured_force_n: f64,
}

/// The controller node (see the module docs).
pub struct ControllerNode {
    gate: ActionGate,
    deadline: Duration,
    ticks: TopicSubscriber<TickMsg>,
    actions: TopicSubscriber<ActionMsg>,
    wrenches: TopicSubscriber<WrenchMsg>,
    poses: TopicSubscriber<ProbePoseMsg>,
    commands: TopicPublisher<CommandMsg>,
    episodes: TopicSubscriber<EpisodeMsg>,
    force_n: f64,
    orientation: [f64; 4],
    report: ControllerReport,
    node: IpcNode,
    // After the node: the role is released once every port of it is gone.
    _role: RoleLock,
}

impl ControllerNode {
    /// Opens the controller's ports under `ipc`.
    pub fn new(cfg: &Config, ipc: &IpcConfig) -> anyhow::Result<Self> {
        let role = RoleLock::acquire(ipc, NodeKind::Controller)?;
        let node = IpcNode::open(ipc, "us_controller")?;
        // In lockstep (an evaluation) the loop waits for the policy, however slow: a run is
        // then the same on any machine; in real time a late answer is replaced by a hold.
        let deadline = if cfg.policy.lockstep {
            PEER_TIMEOUT
        } else {
            Duration::from_secs_f64((1.0 + DEADLINE_MARGIN) / cfg.sim.control_rate_hz)
        };
        Ok(Self {
            gate: ActionGate::new(&cfg.controller),
            deadline,
            ticks: node.subscriber()?,
            actions: node.subscriber()?,
            wrenches: node.subscriber()?,
            poses: node.subscriber()?,
            commands: node.publisher()?,
            // Last: the sim starts once this exists (see sim::PEERS).
            episodes: node.subscriber()?,
            force_n: 0.0,
            orientation: [1.0, 0.0, 0.0, 0.0],
            report: ControllerReport::default(),
            node,
            _role: role,
        })
    }

    /// Wall-clock deadline of a policy answer.
    pub fn deadline(&self) -> Duration {
        self.deadline
    }

    fn update_sensors(&mut self) -> anyhow::Result<()> {
        while let Some(w) = self.wrenches.receive()? {
            let f = Vector3::new(w.wrench[0], w.wrench[1], w.wrench[2]).norm();
            self.force_n = f;
            if f.is_finite() {
                self.report.peak_measured_force_n = self.report.peak_measured_force_n.max(f);
            }
        }
        if let Some(p) = self.poses.latest()? {
            self.orientation = p.orientation;
        }
        Ok(())
    }

    /// Answers one tick: waits up to the deadline for the policy's action
    /// for it, decides, and publishes the command.
    pub fn answer(&mut self, tick: &TickMsg) -> anyhow::Result<CommandMsg> {
        let until = Instant::now() + self.deadline;
        let mut answer = None;
        while answer.is_none() && Instant::now() < until {
            while let Some(a) = self.actions.receive()? {
                // Only an answer to this very observation is fresh; older ones are stale.
                if a.sequence == tick.period && a.time_ns == tick.time_ns {
                    answer = Some(a.action);
                }
            }
            if answer.is_none() {
                self.node.wait(POLL);
            }
        }
        self.update_sensors()?;
        let (action, kind) = self.gate.decide(answer, self.force_n, self.orientation);
        let c = self.gate.counters();
        let cmd = CommandMsg {
            time_ns: tick.time_ns,
            period: tick.period,
            action: action.to_array(),
            kind: kind as u64,
            rejected_non_finite: c.rejected_non_finite,
            deadline_misses: c.deadline_misses,
            retracts: c.retracts,
        };
        self.commands.publish(cmd)?;
        self.report.ticks += 1;
        self.report.gate = c;
        Ok(cmd)
    }

    /// Answers ticks until the session ends (or `stop`).
    pub fn run(mut self, stop: &StopFlag) -> anyhow::Result<ControllerReport> {
        let mut idle = Instant::now();
        loop {
            if stop.is_stopped() {
                anyhow::bail!("controller stopped before the session ended");
            }
            let mut got = false;
            while let Some(t) = self.ticks.receive()? {
                self.answer(&t).context("answering a control tick")?;
                got = true;
            }
            while let Some(e) = self.episodes.receive()? {
                if e.event()? == EpisodeEvent::SessionEnd {
                    return Ok(self.report);
                }
            }
            if got {
                idle = Instant::now();
            } else if idle.elapsed() > PEER_TIMEOUT {
                anyhow::bail!(
                    "no control tick from the sim for {PEER_TIMEOUT:?}: is `us-runtime node sim` \
                     running on the same prefix?"
                );
            } else {
                self.update_sensors()?;
                self.node.wait(POLL);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gate() -> ActionGate {
        ActionGate::new(&ControllerConfig::default())
    }

    const DOWN: [f64; 4] = [0.0, 1.0, 0.0, 0.0]; // beam (probe +z) pointing down in base

    #[test]
    fn finite_actions_pass_unchanged() {
        let mut g = gate();
        let a = [0.001, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let (cmd, kind) = g.decide(Some(a), 8.0, DOWN);
        assert_eq!(kind, CommandKind::Fresh);
        assert_eq!(cmd.to_array(), a);
        assert_eq!(g.counters().fresh, 1);
    }

    #[test]
    fn nan_and_inf_are_rejected_counted_and_held() {
        let mut g = gate();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (cmd, kind) = g.decide(Some([0.0, bad, 0.0, 0.0, 0.0, 0.0, 0.0]), 8.0, DOWN);
            assert_eq!(kind, CommandKind::HoldRejected);
            assert_eq!(cmd, Action::default());
        }
        assert_eq!(g.counters().rejected_non_finite, 3);
        assert_eq!(g.counters().fresh, 0);
    }

    #[test]
    fn a_missed_deadline_holds_below_the_limit_and_retracts_above() {
        let mut g = gate();
        let (cmd, kind) = g.decide(None, 8.0, DOWN);
        assert_eq!((cmd, kind), (Action::default(), CommandKind::HoldLate));
        let (cmd, kind) = g.decide(None, 25.0, DOWN);
        assert_eq!(kind, CommandKind::Retract);
        // Beam points down (-z of base): backing off is +z, by the largest accepted step.
        assert!((cmd.dp[2] - 0.01).abs() < 1e-12, "{cmd:?}");
        assert!(cmd.dp[0].abs() < 1e-12 && cmd.dp[1].abs() < 1e-12);
        let (_, kind) = g.decide(None, f64::NAN, DOWN);
        assert_eq!(
            kind,
            CommandKind::Retract,
            "an unreadable force is treated as too high"
        );
        let c = g.counters();
        assert_eq!((c.deadline_misses, c.retracts), (3, 2));
    }
}
