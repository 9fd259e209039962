//! The sim node: owns the [`Env`] (physics, servo-rate force-limited
//! controller, renderer) and publishes every sample tick's sensors; per
//! control period it executes the controller node's command.
//!
//! Images are rendered by the env straight into a loaned iceoryx2 sample
//! ([`Env::step_rendering_into`] + [`ImagePublisher::publish_with`]): the env
//! keeps no image of its own, nothing is copied between the renderer and
//! any subscriber.

use std::time::Instant;

use anyhow::{bail, Context};
use us_core::config::{Config, ScanSpec};
use us_core::controller::ActionStatus;
use us_core::{quat, Action, Sample};
use us_log::LatencyStats;
use us_sim::env::{Env, EnvError, StartPose};
use us_sim::metrics::{scan_metrics, ScanTrace};
use us_sim::scene::base_to_world;

use super::sample::{SampleMessages, SessionStamp};
use super::{
    sample_period_ns, CommandMsg, EpisodeEvent, EpisodeMsg, NodeKind, Outcome, RoleLock,
    SampleMetaMsg, StopFlag, TickMsg, PEER_TIMEOUT, QUALITY_ACCEPTABLE, SMALL_ROTATION_RAD,
    SMALL_TRANSLATION_M,
};
use crate::ipc::{
    ImagePublisher, IpcConfig, IpcNode, JointStateMsg, ProbePoseMsg, PublishError, QualityMsg,
    TopicPublisher, TopicSubscriber, WrenchMsg,
};

/// Nodes that must subscribe to the episode topic before the sim starts
/// (policy, controller, logger; each opens that subscriber last, so its
/// other ports exist by then).
pub const PEERS: usize = 3;

/// The evaluation's view of one scan: its metrics (`us_sim::metrics`, the definition Python's
/// evaluation uses too), the per-step traces they came from, and every commanded action.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ScanSummary {
    /// Success as the scan's judgement defines it (breath held: an acceptable state reached
    /// and held to the end of the scan).
    pub success: bool,
    /// `held_to_end`, `last_cycle` (free breathing) or `during_hold` (breath-hold protocol).
    pub judgement: &'static str,
    /// RMS distance from the moving plane over the judged steps, m (`null`: breath held).
    pub tracking_rms_m: Option<f64>,
    /// q rose above 0.8 and later fell below 0.2.
    pub overshoot: bool,
    /// First step (1-based) of the final, held run of acceptable states.
    pub steps_to_target: Option<usize>,
    /// First step (1-based) with an acceptable state.
    pub first_acceptable_step: Option<usize>,
    /// Final centroid offset, mm.
    pub final_centroid_offset_mm: f64,
    /// Why it failed (`null`: it succeeded).
    pub failure: Option<&'static str>,
    /// `along` or `across` the image plane: where the target lay at the start.
    pub start_direction: &'static str,
    /// `+x`, `-x`, `+y` or `-y`.
    pub start_side: &'static str,
    /// Distance from the standard plane at the start, m.
    pub start_distance_m: f64,
    /// The standard position in the probe frame at the start, m.
    pub start_target_in_probe_m: [f64; 3],
    /// Per step: the action the controller commanded (the policy's own when fresh).
    pub actions: Vec<[f64; 7]>,
    /// Per step: the command's kind (`fresh`, `hold_late`, `hold_rejected`, `retract`).
    pub command_kinds: Vec<&'static str>,
    /// Per step: the ground-truth label after it.
    pub acceptable_trace: Vec<bool>,
    /// q of every observation the policy acted on (empty without a quality network).
    pub q_trace: Vec<f64>,
    /// Per step: largest true normal force, N.
    pub force_trace: Vec<f64>,
    /// Per step: distance from the standard plane after it, m.
    pub distance_trace: Vec<f64>,
    /// Per step: the kidney's section in the image after it (fraction of the standard plane's).
    pub visible_trace: Vec<f64>,
    /// Per step: fraction of the probe face in contact after it.
    pub contact_trace: Vec<f64>,
    /// Per step: the patient held their breath after it.
    pub breath_held_trace: Vec<bool>,
}

impl ScanSummary {
    fn new(trace: ScanTrace, actions: Vec<[f64; 7]>, kinds: Vec<&'static str>) -> Self {
        let m = scan_metrics(&trace);
        Self {
            success: m.success,
            judgement: m.judgement,
            tracking_rms_m: m.tracking_rms_m,
            overshoot: m.overshoot,
            steps_to_target: m.steps_to_target,
            first_acceptable_step: m.first_acceptable_step,
            final_centroid_offset_mm: m.final_centroid_offset_mm,
            failure: m.failure.map(|f| f.as_str()),
            start_direction: m.start_direction,
            start_side: m.start_side,
            start_distance_m: trace.start_distance_m,
            start_target_in_probe_m: trace.start_target_in_probe_m,
            actions,
            command_kinds: kinds,
            acceptable_trace: trace.acceptable,
            q_trace: trace.q,
            force_trace: trace.force_n,
            distance_trace: trace.distance_m,
            visible_trace: trace.visible,
            contact_trace: trace.contact,
            breath_held_trace: trace.breath_held,
        }
    }
}

/// How one episode went, as the sim saw it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EpisodeReport {
    /// Episode index.
    pub index: u32,
    /// Phantom seed.
    pub phantom_seed: u64,
    /// Seed of the sampled start pose (unused when the scan gave an explicit one).
    pub start_seed: u64,
    /// Probe position in `base` at the start, m.
    pub start_position: [f64; 3],
    /// Probe orientation in `base` at the start, `[w, x, y, z]`.
    pub start_orientation: [f64; 4],
    /// `converged` or `timeout`.
    pub outcome: String,
    /// Control steps executed.
    pub steps: u64,
    /// Samples published (the first at reset included).
    pub samples: u64,
    /// Sim time of the episode, s.
    pub sim_s: f64,
    /// Final distance from the standard plane, m.
    pub final_distance_m: f64,
    /// Final angle from the standard plane, rad.
    pub final_angle_rad: f64,
    /// Largest true normal force on any servo tick, N.
    pub peak_force_n: f64,
    /// Servo ticks during which the hard force limit overrode the controller.
    pub force_limit_ticks: u64,
    /// The evaluation's metrics and traces of this scan.
    pub scan: ScanSummary,
}

/// What the sim did over the session.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SimReport {
    /// Per episode.
    pub episodes: Vec<EpisodeReport>,
    /// Messages published on all topics.
    pub messages: u64,
    /// Commands received by kind: fresh, hold (late), hold (rejected), retract.
    pub commands: [u64; 4],
    /// Wall time of the episodes, s.
    pub wall_s: f64,
    /// Sim time over wall time.
    pub real_time_factor: f64,
    /// Wall time from each control tick's publication to its command's arrival at the sim
    /// (the policy's inference, the gate and both IPC hops), s.
    pub loop_latency: LatencyStats,
}

/// The per-sample publishers.
struct Outputs {
    images: ImagePublisher,
    poses: TopicPublisher<ProbePoseMsg>,
    wrenches: TopicPublisher<WrenchMsg>,
    joints: TopicPublisher<JointStateMsg>,
    meta: TopicPublisher<SampleMetaMsg>,
    sequence: u64,
    messages: u64,
}

impl Outputs {
    /// Publishes one sample: its image, rendered by `render` into the loan, then its
    /// messages (pose, wrench, joints, meta).
    fn publish(
        &mut self,
        sample: &Sample,
        stamp: SessionStamp,
        render: impl FnOnce(&mut [u8]) -> Result<(), EnvError>,
    ) -> anyhow::Result<()> {
        let t = stamp.offset_ns + sample.time_ns;
        self.images.publish_with(t, render).map_err(|e| match e {
            PublishError::Render(e) => anyhow::Error::new(e).context("rendering into the loan"),
            PublishError::Ipc(e) => anyhow::Error::new(e),
        })?;
        let m = SampleMessages::new(sample, self.sequence, stamp)?;
        self.poses.publish(m.pose)?;
        self.wrenches.publish(m.wrench)?;
        self.joints.publish(m.joints)?;
        self.meta.publish(m.meta)?;
        self.sequence += 1;
        self.messages += 5;
        Ok(())
    }
}

/// The running episode.
struct Episode {
    index: u32,
    phantom_seed: u64,
    start_seed: u64,
    trace: ScanTrace,
    actions: Vec<[f64; 7]>,
    kinds: Vec<&'static str>,
    start_position: [f64; 3],
    start_orientation: [f64; 4],
    offset_ns: u64,
    steps: u64,
    samples: u64,
    peak_force_n: f64,
    settled: u32,
    last_sample_ns: u64,
}

/// The sim node (see the module docs).
pub struct SimNode {
    cfg: Config,
    env: Env,
    out: Outputs,
    ticks: TopicPublisher<TickMsg>,
    episodes: TopicPublisher<EpisodeMsg>,
    commands: TopicSubscriber<CommandMsg>,
    quality: TopicSubscriber<QualityMsg>,
    period: u64,
    next_offset_ns: u64,
    latest_q: Option<(u64, f64)>,
    episode: Option<Episode>,
    report: SimReport,
    tick_sent: Option<Instant>,
    latencies: Vec<f64>,
    /// The latency of the command `step` is about to execute (set by `wait_command`).
    command_latency_s: Option<f64>,
    // Last: the ports above must be dropped before their node.
    node: IpcNode,
    // After the node: the role is released once every port of it is gone.
    _role: RoleLock,
}

/// True when the executed action is small enough to count as holding still.
pub fn is_small(a: &Action, orientation: [f64; 4]) -> bool {
    let dp = nalgebra::Vector3::from(a.dp).norm();
    let angle = match (
        quat::from_wxyz(orientation),
        quat::apply_delta(orientation, a.d_o).and_then(quat::from_wxyz),
    ) {
        (Some(o), Some(o2)) => o.angle_to(&o2),
        _ => f64::INFINITY,
    };
    dp <= SMALL_TRANSLATION_M && angle <= SMALL_ROTATION_RAD
}

impl SimNode {
    /// Builds the env for `cfg` and opens the sim's ports under `ipc`.
    pub fn new(cfg: &Config, ipc: &IpcConfig) -> anyhow::Result<Self> {
        let role = RoleLock::acquire(ipc, NodeKind::Sim)?;
        let mut env = Env::new(cfg).context("building the env")?;
        // The env renders only into loaned samples (step_rendering_into / render_into).
        env.set_render_images(false);
        let node = IpcNode::open(ipc, "us_sim")?;
        let out = Outputs {
            images: node.image_publisher()?,
            poses: node.publisher()?,
            wrenches: node.publisher()?,
            joints: node.publisher()?,
            meta: node.publisher()?,
            sequence: 0,
            messages: 0,
        };
        Ok(Self {
            cfg: cfg.clone(),
            env,
            out,
            ticks: node.publisher()?,
            episodes: node.publisher()?,
            commands: node.subscriber()?,
            quality: node.subscriber()?,
            period: 0,
            next_offset_ns: 0,
            latest_q: None,
            episode: None,
            report: SimReport::default(),
            tick_sent: None,
            latencies: Vec::new(),
            command_latency_s: None,
            node,
            _role: role,
        })
    }

    /// Waits until the other nodes have opened their ports.
    pub fn wait_for_peers(&self, peers: usize, stop: &StopFlag) -> anyhow::Result<()> {
        let start = Instant::now();
        while self.episodes.subscriber_count() < peers {
            if stop.is_stopped() {
                bail!("stopped while waiting for the other nodes");
            }
            if start.elapsed() > PEER_TIMEOUT {
                bail!(
                    "only {} of {peers} nodes (policy, controller, logger) subscribed to {} \
                     within {PEER_TIMEOUT:?}: start them with `us-runtime node NAME` on the same prefix",
                    self.episodes.subscriber_count(),
                    self.episodes.service_name()
                );
            }
            self.node.wait(super::POLL);
        }
        Ok(())
    }

    /// The control period whose command the sim waits for.
    pub fn period(&self) -> u64 {
        self.period
    }

    /// The env (read-only: pose, errors, controller counters).
    pub fn env(&self) -> &Env {
        &self.env
    }

    /// Starts episode `index`: reset, announce, publish the first sample and ask for an action.
    pub fn begin_episode(&mut self, index: u32) -> anyhow::Result<()> {
        let (phantom_seed, start_seed) = self.scan_seeds(index);
        let start = self.scan_start(index, start_seed)?;
        let obs = self
            .env
            .reset(phantom_seed, start)
            .with_context(|| format!("resetting episode {index}"))?;
        let offset_ns = self.next_offset_ns;
        self.publish_episode(EpisodeMsg {
            event: EpisodeEvent::Begin as u64,
            index: u64::from(index),
            time_ns: offset_ns + obs.time_ns,
            phantom_seed,
            start_position: obs.position,
            start_orientation: obs.orientation,
            ..EpisodeMsg::default()
        })?;
        let sample = self.env.sample();
        let stamp = SessionStamp {
            offset_ns,
            episode: u64::from(index),
            period: self.period,
            command_latency_s: f64::NAN,
        };
        let env = &mut self.env;
        self.out
            .publish(&sample, stamp, |buf| env.render_into(buf))?;
        let errors = self.env.errors();
        let trace = ScanTrace {
            start_distance_m: errors.distance_m,
            start_target_in_probe_m: self.env.target_in_probe_m(),
            judgement: self.env.judgement(),
            ..ScanTrace::default()
        };
        self.episode = Some(Episode {
            index,
            phantom_seed,
            start_seed,
            trace,
            actions: Vec::new(),
            kinds: Vec::new(),
            start_position: obs.position,
            start_orientation: obs.orientation,
            offset_ns,
            steps: 0,
            samples: 1,
            peak_force_n: sample.normal_force_n,
            settled: 0,
            last_sample_ns: offset_ns + sample.time_ns,
        });
        self.latest_q = None;
        self.publish_tick()
    }

    /// The phantom and start seed of episode `index`: the listed scan, else the seed stream
    /// the recorder uses.
    pub fn scan_seeds(&self, index: u32) -> (u64, u64) {
        match self.cfg.policy.scans.get(index as usize) {
            Some(s) => (s.phantom_seed, s.start_seed),
            None => {
                let (p, s, _) = us_record::demo_seeds(&self.cfg, self.cfg.sim.seed, index);
                (p, s)
            }
        }
    }

    /// Where episode `index` starts: the listed scan's explicit pose (in `base`), else the
    /// pose drawn from `start_seed`.
    fn scan_start(&self, index: u32, start_seed: u64) -> anyhow::Result<StartPose> {
        let Some((p, o)) = self
            .cfg
            .policy
            .scans
            .get(index as usize)
            .and_then(ScanSpec::start_pose)
        else {
            return Ok(StartPose::Sampled { seed: start_seed });
        };
        let in_base = quat::pose(p, o).with_context(|| {
            format!(
                "policy.scans[{index}] start pose {p:?} {o:?}: expected a finite position and a \
                 unit quaternion [w, x, y, z]"
            )
        })?;
        Ok(StartPose::InWorld(base_to_world(&in_base)))
    }

    fn publish_episode(&mut self, msg: EpisodeMsg) -> anyhow::Result<()> {
        self.episodes.publish(msg)?;
        self.out.messages += 1;
        Ok(())
    }

    fn publish_tick(&mut self) -> anyhow::Result<()> {
        let ep = self.episode.as_ref().context("no episode is running")?;
        self.ticks.publish(TickMsg {
            time_ns: ep.last_sample_ns,
            period: self.period,
            episode: u64::from(ep.index),
            episode_start_ns: ep.offset_ns,
            phantom_seed: ep.phantom_seed,
        })?;
        self.tick_sent = Some(Instant::now());
        self.out.messages += 1;
        Ok(())
    }

    /// Waits for the controller's command for the current period.
    pub fn wait_command(&mut self, stop: &StopFlag) -> anyhow::Result<CommandMsg> {
        let start = Instant::now();
        loop {
            while let Some(c) = self.commands.receive()? {
                if c.period == self.period {
                    if let Some(t) = self.tick_sent.take() {
                        let latency = t.elapsed().as_secs_f64();
                        self.latencies.push(latency);
                        self.command_latency_s = Some(latency);
                    }
                    return Ok(c);
                }
            }
            if stop.is_stopped() {
                bail!(
                    "stopped while waiting for the command of period {}",
                    self.period
                );
            }
            if start.elapsed() > PEER_TIMEOUT {
                bail!(
                    "no command for control period {} from the controller node within {:?}: \
                     is `us-runtime node controller` running on the same prefix?",
                    self.period,
                    PEER_TIMEOUT
                );
            }
            self.node.wait(super::POLL);
        }
    }

    /// Executes `cmd` over one control period, publishing every sample;
    /// returns the episode's report when it ended (converged or timeout).
    pub fn step(&mut self, cmd: &CommandMsg) -> anyhow::Result<Option<EpisodeReport>> {
        if cmd.period != self.period {
            bail!(
                "command for period {} arrived while period {} runs",
                cmd.period,
                self.period
            );
        }
        let kind = super::CommandKind::from_wire(cmd.kind)?;
        self.report.commands[kind as usize] += 1;
        let action = Action::from_array(cmd.action);
        let Self {
            env, out, episode, ..
        } = self;
        let ep = episode.as_mut().context("step without an episode")?;
        let orientation_before = quat::to_wxyz(&env.probe_in_base().rotation);
        let stamp = SessionStamp {
            offset_ns: ep.offset_ns,
            episode: u64::from(ep.index),
            period: self.period,
            command_latency_s: self.command_latency_s.take().unwrap_or(f64::NAN),
        };
        let mut failure: Option<anyhow::Error> = None;
        // Each sample goes out inside the step, as its tick is rendered into the loan.
        let r = env
            .step_rendering_into(&action, |sample, img| {
                if failure.is_some() {
                    return;
                }
                match out.publish(sample, stamp, |buf| img.render_into(buf)) {
                    Ok(()) => {
                        ep.last_sample_ns = ep.offset_ns + sample.time_ns;
                        ep.samples += 1;
                    }
                    Err(e) => failure = Some(e),
                }
            })
            .context("stepping the env")?;
        if let Some(e) = failure {
            return Err(e);
        }
        self.period += 1;
        ep.steps += 1;
        ep.peak_force_n = ep.peak_force_n.max(r.max_normal_force_n);
        while let Some(q) = self.quality.receive()? {
            self.latest_q = Some((q.time_ns, q.quality));
        }
        // The q of the observation this step acted on (published before its action).
        if let Some((_, q)) = self.latest_q.filter(|(t, _)| *t == cmd.time_ns) {
            ep.trace.q.push(q);
        }
        ep.actions.push(cmd.action);
        ep.kinds.push(kind.as_str());
        ep.trace.acceptable.push(r.acceptable);
        ep.trace.force_n.push(r.max_normal_force_n);
        ep.trace.distance_m.push(r.errors.distance_m);
        ep.trace.visible.push(r.errors.kidney_visible_fraction);
        ep.trace.breath_held.push(self.env.breath_held());
        ep.trace
            .contact
            .push(self.env.contact_state().contact_fraction);
        let q_ok = self
            .latest_q
            .is_some_and(|(t, q)| t == cmd.time_ns && q >= QUALITY_ACCEPTABLE);
        let small = is_small(&r.outcome.executed, orientation_before);
        let accepted =
            r.outcome.status == ActionStatus::Accepted || r.outcome.status == ActionStatus::Clamped;
        ep.settled = if (r.acceptable || q_ok) && small && accepted {
            ep.settled + 1
        } else {
            0
        };
        let converged = ep.settled >= self.cfg.policy.converge_steps;
        let outcome = if converged && (self.cfg.policy.stop_when_converged || r.done) {
            Outcome::Converged
        } else if r.done {
            Outcome::Timeout
        } else {
            return self.publish_tick().map(|()| None);
        };
        let mut ep = self.episode.take().expect("checked above");
        let counters = *self.env.controller().counters();
        ep.trace.final_distance_m = r.errors.distance_m;
        ep.trace.final_angle_rad = r.errors.angle_rad;
        ep.trace.final_centroid_offset_mm = r.errors.centroid_offset_mm();
        let scan = ScanSummary::new(ep.trace, ep.actions, ep.kinds);
        let report = EpisodeReport {
            index: ep.index,
            phantom_seed: ep.phantom_seed,
            start_seed: ep.start_seed,
            start_position: ep.start_position,
            start_orientation: ep.start_orientation,
            outcome: outcome.as_str().into(),
            steps: ep.steps,
            samples: ep.samples,
            sim_s: self.env.time_s(),
            final_distance_m: r.errors.distance_m,
            final_angle_rad: r.errors.angle_rad,
            peak_force_n: ep.peak_force_n,
            force_limit_ticks: counters.force_limit_ticks,
            scan,
        };
        self.publish_episode(EpisodeMsg {
            event: EpisodeEvent::End as u64,
            index: u64::from(ep.index),
            time_ns: ep.last_sample_ns,
            phantom_seed: ep.phantom_seed,
            start_position: ep.start_position,
            start_orientation: ep.start_orientation,
            outcome: outcome as u64,
            steps: ep.steps,
            samples: ep.samples,
            peak_force_n: ep.peak_force_n,
            final_distance_m: r.errors.distance_m,
            final_angle_rad: r.errors.angle_rad,
            force_limit_ticks: counters.force_limit_ticks,
        })?;
        // As the recorder: the next episode starts one sample period after this one's last state.
        self.next_offset_ns = ep.last_sample_ns + sample_period_ns(&self.cfg);
        self.report.episodes.push(report.clone());
        Ok(Some(report))
    }

    /// Announces the end of the session to every node.
    pub fn end_session(&mut self) -> anyhow::Result<()> {
        self.publish_episode(EpisodeMsg {
            event: EpisodeEvent::SessionEnd as u64,
            time_ns: self.next_offset_ns,
            ..EpisodeMsg::default()
        })
    }

    /// Runs the session's episodes (`policy.scans`, or `policy.episodes` of the seed stream)
    /// in lockstep with the controller, then ends the session.
    pub fn run(mut self, stop: &StopFlag, peers: usize) -> anyhow::Result<SimReport> {
        self.wait_for_peers(peers, stop)?;
        let started = Instant::now();
        let mut sim_s = 0.0;
        let result = (|| -> anyhow::Result<()> {
            for k in 0..self.cfg.policy.episode_count() {
                self.begin_episode(k)?;
                loop {
                    let cmd = self.wait_command(stop)?;
                    if let Some(r) = self.step(&cmd)? {
                        sim_s += r.sim_s;
                        break;
                    }
                }
            }
            Ok(())
        })();
        // Ending the session also on failure lets the other nodes finish instead of timing out.
        let ended = self.end_session();
        result?;
        ended?;
        self.report.wall_s = started.elapsed().as_secs_f64();
        self.report.real_time_factor = sim_s / self.report.wall_s.max(1e-9);
        self.report.messages = self.out.messages;
        self.report.loop_latency = LatencyStats::of(&self.latencies);
        Ok(self.report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOWN: [f64; 4] = [0.0, 1.0, 0.0, 0.0];

    #[test]
    fn small_means_under_a_millimetre_and_a_degree() {
        assert!(is_small(&Action::default(), DOWN));
        let mut a = Action {
            dp: [0.0009, 0.0, 0.0],
            ..Action::default()
        };
        assert!(is_small(&a, DOWN));
        a.dp = [0.0011, 0.0, 0.0];
        assert!(!is_small(&a, DOWN));
        // 2 deg about x, as an element-wise quaternion change.
        let o = quat::from_wxyz(DOWN).unwrap();
        let turned = nalgebra::UnitQuaternion::from_euler_angles(2f64.to_radians(), 0.0, 0.0) * o;
        let b = Action {
            dp: [0.0; 3],
            d_o: quat::delta(DOWN, quat::to_wxyz(&turned)),
        };
        assert!(!is_small(&b, DOWN));
        let nan = Action {
            dp: [0.0; 3],
            d_o: [f64::NAN; 4],
        };
        assert!(!is_small(&nan, DOWN), "an unreadable rotation is not small");
    }
}
