//! The simulated sonographer's decisions, integrated kinematically (the pose
//! moves exactly by each action), so the hand's logic is tested on its own;
//! the closed loop through the controller and contact is in `env.rs`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use us_core::config::SonographerConfig;
use us_core::{quat, Action};
use us_sim::sonographer::{
    expert_action, pose_error, ExpertParams, Sonographer, HOLD_ENTER, SEARCH_MAX_M,
    SEARCH_SURVEY_SPEED_FACTOR, SURVEY_LEG_M,
};

/// The standard plane somewhere in `base`, beam pointing down and a little tilted.
fn target() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.45, 0.01, 0.12),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI + 0.05, -0.03, 0.4),
    )
}

/// Applies an action the way the controller does, without its limits: P + dP, normalize(O + dO).
fn apply(p: &Isometry3<f64>, a: &Action) -> Isometry3<f64> {
    let o = quat::apply_delta(quat::to_wxyz(&p.rotation), a.d_o).expect("a valid dO");
    Isometry3::from_parts(
        Translation3::from(p.translation.vector + Vector3::from(a.dp)),
        quat::from_wxyz(o).unwrap(),
    )
}

/// The target's pose moved `y` m across its image plane (its +y), orientation kept.
fn across_from(t: &Isometry3<f64>, y: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(t.translation.vector + t.rotation * Vector3::new(0.0, y, 0.0)),
        t.rotation,
    )
}

/// The part of an action's dP across the image plane of the probe at `p` (its +y), m.
fn dp_across(p: &Isometry3<f64>, a: &Action) -> f64 {
    Vector3::from(a.dp).dot(&(p.rotation * Vector3::y()))
}

/// A pose 1-3 cm off the target (across its beam), tilted by up to ~6 deg.
fn random_start(rng: &mut impl Rng) -> Isometry3<f64> {
    let t = target();
    let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let r = rng.random_range(0.01..0.03);
    let off = t.rotation * Vector3::new(r * phi.cos(), r * phi.sin(), 0.0);
    let tilt = UnitQuaternion::from_euler_angles(
        rng.random_range(-0.06..0.06),
        rng.random_range(-0.06..0.06),
        rng.random_range(-0.1..0.1),
    );
    Isometry3::from_parts(
        Translation3::from(t.translation.vector + off),
        tilt * t.rotation,
    )
}

#[test]
fn expert_moves_across_the_beam_at_hand_speed_and_turns_towards_the_target() {
    let params = ExpertParams::default();
    let t = target();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..50 {
        let p = random_start(&mut rng);
        let a = expert_action(&p, &t, &params);
        let dp = Vector3::from(a.dp);
        let axis = p.rotation * Vector3::z();
        assert!(dp.dot(&axis).abs() < 1e-12, "commanded depth");
        // Far from the target the hand moves at its top speed: 0.8 mm per 10 Hz sample.
        assert!((dp.norm() - params.speed_m_s * params.step_s).abs() < 1e-12);
        let (d0, a0) = pose_error(&p, &t);
        let next = apply(&p, &a);
        let (d1, a1) = pose_error(&next, &t);
        assert!(
            d1 < d0 && a1 < a0,
            "did not get closer: {d0}->{d1}, {a0}->{a1}"
        );
        assert!(a0 - a1 <= params.angular_speed_rad_s * params.step_s + 1e-9);
    }
}

#[test]
fn expert_answers_any_pose_and_converges_without_overshoot() {
    let params = ExpertParams::default();
    let t = target();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for _ in 0..20 {
        // Any pose at all, including far away and upside down.
        let mut p = Isometry3::from_parts(
            Translation3::new(
                rng.random_range(0.2..0.7),
                rng.random_range(-0.3..0.3),
                rng.random_range(0.0..0.4),
            ),
            UnitQuaternion::from_euler_angles(
                rng.random_range(-3.0..3.0),
                rng.random_range(-1.5..1.5),
                rng.random_range(-3.0..3.0),
            ),
        );
        let mut prev = f64::INFINITY;
        for _ in 0..3000 {
            let a = expert_action(&p, &t, &params);
            assert!(a.is_finite());
            p = apply(&p, &a);
            let (_, ang) = pose_error(&p, &t);
            assert!(ang <= prev + 1e-9, "angle grew: {prev} -> {ang}");
            prev = ang;
        }
        let (d, ang) = pose_error(&p, &t);
        assert!(d < 1e-4 && ang < 1e-4, "ended {d} m, {ang} rad off");
    }
}

#[test]
fn a_perfect_sonographer_reaches_the_target_and_then_holds_still() {
    let cfg = SonographerConfig::default().without_imperfections();
    let t = target();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut p = random_start(&mut rng);
    let mut son = Sonographer::new(&cfg, 5);
    let mut reached = None;
    for k in 0..400 {
        let a = son.action_for(&p, &t);
        if son.is_holding() {
            assert_eq!(a, Action::default(), "moved while holding");
            reached.get_or_insert(k);
        }
        p = apply(&p, &a);
    }
    let k = reached.expect("never reached the target");
    // 1-3 cm at 8 mm/s plus the slow final approach: a few seconds at 10 Hz.
    assert!(k < 150, "took {k} steps");
    let (d, ang) = pose_error(&p, &t);
    assert!(d < HOLD_ENTER.0 && ang < HOLD_ENTER.1);
}

#[test]
fn imperfect_sonographers_still_arrive_and_hold_near_their_perceived_target() {
    let cfg = SonographerConfig::default();
    let t = target();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut steps = Vec::new();
    for seed in 0..40 {
        let mut p = random_start(&mut rng);
        let mut son = Sonographer::new(&cfg, seed);
        let mut reached = None;
        for k in 0..600 {
            let a = son.action_for(&p, &t);
            if son.is_holding() && reached.is_none() {
                reached = Some(k);
            }
            p = apply(&p, &a);
        }
        let k = reached.unwrap_or_else(|| panic!("sonographer {seed} never settled"));
        steps.push(k);
        let (d, _) = pose_error(&p, &t);
        // Its bias is at most bias_m; it holds within the hold-exit band of that.
        assert!(d < cfg.bias_m + 0.003, "sonographer {seed} ended {d} m off");
    }
    let mean = steps.iter().sum::<usize>() as f64 / steps.len() as f64;
    assert!(mean > 20.0 && mean < 200.0, "mean steps {mean}");
}

#[test]
fn the_same_seed_gives_the_same_scan_and_another_seed_another() {
    let cfg = SonographerConfig::default();
    let t = target();
    let scan = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut p = random_start(&mut rng);
        let mut son = Sonographer::new(&cfg, seed);
        (0..100)
            .map(|_| {
                let a = son.action_for(&p, &t);
                p = apply(&p, &a);
                a.to_array().map(f64::to_bits)
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(scan(1), scan(1));
    assert_ne!(scan(1), scan(2));
    // Clone is a snapshot: it continues identically.
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let p = random_start(&mut rng);
    let mut a = Sonographer::new(&cfg, 3);
    a.action_for(&p, &t);
    let mut b = a.clone();
    for _ in 0..20 {
        assert_eq!(a.action_for(&p, &t), b.action_for(&p, &t));
    }
}

#[test]
fn overshooting_scans_pass_the_target_and_come_back() {
    let cfg = SonographerConfig {
        overshoot_probability: 1.0,
        ..SonographerConfig::default().without_imperfections()
    };
    let t = target();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let p0 = random_start(&mut rng);
    let mut p = p0;
    let mut son = Sonographer::new(&cfg, 8);
    assert!(son.overshoot_m() > 0.0);
    let approach = (t.translation.vector - p0.translation.vector).normalize();
    let mut furthest: f64 = 0.0;
    for _ in 0..400 {
        let a = son.action_for(&p, &t);
        p = apply(&p, &a);
        let past = (p.translation.vector - t.translation.vector).dot(&approach);
        furthest = furthest.max(past);
    }
    assert!(
        furthest > 0.5 * son.overshoot_m(),
        "passed the target by only {furthest} m"
    );
    let (d, _) = pose_error(&p, &t);
    assert!(d < HOLD_ENTER.0 + 1e-4, "did not come back: {d} m off");
    assert!(son.is_holding());
}

#[test]
fn hesitation_pauses_the_hand_and_speed_varies_between_scans() {
    let cfg = SonographerConfig {
        hesitation_probability: 0.3,
        ..SonographerConfig::default()
    };
    let t = target();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let p = random_start(&mut rng);
    let mut son = Sonographer::new(&cfg, 1);
    let pauses = (0..100)
        .filter(|_| son.action_for(&p, &t) == Action::default())
        .count();
    assert!(pauses > 15 && pauses < 95, "{pauses} pauses in 100 steps");
    let speeds: Vec<f64> = (0..50)
        .map(|s| Sonographer::new(&SonographerConfig::default(), s).speed_factor())
        .collect();
    let lo = speeds.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = speeds.iter().cloned().fold(0.0, f64::max);
    assert!(
        lo >= 0.8 - 1e-12 && hi <= 1.2 + 1e-12 && hi - lo > 0.2,
        "{lo}..{hi}"
    );
}

#[test]
fn a_searching_sonographer_probes_the_plus_y_side_first_and_turns_back_when_the_section_shrinks() {
    let cfg = SonographerConfig {
        search_probability: 1.0,
        ..SonographerConfig::default().without_imperfections()
    };
    let t = target();
    // 15 mm across the image plane (probe +y of the target frame).
    let mut p = Isometry3::from_parts(
        Translation3::from(t.translation.vector + t.rotation * Vector3::new(0.0, 0.015, 0.0)),
        t.rotation,
    );
    let across = |p: &Isometry3<f64>| {
        (t.translation.vector - p.translation.vector).dot(&(p.rotation * Vector3::y()))
    };
    // The section a sonographer sees shrinks with the distance across the plane.
    let visible = |p: &Isometry3<f64>| (1.0 - across(p).abs() / 0.03).max(0.0);
    let mut son = Sonographer::new(&cfg, 9);
    let start = across(&p).abs();
    let mut widest = start;
    let mut turned_at = None;
    for k in 0..400 {
        let a = son.action_for_view(&p, &t, Some(visible(&p)));
        p = apply(&p, &a);
        widest = widest.max(across(&p).abs());
        if turned_at.is_none() && !son.is_searching() && k > 0 {
            turned_at = Some(k);
        }
    }
    // It went the wrong way until the section had shrunk by SEARCH_SHRINK (0.15 of 1/0.03 m:
    // 4.5 mm), then turned back and found the plane.
    assert!(
        widest > start + 0.004 && widest < start + 0.0055,
        "went {widest} m out"
    );
    assert!(turned_at.is_some_and(|k| k < 20), "turned at {turned_at:?}");
    let (d, _) = pose_error(&p, &t);
    assert!(d < HOLD_ENTER.0, "ended {d} m off");
    assert!(son.is_holding());
    // Without an image the same hand never searches.
    let mut blind = Sonographer::new(&cfg, 9);
    let q = Isometry3::from_parts(
        Translation3::from(t.translation.vector + t.rotation * Vector3::new(0.0, 0.015, 0.0)),
        t.rotation,
    );
    let a = blind.action_for(&q, &t);
    assert!(dp_across(&q, &a) * across(&q) > 0.0);
    // With the target on the +y side the search starts towards anyway, it goes straight there:
    // the first move is +y on either side, so it is something one frame can predict.
    let mut son = Sonographer::new(&cfg, 9);
    let mut p = Isometry3::from_parts(
        Translation3::from(t.translation.vector - t.rotation * Vector3::new(0.0, 0.015, 0.0)),
        t.rotation,
    );
    let start = across(&p).abs();
    for _ in 0..400 {
        let a = son.action_for_view(&p, &t, Some(visible(&p)));
        assert!(!son.is_searching());
        p = apply(&p, &a);
        assert!(
            across(&p).abs() <= start + 1e-3,
            "went out to {}",
            across(&p)
        );
    }
    assert!(pose_error(&p, &t).0 < HOLD_ENTER.0);
}

#[test]
fn a_searching_hand_with_no_kidney_in_view_sweeps_faster() {
    let cfg = SonographerConfig {
        search_probability: 1.0,
        ..SonographerConfig::default().without_imperfections()
    };
    let t = target();
    // 30 mm across the image plane, far from the plane: every step is at the hand's top speed.
    let p = Isometry3::from_parts(
        Translation3::from(t.translation.vector + t.rotation * Vector3::new(0.0, 0.03, 0.0)),
        t.rotation,
    );
    let step = |visible: f64| {
        let mut son = Sonographer::new(&cfg, 3);
        let a = son.action_for_view(&p, &t, Some(visible));
        Vector3::from(a.dp).norm()
    };
    let (in_view, out_of_view) = (step(0.2), step(0.0));
    assert!(in_view > 0.0);
    assert!(
        (out_of_view / in_view - SEARCH_SURVEY_SPEED_FACTOR).abs() < 1e-9,
        "{out_of_view} vs {in_view}"
    );
    // A hand that does not search keeps its speed, kidney in view or not.
    let plain = SonographerConfig::default().without_imperfections();
    let step_plain = |visible: f64| {
        let a = Sonographer::new(&plain, 3).action_for_view(&p, &t, Some(visible));
        Vector3::from(a.dp).norm()
    };
    assert!((step_plain(0.0) - step_plain(0.2)).abs() < 1e-12);
}

#[test]
fn a_sweep_ends_when_the_probe_was_taken_the_other_way() {
    // Under DAgger the policy moves the probe and the teacher only labels: a teacher still
    // sweeping +y while the probe went -y (towards the plane, the section growing) would
    // label "away" at every step. Once the probe has gone SEARCH_MIN_OFFSET_M the other way,
    // the sweep is over and the label points at the plane.
    let cfg = SonographerConfig {
        search_probability: 1.0,
        ..SonographerConfig::default().without_imperfections()
    };
    let t = target();
    let at = |y: f64| across_from(&t, y);
    let mut son = Sonographer::new(&cfg, 5);
    let p0 = at(0.02);
    let a0 = son.action_for_view(&p0, &t, Some(0.3));
    assert!(son.is_searching() && dp_across(&p0, &a0) > 0.0);
    // The policy moved 2 mm towards the plane: the section grew, the hand still sweeps.
    let p1 = at(0.018);
    son.action_for_view(&p1, &t, Some(0.4));
    assert!(son.is_searching());
    // 4 mm the other way: the sweep is over, and the label goes to the plane (-y here).
    let p2 = at(0.016 - 1e-4);
    let a2 = son.action_for_view(&p2, &t, Some(0.5));
    assert!(!son.is_searching());
    assert!(
        dp_across(&p2, &a2) < 0.0,
        "label {a2:?} does not go to the plane"
    );
}

/// Runs a noise-free searching hand from `y` m across the plane of `target()` (probe +y), the
/// kidney's section showing within 20 mm of it; returns the furthest the probe got on the
/// +y and -y sides, the survey legs it began, and the final lateral error.
fn survey_from(y: f64) -> (f64, f64, u32, f64) {
    survey_with(y, SURVEY_LEG_M)
}

/// [`survey_from`] with the survey leg `leg_m` (0 = no survey).
fn survey_with(y: f64, leg_m: f64) -> (f64, f64, u32, f64) {
    search_with(
        y,
        SonographerConfig {
            survey_leg_m: leg_m,
            ..SonographerConfig::default()
        },
    )
}

/// [`survey_from`] for a searching hand with `cfg`'s search keys, its imperfections removed.
fn search_with(y: f64, cfg: SonographerConfig) -> (f64, f64, u32, f64) {
    let cfg = SonographerConfig {
        search_probability: 1.0,
        ..cfg.without_imperfections()
    };
    let t = target();
    let mut p = across_from(&t, y);
    let offset = |p: &Isometry3<f64>| {
        (p.translation.vector - t.translation.vector).dot(&(t.rotation * Vector3::y()))
    };
    let visible = |p: &Isometry3<f64>| (1.0 - offset(p).abs() / 0.02).max(0.0);
    let mut son = Sonographer::new(&cfg, 4);
    let (mut hi, mut lo, mut legs) = (f64::MIN, f64::MAX, 0);
    for _ in 0..600 {
        let a = son.action_for_view(&p, &t, Some(visible(&p)));
        if let Some(leg) = son.survey_leg() {
            legs = legs.max(leg + 1);
        }
        p = apply(&p, &a);
        hi = hi.max(offset(&p) - y);
        lo = lo.min(offset(&p) - y);
    }
    (hi, lo, legs, pose_error(&p, &t).0)
}

#[test]
fn a_searching_hand_that_sees_no_kidney_surveys_further_each_leg_until_it_appears() {
    // 45 mm on the -y side (the target lies +y): the first leg (+y) finds it, no turn.
    let (hi, lo, legs, d) = survey_from(-0.045);
    assert_eq!(legs, 1);
    assert!(lo > -1e-3 && hi < 0.0455, "went {lo}..{hi} m");
    assert!(d < HOLD_ENTER.0, "ended {d} m off");
    // 45 mm on the +y side (the target lies -y): +y for a whole leg, then back past the start
    // until the kidney shows (25 mm short of the plane), then to the plane.
    let (hi, lo, legs, d) = survey_from(0.045);
    assert_eq!(legs, 2);
    assert!((hi - SURVEY_LEG_M).abs() < 2e-3, "first leg reached {hi} m");
    assert!(lo < -0.04, "came back only to {lo} m");
    assert!(d < HOLD_ENTER.0, "ended {d} m off");
    // 55 mm on the -y side: the first leg turns 25 mm short of the plane, 5 mm before the
    // section would show; the second goes 60 mm the wrong way, the third finds it.
    let (hi, lo, legs, _) = survey_from(-0.055);
    assert_eq!(legs, 3);
    assert!(
        (lo + 2.0 * SURVEY_LEG_M).abs() < 2e-3,
        "second leg reached {lo} m"
    );
    assert!(hi > SURVEY_LEG_M + 0.01, "third leg reached only {hi} m");
}

#[test]
fn without_a_survey_leg_a_hand_that_sees_no_kidney_turns_back_after_the_longest_sweep() {
    // survey_leg_m = 0 (the default): 45 mm on the +y side, the sweep goes +y and turns after
    // SEARCH_MAX_M, never beginning a survey leg.
    let (hi, _, legs, d) = survey_with(0.045, 0.0);
    assert_eq!(legs, 0);
    assert!(
        (hi - SEARCH_MAX_M).abs() < 2e-3,
        "swept {hi} m before turning"
    );
    assert!(d < HOLD_ENTER.0, "ended {d} m off");
}

#[test]
fn the_longest_sweep_is_a_config_key_defaulting_to_search_max_m() {
    assert_eq!(SonographerConfig::default().search_sweep_m, SEARCH_MAX_M);
    // 45 mm on the +y side (the target lies -y), a 35 mm sweep: +y for 35 mm, then back past
    // the start to the plane.
    let cfg = SonographerConfig {
        search_sweep_m: 0.035,
        ..SonographerConfig::default()
    };
    let (hi, lo, legs, d) = search_with(0.045, cfg);
    assert_eq!(legs, 0);
    assert!((hi - 0.035).abs() < 2e-3, "swept {hi} m before turning");
    assert!(lo < -0.04, "came back only to {lo} m");
    assert!(d < HOLD_ENTER.0, "ended {d} m off");
}

#[test]
fn a_survey_keeps_its_plan_when_the_probe_is_taken_the_other_way() {
    // Under DAgger the policy moves the probe. Taken back before the leg's end, the hand still
    // labels the leg's way; taken past the end, the next leg's way, however far it goes: a
    // hand that followed the probe's way would teach "go on whichever way you go".
    let cfg = SonographerConfig {
        search_probability: 1.0,
        survey_leg_m: SURVEY_LEG_M,
        ..SonographerConfig::default().without_imperfections()
    };
    let t = target();
    let at = |y: f64| across_from(&t, y);
    let mut son = Sonographer::new(&cfg, 5);
    let a0 = son.action_for_view(&at(0.03), &t, Some(0.0));
    assert_eq!(son.survey_leg(), Some(0));
    assert!(dp_across(&at(0.03), &a0) > 0.0);
    // 5 mm +y, then 10 mm back: still the first leg, +y.
    son.action_for_view(&at(0.035), &t, Some(0.0));
    let a1 = son.action_for_view(&at(0.025), &t, Some(0.0));
    assert_eq!(son.survey_leg(), Some(0));
    assert!(dp_across(&at(0.025), &a1) > 0.0);
    // The leg's end (30 mm from where it began): the second leg, -y, and it stays -y while
    // the probe is taken on +y, 20 and 50 mm past the end.
    for y in [0.061, 0.08, 0.11] {
        let a = son.action_for_view(&at(y), &t, Some(0.0));
        assert_eq!(son.survey_leg(), Some(1), "at {y} m");
        assert!(dp_across(&at(y), &a) < 0.0, "at {y} m");
    }
    // The kidney shows: the survey is over.
    son.action_for_view(&at(0.02), &t, Some(0.1));
    assert_eq!(son.survey_leg(), None);
}

/// Issue #16: a hand following a breathing plane (10 mm / 4 s along its array, a step of
/// 0.1 s) kinematically. The predictive hand (`sonographer.predictive_tracking`) stays within
/// a millimetre of it; the lagged hand, which aims a step ahead and adds the
/// coming step on top, leads the breath by millimetres.
#[test]
fn a_predictive_hand_follows_a_breathing_plane_closer_than_a_lagged_one() {
    let rms_behind = |predictive: bool| {
        let cfg = SonographerConfig {
            predictive_tracking: predictive,
            ..SonographerConfig::default().without_imperfections()
        };
        let params = ExpertParams::from_config(&cfg, 0.1);
        let mut hand = Sonographer::with_params(&cfg, params, 0);
        let breath = |k: usize| {
            let t = target();
            let x = 0.01 * (std::f64::consts::TAU * k as f64 * 0.1 / 4.0).sin();
            Isometry3::from_parts(
                Translation3::from(t.translation.vector + t.rotation * Vector3::new(x, 0.0, 0.0)),
                t.rotation,
            )
        };
        let mut probe = breath(0);
        let mut squares = Vec::new();
        for k in 0..300 {
            let plane = breath(k);
            if k >= 100 {
                squares.push(pose_error(&probe, &plane).0.powi(2));
            }
            probe = apply(&probe, &hand.action_for(&probe, &plane));
        }
        (squares.iter().sum::<f64>() / squares.len() as f64).sqrt()
    };
    let (predictive, lagged) = (rms_behind(true), rms_behind(false));
    // Measured: 0.51 mm (what extrapolating a sinusoid at constant acceleration over the lag
    // leaves) against 2.65 mm.
    assert!(
        predictive < 1e-3,
        "predictive hand {predictive} m behind the breath"
    );
    assert!(
        lagged > 4.0 * predictive,
        "lagged {lagged} m vs predictive {predictive} m"
    );
}

/// `sonographer.search_again`: a hand that found the plane and then lost the section (the
/// probe pushed 12 mm across, under DAgger) searches again as at the start, +y first and back
/// when the section shrinks, so its first move does not depend on the side it cannot see;
/// without it the hand goes straight back, the side taken from the ground truth.
#[test]
fn a_hand_that_loses_the_section_searches_again_only_when_told_to() {
    let t = target();
    let across = |p: &Isometry3<f64>| {
        (t.translation.vector - p.translation.vector).dot(&(p.rotation * Vector3::y()))
    };
    let visible = |p: &Isometry3<f64>| (1.0 - across(p).abs() / 0.03).max(0.0);
    // The first move across after a push of `y` m (+: the plane on the probe's -y side), and
    // whether the hand ends back on the plane, holding.
    let after_push = |search_again: bool, y: f64| {
        let cfg = SonographerConfig {
            search_probability: 1.0,
            search_again,
            ..SonographerConfig::default().without_imperfections()
        };
        let mut son = Sonographer::new(&cfg, 9);
        let mut p = t;
        for _ in 0..10 {
            p = apply(&p, &son.action_for_view(&p, &t, Some(visible(&p))));
        }
        assert!(son.is_holding());
        p = across_from(&p, y);
        let first = son.action_for_view(&p, &t, Some(visible(&p)));
        let searching = son.is_searching();
        let first_across = dp_across(&p, &first);
        p = apply(&p, &first);
        for _ in 0..400 {
            p = apply(&p, &son.action_for_view(&p, &t, Some(visible(&p))));
        }
        (first_across, searching, pose_error(&p, &t).0 < HOLD_ENTER.0)
    };
    // (first move +y, searching, back on the plane) for each push.
    let moves = |search_again: bool, y: f64| {
        let (first, searching, back) = after_push(search_again, y);
        (first > 0.0, searching, back)
    };
    // The plane on the -y side: it sweeps +y (away) first, then finds it.
    assert_eq!(moves(true, 0.012), (true, true, true));
    // The plane on the +y side: +y is the way to it; no search needed.
    assert_eq!(moves(true, -0.012), (true, false, true));
    // Without search_again the hand goes straight to the plane on either side.
    assert_eq!(moves(false, 0.012), (false, false, true));
    // A push that leaves the section acceptable (3 mm, 0.9 of it) is corrected directly.
    assert_eq!(moves(true, 0.003), (false, false, true));
}
