//! The stepping environment: one patient, one robot, one probe.
//!
//! [`Env::step`] executes one action over one control period: per servo tick
//! (dt = 1 / `sim.servo_rate_hz`) the force-limited controller turns the
//! action and the last measured force into joint targets, FK gives the probe
//! in `base` and, through [`crate::scene::BASE_IN_WORLD`], in `world`, and the
//! contact model returns the wrench and the gel coupling. At every sample tick
//! (`sim.sample_rate_hz`) a [`Sample`] is taken for logging, with the
//! ground-truth label, and the B-mode image is rendered into the
//! env's one reusable buffer ([`Env::step`] renders only the last sample
//! tick's image, the one the observation shows: rendering is a pure function
//! of pose, time and coupling, so skipping the others changes no byte; a
//! caller of [`Env::step_with`] gets every tick's). The observation at the end of the period has
//! the current pose and wrench and the image of the last sample tick, and the
//! step's errors and label are those of that tick too: like a frame grabber,
//! imaging runs at the sample rate, however fast the control. The servo is
//! ideal: the arm is where its joint targets are.
//!
//! Deterministic given the config, the phantom seed, the start and the
//! actions; [`Env::snapshot`] / [`Env::restore`] continue bit-identically
//! (controller state, contact stick/slip and sensor-noise RNG, time).

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use us_core::config::{Config, ConfigError};
use us_core::controller::{
    axial_force_n, ActionOutcome, ActionStatus, CartesianController, ControllerCounters,
    ControllerError, ControllerState, Joints, ProbeKinematics,
};
use us_core::quat;
use us_core::robot::Robot;
use us_core::{Action, Label, Observation, Sample, IMAGE_SIZE};

use crate::contact::law::indentation_for_force_m;
use crate::contact::{
    ContactError, ContactModel, ContactSnapshot, ContactState, ProbeFace, SkinSurface,
};
use crate::ground_truth::{is_acceptable, standard_plane, Errors, GroundTruth};
use crate::phantom::{Breathing, Phantom, PhantomError};
use crate::scene::{base_to_world, world_to_base};
use crate::ultrasound::{RenderError, Renderer, IMAGE_PIXELS};

/// Smallest face fraction in contact for a usable image (label needs it).
pub const CONTACT_OK_FRACTION: f64 = 0.5;
/// Smallest normal force for a usable image (label needs it), N.
pub const CONTACT_OK_FORCE_N: f64 = 1.0;
/// Skin mesh resolution of the contact model over the phantom's skin patch (vertices per side).
pub const SKIN_MESH_VERTICES: (usize, usize) = (81, 61);
/// Servo ticks the contact settles at the start pose before time 0.
const SETTLE_TICKS: usize = 5;
/// Seed of the joint search for start poses: elbow up, wrist pointing down, base x towards the patient.
pub const HOME_JOINTS: Joints = [0.0, -1.3, 1.6, -1.87, -1.57, 0.0];

/// Why the env could not be built, reset, stepped or restored.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Breathing parameters the phantom does not support.
    #[error(transparent)]
    Phantom(#[from] PhantomError),
    /// The contact model rejected its inputs.
    #[error(transparent)]
    Contact(#[from] ContactError),
    /// A rate the controller cannot run at.
    #[error(transparent)]
    Controller(#[from] ControllerError),
    /// The renderer rejected its inputs.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// A start pose the arm cannot reach.
    #[error("start pose {0} is not reachable by the arm: expected a probe pose within the UR5e workspace")]
    Unreachable(String),
    /// A start pose or joint vector with a non-finite value.
    #[error("start {0} is not finite: expected finite metres, radians and a unit quaternion")]
    NonFiniteStart(String),
    /// `step` before `reset`.
    #[error("the env has no episode: call reset(phantom_seed, start) first")]
    NotReset,
    /// A snapshot taken under another config (the sections that differ).
    #[error(
        "the snapshot was taken by an env with another config (it differs in {0}): expected a \
         snapshot of an env with this env's config"
    )]
    SnapshotConfig(String),
}

/// Where an episode starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StartPose {
    /// Drawn from `seed`: probe on the skin 1-3 cm around the standard
    /// position, the standard orientation tilted by 1-5 deg, pressed to the
    /// indentation of the force setpoint.
    Sampled {
        /// Seed of the draw.
        seed: u64,
    },
    /// The probe frame at this pose in `world` (pressed into the skin by the caller's choice).
    InWorld(Isometry3<f64>),
    /// The arm at these joints, rad.
    Joints(Joints),
}

/// What one [`Env::step`] returns.
#[derive(Clone, Debug)]
pub struct StepResult {
    /// Observation at the end of the control period (image of the last sample tick).
    pub observation: Observation,
    /// Samples taken inside the period (at the sample rate).
    pub samples: Vec<Sample>,
    /// Ground-truth errors at the last sample tick.
    pub errors: Errors,
    /// Acceptable standard plane at the last sample tick.
    pub acceptable: bool,
    /// What the controller did with the action (executed, clamped action).
    pub outcome: ActionOutcome,
    /// Controller counters since reset.
    pub counters: ControllerCounters,
    /// Contact state at the end of the period.
    pub contact: ContactState,
    /// Largest true normal contact force on any servo tick of the period, N.
    pub max_normal_force_n: f64,
    /// Smallest true normal contact force on any servo tick of the period, N (with
    /// `max_normal_force_n`, how well the force loop held its setpoint over the period).
    pub min_normal_force_n: f64,
    /// Largest true compressive force along the probe axis on any servo tick of the period, N.
    pub max_axial_force_n: f64,
    /// The episode has reached `sim.max_episode_s`.
    pub done: bool,
}

/// One sample tick's image inside [`Env::step_rendering_into`]: renders it
/// into a caller's buffer; nothing else of the env is reachable through it.
pub struct SampleImage<'a> {
    env: &'a mut Env,
}

impl SampleImage<'_> {
    /// Renders this tick's B-mode image into `out` (`IMAGE_SIZE * IMAGE_SIZE` bytes, row 0 at the face).
    pub fn render_into(&mut self, out: &mut [u8]) -> Result<(), EnvError> {
        self.env.render_into(out)
    }
}

/// Which sample ticks of a control period [`Env::step_inner`] renders into the env's buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum RenderAt {
    /// Every one (a per-sample consumer sees each image).
    EverySample,
    /// Only the last (the observation's image).
    LastSample,
    /// None (images off, or the caller renders into its own buffer).
    Never,
}

/// Everything needed to continue an episode bit-identically.
#[derive(Clone, Debug)]
pub struct EnvSnapshot {
    // The config it was taken under: its state means nothing under another one.
    config: Config,
    phantom_seed: u64,
    controller: ControllerState,
    control_rate_hz: f64,
    contact: ContactSnapshot,
    episode: EpisodeState,
}

/// What an episode changes in the env besides the controller and the contact: the one value
/// that a snapshot copies (the robot, phantom, renderer and config stay as they are).
#[derive(Clone, Debug)]
struct EpisodeState {
    /// Servo ticks since the episode began.
    tick: u64,
    /// The last measured contact force, probe frame, N.
    force_in_probe: Vector3<f64>,
    /// Probe pose (base) at the last sample.
    last_sample_pose: Isometry3<f64>,
    /// Joints at the last sample.
    last_sample_joints: Joints,
    /// Translation and rotation clamps of the last action (0 or 1 each).
    last_clamps: (u32, u32),
    /// The last rendered B-mode frame.
    image: Vec<u8>,
    /// Ground-truth errors at the last sample.
    errors: Errors,
    /// Whether the last sample was an acceptable standard plane.
    acceptable: bool,
    /// What the controller did with the last action.
    last_outcome: ActionOutcome,
}

/// The stepping environment (see the module docs).
pub struct Env {
    cfg: Config,
    robot: Robot,
    controller: CartesianController,
    phantom: Phantom,
    ground_truth: GroundTruth,
    renderer: Renderer,
    contact: ContactModel,
    ft_in_probe: UnitQuaternion<f64>,
    render_images: bool,
    ticks_per_sample: u64,
    episode: EpisodeState,
    has_episode: bool,
}

/// The phantom's skin patch as the contact model's triangle mesh.
fn skin_of(phantom: &Phantom) -> Result<SkinSurface, ContactError> {
    let mesh = phantom.skin_mesh(SKIN_MESH_VERTICES.0, SKIN_MESH_VERTICES.1);
    SkinSurface::from_mesh(mesh.vertices, mesh.indices)
}

/// Mixes seeds into one (SplitMix64 finaliser), so every episode gets its own noise stream.
fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A seed from the exact bits of some numbers (an explicit start pose or joint vector).
fn bits_key(values: impl Iterator<Item = f64>) -> u64 {
    values.fold(0x0000_706f_7365, |k, v| mix(k, v.to_bits()))
}

fn finite_iso(p: &Isometry3<f64>) -> bool {
    p.translation.vector.iter().all(|v| v.is_finite())
        && p.rotation.coords.iter().all(|v| v.is_finite())
}

impl Env {
    /// An env for `cfg` (validated here), with phantom `cfg.phantom.seed` at
    /// the standard plane until the first [`Env::reset`].
    pub fn new(cfg: &Config) -> Result<Env, EnvError> {
        cfg.validate()?;
        let robot = Robot::ur5e_probe();
        let phantom = Phantom::from_seed(
            cfg.phantom.seed,
            Breathing::for_patient(&cfg.phantom, cfg.phantom.seed)?,
        );
        let ft = robot
            .fk(&HOME_JOINTS, "ft_sensor")
            .expect("the shipped URDF has an ft_sensor link");
        let probe = robot.probe_in_base(&HOME_JOINTS);
        let probe_in_sensor = ft.inverse() * probe;
        let contact = ContactModel::new(
            skin_of(&phantom)?,
            ProbeFace::from_probe_config(&cfg.probe)?,
            probe_in_sensor,
            &cfg.contact,
            cfg.sim.seed,
        )?;
        let mut controller = CartesianController::new(
            &cfg.controller,
            cfg.sim.control_rate_hz,
            cfg.sim.servo_rate_hz,
            HOME_JOINTS,
            &robot,
        )?;
        controller.set_face_reach_m(contact.face_reach_m());
        let ground_truth = GroundTruth::new(&phantom, &cfg.probe);
        let pose = robot.probe_in_base(&HOME_JOINTS);
        let errors = ground_truth.errors(&phantom, &base_to_world(&pose), 0.0);
        Ok(Env {
            cfg: cfg.clone(),
            ft_in_probe: probe_in_sensor.rotation.inverse(),
            robot,
            controller,
            ground_truth,
            renderer: Renderer::new(&cfg.probe),
            contact,
            phantom,
            render_images: true,
            ticks_per_sample: (cfg.sim.servo_rate_hz / cfg.sim.sample_rate_hz).round() as u64,
            episode: EpisodeState {
                tick: 0,
                force_in_probe: Vector3::zeros(),
                last_sample_pose: pose,
                last_sample_joints: HOME_JOINTS,
                last_clamps: (0, 0),
                image: vec![0; IMAGE_PIXELS],
                errors,
                acceptable: false,
                last_outcome: ActionOutcome {
                    executed: Action::default(),
                    status: ActionStatus::Accepted,
                    force_setpoint_n: cfg.controller.force_setpoint_n,
                },
            },
            has_episode: false,
        })
    }

    /// Turns image rendering on or off (off: images stay black; for fast
    /// force and control tests; errors and labels are still computed).
    pub fn set_render_images(&mut self, on: bool) {
        self.render_images = on;
    }

    /// Re-times the control period (e.g. to the sample rate, for a hand-guiding sonographer).
    /// The rate must pass the config's own rules for `sim.control_rate_hz` (range and
    /// division of the servo rate): 1e-4 Hz divides it, but one step would last hours.
    pub fn set_control_rate_hz(&mut self, hz: f64) -> Result<(), EnvError> {
        let mut cfg = self.cfg.clone();
        cfg.sim.control_rate_hz = hz;
        cfg.validate()?;
        self.controller.set_control_rate_hz(hz)?;
        Ok(())
    }

    /// Control rate, Hz.
    pub fn control_rate_hz(&self) -> f64 {
        self.controller.control_rate_hz()
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// Starts an episode on phantom `phantom_seed` (seeds >= 1000 are
    /// evaluation patients) at `start`; returns the first observation (time 0).
    pub fn reset(&mut self, phantom_seed: u64, start: StartPose) -> Result<Observation, EnvError> {
        if phantom_seed != self.phantom.seed() {
            self.load_phantom(phantom_seed)?;
        }
        // The noise stream follows from the scan alone (never from how many episodes this env
        // ran before), so a start given as a pose replays identically in any env.
        let start_key = match start {
            StartPose::Sampled { seed } => seed,
            StartPose::InWorld(p) => bits_key(
                p.translation
                    .vector
                    .iter()
                    .chain(p.rotation.coords.iter())
                    .copied(),
            ),
            StartPose::Joints(q) => bits_key(q.iter().copied()),
        };
        let q = match start {
            StartPose::Joints(q) => {
                if q.iter().any(|v| !v.is_finite()) {
                    return Err(EnvError::NonFiniteStart(format!("joints {q:?}")));
                }
                q
            }
            StartPose::InWorld(p) => self.joints_for(&p)?,
            StartPose::Sampled { seed } => {
                let p = self.sample_start(seed);
                self.joints_for(&p)?
            }
        };
        self.controller.reset(q, &self.robot)?;
        self.contact
            .reset_with_seed(mix(mix(self.cfg.sim.seed, phantom_seed), start_key));
        let pose = self.robot.probe_in_base(&q);
        let world = base_to_world(&pose);
        let dt = 1.0 / self.cfg.sim.servo_rate_hz;
        for _ in 0..SETTLE_TICKS {
            self.contact.step(&world, dt);
        }
        self.episode.force_in_probe = self.ft_in_probe * self.contact.tared_force();
        self.episode.tick = 0;
        self.episode.last_sample_pose = pose;
        self.episode.last_sample_joints = q;
        self.episode.last_clamps = (0, 0);
        self.has_episode = true;
        self.episode.last_outcome = ActionOutcome {
            executed: Action::default(),
            status: ActionStatus::Accepted,
            force_setpoint_n: self.controller.force_setpoint_n(),
        };
        self.measure_and_render(&pose)?;
        Ok(self.observation())
    }

    fn load_phantom(&mut self, seed: u64) -> Result<(), EnvError> {
        self.set_phantom(Phantom::from_seed(
            seed,
            Breathing::for_patient(&self.cfg.phantom, seed)?,
        ))
    }

    /// Loads a custom patient (e.g. `Phantom::homogeneous`, flat skin); a
    /// following `reset(phantom.seed(), ..)` keeps it. Snapshots name the
    /// phantom by seed, so restore them only while it is loaded.
    pub fn set_phantom(&mut self, phantom: Phantom) -> Result<(), EnvError> {
        self.contact.replace_skin(skin_of(&phantom)?)?;
        self.ground_truth = GroundTruth::new(&phantom, &self.cfg.probe);
        self.phantom = phantom;
        self.has_episode = false;
        Ok(())
    }

    /// A start pose in `world` drawn from `seed` (see [`StartPose::Sampled`]).
    pub fn sample_start(&self, seed: u64) -> Isometry3<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(mix(seed, 0x0073_7461_7274));
        let std = standard_plane(&self.phantom, 0.0);
        let s = std.translation.vector;
        let n = self.phantom.skin_normal(s.x, s.y);
        let x = std.rotation * Vector3::x();
        let t1 = (x - n * x.dot(&n)).normalize();
        let t2 = n.cross(&t1);
        // Uniform over the annulus area, not over its radius.
        let st = &self.cfg.start;
        let (r0, r1) = (st.distance_min_m, st.distance_max_m);
        let r = (r0 * r0 + rng.random::<f64>() * (r1 * r1 - r0 * r0)).sqrt();
        let phi = rng.random_range(0.0..std::f64::consts::TAU);
        let mut p = s + (t1 * phi.cos() + t2 * phi.sin()) * r;
        p.z = self.phantom.skin_height(p.x, p.y);
        let axis = loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            if let Some(u) = Unit::try_new(v, 1e-3).filter(|_| v.norm() <= 1.0) {
                break u;
            }
        };
        let tilt = st.tilt_min_rad + rng.random::<f64>() * (st.tilt_max_rad - st.tilt_min_rad);
        let rot = UnitQuaternion::from_axis_angle(&axis, tilt) * std.rotation;
        // Pressed in along the beam to the indentation of the force setpoint.
        let depth =
            indentation_for_force_m(self.cfg.controller.force_setpoint_n, &self.cfg.contact);
        let p = p + (rot * Vector3::z()) * depth;
        Isometry3::from_parts(Translation3::from(p), rot)
    }

    fn joints_for(&self, probe_in_world: &Isometry3<f64>) -> Result<Joints, EnvError> {
        if !finite_iso(probe_in_world) {
            return Err(EnvError::NonFiniteStart(format!("{probe_in_world:?}")));
        }
        let target = world_to_base(probe_in_world);
        self.robot
            .probe_ik(&target, &HOME_JOINTS)
            .ok_or_else(|| EnvError::Unreachable(format!("{probe_in_world:?} (world)")))
    }

    /// Executes `action` over one control period (see the module docs).
    pub fn step(&mut self, action: &Action) -> Result<StepResult, EnvError> {
        let render = self.render_at(RenderAt::LastSample);
        self.step_inner(action, render, |_, _| {})
    }

    /// [`Env::step`] that also hands every sample with its image
    /// (the env's reusable buffer; black when rendering is off) to `on_sample`,
    /// e.g. to copy it into a loaned shared-memory sample.
    pub fn step_with(
        &mut self,
        action: &Action,
        mut on_sample: impl FnMut(&Sample, &[u8]),
    ) -> Result<StepResult, EnvError> {
        let render = self.render_at(RenderAt::EverySample);
        self.step_inner(action, render, |env, sample| {
            on_sample(sample, &env.episode.image)
        })
    }

    /// [`Env::step`] that renders nothing itself: at every sample tick
    /// `on_sample` gets the sample and a [`SampleImage`] that renders that
    /// tick's image straight into the caller's buffer (e.g. a loaned
    /// shared-memory sample), so no env-side image and no copy exist. The
    /// env's own image buffer (and so `Observation::image`) is left untouched.
    pub fn step_rendering_into(
        &mut self,
        action: &Action,
        mut on_sample: impl FnMut(&Sample, &mut SampleImage<'_>),
    ) -> Result<StepResult, EnvError> {
        self.step_inner(action, RenderAt::Never, |env, sample| {
            on_sample(sample, &mut SampleImage { env })
        })
    }

    /// Renders the probe plane at the current pose, time and coupling into
    /// `out` (`IMAGE_SIZE * IMAGE_SIZE` bytes), without touching the env's buffer.
    pub fn render_into(&mut self, out: &mut [u8]) -> Result<(), EnvError> {
        let world = self.probe_in_world();
        let t = self.time_s();
        let coupling = *self.contact.last_state();
        self.renderer
            .render(&self.phantom, &world, t, coupling.coupling(), out)?;
        Ok(())
    }

    /// The linear envelope before log compression (after PSF, TGC and gain) at the current
    /// pose, time and coupling, on the polar grid (see [`Renderer::render_envelope`]):
    /// `out[l * n_samples + k]`, length [`Env::envelope_shape`]'s product.
    pub fn render_envelope_into(&mut self, out: &mut [f32]) -> Result<(), EnvError> {
        let world = self.probe_in_world();
        let t = self.time_s();
        let coupling = *self.contact.last_state();
        self.renderer
            .render_envelope(&self.phantom, &world, t, coupling.coupling(), out)?;
        Ok(())
    }

    /// `(n_lines, n_samples)` of the envelope's polar grid.
    pub fn envelope_shape(&self) -> (usize, usize) {
        let g = self.renderer.geometry();
        (g.n_lines, g.n_samples)
    }

    /// The fan geometry of the images and the envelope (line angles, sample spacing).
    pub fn fan_geometry(&self) -> &crate::ultrasound::FanGeometry {
        self.renderer.geometry()
    }

    /// Switches time-gain compensation on or off for the images rendered from now on; the
    /// env's config (`probe.tgc`) follows, so snapshots and `config()` say which was used.
    pub fn set_tgc(&mut self, on: bool) {
        self.renderer.set_tgc(on);
        self.cfg.probe.tgc = on;
    }

    /// Whether time-gain compensation is on.
    pub fn tgc(&self) -> bool {
        self.renderer.tgc()
    }

    /// `wanted`, or [`RenderAt::Never`] while images are off.
    fn render_at(&self, wanted: RenderAt) -> RenderAt {
        if self.render_images {
            wanted
        } else {
            RenderAt::Never
        }
    }

    fn step_inner(
        &mut self,
        action: &Action,
        render: RenderAt,
        mut on_sample: impl FnMut(&mut Env, &Sample),
    ) -> Result<StepResult, EnvError> {
        if !self.has_episode {
            return Err(EnvError::NotReset);
        }
        let before = *self.controller.counters();
        let outcome = self.controller.set_action(action, &self.robot);
        let after = self.controller.counters();
        self.episode.last_outcome = outcome;
        // Only set_action counts clamps, once per action: each difference is 0 or 1.
        self.episode.last_clamps = (
            (after.clamped_translation - before.clamped_translation) as u32,
            (after.clamped_rotation - before.clamped_rotation) as u32,
        );
        let dt = 1.0 / self.cfg.sim.servo_rate_hz;
        let n = self.controller.ticks_per_action();
        let end_tick = self.episode.tick + u64::from(n);
        let mut samples = Vec::new();
        let mut max_normal: f64 = 0.0;
        let mut min_normal = f64::INFINITY;
        let mut max_axial: f64 = 0.0;
        for _ in 0..n {
            let q = self
                .controller
                .servo(&self.episode.force_in_probe, &self.robot);
            let pose = self.robot.probe_in_base(&q);
            let state = self.contact.step(&base_to_world(&pose), dt);
            // The controller reads the tared sensor (zeroed in air at reset), as a real
            // force loop does: a bias of either sign cannot hide force from the limit.
            self.episode.force_in_probe = self.ft_in_probe * self.contact.tared_force();
            max_normal = max_normal.max(state.normal_force_n);
            min_normal = min_normal.min(state.normal_force_n);
            max_axial = max_axial.max(axial_force_n(&state.true_wrench, &self.ft_in_probe));
            self.episode.tick += 1;
            if self.episode.tick % self.ticks_per_sample == 0 {
                let rendered = match render {
                    RenderAt::EverySample => true,
                    RenderAt::LastSample => self.episode.tick + self.ticks_per_sample > end_tick,
                    RenderAt::Never => false,
                };
                self.measure(&pose, rendered)?;
                let sample = self.sample_at(&q, &pose, &state);
                on_sample(self, &sample);
                samples.push(sample);
                self.episode.last_sample_pose = pose;
                self.episode.last_sample_joints = q;
            }
        }
        Ok(StepResult {
            observation: self.observation(),
            samples,
            errors: self.episode.errors,
            acceptable: self.episode.acceptable,
            outcome,
            counters: *self.controller.counters(),
            contact: *self.contact.last_state(),
            max_normal_force_n: max_normal,
            min_normal_force_n: if n == 0 { 0.0 } else { min_normal },
            max_axial_force_n: max_axial,
            done: self.time_s() >= self.cfg.sim.max_episode_s - 0.5 * dt,
        })
    }

    /// Computes the ground truth and renders the image at the current time and `pose` (in `base`).
    fn measure_and_render(&mut self, pose: &Isometry3<f64>) -> Result<(), EnvError> {
        self.measure(pose, self.render_images)
    }

    /// Ground truth at the current time and `pose` (in `base`); renders into the env's buffer if `render`.
    fn measure(&mut self, pose: &Isometry3<f64>, render: bool) -> Result<(), EnvError> {
        let t = self.time_s();
        let world = base_to_world(pose);
        self.episode.errors = self.ground_truth.errors(&self.phantom, &world, t);
        let c = self.contact.last_state();
        let contact_ok =
            c.contact_fraction >= CONTACT_OK_FRACTION && c.normal_force_n >= CONTACT_OK_FORCE_N;
        self.episode.acceptable = is_acceptable(&self.episode.errors, contact_ok);
        if render {
            let coupling = *c;
            self.renderer.render(
                &self.phantom,
                &world,
                t,
                coupling.coupling(),
                &mut self.episode.image,
            )?;
        }
        Ok(())
    }

    /// The current state as a sample, with the motion and joint velocities since the last
    /// sample tick: right after reset, an episode's first sample (no motion, zero joint velocities).
    pub fn sample(&self) -> Sample {
        self.sample_at(
            &self.controller.joints(),
            &self.probe_in_base(),
            self.contact.last_state(),
        )
    }

    /// The sample of joints `q`, probe `pose` (in `base`) and contact `state` now, with the
    /// ground truth last measured and the last action's outcome.
    fn sample_at(&self, q: &Joints, pose: &Isometry3<f64>, state: &ContactState) -> Sample {
        let o = quat::to_wxyz(&pose.rotation);
        let o_prev = quat::to_wxyz(&self.episode.last_sample_pose.rotation);
        let dp = pose.translation.vector - self.episode.last_sample_pose.translation.vector;
        let sample_hz = self.cfg.sim.sample_rate_hz;
        let last_q = &self.episode.last_sample_joints;
        let e = &self.episode.errors;
        Sample {
            time_ns: self.time_ns(),
            joints: *q,
            joint_velocities: std::array::from_fn(|j| (q[j] - last_q[j]) * sample_hz),
            position: [pose.translation.x, pose.translation.y, pose.translation.z],
            orientation: o,
            wrench: state.measured_wrench.to_array(),
            normal_force_n: state.normal_force_n,
            motion_since_previous: Action {
                dp: [dp.x, dp.y, dp.z],
                d_o: quat::delta(o_prev, o),
            },
            executed: self.episode.last_outcome.status == ActionStatus::Accepted,
            translation_clamps: self.episode.last_clamps.0,
            rotation_clamps: self.episode.last_clamps.1,
            label: Label {
                acceptable: self.episode.acceptable,
                distance_m: e.distance_m,
                angle_rad: e.angle_rad,
                centroid_offset_mm: e.centroid_offset_mm(),
            },
        }
    }

    /// The observation now (a copy of the last rendered image).
    pub fn observation(&self) -> Observation {
        let pose = self.probe_in_base();
        Observation {
            time_ns: self.time_ns(),
            image: self.episode.image.clone(),
            orientation: quat::to_wxyz(&pose.rotation),
            wrench: self.contact.last_state().measured_wrench.to_array(),
            position: [pose.translation.x, pose.translation.y, pose.translation.z],
        }
    }

    /// Sim time since reset, ns.
    pub fn time_ns(&self) -> u64 {
        // Exact for servo rates that divide 1e9 ns (500 Hz: 2 ms per tick).
        (self.episode.tick as f64 * 1e9 / self.cfg.sim.servo_rate_hz).round() as u64
    }

    /// Sim time since reset, s.
    pub fn time_s(&self) -> f64 {
        self.episode.tick as f64 / self.cfg.sim.servo_rate_hz
    }

    /// Joint positions, rad.
    pub fn joints(&self) -> Joints {
        self.controller.joints()
    }

    /// Probe frame in `base`.
    pub fn probe_in_base(&self) -> Isometry3<f64> {
        self.robot.probe_in_base(&self.controller.joints())
    }

    /// Probe frame in `world`.
    pub fn probe_in_world(&self) -> Isometry3<f64> {
        base_to_world(&self.probe_in_base())
    }

    /// The patient.
    pub fn phantom(&self) -> &Phantom {
        &self.phantom
    }

    /// True while the patient holds their breath now (the breath-hold protocol's holds).
    pub fn breath_held(&self) -> bool {
        self.phantom.breathing().is_held(self.time_s())
    }

    /// How this episode's success is judged, from the patient's breathing and the control rate.
    pub fn judgement(&self) -> crate::metrics::Judgement {
        crate::metrics::Judgement::for_breathing(
            &self.phantom.breathing(),
            1.0 / self.control_rate_hz(),
        )
    }

    /// The robot model.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// Ground truth of the current phantom.
    pub fn ground_truth(&self) -> &GroundTruth {
        &self.ground_truth
    }

    /// The standard-plane probe pose in `world` now (it moves with breathing).
    pub fn standard_plane_in_world(&self) -> Isometry3<f64> {
        standard_plane(&self.phantom, self.time_s())
    }

    /// The standard-plane probe pose in `base` now.
    pub fn standard_plane_in_base(&self) -> Isometry3<f64> {
        world_to_base(&self.standard_plane_in_world())
    }

    /// Where the standard-plane position lies in the probe frame now, m: +x along the
    /// array (image columns), +y across the image plane, +z along the beam.
    pub fn target_in_probe_m(&self) -> [f64; 3] {
        // A point, not a vector: the probe's translation applies too.
        let t = nalgebra::Point3::from(self.standard_plane_in_base().translation.vector);
        let t = self.probe_in_base().inverse_transform_point(&t);
        [t.x, t.y, t.z]
    }

    /// Ground-truth errors of the current pose.
    pub fn errors(&self) -> Errors {
        self.episode.errors
    }

    /// Ground-truth errors the probe would have at `probe_in_base` now (the phantom and time
    /// as they are; the probe is not moved): labels for poses recorded elsewhere.
    pub fn errors_at(&self, probe_in_base: &Isometry3<f64>) -> Errors {
        self.ground_truth
            .errors(&self.phantom, &base_to_world(probe_in_base), self.time_s())
    }

    /// Ground-truth label of the current pose.
    pub fn acceptable(&self) -> bool {
        self.episode.acceptable
    }

    /// The last contact state.
    pub fn contact_state(&self) -> &ContactState {
        self.contact.last_state()
    }

    /// The controller (counters, setpoint, rates).
    pub fn controller(&self) -> &CartesianController {
        &self.controller
    }

    /// The last rendered image (row-major `IMAGE_SIZE` x `IMAGE_SIZE`).
    pub fn image(&self) -> &[u8] {
        debug_assert_eq!(self.episode.image.len(), IMAGE_SIZE * IMAGE_SIZE);
        &self.episode.image
    }

    /// Everything needed to continue this episode bit-identically.
    pub fn snapshot(&self) -> EnvSnapshot {
        EnvSnapshot {
            config: self.cfg.clone(),
            phantom_seed: self.phantom.seed(),
            controller: self.controller.state(),
            control_rate_hz: self.controller.control_rate_hz(),
            contact: self.contact.snapshot(),
            episode: self.episode.clone(),
        }
    }

    /// Continues from `snap` (reloading its phantom if another one is loaded);
    /// a snapshot of an env with another config is an error naming the sections that differ.
    pub fn restore(&mut self, snap: &EnvSnapshot) -> Result<(), EnvError> {
        if snap.config != self.cfg {
            let (a, b) = (&snap.config, &self.cfg);
            let differ: Vec<&str> = [
                ("[sim]", a.sim != b.sim),
                ("[phantom]", a.phantom != b.phantom),
                ("[probe]", a.probe != b.probe),
                ("[contact]", a.contact != b.contact),
                ("[controller]", a.controller != b.controller),
                ("[sonographer]", a.sonographer != b.sonographer),
                ("[logging]", a.logging != b.logging),
                ("[policy]", a.policy != b.policy),
                ("[start]", a.start != b.start),
            ]
            .into_iter()
            .filter_map(|(name, differs)| differs.then_some(name))
            .collect();
            let differ = if differ.is_empty() {
                "a section not listed here".to_string()
            } else {
                differ.join(", ")
            };
            return Err(EnvError::SnapshotConfig(differ));
        }
        if snap.phantom_seed != self.phantom.seed() {
            self.load_phantom(snap.phantom_seed)?;
        }
        self.controller.set_control_rate_hz(snap.control_rate_hz)?;
        self.controller.restore(&snap.controller);
        self.contact.restore(&snap.contact)?;
        self.episode.clone_from(&snap.episode);
        self.has_episode = true;
        Ok(())
    }
}
