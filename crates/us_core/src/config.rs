//! The one TOML configuration of a run (`configs/sim.toml`).
//!
//! Every section rejects unknown keys and every value is range-checked after
//! parsing; an error names the key, the value it got and what is allowed.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// A configuration that could not be read, parsed or validated.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Io {
        /// The path that was tried.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// TOML syntax error, unknown key or wrong type (the message names the key).
    #[error("invalid config {origin}: {message}")]
    Parse {
        /// File name or `<string>`.
        origin: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// Values that are each in range but unsafe together (named, with the bound they break).
    #[error("config keys {keys}: {problem}; expected {expected}")]
    Inconsistent {
        /// The dotted keys involved.
        keys: String,
        /// What is wrong, with the values.
        problem: String,
        /// What would be accepted.
        expected: String,
    },
    /// A value outside its allowed range.
    #[error("config key `{key}` = {value} is out of range: expected {allowed}")]
    OutOfRange {
        /// Dotted key, e.g. `controller.force_limit_n`.
        key: String,
        /// The value found.
        value: String,
        /// What is allowed, in words.
        allowed: String,
    },
}

/// Reads exactly three numbers: serde's fixed-size arrays take the first three of a longer
/// TOML array silently, and a corner given with four values is a mistake to name, not to cut.
fn three_numbers<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let v: Vec<f64> = Vec::deserialize(d)?;
    v.as_slice().try_into().map_err(|_| {
        serde::de::Error::custom(format!(
            "expected 3 numbers [x, y, z] in metres, got {} ({v:?})",
            v.len()
        ))
    })
}

/// Reads an optional array of exactly `N` numbers (`what` names them in the error).
fn exactly_n<'de, D: serde::Deserializer<'de>, const N: usize>(
    d: D,
    what: &str,
) -> Result<Option<[f64; N]>, D::Error> {
    let v: Option<Vec<f64>> = Option::deserialize(d)?;
    v.map(|v| {
        v.as_slice().try_into().map_err(|_| {
            serde::de::Error::custom(format!("expected {what}, got {} numbers ({v:?})", v.len()))
        })
    })
    .transpose()
}

/// An optional position: exactly `[x, y, z]`.
fn optional_position<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<[f64; 3]>, D::Error> {
    exactly_n(d, "3 numbers [x, y, z] in metres")
}

/// An optional quaternion: exactly `[w, x, y, z]`.
fn optional_quaternion<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<[f64; 4]>, D::Error> {
    exactly_n(d, "4 numbers [w, x, y, z]")
}

/// Largest accepted gain of the discrete admittance loop per servo tick (see `check_force_loop`).
pub const MAX_ADMITTANCE_LOOP_GAIN: f64 = 0.5;

/// Sensor-noise standard deviations that must fit in the protective band: a Gaussian reading
/// is below the true force by more than 3 sigma once in 740 readings, and each tick's error is
/// independent, so two such readings in a row (needed to walk past the band) are ~2e-6.
pub const SENSOR_NOISE_SIGMAS: f64 = 3.0;

/// How stiff the contact is at the force limit, as the force loop sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceLoopStiffness {
    /// Tangent stiffness of the whole-face tissue law at the indentation of the force limit, N/m.
    pub elastic_n_per_m: f64,
    /// Elastic plus damping times the servo rate: the force added by going 1 m deeper within one tick, N/m.
    pub per_tick_n_per_m: f64,
}

impl ForceLoopStiffness {
    /// The stiffness of `cfg`'s tissue at `cfg`'s force limit.
    pub fn of(cfg: &Config) -> Self {
        let c = &cfg.contact;
        // The law's tangent stiffness grows with depth, so its value at the limit bounds it
        // over every force the guard lets the probe reach.
        let d = crate::tissue::indentation_for_force_m(cfg.controller.force_limit_n, c);
        let elastic = crate::tissue::tissue_stiffness_n_per_m(d, c);
        // Damping acts on the indentation rate: a step of x within one tick adds c x / dt.
        Self {
            elastic_n_per_m: elastic,
            per_tick_n_per_m: elastic + c.damping_n_s_per_m * cfg.sim.servo_rate_hz,
        }
    }
}

/// Checks `lo <= v <= hi` (and finiteness) for the dotted `key`.
fn check_range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            key: key.to_string(),
            value: v.to_string(),
            allowed: format!("a number in [{lo}, {hi}]"),
        })
    }
}

/// Checks that `v` is one of `allowed` for the dotted `key`.
fn check_one_of(key: &str, v: &str, allowed: &[&str]) -> Result<(), ConfigError> {
    if allowed.contains(&v) {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            key: key.to_string(),
            value: format!("{v:?}"),
            allowed: format!("one of {allowed:?}"),
        })
    }
}

/// Timing of the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Master seed of the run (phantoms, start poses, noise).
    pub seed: u64,
    /// Rate at which observations are sampled and logged, Hz (reference: 10).
    pub sample_rate_hz: f64,
    /// Rate at which the policy is asked for an action, Hz (reference: 2).
    pub control_rate_hz: f64,
    /// Servo (physics and joint-target) rate, Hz.
    pub servo_rate_hz: f64,
    /// Longest episode, seconds of sim time.
    pub max_episode_s: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            sample_rate_hz: 10.0,
            control_rate_hz: 2.0,
            servo_rate_hz: 500.0,
            max_episode_s: 30.0,
        }
    }
}

/// Which patient is scanned.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhantomConfig {
    /// Phantom seed; seeds >= 1000 are reserved for evaluation.
    pub seed: u64,
    /// Cranio-caudal breathing amplitude of kidney and liver, metres (0 disables); with
    /// `breathing_amplitude_max_m`, the low end of the range each patient's is drawn from.
    pub breathing_amplitude_m: f64,
    /// High end of the per-patient amplitude draw, m (absent: every patient breathes
    /// `breathing_amplitude_m`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub breathing_amplitude_max_m: Option<f64>,
    /// Breathing period, seconds; with `breathing_period_max_s`, the low end of the range.
    pub breathing_period_s: f64,
    /// High end of the per-patient period draw, s (absent: every patient's is
    /// `breathing_period_s`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub breathing_period_max_s: Option<f64>,
    /// `free` (breathing throughout the scan) or `breath_hold` (the patient holds at
    /// end-expiration for `breath_hold_s`, breathes `breaths_between_holds` breaths, holds
    /// again, ...).
    pub breathing_pattern: String,
    /// Length of each breath hold, s.
    pub breath_hold_s: f64,
    /// Breaths between two breath holds.
    pub breaths_between_holds: u32,
}

impl Default for PhantomConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            breathing_amplitude_m: 0.0,
            breathing_amplitude_max_m: None,
            breathing_period_s: 4.0,
            breathing_period_max_s: None,
            breathing_pattern: "free".into(),
            // Assumed: a hold a sick patient can give at end-expiration, long enough for a
            // sonographer to find and freeze the plane (healthy adults hold 30 s or more
            // from rest; Parkes 2006, Exp Physiol 91(1)).
            breath_hold_s: 12.0,
            breaths_between_holds: 2,
        }
    }
}

/// The convex abdominal transducer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProbeConfig {
    /// Centre frequency, MHz.
    pub frequency_mhz: f64,
    /// Angular field of view of the fan, degrees.
    pub field_of_view_deg: f64,
    /// Imaging depth below the transducer face, metres.
    pub depth_m: f64,
    /// Radius of curvature of the convex array, metres.
    pub radius_m: f64,
    /// Dynamic range of log compression, dB.
    pub dynamic_range_db: f64,
    /// Overall receive gain, dB.
    pub gain_db: f64,
    /// Time-gain compensation: undo the depth attenuation of soft tissue (on by default;
    /// off shows the raw fall of echo strength with depth).
    #[serde(deserialize_with = "tgc_switch")]
    pub tgc: bool,
}

/// Reads `probe.tgc`: only `true` or `false`, with an error that names the key.
fn tgc_switch<'de, D: serde::Deserializer<'de>>(d: D) -> Result<bool, D::Error> {
    match toml::Value::deserialize(d)? {
        toml::Value::Boolean(on) => Ok(on),
        other => Err(serde::de::Error::custom(format!(
            "config key `probe.tgc` = {other}: expected true (time-gain compensation on, \
             the default) or false (off)"
        ))),
    }
}

impl Default for ProbeConfig {
    fn default() -> Self {
        Self {
            frequency_mhz: 3.5,
            field_of_view_deg: 60.0,
            depth_m: 0.16,
            radius_m: 0.05,
            dynamic_range_db: 60.0,
            gain_db: 0.0,
            tgc: true,
        }
    }
}

/// Soft-tissue reaction and force/torque sensor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactConfig {
    /// Small-indentation tissue stiffness of the whole probe face, N/m.
    pub stiffness_n_per_m: f64,
    /// Exponent of the stiffening law F = k d (1 + (d / d_ref)^p) (dimensionless).
    pub stiffening_exponent: f64,
    /// Indentation at which stiffness has doubled, metres.
    pub stiffening_depth_m: f64,
    /// Tissue damping, N s/m.
    pub damping_n_s_per_m: f64,
    /// Coulomb friction coefficient between gel-coated probe and skin.
    pub friction_coefficient: f64,
    /// Standard deviation of sensor force noise, N.
    pub force_noise_n: f64,
    /// Standard deviation of sensor torque noise, N m.
    pub torque_noise_nm: f64,
    /// Constant sensor bias on each force axis, N.
    pub force_bias_n: f64,
}

impl Default for ContactConfig {
    fn default() -> Self {
        Self {
            stiffness_n_per_m: 600.0,
            stiffening_exponent: 2.0,
            stiffening_depth_m: 0.02,
            damping_n_s_per_m: 20.0,
            friction_coefficient: 0.2,
            force_noise_n: 0.05,
            torque_noise_nm: 0.002,
            force_bias_n: 0.0,
        }
    }
}

/// The force the admittance loop holds at the setpoint (`controller.regulated_force`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RegulatedForce {
    /// Its component along the probe axis: on skin tilted against the beam (a slope, the
    /// skin patch's curved edge) the normal force is larger than that by up to 1 / cos(tilt).
    Axial,
    /// Its magnitude (`ControllerConfig`'s default): the normal force itself to within
    /// friction's share (Coulomb friction mu adds at most a factor sqrt(1 + mu^2), 2 % at the
    /// gel's 0.2), however the skin lies.
    Magnitude,
}

/// The force-limited Cartesian controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Contact force the admittance loop holds (`regulated_force`), newtons.
    pub force_setpoint_n: f64,
    /// Lowest force setpoint an action may ask for, newtons.
    pub force_min_n: f64,
    /// Highest force setpoint an action may ask for, newtons.
    pub force_max_n: f64,
    /// Hard force limit, checked at the servo rate: above it the probe retracts, newtons.
    pub force_limit_n: f64,
    /// Largest translation one action may ask for, metres.
    pub max_translation_m: f64,
    /// Largest rotation one action may ask for, radians.
    pub max_rotation_rad: f64,
    /// Admittance gain: probe-axis velocity per newton of force error, m/(N s).
    pub admittance_gain: f64,
    /// Which force the admittance loop holds at the setpoint (the band and the hard limit
    /// always look at the magnitude).
    pub regulated_force: RegulatedForce,
    /// Joint speed limit, rad/s (UR5e: 180 deg/s).
    pub joint_speed_limit_rad_s: f64,
    /// Joint acceleration limit, rad/s^2.
    pub joint_acceleration_limit_rad_s2: f64,
    /// Fastest probe translation the controller commands, m/s (caps the per-action translation at high control rates).
    pub max_linear_speed_m_s: f64,
    /// Fastest probe rotation the controller commands, rad/s.
    pub max_angular_speed_rad_s: f64,
    /// Change of force setpoint per metre of action along the beam axis, N/m.
    pub force_nudge_n_per_m: f64,
    /// Lower corner of the box in `base` that the probe origin must stay in, metres.
    #[serde(deserialize_with = "three_numbers")]
    pub workspace_min_m: [f64; 3],
    /// Upper corner of the box in `base` that the probe origin must stay in, metres.
    #[serde(deserialize_with = "three_numbers")]
    pub workspace_max_m: [f64; 3],
    /// Largest angle between the beam (probe +z) and straight down (-z of `base`), radians.
    pub max_tilt_rad: f64,
    /// Stiffest contact the force guard is rated for, N/m: per servo tick, the probe may go
    /// deeper by at most (guard force - measured force) / this (see `controller` module docs).
    /// The validator checks that the configured tissue is within the rating.
    pub max_contact_stiffness_n_per_m: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            force_setpoint_n: 8.0,
            force_min_n: 3.0,
            force_max_n: 15.0,
            force_limit_n: 20.0,
            max_translation_m: 0.01,
            max_rotation_rad: 0.1,
            // Against skin rising or falling under a sliding probe the loop lags by (speed /
            // gain) N: the patch's edge crossed at 12 mm/s rises ~2.4 mm/s, 0.4 N at this gain
            // (1.2 N at the earlier 0.002). Per servo tick the loop gain is 0.006 x 12.1 kN/m /
            // 500 Hz = 0.15, within the validator's 0.5 (MAX_ADMITTANCE_LOOP_GAIN).
            admittance_gain: 0.006,
            regulated_force: RegulatedForce::Magnitude,
            joint_speed_limit_rad_s: std::f64::consts::PI,
            joint_acceleration_limit_rad_s2: 10.0,
            max_linear_speed_m_s: 0.05,
            max_angular_speed_rad_s: 0.5,
            force_nudge_n_per_m: 600.0,
            // Keeps the probe over the phantom's skin patch (world x +-0.2 m, y +-0.15 m)
            // with room for the 50 mm face: base x = world y + 0.45, base y = -world x.
            workspace_min_m: [0.33, -0.17, 0.0],
            workspace_max_m: [0.57, 0.17, 0.40],
            max_tilt_rad: 0.6,
            // The default tissue's per-tick stiffness at the 20 N limit is 12.1 kN/m
            // (2.06 kN/m elastic + 20 N s/m damping at 500 Hz): rated with 65 % headroom.
            max_contact_stiffness_n_per_m: 20_000.0,
        }
    }
}

/// The simulated sonographer's imperfections.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonographerConfig {
    /// Standard deviation of per-step translation noise, metres.
    pub position_noise_m: f64,
    /// Standard deviation of per-step rotation noise, radians.
    pub rotation_noise_rad: f64,
    /// Systematic bias of the perceived target, metres.
    pub bias_m: f64,
    /// Relative spread of hand speed between scans (0 = always the same).
    pub speed_variation: f64,
    /// Probability that a scan overshoots the target and corrects back.
    pub overshoot_probability: f64,
    /// Probability per step of hesitating (holding still).
    pub hesitation_probability: f64,
    /// Probability that a scan whose target lies across the image plane searches: it first
    /// moves to the probe's +y side and, the target lying the other way, turns back when the
    /// kidney's section shrinks.
    pub search_probability: f64,
    /// A searching scan that has not yet seen the kidney surveys across the image plane in
    /// legs of growing reach, leg k sweeping to (k + 1) times this from where it began (+y
    /// first, then alternating), until the kidney appears; 0 = off (it turns back after
    /// `us_sim::sonographer::SEARCH_MAX_M` like any search), m.
    pub survey_leg_m: f64,
    /// Longest wrong-way sweep of a search before the hand turns back regardless, m (default
    /// `us_sim::sonographer::SEARCH_MAX_M`, 15 mm): with nothing in view, the hand finds a
    /// target on the sweep's side up to this plus the ~20 mm the section shows from.
    pub search_sweep_m: f64,
    /// Top hand speed across the probe axis, m/s.
    pub speed_m_s: f64,
    /// How long a demonstration holds the standard plane before it ends, s.
    pub hold_s: f64,
    /// A hand tracking a moving plane anticipates it: it extrapolates the plane's acceleration
    /// over its reaction lag as well as its velocity, and keeps closing its error while it
    /// holds. Pursuit of a predictable periodic target loses its lag within a cycle or two
    /// (Dallos & Jones 1963, IEEE Trans Autom Control 8(3):218; Barnes 2008, Brain Cogn
    /// 68(3):309). False: the velocity only, and a hold that follows the plane's motion without
    /// correcting within its band (2.5 mm), which leaves the probe ~2-3 mm RMS behind a breath.
    pub predictive_tracking: bool,
    /// A searching hand that found the kidney and then lost its section (below
    /// `us_sim::sonographer::SEARCH_AGAIN_VISIBLE` of the standard one, the plane across the
    /// image) searches again as it did at the start: +y first, turning back when the section
    /// shrinks, so every move across the plane is one the image explains. False: it goes
    /// straight back to the plane, the side taken from the ground truth.
    pub search_again: bool,
}

impl Default for SonographerConfig {
    fn default() -> Self {
        Self {
            // Physiological hand tremor is ~0.04-0.2 mm RMS (Riviere, Rader & Khosla 1997,
            // "Characteristics of hand motion of eye surgeons", IEEE EMBS: 38 um RMS per axis);
            // a hand guiding a robot arm in freedrive is damped further by the arm's inertia.
            position_noise_m: 0.0001,
            rotation_noise_rad: 0.001,
            bias_m: 0.001,
            speed_variation: 0.2,
            overshoot_probability: 0.2,
            hesitation_probability: 0.05,
            search_probability: 0.0,
            survey_leg_m: 0.0,
            search_sweep_m: 0.015, // us_sim::sonographer::SEARCH_MAX_M
            // Free-hand abdominal sweeps run at roughly 5-10 mm/s (DESIGN.md brief).
            speed_m_s: 0.008,
            hold_s: 2.0,
            predictive_tracking: false,
            search_again: false,
        }
    }
}

impl SonographerConfig {
    /// This hand without its human imperfections: no tremor, bias, speed spread, overshoot
    /// or hesitation (the ideal hand a teacher or a test needs); speed, hold and searching kept.
    pub fn without_imperfections(&self) -> Self {
        Self {
            position_noise_m: 0.0,
            rotation_noise_rad: 0.0,
            bias_m: 0.0,
            speed_variation: 0.0,
            overshoot_probability: 0.0,
            hesitation_probability: 0.0,
            ..self.clone()
        }
    }
}

/// Where and how the run is logged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoggingConfig {
    /// Directory that receives one MCAP file per recording.
    pub dir: String,
    /// Chunk compression: `zstd`, `lz4` or `none`.
    pub compression: String,
    /// Target uncompressed chunk size, bytes.
    pub chunk_size_bytes: u64,
    /// zstd level, -7 (fastest) to 19 (smallest). Negative levels store
    /// literals without entropy coding: on speckle images -1 reads back
    /// 2.2x faster than 1 (2.9 vs 1.3 GB/s) for files 9 % larger.
    pub zstd_level: i32,
    /// Wall-clock start of a recording, ns since the Unix epoch (UTC): MCAP log times are
    /// this plus the sim time, so viewers show when it was recorded. Absent: the clock when
    /// the file is created; pinned, the same run writes the same bytes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_time_ns: Option<u64>,
}

/// Latest accepted `logging.start_time_ns`: 2100-01-01T00:00:00Z, so that a start plus any
/// sim time stays far inside `u64` nanoseconds.
pub const MAX_START_TIME_NS: u64 = 4_102_444_800_000_000_000;

impl Default for LoggingConfig {
    fn default() -> Self {
        Self {
            dir: "logs".into(),
            compression: "zstd".into(),
            chunk_size_bytes: 4 * 1024 * 1024,
            zstd_level: -1,
            start_time_ns: None,
        }
    }
}

/// Which policy drives the probe.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    /// `sonographer` (the simulated expert) or `onnx` (a trained network).
    pub kind: String,
    /// Exported policy network (for `kind = "onnx"`).
    pub policy_onnx: String,
    /// Exported state-quality network (for `kind = "onnx"`).
    pub quality_onnx: String,
    /// Episodes to run.
    pub episodes: u32,
    /// Consecutive control steps with an acceptable state (label or q >= 0.5) and
    /// a small executed action after which an episode counts as converged.
    pub converge_steps: u32,
    /// End an episode once it converged (`false`: every episode runs to
    /// `sim.max_episode_s`, as the Python evaluation scans).
    pub stop_when_converged: bool,
    /// The controller waits for each control period's action however long it takes (an
    /// evaluation: deterministic) instead of holding after a deadline (deployment).
    pub lockstep: bool,
    /// The scans to run, in order (empty: `episodes` scans from the seed stream). Each is
    /// a phantom seed and the start seed of its sampled start pose, as the Python
    /// evaluation's `(phantom seed, start seed)`.
    pub scans: Vec<ScanSpec>,
    /// Per-scan summary JSON (the evaluation's metrics, `us_sim::metrics`) written here
    /// after the session (empty: none).
    pub summary_json: String,
}

/// One scan of a list: which phantom, and where the probe starts: drawn from the `[start]`
/// ranges with `start_seed`, or the explicit pose `start_position` + `start_orientation`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScanSpec {
    /// Phantom (patient) seed; held-out phantoms are seeds >= 1000.
    pub phantom_seed: u64,
    /// Seed of the start pose drawn from the `[start]` ranges (unused with an explicit pose).
    #[serde(default)]
    pub start_seed: u64,
    /// Explicit start: the probe frame's position in `base`, m (with `start_orientation`).
    #[serde(
        default,
        deserialize_with = "optional_position",
        skip_serializing_if = "Option::is_none"
    )]
    pub start_position: Option<[f64; 3]>,
    /// Explicit start: the probe frame's orientation in `base`, `[w, x, y, z]` (normalised
    /// on use; with `start_position`).
    #[serde(
        default,
        deserialize_with = "optional_quaternion",
        skip_serializing_if = "Option::is_none"
    )]
    pub start_orientation: Option<[f64; 4]>,
}

impl ScanSpec {
    /// The explicit start pose `(position, orientation)`, if the scan gives one.
    pub fn start_pose(&self) -> Option<([f64; 3], [f64; 4])> {
        self.start_position.zip(self.start_orientation)
    }

    /// Both or neither of the pose keys, finite, and a quaternion of non-zero norm.
    fn check(&self, i: usize) -> Result<(), ConfigError> {
        let key = |k: &str| format!("policy.scans[{i}].{k}");
        match (self.start_position, self.start_orientation) {
            (None, None) => Ok(()),
            (Some(_), None) | (None, Some(_)) => Err(ConfigError::Inconsistent {
                keys: format!("{}, {}", key("start_position"), key("start_orientation")),
                problem: "only one of the two is given".into(),
                expected: "both (an explicit start pose in `base`) or neither (start_seed draws \
                           one)"
                    .into(),
            }),
            (Some(p), Some(q)) => {
                if let Some(v) = p.iter().find(|v| !v.is_finite()) {
                    return Err(ConfigError::OutOfRange {
                        key: key("start_position"),
                        value: format!("{p:?} (holds {v})"),
                        allowed: "finite metres [x, y, z] in `base`".into(),
                    });
                }
                if crate::quat::from_wxyz(q).is_none() {
                    return Err(ConfigError::OutOfRange {
                        key: key("start_orientation"),
                        value: format!("{q:?}"),
                        allowed: "a finite quaternion [w, x, y, z] of non-zero norm".into(),
                    });
                }
                Ok(())
            }
        }
    }
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            kind: "sonographer".into(),
            policy_onnx: "models/policy.onnx".into(),
            quality_onnx: "models/quality.onnx".into(),
            episodes: 1,
            converge_steps: 4,
            stop_when_converged: true,
            lockstep: false,
            scans: Vec::new(),
            summary_json: String::new(),
        }
    }
}

impl PolicyConfig {
    /// Episodes the session runs: one per listed scan, else `episodes`.
    pub fn episode_count(&self) -> u32 {
        if self.scans.is_empty() {
            self.episodes
        } else {
            u32::try_from(self.scans.len()).unwrap_or(u32::MAX)
        }
    }
}

/// Where a sampled episode starts: on the skin in an annulus around the standard position,
/// the standard orientation tilted by a random angle about a random axis, pressed to the
/// indentation of the force setpoint. Defaults: the reference method's 1-3 cm and 1-5 deg
/// (Deng et al. 2021).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartConfig {
    /// Inner radius of the start annulus around the standard position, along the skin, m.
    pub distance_min_m: f64,
    /// Outer radius of the start annulus, m.
    pub distance_max_m: f64,
    /// Smallest tilt of the start orientation from the standard one, rad.
    pub tilt_min_rad: f64,
    /// Largest tilt of the start orientation from the standard one, rad.
    pub tilt_max_rad: f64,
}

impl Default for StartConfig {
    fn default() -> Self {
        Self {
            distance_min_m: 0.01,
            distance_max_m: 0.03,
            tilt_min_rad: 1f64.to_radians(),
            tilt_max_rad: 5f64.to_radians(),
        }
    }
}

/// The whole run configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Timing and seed.
    pub sim: SimConfig,
    /// The patient.
    pub phantom: PhantomConfig,
    /// The transducer and its image.
    pub probe: ProbeConfig,
    /// Tissue reaction and sensor.
    pub contact: ContactConfig,
    /// Force-limited Cartesian controller.
    pub controller: ControllerConfig,
    /// The simulated expert.
    pub sonographer: SonographerConfig,
    /// MCAP logging.
    pub logging: LoggingConfig,
    /// The policy that drives the probe.
    pub policy: PolicyConfig,
    /// Where sampled episodes start.
    pub start: StartConfig,
}

impl Config {
    /// Reads, parses and validates a TOML file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and validates TOML text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks every value against its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let s = &self.sim;
        check_range("sim.sample_rate_hz", s.sample_rate_hz, 0.1, 1000.0)?;
        check_range("sim.control_rate_hz", s.control_rate_hz, 0.1, 1000.0)?;
        check_range("sim.servo_rate_hz", s.servo_rate_hz, 50.0, 5000.0)?;
        check_range("sim.max_episode_s", s.max_episode_s, 0.1, 3600.0)?;
        for (key, rate) in [
            ("sim.sample_rate_hz", s.sample_rate_hz),
            ("sim.control_rate_hz", s.control_rate_hz),
        ] {
            let ratio = s.servo_rate_hz / rate;
            if (ratio - ratio.round()).abs() > 1e-9 {
                return Err(ConfigError::OutOfRange {
                    key: key.into(),
                    value: rate.to_string(),
                    allowed: format!(
                        "a rate that divides sim.servo_rate_hz = {} exactly",
                        s.servo_rate_hz
                    ),
                });
            }
        }
        let p = &self.phantom;
        check_range(
            "phantom.breathing_amplitude_m",
            p.breathing_amplitude_m,
            0.0,
            0.02,
        )?;
        if let Some(hi) = p.breathing_amplitude_max_m {
            check_range(
                "phantom.breathing_amplitude_max_m",
                hi,
                p.breathing_amplitude_m,
                0.02,
            )?;
        }
        check_range("phantom.breathing_period_s", p.breathing_period_s, 2.0, 8.0)?;
        if let Some(hi) = p.breathing_period_max_s {
            check_range(
                "phantom.breathing_period_max_s",
                hi,
                p.breathing_period_s,
                8.0,
            )?;
        }
        check_one_of(
            "phantom.breathing_pattern",
            &p.breathing_pattern,
            &["free", "breath_hold"],
        )?;
        check_range("phantom.breath_hold_s", p.breath_hold_s, 1.0, 120.0)?;
        check_range(
            "phantom.breaths_between_holds",
            f64::from(p.breaths_between_holds),
            1.0,
            100.0,
        )?;
        let pr = &self.probe;
        check_range("probe.frequency_mhz", pr.frequency_mhz, 1.0, 15.0)?;
        check_range("probe.field_of_view_deg", pr.field_of_view_deg, 10.0, 120.0)?;
        check_range("probe.depth_m", pr.depth_m, 0.02, 0.30)?;
        check_range("probe.radius_m", pr.radius_m, 0.01, 0.1)?;
        check_range("probe.dynamic_range_db", pr.dynamic_range_db, 20.0, 100.0)?;
        check_range("probe.gain_db", pr.gain_db, -40.0, 40.0)?;
        let c = &self.contact;
        check_range(
            "contact.stiffness_n_per_m",
            c.stiffness_n_per_m,
            50.0,
            5000.0,
        )?;
        check_range(
            "contact.stiffening_exponent",
            c.stiffening_exponent,
            1.0,
            4.0,
        )?;
        check_range(
            "contact.stiffening_depth_m",
            c.stiffening_depth_m,
            0.002,
            0.1,
        )?;
        check_range(
            "contact.damping_n_s_per_m",
            c.damping_n_s_per_m,
            0.0,
            1000.0,
        )?;
        check_range(
            "contact.friction_coefficient",
            c.friction_coefficient,
            0.0,
            1.5,
        )?;
        check_range("contact.force_noise_n", c.force_noise_n, 0.0, 5.0)?;
        check_range("contact.torque_noise_nm", c.torque_noise_nm, 0.0, 0.5)?;
        check_range("contact.force_bias_n", c.force_bias_n, -5.0, 5.0)?;
        let k = &self.controller;
        check_range("controller.force_limit_n", k.force_limit_n, 1.0, 50.0)?;
        check_range(
            "controller.force_min_n",
            k.force_min_n,
            0.0,
            k.force_limit_n,
        )?;
        check_range(
            "controller.force_max_n",
            k.force_max_n,
            k.force_min_n,
            k.force_limit_n,
        )?;
        check_range(
            "controller.force_setpoint_n",
            k.force_setpoint_n,
            k.force_min_n,
            k.force_max_n,
        )?;
        check_range(
            "controller.max_translation_m",
            k.max_translation_m,
            1e-5,
            0.1,
        )?;
        check_range("controller.max_rotation_rad", k.max_rotation_rad, 1e-4, 1.0)?;
        check_range("controller.admittance_gain", k.admittance_gain, 0.0, 0.1)?;
        check_range(
            "controller.joint_speed_limit_rad_s",
            k.joint_speed_limit_rad_s,
            0.01,
            std::f64::consts::PI,
        )?;
        check_range(
            "controller.joint_acceleration_limit_rad_s2",
            k.joint_acceleration_limit_rad_s2,
            0.1,
            100.0,
        )?;
        check_range(
            "controller.max_linear_speed_m_s",
            k.max_linear_speed_m_s,
            1e-4,
            0.5,
        )?;
        check_range(
            "controller.max_angular_speed_rad_s",
            k.max_angular_speed_rad_s,
            1e-3,
            3.0,
        )?;
        check_range(
            "controller.force_nudge_n_per_m",
            k.force_nudge_n_per_m,
            0.0,
            1e5,
        )?;
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            let lo_key = format!("controller.workspace_min_m[{i}] ({axis})");
            let hi_key = format!("controller.workspace_max_m[{i}] ({axis})");
            // UR5e reach is 0.85 m: a box beyond 1 m around the base cannot be reached anyway.
            check_range(&lo_key, k.workspace_min_m[i], -1.0, 1.0)?;
            check_range(
                &hi_key,
                k.workspace_max_m[i],
                k.workspace_min_m[i] + 1e-3,
                1.0,
            )?;
        }
        check_range("controller.max_tilt_rad", k.max_tilt_rad, 0.05, 1.5)?;
        check_range(
            "controller.max_contact_stiffness_n_per_m",
            k.max_contact_stiffness_n_per_m,
            100.0,
            1e8,
        )?;
        self.check_force_loop()?;
        let so = &self.sonographer;
        check_range(
            "sonographer.position_noise_m",
            so.position_noise_m,
            0.0,
            0.01,
        )?;
        check_range(
            "sonographer.rotation_noise_rad",
            so.rotation_noise_rad,
            0.0,
            0.2,
        )?;
        check_range("sonographer.bias_m", so.bias_m, 0.0, 0.01)?;
        check_range("sonographer.speed_variation", so.speed_variation, 0.0, 0.9)?;
        check_range(
            "sonographer.overshoot_probability",
            so.overshoot_probability,
            0.0,
            1.0,
        )?;
        check_range(
            "sonographer.hesitation_probability",
            so.hesitation_probability,
            0.0,
            0.9,
        )?;
        check_range(
            "sonographer.search_probability",
            so.search_probability,
            0.0,
            1.0,
        )?;
        check_range("sonographer.survey_leg_m", so.survey_leg_m, 0.0, 0.1)?;
        check_range("sonographer.search_sweep_m", so.search_sweep_m, 0.003, 0.1)?;
        check_range("sonographer.speed_m_s", so.speed_m_s, 0.0005, 0.05)?;
        check_range("sonographer.hold_s", so.hold_s, 0.0, 30.0)?;
        let l = &self.logging;
        check_one_of(
            "logging.compression",
            &l.compression,
            &["zstd", "lz4", "none"],
        )?;
        check_range(
            "logging.chunk_size_bytes",
            l.chunk_size_bytes as f64,
            4096.0,
            1024.0 * 1024.0 * 1024.0,
        )?;
        check_range("logging.zstd_level", l.zstd_level as f64, -7.0, 19.0)?;
        if let Some(t) = l.start_time_ns.filter(|&t| t >= MAX_START_TIME_NS) {
            return Err(ConfigError::OutOfRange {
                key: "logging.start_time_ns".into(),
                value: t.to_string(),
                allowed: format!(
                    "nanoseconds since the Unix epoch before 2100-01-01 (< {MAX_START_TIME_NS}), \
                     or no key (the clock when the file is created)"
                ),
            });
        }
        let st = &self.start;
        // 10 cm reaches the edge of the phantom's skin patch from its kidney.
        check_range("start.distance_min_m", st.distance_min_m, 0.0, 0.1)?;
        check_range(
            "start.distance_max_m",
            st.distance_max_m,
            st.distance_min_m,
            0.1,
        )?;
        check_range("start.tilt_min_rad", st.tilt_min_rad, 0.0, 0.35)?;
        check_range("start.tilt_max_rad", st.tilt_max_rad, st.tilt_min_rad, 0.35)?;
        let po = &self.policy;
        check_one_of("policy.kind", &po.kind, &["sonographer", "onnx"])?;
        check_range("policy.episodes", po.episodes as f64, 1.0, 100_000.0)?;
        check_range(
            "policy.scans (count)",
            po.scans.len() as f64,
            0.0,
            100_000.0,
        )?;
        for (i, scan) in po.scans.iter().enumerate() {
            scan.check(i)?;
        }
        check_range(
            "policy.converge_steps",
            po.converge_steps as f64,
            1.0,
            10_000.0,
        )?;
        Ok(())
    }

    /// The force limit as a guarantee (controller module docs): rejects tissue stiffer than
    /// the controller's force guard is rated for, an admittance loop that would overshoot on
    /// it, and a sensor too noisy for the protective band.
    fn check_force_loop(&self) -> Result<(), ConfigError> {
        let (c, k) = (&self.contact, &self.controller);
        let servo_hz = self.sim.servo_rate_hz;
        let stiffness = ForceLoopStiffness::of(self);
        if stiffness.per_tick_n_per_m > k.max_contact_stiffness_n_per_m {
            return Err(ConfigError::Inconsistent {
                keys: "contact.stiffness_n_per_m, contact.stiffening_depth_m, \
                       contact.stiffening_exponent, contact.damping_n_s_per_m, \
                       sim.servo_rate_hz, controller.force_limit_n, \
                       controller.max_contact_stiffness_n_per_m"
                    .into(),
                problem: format!(
                    "the tissue's per-tick stiffness at the force limit ({:.0} N/m elastic + \
                     damping {} N s/m x servo rate {servo_hz} Hz = {:.0} N/m) exceeds the force \
                     guard's rating controller.max_contact_stiffness_n_per_m = {}",
                    stiffness.elastic_n_per_m,
                    c.damping_n_s_per_m,
                    stiffness.per_tick_n_per_m,
                    k.max_contact_stiffness_n_per_m
                ),
                expected: format!(
                    "controller.max_contact_stiffness_n_per_m >= {:.0} (the probe then approaches \
                     the limit more slowly) or softer tissue",
                    stiffness.per_tick_n_per_m.ceil()
                ),
            });
        }
        // The discrete admittance loop moves the depth by gain * error / servo rate per tick; a
        // force error then changes by that times the per-tick stiffness. Above 1 it overshoots
        // every tick (above 2 it diverges); 0.5 keeps a margin for the tissue stiffening.
        let loop_gain = k.admittance_gain * stiffness.per_tick_n_per_m / servo_hz;
        if loop_gain > MAX_ADMITTANCE_LOOP_GAIN {
            return Err(ConfigError::Inconsistent {
                keys: "controller.admittance_gain, sim.servo_rate_hz and the contact stiffness"
                    .into(),
                problem: format!(
                    "admittance loop gain per servo tick = admittance_gain {} x per-tick \
                     stiffness {:.0} N/m / servo rate {servo_hz} Hz = {loop_gain:.3}: the force \
                     loop would overshoot and ring",
                    k.admittance_gain, stiffness.per_tick_n_per_m
                ),
                expected: format!(
                    "a loop gain <= {MAX_ADMITTANCE_LOOP_GAIN}: controller.admittance_gain <= {:.3e}",
                    MAX_ADMITTANCE_LOOP_GAIN * servo_hz / stiffness.per_tick_n_per_m
                ),
            });
        }
        let band = 0.5 * (k.force_limit_n - k.force_max_n);
        if SENSOR_NOISE_SIGMAS * c.force_noise_n > band {
            return Err(ConfigError::Inconsistent {
                keys: "contact.force_noise_n, controller.force_max_n, controller.force_limit_n"
                    .into(),
                problem: format!(
                    "{SENSOR_NOISE_SIGMAS} x sensor noise {} N = {:.2} N is wider than the \
                     protective band between the hold threshold and the limit \
                     ((force_limit_n {} - force_max_n {}) / 2 = {band:.2} N): a low reading \
                     could let the probe past the limit",
                    c.force_noise_n,
                    SENSOR_NOISE_SIGMAS * c.force_noise_n,
                    k.force_limit_n,
                    k.force_max_n
                ),
                expected: format!(
                    "contact.force_noise_n <= {:.3} N, or a wider band",
                    band / SENSOR_NOISE_SIGMAS
                ),
            });
        }
        Ok(())
    }

    /// Serialises back to TOML (embedded in MCAP metadata).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a validated config always serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> String {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/sim.toml");
        std::fs::read_to_string(path).expect("configs/sim.toml ships with the repo")
    }

    #[test]
    fn shipped_config_parses_and_equals_defaults() {
        let cfg = Config::parse(&shipped(), "sim.toml").unwrap();
        assert_eq!(cfg, Config::default());
    }

    #[test]
    fn unknown_key_is_rejected_by_name() {
        let err = Config::parse("[controller]\nforce_limt_n = 20.0\n", "t").unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, ConfigError::Parse { .. }));
        assert!(msg.contains("force_limt_n"), "{msg}");
    }

    #[test]
    fn tgc_is_a_switch_named_in_its_error() {
        assert!(Config::default().probe.tgc, "on by default");
        let off = Config::parse("[probe]\ntgc = false\n", "t").unwrap();
        assert!(!off.probe.tgc);
        assert_eq!(Config::parse(&off.to_toml(), "again").unwrap(), off);
        for bad in ["\"off\"", "0", "1.0"] {
            let err = Config::parse(&format!("[probe]\ntgc = {bad}\n"), "t").unwrap_err();
            let msg = err.to_string();
            assert!(
                msg.contains("`probe.tgc`") && msg.contains("expected true") && msg.contains(bad),
                "{msg}"
            );
        }
    }

    #[test]
    fn recording_start_is_optional_and_checked() {
        assert_eq!(Config::default().logging.start_time_ns, None);
        assert!(!Config::default().to_toml().contains("start_time_ns"));
        let pinned =
            Config::parse("[logging]\nstart_time_ns = 1700000000000000000\n", "t").unwrap();
        assert_eq!(
            pinned.logging.start_time_ns,
            Some(1_700_000_000_000_000_000)
        );
        assert_eq!(Config::parse(&pinned.to_toml(), "again").unwrap(), pinned);
        let err = Config::parse("[logging]\nstart_time_ns = 4102444800000000000\n", "t")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("logging.start_time_ns") && err.contains("2100"),
            "{err}"
        );
        let err = Config::parse("[logging]\nstart_time_ns = -1\n", "t")
            .unwrap_err()
            .to_string();
        assert!(err.contains("start_time_ns"), "{err}");
    }

    #[test]
    fn unknown_section_is_rejected() {
        let err = Config::parse("[robot_arm]\nx = 1\n", "t").unwrap_err();
        assert!(err.to_string().contains("robot_arm"), "{err}");
    }

    #[test]
    fn wrong_type_names_the_key() {
        let err = Config::parse("[sim]\nseed = \"abc\"\n", "t").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("seed"), "{msg}");
    }

    #[test]
    fn out_of_range_names_key_value_and_range() {
        let err = Config::parse("[controller]\nforce_limit_n = 500.0\n", "t").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("controller.force_limit_n"), "{msg}");
        assert!(msg.contains("500"), "{msg}");
        assert!(msg.contains("[1, 50]"), "{msg}");
    }

    #[test]
    fn setpoint_must_sit_inside_the_force_band() {
        let err = Config::parse("[controller]\nforce_setpoint_n = 18.0\n", "t").unwrap_err();
        assert!(
            err.to_string().contains("controller.force_setpoint_n"),
            "{err}"
        );
    }

    #[test]
    fn rates_must_divide_the_servo_rate() {
        let err = Config::parse("[sim]\ncontrol_rate_hz = 3.0\n", "t").unwrap_err();
        assert!(err.to_string().contains("sim.control_rate_hz"), "{err}");
    }

    #[test]
    fn bad_enum_value_lists_the_choices() {
        let err = Config::parse("[policy]\nkind = \"magic\"\n", "t").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("policy.kind") && msg.contains("onnx"), "{msg}");
        let err = Config::parse("[controller]\nregulated_force = \"normal\"\n", "t").unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("regulated_force") && msg.contains("`axial` or `magnitude`"),
            "{msg}"
        );
        let cfg = Config::parse("[controller]\nregulated_force = \"axial\"\n", "t").unwrap();
        assert_eq!(cfg.controller.regulated_force, RegulatedForce::Axial);
    }

    #[test]
    fn missing_file_is_a_clear_error() {
        let err = Config::from_file("/nonexistent/sim.toml").unwrap_err();
        assert!(err.to_string().contains("/nonexistent/sim.toml"), "{err}");
    }

    #[test]
    fn nan_is_out_of_range() {
        let err = Config::parse("[probe]\ndepth_m = nan\n", "t").unwrap_err();
        assert!(err.to_string().contains("probe.depth_m"), "{err}");
    }

    #[test]
    fn round_trips_through_toml() {
        let cfg = Config::default();
        assert_eq!(Config::parse(&cfg.to_toml(), "t").unwrap(), cfg);
    }

    #[test]
    fn a_scan_starts_from_a_seed_or_from_a_whole_explicit_pose() {
        let text = "[policy]\nscans = [{ phantom_seed = 1003, start_seed = 2 }, \
                    { phantom_seed = 1004, start_position = [0.45, 0.02, 0.1], \
                    start_orientation = [0.0, 1.0, 0.0, 0.0] }]\n";
        let cfg = Config::parse(text, "t").unwrap();
        let scans = &cfg.policy.scans;
        assert_eq!(scans[0].start_pose(), None);
        assert_eq!(
            scans[1].start_pose(),
            Some(([0.45, 0.02, 0.1], [0.0, 1.0, 0.0, 0.0]))
        );
        assert_eq!(Config::parse(&cfg.to_toml(), "t").unwrap(), cfg);
        let bad = |scan: &str| {
            let text = format!("[policy]\nscans = [{{ phantom_seed = 1, {scan} }}]\n");
            Config::parse(&text, "t").unwrap_err().to_string()
        };
        let msg = bad("start_position = [0.45, 0.02, 0.1]");
        assert!(
            msg.contains("policy.scans[0].start_position, policy.scans[0].start_orientation")
                && msg.contains("only one of the two"),
            "{msg}"
        );
        let msg = bad("start_position = [0.4, 0.0, 0.1], start_orientation = [0.0, 0.0, 0.0, 0.0]");
        assert!(
            msg.contains("policy.scans[0].start_orientation") && msg.contains("non-zero norm"),
            "{msg}"
        );
        let msg = bad("start_position = [0.4, nan, 0.1], start_orientation = [0.0, 1.0, 0.0, 0.0]");
        assert!(msg.contains("policy.scans[0].start_position"), "{msg}");
        let msg = bad("start_position = [0.4, 0.1], start_orientation = [0.0, 1.0, 0.0, 0.0]");
        assert!(
            msg.contains("expected 3 numbers [x, y, z] in metres, got 2"),
            "{msg}"
        );
    }

    #[test]
    fn a_workspace_corner_needs_exactly_three_numbers() {
        // serde's [f64; 3] took the first three of four silently.
        let text = "[controller]\nworkspace_min_m = [0.33, -0.17, 0.0, 9.0]\n";
        let msg = Config::parse(text, "t.toml").unwrap_err().to_string();
        assert!(msg.contains("workspace_min_m"), "{msg}");
        assert!(
            msg.contains("expected 3 numbers [x, y, z] in metres, got 4"),
            "{msg}"
        );
        let ok = "[controller]\nworkspace_min_m = [0.3, -0.17, 0.0]\n";
        assert_eq!(
            Config::parse(ok, "t.toml")
                .unwrap()
                .controller
                .workspace_min_m[0],
            0.3
        );
    }
}
