//! How one scan went: success, overshoot, steps to target, final errors and why a failed scan
//! failed. The one definition of the evaluation's per-scan metrics: the Rust loop's summary
//! (`us-runtime`, `policy.summary_json`) computes them here, and Python's evaluation
//! (`us_train.train.eval`) calls this same code through `us_py.scan_metrics`.
//!
//! What success means depends on the breath ([`Judgement`], chosen by
//! [`Judgement::for_breathing`]): with the breath held (or no breathing), an acceptable plane
//! reached and held to the end of the scan; under free breathing, the plane shown over most
//! ([`FREE_BREATHING_SHARE`]) of the last breathing cycle, as a sonographer records a cine
//! loop of about one breath and keeps its good frames; under the breath-hold protocol, the
//! plane held for [`BREATH_HOLD_ACQUIRE_S`] inside one hold, as a sonographer freezes the image
//! while the patient holds still. The shares and durations are this project's choices (no
//! guideline fixes them); they are named here once.
//!
//! A scan is a sequence of control steps; every per-step trace holds one value per executed
//! step (the state after it), except `q`, which holds the state quality of every observation
//! the policy saw (the one after reset first).

use crate::env::{CONTACT_OK_FORCE_N, CONTACT_OK_FRACTION};
use crate::phantom::{Breathing, BreathingPattern};

/// q above this counts as "found it" for the overshoot criterion.
pub const Q_HIGH: f64 = 0.8;
/// q below this after a high q is an overshoot (the reference's failure mode).
pub const Q_LOW: f64 = 0.2;
/// A failed scan "drifted off" when it ended this much further from the plane than it started, m.
pub const DRIFT_M: f64 = 0.002;
/// Reversals of the distance trace of at least this size count towards oscillation, m.
pub const OSCILLATION_STEP_M: f64 = 0.001;
/// This many reversals make a failed scan "oscillated".
pub const OSCILLATION_REVERSALS: usize = 3;
/// A kidney section below this fraction of the standard plane's area was never found.
pub const FOUND_FRACTION: f64 = 0.5;

/// Share of the last breathing cycle's steps that must show an acceptable plane for a
/// free-breathing scan to succeed.
pub const FREE_BREATHING_SHARE: f64 = 0.8;
/// How long an acceptable plane must be held inside one breath hold, s.
pub const BREATH_HOLD_ACQUIRE_S: f64 = 1.0;

/// How a scan's success is judged (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Judgement {
    /// Breath held or no breathing: an acceptable state reached and held to the end.
    #[default]
    HeldToEnd,
    /// Free breathing: at least [`FREE_BREATHING_SHARE`] of the last `steps` steps (one
    /// breathing cycle) acceptable.
    LastCycle {
        /// Control steps in one breathing cycle.
        steps: usize,
    },
    /// Breath-hold protocol: `steps` consecutive acceptable steps, all inside a hold.
    DuringHold {
        /// Control steps in [`BREATH_HOLD_ACQUIRE_S`].
        steps: usize,
    },
}

impl Judgement {
    /// The judgement of a scan of a patient breathing as `breathing`, one control step
    /// lasting `control_period_s`.
    pub fn for_breathing(breathing: &Breathing, control_period_s: f64) -> Self {
        let steps = |s: f64| ((s / control_period_s).ceil() as usize).max(1);
        if !breathing.moves() {
            return Judgement::HeldToEnd;
        }
        match breathing.pattern() {
            BreathingPattern::Free => Judgement::LastCycle {
                steps: steps(breathing.period_s()),
            },
            BreathingPattern::BreathHold { .. } => Judgement::DuringHold {
                steps: steps(BREATH_HOLD_ACQUIRE_S),
            },
        }
    }

    /// The name used in JSON and in Python: `held_to_end`, `last_cycle` or `during_hold`.
    pub fn as_str(self) -> &'static str {
        match self {
            Judgement::HeldToEnd => "held_to_end",
            Judgement::LastCycle { .. } => "last_cycle",
            Judgement::DuringHold { .. } => "during_hold",
        }
    }

    /// The steps it counts (0 for `held_to_end`).
    pub fn steps(self) -> usize {
        match self {
            Judgement::HeldToEnd => 0,
            Judgement::LastCycle { steps } | Judgement::DuringHold { steps } => steps,
        }
    }

    /// From [`Judgement::as_str`] and [`Judgement::steps`] (None: an unknown name or 0 steps).
    pub fn from_parts(name: &str, steps: usize) -> Option<Self> {
        match (name, steps) {
            ("held_to_end", _) => Some(Judgement::HeldToEnd),
            ("last_cycle", s) if s > 0 => Some(Judgement::LastCycle { steps: s }),
            ("during_hold", s) if s > 0 => Some(Judgement::DuringHold { steps: s }),
            _ => None,
        }
    }
}

/// Why a failed scan failed, checked in this order (the first that applies).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FailureMode {
    /// Force or face contact fell below what an image needs.
    LostContact,
    /// Reached an acceptable plane, then left it (overshoot).
    PassedIt,
    /// Ended further from the plane than it started.
    DriftedOff,
    /// Went back and forth around the plane without settling on it.
    Oscillated,
    /// The kidney's section never reached half its standard-plane area.
    NeverFound,
    /// Came closer but stopped before an acceptable plane.
    StoppedShort,
}

impl FailureMode {
    /// Every mode, in the order they are checked.
    pub const ALL: [FailureMode; 6] = [
        FailureMode::LostContact,
        FailureMode::PassedIt,
        FailureMode::DriftedOff,
        FailureMode::Oscillated,
        FailureMode::NeverFound,
        FailureMode::StoppedShort,
    ];

    /// The snake-case name used in JSON and in Python.
    pub fn as_str(self) -> &'static str {
        match self {
            FailureMode::LostContact => "lost_contact",
            FailureMode::PassedIt => "passed_it",
            FailureMode::DriftedOff => "drifted_off",
            FailureMode::Oscillated => "oscillated",
            FailureMode::NeverFound => "never_found",
            FailureMode::StoppedShort => "stopped_short",
        }
    }
}

/// What was measured over one scan (see the module docs for the trace lengths).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScanTrace {
    /// Ground-truth label of the state after each step.
    pub acceptable: Vec<bool>,
    /// State quality of every observation the policy saw (empty: no quality network).
    pub q: Vec<f64>,
    /// Largest true normal force during each step, N.
    pub force_n: Vec<f64>,
    /// Distance from the standard plane after each step, m.
    pub distance_m: Vec<f64>,
    /// Kidney section in the image after each step, fraction of the standard plane's.
    pub visible: Vec<f64>,
    /// Fraction of the probe face in contact after each step.
    pub contact: Vec<f64>,
    /// Distance from the standard plane at the start, m.
    pub start_distance_m: f64,
    /// Where the standard position lay in the probe frame at the start, m.
    pub start_target_in_probe_m: [f64; 3],
    /// Ground-truth distance, angle (rad) and centroid offset (mm) at the end.
    pub final_distance_m: f64,
    /// Final angle from the standard plane, rad.
    pub final_angle_rad: f64,
    /// Final offset of the kidney's centroid from the image centre line, mm.
    pub final_centroid_offset_mm: f64,
    /// Per step: the patient held their breath after it (empty: no breath-hold protocol).
    pub breath_held: Vec<bool>,
    /// How success is judged.
    pub judgement: Judgement,
}

/// The per-scan metrics of the evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanMetrics {
    /// Success as the scan's [`Judgement`] defines it (breath held: an acceptable state
    /// reached and held to the end of the scan).
    pub success: bool,
    /// The judgement's name ([`Judgement::as_str`]).
    pub judgement: &'static str,
    /// Root mean square distance from the (moving) standard plane over the judged steps, m:
    /// the last breathing cycle, or every step inside a hold (None when the breath is held
    /// throughout).
    pub tracking_rms_m: Option<f64>,
    /// q rose above [`Q_HIGH`] and later fell below [`Q_LOW`].
    pub overshoot: bool,
    /// First step (1-based) of the final, held run of acceptable states.
    pub steps_to_target: Option<usize>,
    /// First step (1-based) with an acceptable state.
    pub first_acceptable_step: Option<usize>,
    /// Final distance from the standard plane, m.
    pub final_distance_m: f64,
    /// Final angle from the standard plane, rad.
    pub final_angle_rad: f64,
    /// Final centroid offset, mm.
    pub final_centroid_offset_mm: f64,
    /// Largest true normal force of the scan, N.
    pub peak_force_n: f64,
    /// Control steps executed.
    pub steps: usize,
    /// Why it failed (None: it succeeded).
    pub failure: Option<FailureMode>,
    /// `along` (probe x, in the image) or `across` (probe y) the image plane: where the
    /// standard position lay at the start.
    pub start_direction: &'static str,
    /// `+x`, `-x`, `+y` or `-y`: the larger component of that start offset, with its sign.
    pub start_side: &'static str,
}

/// Direction changes of `trace`, counting only moves of at least `step` (hysteresis).
pub fn reversals(trace: &[f64], step: f64) -> usize {
    let Some((&first, rest)) = trace.split_first() else {
        return 0;
    };
    let (mut count, mut anchor, mut direction) = (0, first, 0i8);
    for &v in rest {
        let d = v - anchor;
        if d.abs() < step {
            continue;
        }
        let sign = if d > 0.0 { 1 } else { -1 };
        if direction != 0 && sign != direction {
            count += 1;
        }
        direction = sign;
        anchor = v;
    }
    count
}

/// Where the target lay at the start: (`along` | `across`, side).
pub fn start_direction(target_in_probe: [f64; 3]) -> (&'static str, &'static str) {
    let (x, y) = (target_in_probe[0], target_in_probe[1]);
    if x.abs() >= y.abs() {
        ("along", if x >= 0.0 { "+x" } else { "-x" })
    } else {
        ("across", if y >= 0.0 { "+y" } else { "-y" })
    }
}

fn min(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// The metrics of one scan (see [`ScanMetrics`]).
pub fn scan_metrics(t: &ScanTrace) -> ScanMetrics {
    let held = t.acceptable.iter().rev().take_while(|&&a| a).count();
    let held_from = (held > 0).then(|| t.acceptable.len() - held);
    let mut seen_high = false;
    let overshoot = t.q.iter().any(|&v| {
        seen_high |= v > Q_HIGH;
        seen_high && v < Q_LOW
    });
    let first_acceptable_step = t.acceptable.iter().position(|&a| a).map(|i| i + 1);
    let n = t.acceptable.len();
    let held_breath = |i: usize| t.breath_held.get(i).copied().unwrap_or(false);
    let (success, judged): (bool, Vec<usize>) = match t.judgement {
        Judgement::HeldToEnd => (held_from.is_some(), Vec::new()),
        Judgement::LastCycle { steps } => {
            let window: Vec<usize> = (n.saturating_sub(steps)..n).collect();
            let good = window.iter().filter(|&&i| t.acceptable[i]).count();
            let ok = n >= steps && good as f64 >= FREE_BREATHING_SHARE * steps as f64;
            (ok, window)
        }
        Judgement::DuringHold { steps } => {
            let mut run = 0;
            let ok = (0..n).any(|i| {
                run = if t.acceptable[i] && held_breath(i) {
                    run + 1
                } else {
                    0
                };
                run >= steps
            });
            (ok, (0..n).filter(|&i| held_breath(i)).collect())
        }
    };
    let tracking_rms_m = (!judged.is_empty()).then(|| {
        let sq: f64 = judged.iter().map(|&i| t.distance_m[i].powi(2)).sum();
        (sq / judged.len() as f64).sqrt()
    });
    let failure = if success {
        None
    } else if min(&t.contact) < CONTACT_OK_FRACTION || min(&t.force_n) < CONTACT_OK_FORCE_N {
        Some(FailureMode::LostContact)
    } else if first_acceptable_step.is_some() {
        Some(FailureMode::PassedIt)
    } else if t.final_distance_m > t.start_distance_m + DRIFT_M {
        Some(FailureMode::DriftedOff)
    } else if reversals(&t.distance_m, OSCILLATION_STEP_M) >= OSCILLATION_REVERSALS {
        Some(FailureMode::Oscillated)
    } else if max(&t.visible) < FOUND_FRACTION {
        Some(FailureMode::NeverFound)
    } else {
        Some(FailureMode::StoppedShort)
    };
    let (start_direction, start_side) = start_direction(t.start_target_in_probe_m);
    ScanMetrics {
        success,
        judgement: t.judgement.as_str(),
        tracking_rms_m,
        overshoot,
        steps_to_target: held_from.map(|i| i + 1),
        first_acceptable_step,
        final_distance_m: t.final_distance_m,
        final_angle_rad: t.final_angle_rad,
        final_centroid_offset_mm: t.final_centroid_offset_mm,
        peak_force_n: if t.force_n.is_empty() {
            0.0
        } else {
            max(&t.force_n)
        },
        steps: t.acceptable.len(),
        failure,
        start_direction,
        start_side,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(acceptable: &[bool]) -> ScanTrace {
        let n = acceptable.len();
        ScanTrace {
            acceptable: acceptable.to_vec(),
            q: vec![0.5; n + 1],
            force_n: vec![8.0; n],
            distance_m: vec![0.01; n],
            visible: vec![0.9; n],
            contact: vec![1.0; n],
            start_distance_m: 0.02,
            start_target_in_probe_m: [0.0, -0.02, 0.0],
            final_distance_m: 0.001,
            ..ScanTrace::default()
        }
    }

    #[test]
    fn success_is_an_acceptable_state_held_to_the_end() {
        let m = scan_metrics(&trace(&[false, true, false, true, true]));
        assert!(m.success && m.failure.is_none());
        assert_eq!(
            (m.steps_to_target, m.first_acceptable_step),
            (Some(4), Some(2))
        );
        assert_eq!((m.start_direction, m.start_side), ("across", "-y"));
        let m = scan_metrics(&trace(&[true, true, false]));
        assert!(!m.success);
        assert_eq!(m.failure, Some(FailureMode::PassedIt));
    }

    #[test]
    fn overshoot_is_high_then_low_q() {
        let mut t = trace(&[true; 3]);
        t.q = vec![0.1, 0.9, 0.5, 0.1];
        assert!(scan_metrics(&t).overshoot);
        t.q = vec![0.1, 0.5, 0.9, 0.7];
        assert!(!scan_metrics(&t).overshoot);
    }

    #[test]
    fn failures_are_named_in_order() {
        let mut t = trace(&[false; 4]);
        t.force_n[2] = 0.5;
        assert_eq!(scan_metrics(&t).failure, Some(FailureMode::LostContact));
        let mut t = trace(&[false; 4]);
        t.final_distance_m = 0.03;
        assert_eq!(scan_metrics(&t).failure, Some(FailureMode::DriftedOff));
        let mut t = trace(&[false; 6]);
        t.distance_m = vec![0.01, 0.012, 0.01, 0.012, 0.01, 0.012];
        assert_eq!(reversals(&t.distance_m, OSCILLATION_STEP_M), 4);
        assert_eq!(scan_metrics(&t).failure, Some(FailureMode::Oscillated));
        let mut t = trace(&[false; 4]);
        t.visible = vec![0.1; 4];
        assert_eq!(scan_metrics(&t).failure, Some(FailureMode::NeverFound));
        assert_eq!(
            scan_metrics(&trace(&[false; 4])).failure,
            Some(FailureMode::StoppedShort)
        );
    }

    #[test]
    fn free_breathing_succeeds_on_most_of_the_last_cycle() {
        // 8 steps per cycle: 7 of the last 8 acceptable is 87.5 % >= 80 %, 6 is 75 %.
        let mut t = trace(&[true, false, true, true, true, true, true, false, true, true]);
        t.judgement = Judgement::LastCycle { steps: 8 };
        t.distance_m = vec![0.003; 10];
        let m = scan_metrics(&t);
        assert!(m.success && m.failure.is_none(), "{m:?}");
        assert_eq!(m.judgement, "last_cycle");
        assert!((m.tracking_rms_m.unwrap() - 0.003).abs() < 1e-12);
        t.acceptable[3] = false;
        assert!(!scan_metrics(&t).success);
        // Shorter than one cycle: not judged a success.
        let mut t = trace(&[true; 5]);
        t.judgement = Judgement::LastCycle { steps: 8 };
        assert!(!scan_metrics(&t).success);
    }

    #[test]
    fn breath_hold_succeeds_on_a_plane_held_inside_one_hold() {
        let mut t = trace(&[false, true, true, true, false, false]);
        t.judgement = Judgement::DuringHold { steps: 2 };
        t.breath_held = vec![true, true, true, false, false, false];
        let m = scan_metrics(&t);
        assert!(m.success, "{m:?}");
        assert_eq!(m.judgement, "during_hold");
        // The same plane, but the hold ended before the second acceptable step.
        t.breath_held = vec![true, true, false, false, false, false];
        assert!(!scan_metrics(&t).success);
        t.breath_held = Vec::new();
        assert!(!scan_metrics(&t).success, "no hold, no success");
        assert_eq!(
            Judgement::from_parts("during_hold", 2),
            Some(Judgement::DuringHold { steps: 2 })
        );
        assert_eq!(Judgement::from_parts("last_cycle", 0), None);
    }

    #[test]
    fn the_judgement_follows_the_breath() {
        let free = Breathing::new(0.01, 4.0).unwrap();
        assert_eq!(
            Judgement::for_breathing(&free, 0.5),
            Judgement::LastCycle { steps: 8 }
        );
        let hold = free
            .with_pattern(BreathingPattern::BreathHold {
                hold_s: 12.0,
                breaths: 2,
            })
            .unwrap();
        assert_eq!(
            Judgement::for_breathing(&hold, 0.1),
            Judgement::DuringHold { steps: 10 }
        );
        assert_eq!(
            Judgement::for_breathing(&Breathing::none(), 0.5),
            Judgement::HeldToEnd
        );
    }

    #[test]
    fn reversals_ignore_moves_below_the_step() {
        assert_eq!(reversals(&[0.0, 0.0005, 0.0, 0.0005], 0.001), 0);
        assert_eq!(reversals(&[], 0.001), 0);
    }
}
