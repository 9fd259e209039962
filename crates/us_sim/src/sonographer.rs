//! The simulated sonographer: a demonstrator that sees the ground truth and
//! moves the probe, one sample step at a time, from wherever it is to the
//! standard plane, then holds still, as a hand guiding the probe would.
//!
//! Two layers:
//! - [`expert_action`]: pure and stateless, the ideal hand's `(dP, dO)` for
//!   any probe pose and target (this is the "human guidance" of
//!   post-optimization: it must answer for any state, not only on its own path);
//! - [`Sonographer`]: one demonstrator in one episode, seeded, with the human
//!   imperfections of [`SonographerConfig`]: tremor noise, a systematic bias
//!   of where it thinks the target is, a per-scan hand speed, scans that pass
//!   the target and come back, and hesitations. Deterministic given the seed
//!   and the sequence of poses it is shown; `Clone` is its snapshot.
//!
//! A moving target (a breathing patient) is tracked as a person tracks one: the hand sees
//! the plane [`REACTION_LAG_S`] late, extrapolates its motion over that lag and the coming
//! step, and adds that motion to its own (feed-forward), up to [`TRACKING_SPEED_FACTOR`]
//! times its hand speed; a hold follows the plane instead of standing still. A predictive
//! hand (`sonographer.predictive_tracking`) also extrapolates the plane's acceleration and
//! keeps closing its error while it holds: ~0.6 mm RMS behind a 10 mm / 4 s breath in the
//! 10 Hz loop instead of ~2.6 mm. A target that does not move leaves every action as it was
//! without tracking.
//!
//! Depth is not the hand's business here: the force loop of the controller
//! owns the probe axis, so the expert moves the probe only across its axis
//! (an axial `dP` would nudge the force setpoint instead).
//!
//! Hand speed: free-hand abdominal sweeps run at roughly 5-10 mm/s (the
//! project's design brief); the default 8 mm/s (`sonographer.speed_m_s`)
//! gives 0.8 mm per 10 Hz sample.
//! Approaching the target the hand slows down in proportion to the remaining
//! error, which is consistent with the reference data set averaging ~21 s per
//! scan over 1-3 cm (21,221 samples / 100 demonstrations at 10 Hz, Deng et
//! al. 2021), most of it spent on the fine approach and the hold. The
//! rotation speed (10 deg/s) is an assumption of the same order.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use us_core::config::SonographerConfig;
use us_core::quat;
use us_core::Action;

/// Tuning of the ideal hand of [`expert_action`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExpertParams {
    /// Interval one action covers (the sample period), s.
    pub step_s: f64,
    /// Top hand speed across the probe axis, m/s.
    pub speed_m_s: f64,
    /// Top hand rotation speed, rad/s (assumed ~10 deg/s for a hand turning a probe).
    pub angular_speed_rad_s: f64,
    /// Fraction of the remaining error corrected per step near the target
    /// (a proportional approach: it slows down as it arrives, no overshoot).
    pub approach_gain: f64,
}

impl ExpertParams {
    /// The configured hand, each action spanning `step_s` seconds (the sample period).
    pub fn from_config(cfg: &SonographerConfig, step_s: f64) -> Self {
        Self {
            step_s,
            speed_m_s: cfg.speed_m_s,
            ..Self::default()
        }
    }
}

impl Default for ExpertParams {
    fn default() -> Self {
        Self {
            step_s: 0.1,
            speed_m_s: 0.008,
            angular_speed_rad_s: 10f64.to_radians(),
            approach_gain: 0.35,
        }
    }
}

/// The ideal hand's action from `probe` towards `target` (both the probe
/// frame in `base`): `dP` across the probe axis, at most `speed * step`
/// long and a fraction `approach_gain` of the remaining error; `dO` turns
/// the orientation the same way, with `apply_delta(O, dO)` landing exactly on
/// the planned orientation.
pub fn expert_action(
    probe: &Isometry3<f64>,
    target: &Isometry3<f64>,
    params: &ExpertParams,
) -> Action {
    let axis = probe.rotation * Vector3::z();
    let e = target.translation.vector - probe.translation.vector;
    let lateral = e - axis * e.dot(&axis);
    let dist = lateral.norm();
    let step = (params.speed_m_s * params.step_s).min(params.approach_gain * dist);
    let dp = if dist > 0.0 {
        lateral * (step / dist)
    } else {
        Vector3::zeros()
    };
    let next = turn_towards(&probe.rotation, &target.rotation, params);
    Action {
        dp: [dp.x, dp.y, dp.z],
        d_o: quat::delta(quat::to_wxyz(&probe.rotation), quat::to_wxyz(&next)),
    }
}

/// One step of rotation from `from` towards `to` under the expert's limits.
fn turn_towards(
    from: &UnitQuaternion<f64>,
    to: &UnitQuaternion<f64>,
    params: &ExpertParams,
) -> UnitQuaternion<f64> {
    let angle = from.angle_to(to);
    if angle < 1e-12 {
        return *from;
    }
    let step = (params.angular_speed_rad_s * params.step_s).min(params.approach_gain * angle);
    // `rotation_to` is the short way round; scaling its angle keeps the axis.
    let rel = from.rotation_to(to);
    let scaled = rel.powf(step / angle);
    scaled * from
}

/// Error of `probe` from `target`: lateral distance (m) across the probe axis and angle (rad).
pub fn pose_error(probe: &Isometry3<f64>, target: &Isometry3<f64>) -> (f64, f64) {
    let axis = probe.rotation * Vector3::z();
    let e = target.translation.vector - probe.translation.vector;
    (
        (e - axis * e.dot(&axis)).norm(),
        probe.rotation.angle_to(&target.rotation),
    )
}

/// Within this lateral error (m) and angle (rad) the sonographer stops and holds.
pub const HOLD_ENTER: (f64, f64) = (0.0008, 0.015);
/// Beyond this lateral error (m) or angle (rad) a holding sonographer corrects again.
pub const HOLD_EXIT: (f64, f64) = (0.0025, 0.05);
/// Longest hesitation, in steps.
pub const MAX_HESITATION_STEPS: u32 = 5;
/// Range of how far an overshooting scan passes the target, m.
pub const OVERSHOOT_RANGE_M: (f64, f64) = (0.004, 0.010);
/// A search starts only when the target lies at least this far across the image plane, m
/// (closer, the section barely changes with the side and a sonographer just centres it).
pub const SEARCH_MIN_OFFSET_M: f64 = 0.003;
/// A searching hand turns back once the kidney's section has shrunk by this fraction of the
/// standard plane's area below the largest it saw on the way (or once a section it saw is gone).
pub const SEARCH_SHRINK: f64 = 0.15;
/// Longest wrong-way sweep before the hand turns back regardless, m: the default of
/// `sonographer.search_sweep_m`. With nothing in view the sweep finds a target on its own side
/// up to this plus the ~20 mm the section shows from (so up to ~35 mm: every training start,
/// 1-3 cm, but not a far one).
pub const SEARCH_MAX_M: f64 = 0.015;
/// The demo's survey leg (`sonographer.survey_leg_m`, configs/demo/sim_survey.toml), m: a
/// searching hand that has not yet seen the kidney surveys across the image plane in legs of
/// growing reach, leg `k` sweeping to `(k + 1)` times the leg from where the survey began, on
/// the probe's +y side first and then alternating (+30 mm, -60 mm, +90 mm, ...), as a
/// sonographer who has lost the organ sweeps further each time. The kidney's section shows
/// within about 20 mm across the plane (the demo's phantoms 1000-1004: 0.13-0.25 of the
/// standard section at 20 mm, none at 25 mm), so a first leg of 30 mm finds a target up to
/// 50 mm away on the +y side without a turn, and the second one up to 80 mm on the -y side;
/// a longer first leg costs every start on the -y side twice its length.
pub const SURVEY_LEG_M: f64 = 0.03;
/// Hand-speed factor of a searching scan while the kidney is out of view: a survey sweep,
/// slowed to the scan's own speed once the organ appears. At the default 8 mm/s hand this is
/// 16 mm/s, within the 5-20 mm/s of hand-guided scans (configs/sim.toml, `[controller]`
/// `max_linear_speed_m_s`); without it, a start 25-30 mm the wrong side with nothing in
/// view ran out of the 30 s scan (12 of 200 held-out scans of the noise-free searching hand).
pub const SEARCH_SURVEY_SPEED_FACTOR: f64 = 2.0;
/// With `sonographer.search_again`, a hand that found the kidney searches again once its
/// section falls below this fraction of the standard plane's: the acceptable plane's least
/// (`ground_truth::ACCEPT_VISIBLE_FRACTION`), where the image says the plane is lost.
pub const SEARCH_AGAIN_VISIBLE: f64 = crate::ground_truth::ACCEPT_VISIBLE_FRACTION;

/// How late the hand sees the plane move, s: a simple visual reaction time is about
/// 0.2-0.25 s (Woods et al. 2015, Front Hum Neurosci 9:131).
pub const REACTION_LAG_S: f64 = 0.2;
/// Top speed of a hand tracking a moving plane, as a multiple of its scanning speed: the same
/// factor as its survey sweep ([`SEARCH_SURVEY_SPEED_FACTOR`]), 16 mm/s at the default hand,
/// the peak speed of a 10 mm / 4 s breath (15.7 mm/s).
pub const TRACKING_SPEED_FACTOR: f64 = SEARCH_SURVEY_SPEED_FACTOR;

/// The way leg `leg` of a survey goes along its axis: +1 for the first and every other one.
fn leg_sign(leg: u32) -> f64 {
    if leg % 2 == 0 {
        1.0
    } else {
        -1.0
    }
}

/// Where a scan is in its search across the image plane (see [`Sonographer::action_for_view`]).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Search {
    /// This scan does not search (or has not been shown an image yet).
    Off,
    /// It will search when first shown the image with the target across the plane.
    Pending,
    /// Sweeping along `dir` (base; the probe's +y when the search began) from `from`, the
    /// target lying the other way; the largest section seen on the way `best`.
    Sweeping {
        dir: Vector3<f64>,
        from: Vector3<f64>,
        best: f64,
    },
    /// Nothing seen yet: leg `leg` of the survey (see [`SURVEY_LEG_M`]) along `axis` (base;
    /// the probe's +y when the survey began) from `from`. A leg ends only where it reaches:
    /// a probe that someone else (a policy, under DAgger) takes the other way, or past the
    /// leg's end, is told to go on with the plan, not followed (followed, the labels would say
    /// "keep going whichever way you go", and the policy would never learn to turn).
    Surveying {
        axis: Vector3<f64>,
        from: Vector3<f64>,
        leg: u32,
    },
    /// Turned back: it goes to the target like any scan.
    Done,
    /// Done, and the section has been acceptable since (`sonographer.search_again`): losing
    /// it now starts a new search.
    Found,
}

/// One simulated sonographer in one episode (see the module docs).
#[derive(Clone, Debug)]
pub struct Sonographer {
    cfg: SonographerConfig,
    params: ExpertParams,
    rng: ChaCha8Rng,
    /// Perceived target offset, expressed in the target frame (x, y only), m.
    bias_in_target: Vector3<f64>,
    /// This scan's hand speed factor.
    speed_factor: f64,
    /// Distance past the target this scan aims at first (0 = no overshoot), m.
    overshoot_m: f64,
    /// Direction of the overshoot in `base`, fixed at the first step.
    overshoot_dir: Option<Vector3<f64>>,
    /// True once the overshoot point has been reached (correcting back).
    overshoot_done: bool,
    /// Steps of hesitation left.
    hesitation_left: u32,
    /// Holding still at the (perceived) target.
    holding: bool,
    search: Search,
    steps: u64,
    /// The true target at the last calls, newest last (enough for the reaction lag).
    seen: VecDeque<Vector3<f64>>,
}

impl Sonographer {
    /// A sonographer for one episode, its imperfections drawn from `seed`.
    pub fn new(cfg: &SonographerConfig, seed: u64) -> Self {
        Self::with_params(cfg, ExpertParams::default(), seed)
    }

    /// The sonographer of one demonstration or teaching episode: its hand tuned from `cfg`
    /// for actions that each span one sample interval at `sample_rate_hz` (what a trained
    /// policy's action spans), its imperfections drawn from `seed`.
    pub fn at_sample_rate(cfg: &SonographerConfig, sample_rate_hz: f64, seed: u64) -> Self {
        Self::with_params(
            cfg,
            ExpertParams::from_config(cfg, 1.0 / sample_rate_hz),
            seed,
        )
    }

    /// [`Sonographer::new`] with explicit hand tuning (e.g. another sample period).
    pub fn with_params(cfg: &SonographerConfig, params: ExpertParams, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x736f_6e6f_6772_6170);
        let phi = rng.random_range(0.0..std::f64::consts::TAU);
        let bias_in_target = Vector3::new(phi.cos(), phi.sin(), 0.0) * cfg.bias_m;
        let speed_factor = 1.0 + cfg.speed_variation * rng.random_range(-1.0..=1.0);
        let overshoot_m = if rng.random_bool(cfg.overshoot_probability) {
            rng.random_range(OVERSHOOT_RANGE_M.0..OVERSHOOT_RANGE_M.1)
        } else {
            0.0
        };
        // Drawn only when enabled, so a config without searches keeps every other draw.
        let search = if cfg.search_probability > 0.0 && rng.random_bool(cfg.search_probability) {
            Search::Pending
        } else {
            Search::Off
        };
        Self {
            cfg: cfg.clone(),
            params,
            rng,
            bias_in_target,
            speed_factor,
            overshoot_m,
            overshoot_dir: None,
            overshoot_done: false,
            hesitation_left: 0,
            holding: false,
            search,
            steps: 0,
            seen: VecDeque::new(),
        }
    }

    /// This scan's hand-speed factor (1 = nominal).
    pub fn speed_factor(&self) -> f64 {
        self.speed_factor
    }

    /// How far this scan passes the target before correcting, m (0 = it does not).
    pub fn overshoot_m(&self) -> f64 {
        self.overshoot_m
    }

    /// True while the sonographer holds still at what it believes is the target.
    pub fn is_holding(&self) -> bool {
        self.holding
    }

    /// Actions given so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Where this sonographer believes the target is (its bias applied), in `base`.
    pub fn perceived_target(&self, target: &Isometry3<f64>) -> Isometry3<f64> {
        let mut t = *target;
        t.translation.vector += target.rotation * self.bias_in_target;
        t
    }

    /// The hand's next action for the probe at `probe` (probe in `base`),
    /// the true standard plane being `target` (probe frame in `base`).
    /// Any pose is a valid input. A hand shown no image never searches.
    pub fn action_for(&mut self, probe: &Isometry3<f64>, target: &Isometry3<f64>) -> Action {
        self.action_for_view(probe, target, None)
    }

    /// True while this scan sweeps away from the target across the image plane (searching).
    pub fn is_searching(&self) -> bool {
        matches!(self.search, Search::Sweeping { .. })
    }

    /// The leg of the survey this scan is on while it has not seen the kidney yet (see
    /// [`SURVEY_LEG_M`]), else `None`.
    pub fn survey_leg(&self) -> Option<u32> {
        match self.search {
            Search::Surveying { leg, .. } => Some(leg),
            _ => None,
        }
    }

    /// [`Sonographer::action_for`] for a hand that also watches the image: `visible` is the
    /// kidney's section in it as a fraction of the standard plane's (ground truth's
    /// `kidney_visible_fraction`). A searching scan (`sonographer.search_probability`)
    /// whose target lies across the image plane first moves towards the probe's +y side,
    /// whichever side the target is on (one frame does not tell the side, so the first move
    /// is a convention a policy can see), and, if the target lay the other way, turns back
    /// when the section has shrunk by [`SEARCH_SHRINK`] (or after `sonographer.search_sweep_m`,
    /// by default [`SEARCH_MAX_M`]): every turn is decided by what the image showed, as a
    /// sonographer finds the side by moving.
    /// With `sonographer.survey_leg_m` > 0, shown a first image without the kidney, it surveys
    /// in legs of growing reach ([`SURVEY_LEG_M`]) until the kidney appears, then goes to it.
    pub fn action_for_view(
        &mut self,
        probe: &Isometry3<f64>,
        target: &Isometry3<f64>,
        visible: Option<f64>,
    ) -> Action {
        self.steps += 1;
        let (target, feed_forward) = self.track(target, probe);
        let target = &target;
        let perceived = self.perceived_target(target);
        let mut aim = perceived;
        if let Some(v) = visible {
            self.update_search(probe, &perceived, v);
        }
        let sweep = match self.search {
            Search::Sweeping { dir, .. } => Some(dir),
            Search::Surveying { axis, leg, .. } => Some(axis * leg_sign(leg)),
            _ => None,
        };
        if let Some(dir) = sweep {
            // Keep correcting along the array and in rotation; across the plane, keep sweeping.
            let across = probe.rotation * Vector3::y();
            let e = perceived.translation.vector - probe.translation.vector;
            aim.translation.vector =
                probe.translation.vector + (e - across * e.dot(&across)) + dir * SEARCH_MAX_M;
        } else if self.overshoot_m > 0.0 && !self.overshoot_done {
            let axis = probe.rotation * Vector3::z();
            let dir = *self.overshoot_dir.get_or_insert_with(|| {
                let e = perceived.translation.vector - probe.translation.vector;
                (e - axis * e.dot(&axis))
                    .try_normalize(1e-9)
                    .unwrap_or_else(|| target.rotation * Vector3::x())
            });
            aim.translation.vector += dir * self.overshoot_m;
            let (d, _) = pose_error(probe, &aim);
            if d < 0.5 * HOLD_EXIT.0 {
                self.overshoot_done = true;
                aim = perceived;
            }
        }

        let (dist, angle) = pose_error(probe, &aim);
        // A hold follows a moving plane; a predictive hand also keeps closing its error within
        // the hold band (pursuit corrects continuously), where a lagged one only follows.
        let hold = Action {
            dp: if self.cfg.predictive_tracking && feed_forward != Vector3::zeros() {
                let closing = Vector3::from(expert_action(probe, &aim, &self.params).dp);
                self.tracking_capped(closing + feed_forward).into()
            } else {
                feed_forward.into()
            },
            ..Action::default()
        };
        if self.holding {
            if dist > HOLD_EXIT.0 || angle > HOLD_EXIT.1 {
                self.holding = false;
            } else {
                return hold;
            }
        } else if aim == perceived && dist < HOLD_ENTER.0 && angle < HOLD_ENTER.1 {
            self.holding = true;
            return hold;
        }

        if self.hesitation_left > 0 {
            self.hesitation_left -= 1;
            return Action::default();
        }
        if self.cfg.hesitation_probability > 0.0
            && self.rng.random_bool(self.cfg.hesitation_probability)
        {
            self.hesitation_left = self.rng.random_range(0..MAX_HESITATION_STEPS);
            return Action::default();
        }

        // A searching hand that sees no kidney sweeps faster (what it sees tells it to).
        let survey = self.search != Search::Off && visible.is_some_and(|v| v <= 0.0);
        let speed = self.speed_factor
            * if survey {
                SEARCH_SURVEY_SPEED_FACTOR
            } else {
                1.0
            };
        let params = ExpertParams {
            speed_m_s: self.params.speed_m_s * speed,
            angular_speed_rad_s: self.params.angular_speed_rad_s * self.speed_factor,
            ..self.params
        };
        let mut ideal = expert_action(probe, &aim, &params);
        if feed_forward != Vector3::zeros() {
            // The plane's own motion on top of the approach.
            ideal.dp = self
                .tracking_capped(Vector3::from(ideal.dp) + feed_forward)
                .into();
        }
        self.with_tremor(probe, ideal)
    }

    /// `dp` (one step, m) shortened to the hand's tracking speed ([`TRACKING_SPEED_FACTOR`]).
    fn tracking_capped(&self, dp: Vector3<f64>) -> Vector3<f64> {
        let top = TRACKING_SPEED_FACTOR * self.params.speed_m_s * self.speed_factor;
        dp * (top * self.params.step_s / dp.norm()).min(1.0)
    }

    /// The target as the hand perceives it, [`REACTION_LAG_S`] late and extrapolated over the
    /// lag (the lagged hand: and the coming step), and the plane's motion over the coming step
    /// across the probe axis (the feed-forward); the target itself and zero for a target that
    /// does not move. The extrapolation carries the plane's last velocity and, with
    /// `sonographer.predictive_tracking`, its acceleration too.
    fn track(
        &mut self,
        target: &Isometry3<f64>,
        probe: &Isometry3<f64>,
    ) -> (Isometry3<f64>, Vector3<f64>) {
        let step = self.params.step_s;
        let lag = (REACTION_LAG_S / step).round() as usize;
        self.seen.push_back(target.translation.vector);
        while self.seen.len() > lag + 3 {
            self.seen.pop_front();
        }
        let n = self.seen.len();
        let at = |back: usize| self.seen[n.saturating_sub(1 + lag + back)];
        let late = at(0);
        let per_step = late - at(1);
        if per_step == Vector3::zeros() && late == target.translation.vector {
            return (*target, Vector3::zeros());
        }
        // The lagged hand aims a step beyond the plane it extrapolates to now and adds the
        // coming step's motion on top, so it counts that step twice (it leads a breath by a
        // step); the predictive one aims at the plane now and lets the feed-forward carry it.
        let (ahead, accel) = if self.cfg.predictive_tracking {
            (lag as f64, per_step - (at(1) - at(2)))
        } else {
            ((lag + 1) as f64, Vector3::zeros())
        };
        // A constant second difference: x(k + m) = x(k) + m v(k) + m (m + 1) / 2 a.
        let mut perceived = *target;
        perceived.translation.vector =
            late + per_step * ahead + accel * (ahead * (ahead + 1.0) / 2.0);
        let motion = per_step + accel * (ahead + 1.0);
        let axis = probe.rotation * Vector3::z();
        (perceived, motion - axis * motion.dot(&axis))
    }

    /// Starts, follows and ends the search from the section `visible` in the image now.
    fn update_search(&mut self, probe: &Isometry3<f64>, perceived: &Isometry3<f64>, visible: f64) {
        let p = probe.translation.vector;
        let across = probe.rotation * Vector3::y();
        let e_y = (perceived.translation.vector - p).dot(&across);
        match self.search {
            Search::Done if self.cfg.search_again && visible >= SEARCH_AGAIN_VISIBLE => {
                self.search = Search::Found;
            }
            // Lost with the plane on the -y side: sweep +y as at the start (on the +y side the
            // hand goes there, which is the same move).
            Search::Found if visible < SEARCH_AGAIN_VISIBLE && e_y <= -SEARCH_MIN_OFFSET_M => {
                self.search = Search::Sweeping {
                    dir: across,
                    from: p,
                    best: visible,
                };
            }
            Search::Pending => {
                // Close to the plane, or the target on the +y side the search starts towards
                // anyway: the hand simply goes there.
                self.search = if visible <= 0.0 && self.cfg.survey_leg_m > 0.0 {
                    Search::Surveying {
                        axis: across,
                        from: p,
                        leg: 0,
                    }
                } else if e_y <= -SEARCH_MIN_OFFSET_M {
                    Search::Sweeping {
                        dir: across,
                        from: p,
                        best: visible,
                    }
                } else {
                    Search::Done
                };
            }
            Search::Sweeping { dir, from, best } => {
                let best = best.max(visible);
                let shrunk = visible < best - SEARCH_SHRINK || (best > 0.0 && visible <= 0.0);
                // Along the sweep: a probe that someone else (a policy, under DAgger) moved the
                // other way has shown the hand the section growing towards the plane.
                let progress = (p - from).dot(&dir);
                let too_far = progress >= self.cfg.search_sweep_m;
                let went_back = progress <= -SEARCH_MIN_OFFSET_M;
                self.search = if shrunk || too_far || went_back {
                    Search::Done
                } else {
                    Search::Sweeping { dir, from, best }
                };
            }
            Search::Surveying { axis, from, leg } => {
                // The kidney came into view ahead: the hand goes to it.
                if visible > 0.0 {
                    self.search = Search::Done;
                    return;
                }
                let along = (p - from).dot(&axis) * leg_sign(leg);
                let reach = f64::from(leg + 1) * self.cfg.survey_leg_m;
                self.search = Search::Surveying {
                    axis,
                    from,
                    leg: leg + u32::from(along >= reach),
                };
            }
            Search::Off | Search::Done | Search::Found => {}
        }
    }

    /// Adds hand tremor: translation noise across the probe axis and a small random rotation.
    fn with_tremor(&mut self, probe: &Isometry3<f64>, ideal: Action) -> Action {
        let sp = self.cfg.position_noise_m;
        let sr = self.cfg.rotation_noise_rad;
        let mut gauss = |s: f64| -> f64 {
            let n: f64 = self.rng.sample(StandardNormal);
            n * s
        };
        let axis = probe.rotation * Vector3::z();
        let n = Vector3::new(gauss(sp), gauss(sp), gauss(sp));
        let dp = Vector3::from(ideal.dp) + (n - axis * n.dot(&axis));
        let o = quat::to_wxyz(&probe.rotation);
        let planned = quat::apply_delta(o, ideal.d_o)
            .and_then(quat::from_wxyz)
            .unwrap_or(probe.rotation);
        let wobble = Vector3::new(gauss(sr), gauss(sr), gauss(sr));
        let noisy = match Unit::try_new(wobble, 1e-15) {
            Some(ax) => UnitQuaternion::from_axis_angle(&ax, wobble.norm()) * planned,
            None => planned,
        };
        Action {
            dp: [dp.x, dp.y, dp.z],
            d_o: quat::delta(o, quat::to_wxyz(&noisy)),
        }
    }
}
