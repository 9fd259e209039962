//! The policy node: on every control tick it assembles the observation the
//! tick names (image, orientation, wrench; position too, for a simulated
//! sonographer who sees the probe) and publishes the [`PolicySource`]'s
//! action, and the state quality q when the source has a quality network.
//!
//! The node forwards whatever the source returns, NaN included: validating
//! actions is the controller's job (one gate for every policy, trusted or not).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use nalgebra::{Isometry3, Translation3};
use us_core::config::Config;
use us_core::{quat, Action, Observation};
use us_sim::ground_truth::standard_plane;
use us_sim::phantom::{Breathing, Phantom};
use us_sim::scene::world_to_base;
use us_sim::sonographer::Sonographer;

use super::{EpisodeEvent, EpisodeMsg, NodeKind, RoleLock, StopFlag, TickMsg, PEER_TIMEOUT, POLL};
use crate::ipc::{
    ActionMsg, ImageSample, ImageSubscriber, IpcConfig, IpcNode, ProbePoseMsg, QualityMsg,
    TopicPublisher, TopicSubscriber, WrenchMsg,
};

/// Where actions come from: the simulated sonographer, a trained network, or a test double.
pub trait PolicySource: Send {
    /// A new episode starts with `tick` (its phantom and start time).
    fn begin_episode(&mut self, tick: &TickMsg) -> anyhow::Result<()>;
    /// The action for `obs` (`episode_s`: time since the episode began, s).
    fn act(&mut self, obs: &Observation, episode_s: f64) -> anyhow::Result<Action>;
    /// State quality q(s) in [0, 1], when the source has a quality network.
    fn quality(&mut self, _obs: &Observation) -> anyhow::Result<Option<f64>> {
        Ok(None)
    }
}

/// The simulated sonographer of `us_sim`, seeded per episode as the recorder seeds it.
pub struct SonographerSource {
    cfg: Config,
    phantom: Option<Phantom>,
    hand: Option<Sonographer>,
}

impl SonographerSource {
    /// A sonographer for the run `cfg`.
    pub fn new(cfg: &Config) -> Self {
        Self {
            cfg: cfg.clone(),
            phantom: None,
            hand: None,
        }
    }
}

impl PolicySource for SonographerSource {
    fn begin_episode(&mut self, tick: &TickMsg) -> anyhow::Result<()> {
        let index = u32::try_from(tick.episode).context("episode index exceeds u32")?;
        let (_, _, hand_seed) = us_record::demo_seeds(&self.cfg, self.cfg.sim.seed, index);
        if self.phantom.as_ref().map(|p| p.seed()) != Some(tick.phantom_seed) {
            let breathing = Breathing::for_patient(&self.cfg.phantom, tick.phantom_seed)?;
            self.phantom = Some(Phantom::from_seed(tick.phantom_seed, breathing));
        }
        // Its action spans one sample interval, as a trained policy's does
        // (executed over one control period by the controller).
        self.hand = Some(Sonographer::at_sample_rate(
            &self.cfg.sonographer,
            self.cfg.sim.sample_rate_hz,
            hand_seed,
        ));
        Ok(())
    }

    fn act(&mut self, obs: &Observation, episode_s: f64) -> anyhow::Result<Action> {
        let (Some(phantom), Some(hand)) = (&self.phantom, &mut self.hand) else {
            anyhow::bail!("sonographer asked to act before begin_episode");
        };
        let rot = quat::from_wxyz(obs.orientation).with_context(|| {
            format!("orientation {:?} is not a unit quaternion", obs.orientation)
        })?;
        let probe = Isometry3::from_parts(Translation3::from(obs.position), rot);
        let target = world_to_base(&standard_plane(phantom, episode_s));
        Ok(hand.action_for(&probe, &target))
    }
}

/// A trained policy network (and optionally the state-quality network), run by `us_infer`.
pub struct OnnxSource {
    policy: us_infer::PolicyNetwork,
    quality: Option<us_infer::QualityNetwork>,
}

/// The sidecar `us-train export` writes next to a graph: `x.onnx` -> `x.json`.
pub fn sidecar_of(onnx: &Path) -> PathBuf {
    onnx.with_extension("json")
}

impl OnnxSource {
    /// Loads `policy_onnx` and, unless `quality_onnx` is empty, the quality
    /// network, each with its `.json` sidecar next to it.
    pub fn load(policy_onnx: &Path, quality_onnx: Option<&Path>) -> anyhow::Result<Self> {
        let policy = us_infer::PolicyNetwork::load(policy_onnx, sidecar_of(policy_onnx))
            .with_context(|| format!("loading the policy network {}", policy_onnx.display()))?;
        let quality = quality_onnx
            .map(|q| {
                us_infer::QualityNetwork::load(q, sidecar_of(q))
                    .with_context(|| format!("loading the quality network {}", q.display()))
            })
            .transpose()?;
        Ok(Self { policy, quality })
    }
}

impl PolicySource for OnnxSource {
    fn begin_episode(&mut self, _tick: &TickMsg) -> anyhow::Result<()> {
        // A policy with memory starts every scan from an empty one, as in Python's evaluation.
        self.policy
            .reset()
            .context("resetting the policy network's memory")
    }

    fn act(&mut self, obs: &Observation, _episode_s: f64) -> anyhow::Result<Action> {
        match self.policy.act(obs) {
            Ok(a) => Ok(a),
            // A diverged output goes to the gate as NaN, to be rejected and counted there.
            Err(us_infer::InferError::NonFinite { .. }) => Ok(Action::from_array([f64::NAN; 7])),
            Err(e) => Err(e).context("running the policy network"),
        }
    }

    fn quality(&mut self, obs: &Observation) -> anyhow::Result<Option<f64>> {
        let Some(q) = &mut self.quality else {
            return Ok(None);
        };
        match q.score(obs) {
            Ok(v) => Ok(Some(v)),
            // No usable q for this state: the sim then judges convergence by the label alone.
            Err(us_infer::InferError::NonFinite { .. })
            | Err(us_infer::InferError::OutOfRange { .. }) => Ok(None),
            Err(e) => Err(e).context("running the quality network"),
        }
    }
}

/// The source `policy.kind` names (`onnx`: `policy.policy_onnx`, and
/// `policy.quality_onnx` unless it is empty).
pub fn source_for(cfg: &Config) -> anyhow::Result<Box<dyn PolicySource>> {
    match cfg.policy.kind.as_str() {
        "sonographer" => Ok(Box::new(SonographerSource::new(cfg))),
        "onnx" => {
            let quality =
                (!cfg.policy.quality_onnx.is_empty()).then(|| Path::new(&cfg.policy.quality_onnx));
            Ok(Box::new(OnnxSource::load(
                Path::new(&cfg.policy.policy_onnx),
                quality,
            )?))
        }
        other => {
            anyhow::bail!("policy.kind {other:?} is unknown: expected \"sonographer\" or \"onnx\"")
        }
    }
}

/// What the policy node did over the session.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct PolicyReport {
    /// Actions published.
    pub actions: u64,
    /// Ticks skipped because a newer one was already waiting (the source was too slow).
    pub skipped_ticks: u64,
    /// Quality values published.
    pub qualities: u64,
    /// Mean wall time of one `act`, s.
    pub mean_act_s: f64,
}

/// The policy node (see the module docs).
pub struct PolicyNode {
    source: Box<dyn PolicySource>,
    ticks: TopicSubscriber<TickMsg>,
    images: ImageSubscriber,
    poses: TopicSubscriber<ProbePoseMsg>,
    wrenches: TopicSubscriber<WrenchMsg>,
    actions: TopicPublisher<ActionMsg>,
    quality: TopicPublisher<QualityMsg>,
    episodes: TopicSubscriber<EpisodeMsg>,
    image: Option<ImageSample>,
    pose: Option<ProbePoseMsg>,
    wrench: Option<WrenchMsg>,
    episode: Option<u64>,
    act_s: f64,
    report: PolicyReport,
    node: IpcNode,
    // After the node: the role is released once every port of it is gone.
    _role: RoleLock,
}

impl PolicyNode {
    /// Opens the policy's ports under `ipc`, acting with `source`.
    pub fn new(ipc: &IpcConfig, source: Box<dyn PolicySource>) -> anyhow::Result<Self> {
        let role = RoleLock::acquire(ipc, NodeKind::Policy)?;
        let node = IpcNode::open(ipc, "us_policy")?;
        Ok(Self {
            source,
            ticks: node.subscriber()?,
            images: node.image_subscriber()?,
            poses: node.subscriber()?,
            wrenches: node.subscriber()?,
            actions: node.publisher()?,
            quality: node.publisher()?,
            // Last: the sim starts once this exists (see sim::PEERS).
            episodes: node.subscriber()?,
            image: None,
            pose: None,
            wrench: None,
            episode: None,
            act_s: 0.0,
            report: PolicyReport::default(),
            node,
            _role: role,
        })
    }

    fn update_sensors(&mut self) -> anyhow::Result<()> {
        while let Some(s) = self.images.receive()? {
            // Replacing drops (returns) the older sample: at most two are borrowed.
            self.image = Some(s);
        }
        if let Some(p) = self.poses.latest()? {
            self.pose = Some(p);
        }
        if let Some(w) = self.wrenches.latest()? {
            self.wrench = Some(w);
        }
        Ok(())
    }

    /// The observation at `time_ns`, if all its sensors have arrived.
    fn observation(&self, time_ns: u64) -> Option<Observation> {
        let (img, pose, wrench) = (self.image.as_ref()?, self.pose?, self.wrench?);
        if img.header().time_ns != time_ns || pose.time_ns != time_ns || wrench.time_ns != time_ns {
            return None;
        }
        Some(Observation {
            time_ns,
            image: img.pixels().to_vec(),
            orientation: pose.orientation,
            wrench: wrench.wrench,
            position: pose.position,
        })
    }

    /// Answers `tick`: publishes the source's action (and quality) for its observation.
    pub fn answer(&mut self, tick: &TickMsg) -> anyhow::Result<()> {
        // The sensors were published before the tick; a peer process may still be delivering.
        let start = Instant::now();
        let obs = loop {
            self.update_sensors()?;
            if let Some(o) = self.observation(tick.time_ns) {
                break o;
            }
            if start.elapsed() > PEER_TIMEOUT {
                anyhow::bail!(
                    "the sensors of tick {} (t = {} ns) never arrived",
                    tick.period,
                    tick.time_ns
                );
            }
            self.node.wait(POLL);
        };
        if self.episode != Some(tick.episode) {
            self.source.begin_episode(tick)?;
            self.episode = Some(tick.episode);
        }
        let episode_s = tick.time_ns.saturating_sub(tick.episode_start_ns) as f64 * 1e-9;
        let t0 = Instant::now();
        if let Some(q) = self.source.quality(&obs)? {
            self.quality
                .publish(QualityMsg::new(tick.time_ns, tick.period, q, None)?)?;
            self.report.qualities += 1;
        }
        let action = self.source.act(&obs, episode_s)?;
        self.act_s += t0.elapsed().as_secs_f64();
        // Raw, not ActionMsg::new: a non-finite action must reach the gate to be rejected there.
        self.actions.publish(ActionMsg {
            time_ns: tick.time_ns,
            sequence: tick.period,
            action: action.to_array(),
        })?;
        self.report.actions += 1;
        Ok(())
    }

    /// Answers the newest tick until the session ends (or `stop`).
    pub fn run(mut self, stop: &StopFlag) -> anyhow::Result<PolicyReport> {
        let mut idle = Instant::now();
        loop {
            if stop.is_stopped() {
                anyhow::bail!("policy stopped before the session ended");
            }
            let mut newest = None;
            while let Some(t) = self.ticks.receive()? {
                if newest.is_some() {
                    self.report.skipped_ticks += 1;
                }
                newest = Some(t);
            }
            if let Some(t) = newest {
                self.answer(&t)?;
                idle = Instant::now();
            }
            while let Some(e) = self.episodes.receive()? {
                if e.event()? == EpisodeEvent::SessionEnd {
                    self.report.mean_act_s = self.act_s / (self.report.actions.max(1) as f64);
                    return Ok(self.report);
                }
            }
            if newest.is_none() {
                if idle.elapsed() > PEER_TIMEOUT {
                    anyhow::bail!(
                        "no control tick from the sim for {PEER_TIMEOUT:?}: is `us-runtime node \
                         sim` running on the same prefix?"
                    );
                }
                self.update_sensors()?;
                self.node.wait(POLL);
            }
        }
    }
}
