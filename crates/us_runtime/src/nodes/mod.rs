//! The four nodes of a session (sim, policy, controller, logger) and the
//! session-level topics they exchange over iceoryx2.
//!
//! Each node is a plain struct with an explicit `step`-like method (testable
//! without threads) and a thin `run` loop; a node opens its own
//! [`IpcNode`](crate::ipc::IpcNode), so it can be a thread of `us-runtime
//! --config` or its own process (`us-runtime node NAME`).
//!
//! ```text
//!   sim --image/probe_pose/wrench/joint_state/sample--> policy, logger
//!   sim --control_tick (observation t, period k)------> policy, controller
//!   policy --action (answers tick k)-------------------> controller (gate)
//!   controller --command (gated action of period k)---> sim
//!   sim --episode (begin/end/session end)-------------> everyone
//! ```
//!
//! Lockstep: the sim executes control period `k` only with the controller's
//! command for `k`, so a session is deterministic given its seeds and the
//! sequence of commands, and it runs as fast as the nodes answer (faster
//! than real time with the sonographer). The controller's deadline is in
//! wall time, one control period plus [`DEADLINE_MARGIN`]: a policy that is
//! late is replaced by hold (or retract), exactly as on a real robot, where
//! the sim would be the arm and the world would not wait.
//!
//! The servo-rate Cartesian controller and its hard force limit live inside
//! the sim node's [`us_sim::env::Env::step`], not in the controller node:
//! the force loop closes at 500 Hz on the measured wrench, and over IPC each
//! servo tick would be a round trip whose jitter makes the physics depend on
//! the scheduler, i.e. not deterministic. On a real UR5e the same split
//! holds: the force loop runs in the robot controller, next to the motors;
//! the controller node here is the action gate in front of it.

pub mod controller;
pub mod logger;
pub mod policy;
pub mod sample;
pub mod sim;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use iceoryx2::port::notifier::{Notifier, NotifierCreateError};
use iceoryx2::prelude::*;
use us_core::config::Config;

use crate::ipc::{cleanup_stale_nodes, IpcConfig, TopicMessage};

/// Fraction of a control period the controller waits beyond it for a fresh action.
pub const DEADLINE_MARGIN: f64 = 0.5;
/// Largest executed translation that still counts as "holding still" for convergence, m.
pub const SMALL_TRANSLATION_M: f64 = 0.001;
/// Largest executed rotation that still counts as "holding still" for convergence, rad (1 deg).
pub const SMALL_ROTATION_RAD: f64 = std::f64::consts::PI / 180.0;
/// State quality at or above which a state counts as acceptable (q is a probability).
pub const QUALITY_ACCEPTABLE: f64 = 0.5;
/// How long a node waits for its peers to connect, or for a message the protocol guarantees.
pub const PEER_TIMEOUT: Duration = Duration::from_secs(60);
/// Cycle of the node loops' [`IpcNode::wait`](crate::ipc::IpcNode::wait): short, as every
/// node is waiting on another.
pub const POLL: Duration = Duration::from_micros(200);

/// A sample-period tick that asks for an action: the observation at
/// `time_ns` is complete (image, pose, wrench published) and control period
/// `period` will execute whatever the controller commands for it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("us::ControlTick")]
pub struct TickMsg {
    /// Sim time of the observation the action must answer, ns.
    pub time_ns: u64,
    /// Control period number over the whole session, from 0.
    pub period: u64,
    /// Episode index.
    pub episode: u64,
    /// Sim time of the episode's first sample, ns (episode time = `time_ns - episode_start_ns`).
    pub episode_start_ns: u64,
    /// Phantom seed of the episode (a simulated sonographer needs the patient).
    pub phantom_seed: u64,
}

impl TopicMessage for TickMsg {
    const TOPIC: &'static str = "control_tick";
}

/// How the controller arrived at a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum CommandKind {
    /// The policy's action, on time and finite.
    Fresh = 0,
    /// No action within the deadline: zero action.
    HoldLate = 1,
    /// The action was NaN or infinite: zero action.
    HoldRejected = 2,
    /// No valid action and the force above the limit: back off along the beam.
    Retract = 3,
}

impl CommandKind {
    /// The kind from its wire value; unknown values are an error naming them.
    pub fn from_wire(v: u64) -> anyhow::Result<Self> {
        Ok(match v {
            0 => Self::Fresh,
            1 => Self::HoldLate,
            2 => Self::HoldRejected,
            3 => Self::Retract,
            _ => anyhow::bail!("command kind {v} is unknown: expected 0..=3"),
        })
    }

    /// Its name in summaries.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Fresh => "fresh",
            Self::HoldLate => "hold_late",
            Self::HoldRejected => "hold_rejected",
            Self::Retract => "retract",
        }
    }
}

/// The gated action the sim executes over control period `period`.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("us::Command")]
pub struct CommandMsg {
    /// Sim time of the observation it answers, ns.
    pub time_ns: u64,
    /// Control period it is for.
    pub period: u64,
    /// `[dpx, dpy, dpz, dow, dox, doy, doz]`, always finite.
    pub action: [f64; 7],
    /// [`CommandKind`] as `u64`.
    pub kind: u64,
    /// Actions rejected as non-finite so far.
    pub rejected_non_finite: u64,
    /// Deadlines missed so far.
    pub deadline_misses: u64,
    /// Retract commands so far.
    pub retracts: u64,
}

impl TopicMessage for CommandMsg {
    const TOPIC: &'static str = "command";
}

/// Per-sample data that is not a sensor reading: what was executed and the ground truth
/// (with the session's stamp; [`sample::SampleMessages`] maps it to and from a sample).
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("us::SampleMeta")]
pub struct SampleMetaMsg {
    /// Sim time of the sample, ns.
    pub time_ns: u64,
    /// Sample number over the session.
    pub sequence: u64,
    /// Episode index.
    pub episode: u64,
    /// Motion executed since the previous sample `(P[i]-P[i-1], O[i]-O[i-1])` in `base`.
    pub motion_since_previous: [f64; 7],
    /// 1 when the action of the step that produced this sample was accepted unclamped.
    pub executed: u64,
    /// 1 when that action's translation was clamped.
    pub translation_clamps: u64,
    /// 1 when that action's rotation was clamped.
    pub rotation_clamps: u64,
    /// Ground-truth label: 1 acceptable standard plane, 0 not.
    pub acceptable: u64,
    /// Distance of the probe from the standard plane pose, m.
    pub distance_m: f64,
    /// Angle of the probe from the standard plane pose, rad.
    pub angle_rad: f64,
    /// Offset of the kidney centroid from the image centre, mm.
    pub centroid_offset_mm: f64,
    /// True normal contact force, N.
    pub normal_force_n: f64,
    /// Control period whose command produced this sample (the episode's first sample: the
    /// period its first command will have).
    pub period: u64,
    /// That command's loop latency (tick published -> command at the sim), s; NaN for an
    /// episode's first sample, which no command produced.
    pub command_latency_s: f64,
}

impl TopicMessage for SampleMetaMsg {
    const TOPIC: &'static str = "sample";
}

/// What an [`EpisodeMsg`] announces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum EpisodeEvent {
    /// An episode starts; its first sample follows.
    Begin = 1,
    /// An episode ended; all its samples were published before.
    End = 2,
    /// The session is over; every node may finish.
    SessionEnd = 3,
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum Outcome {
    /// Still running.
    None = 0,
    /// Acceptable plane held with small actions for `policy.converge_steps` control steps.
    Converged = 1,
    /// `sim.max_episode_s` reached first.
    Timeout = 2,
}

impl Outcome {
    /// The outcome from its wire value (unknown values read as `None`).
    pub fn from_wire(v: u64) -> Self {
        match v {
            1 => Self::Converged,
            2 => Self::Timeout,
            _ => Self::None,
        }
    }

    /// The word written into the log's episode channel.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Converged => "converged",
            Self::Timeout => "timeout",
        }
    }
}

/// Episode boundaries and the session's end, with the episode's numbers.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("us::Episode")]
pub struct EpisodeMsg {
    /// [`EpisodeEvent`] as `u64`.
    pub event: u64,
    /// Episode index.
    pub index: u64,
    /// Sim time: first sample (begin) or last state (end), ns.
    pub time_ns: u64,
    /// Phantom seed.
    pub phantom_seed: u64,
    /// Start probe position in `base`, m.
    pub start_position: [f64; 3],
    /// Start probe orientation in `base`, `[w, x, y, z]`.
    pub start_orientation: [f64; 4],
    /// [`Outcome`] as `u64` (end only).
    pub outcome: u64,
    /// Control steps executed (end only).
    pub steps: u64,
    /// Samples published (end only).
    pub samples: u64,
    /// Largest true normal contact force on any servo tick, N (end only).
    pub peak_force_n: f64,
    /// Final distance from the standard plane, m (end only).
    pub final_distance_m: f64,
    /// Final angle from the standard plane, rad (end only).
    pub final_angle_rad: f64,
    /// Servo ticks the hard force limit overrode the controller (end only).
    pub force_limit_ticks: u64,
}

impl TopicMessage for EpisodeMsg {
    const TOPIC: &'static str = "episode";
}

impl EpisodeMsg {
    /// The event; unknown values are an error naming them.
    pub fn event(&self) -> anyhow::Result<EpisodeEvent> {
        Ok(match self.event {
            1 => EpisodeEvent::Begin,
            2 => EpisodeEvent::End,
            3 => EpisodeEvent::SessionEnd,
            v => anyhow::bail!("episode event {v} is unknown: expected 1, 2 or 3"),
        })
    }
}

/// The four nodes, by their command-line names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum NodeKind {
    /// Physics, servo controller, renderer: publishes the sensors.
    Sim,
    /// The policy: actions (and quality) from the sensors.
    Policy,
    /// The action gate: validation, deadline, hold/retract.
    Controller,
    /// Writes the session's MCAP log.
    Logger,
}

impl NodeKind {
    /// All nodes, in start order (the sim last, as it waits for the others).
    pub const ALL: [NodeKind; 4] = [
        NodeKind::Logger,
        NodeKind::Controller,
        NodeKind::Policy,
        NodeKind::Sim,
    ];

    /// The name used on the command line and for the iceoryx2 node.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sim => "sim",
            Self::Policy => "policy",
            Self::Controller => "controller",
            Self::Logger => "logger",
        }
    }
}

/// Proof that this is the only node of its role on a prefix (in its domain).
///
/// Two nodes of one role on one prefix would each answer every tick, or both
/// write every sample: the sessions corrupt each other silently. The claim is
/// the single notifier of the event service `<prefix>/role/<role>`: iceoryx2
/// registers ports atomically, so of two nodes starting at once exactly one
/// gets it, and a killed holder's claim goes with its node at the next
/// stale-node cleanup.
pub struct RoleLock {
    // Field order is drop order: the port before its node.
    _notifier: Notifier<ipc::Service>,
    _node: Node<ipc::Service>,
}

impl RoleLock {
    /// Claims `role` on `ipc`'s prefix; an error naming the prefix when a live node holds it.
    pub fn acquire(ipc: &IpcConfig, role: NodeKind) -> anyhow::Result<Self> {
        let name = ipc.service_name(&format!("role/{}", role.name()))?;
        // A claim left by a killed process is released here, not refused.
        cleanup_stale_nodes(ipc)?;
        let iox = |what: &str, e: &dyn std::fmt::Debug| {
            anyhow::anyhow!("iceoryx2 {what} failed for {name}: {e:?}")
        };
        let node = NodeBuilder::new()
            .name(
                &NodeName::new(&format!("us_{}_role", role.name()))
                    .map_err(|e| iox("node name", &e))?,
            )
            .config(&ipc.iceoryx_config()?)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| iox("node create", &e))?;
        let service = node
            .service_builder(&ServiceName::new(&name).map_err(|e| iox("service name", &e))?)
            .event()
            .max_notifiers(1)
            .open_or_create()
            .map_err(|e| iox("service open", &e))?;
        let notifier = match service.notifier_builder().create() {
            Ok(n) => n,
            Err(NotifierCreateError::ExceedsMaxSupportedNotifiers) => anyhow::bail!(
                "a {role} node is already running on prefix `{prefix}`{domain}: stop it, or give \
                 this session another --prefix",
                role = role.name(),
                prefix = ipc.prefix,
                domain = ipc
                    .domain
                    .as_deref()
                    .map(|d| format!(" (domain `{d}`)"))
                    .unwrap_or_default(),
            ),
            Err(e) => return Err(iox("role claim", &e)),
        };
        Ok(Self {
            _notifier: notifier,
            _node: node,
        })
    }
}

/// A flag every node loop checks, so a session can be stopped from outside (or on error).
#[derive(Clone, Debug, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A flag that is not raised.
    pub fn new() -> Self {
        Self::default()
    }

    /// Raises the flag.
    pub fn stop(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// True once raised.
    pub fn is_stopped(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// Control period in ns of a (validated) config.
pub fn control_period_ns(cfg: &Config) -> u64 {
    (1e9 / cfg.sim.control_rate_hz).round() as u64
}

/// Sample period in ns of a (validated) config.
pub fn sample_period_ns(cfg: &Config) -> u64 {
    (1e9 / cfg.sim.sample_rate_hz).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_values_round_trip_and_unknown_ones_are_named() {
        for k in [
            CommandKind::Fresh,
            CommandKind::HoldLate,
            CommandKind::HoldRejected,
            CommandKind::Retract,
        ] {
            assert_eq!(CommandKind::from_wire(k as u64).unwrap(), k);
        }
        let err = CommandKind::from_wire(7).unwrap_err().to_string();
        assert!(err.contains('7'), "{err}");
        let e = EpisodeMsg {
            event: 9,
            ..EpisodeMsg::default()
        };
        assert!(e.event().unwrap_err().to_string().contains('9'));
        assert_eq!(Outcome::from_wire(1).as_str(), "converged");
        assert_eq!(Outcome::from_wire(2).as_str(), "timeout");
    }

    #[test]
    fn periods_follow_the_config_rates() {
        let cfg = Config::default();
        assert_eq!(control_period_ns(&cfg), 500_000_000);
        assert_eq!(sample_period_ns(&cfg), 100_000_000);
    }
}
