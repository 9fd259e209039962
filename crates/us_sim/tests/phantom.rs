//! The phantom: determinism, seed variation within the documented ranges,
//! breathing, the skin API and the tissue layering.

use nalgebra::{Point3, Vector3};
use us_core::config::PhantomConfig;
use us_sim::phantom::{
    Breathing, BreathingPattern, Phantom, Tissue, KIDNEY_NOMINAL_SEMI_AXES_M, SKIN_PATCH_X,
    SKIN_PATCH_Y,
};

#[test]
fn same_seed_gives_the_same_phantom_and_different_seeds_differ() {
    let a = Phantom::from_seed(7, Breathing::none());
    let b = Phantom::from_seed(7, Breathing::none());
    let c = Phantom::from_seed(8, Breathing::none());
    assert_eq!(a, b);
    assert_ne!(a.kidney_centre(0.0), c.kidney_centre(0.0));
}

#[test]
fn evaluation_seeds_start_at_1000() {
    assert!(!Phantom::is_evaluation_seed(0));
    assert!(!Phantom::is_evaluation_seed(999));
    assert!(Phantom::is_evaluation_seed(1000));
    assert!(Phantom::is_evaluation_seed(123_456));
}

#[test]
fn seeds_vary_the_kidney_within_the_stated_ranges() {
    let n = KIDNEY_NOMINAL_SEMI_AXES_M;
    let mut xs = Vec::new();
    let mut depths = Vec::new();
    let mut tilts = Vec::new();
    for seed in 0..60 {
        let p = Phantom::from_seed(seed, Breathing::none());
        let c = p.kidney_centre(0.0);
        assert!(
            c.x.abs() <= 0.02 + 1e-12 && c.y.abs() <= 0.02 + 1e-12,
            "seed {seed}: centre {c}"
        );
        let d = p.kidney_depth();
        assert!((0.06..=0.11).contains(&d), "seed {seed}: depth {d}");
        // The kidney's top clears the abdominal wall (straight above its centre).
        let top = p.skin_height(c.x, c.y);
        let first = (0..1500)
            .map(|i| i as f64 * 1e-4)
            .find(|dd| p.is_in_kidney(&Point3::new(c.x, c.y, top - dd), 0.0))
            .unwrap();
        assert!(
            first > p.wall_thickness(),
            "seed {seed}: kidney at {first}, wall {}",
            p.wall_thickness()
        );
        let s = p.kidney_semi_axes();
        for i in 0..3 {
            let r = s[i] / n[i];
            assert!(
                (0.85 * 0.96 - 1e-9..=1.15 * 1.04 + 1e-9).contains(&r),
                "seed {seed}: axis {i} ratio {r}"
            );
        }
        // Yaw and pitch of at most 15 deg each tilt the long axis by at most ~21.2 deg.
        let tilt = p.kidney_long_axis().angle(&Vector3::x()).to_degrees();
        assert!(
            tilt <= 21.3,
            "seed {seed}: long axis {tilt} deg from world x"
        );
        xs.push(c.x);
        depths.push(d);
        tilts.push(tilt);
        let ribs = p.ribs();
        assert_eq!(ribs.len(), 3);
        assert!(
            (0.047..=0.083).contains(&ribs[0].x_m),
            "seed {seed}: first rib at {}",
            ribs[0].x_m
        );
    }
    let spread = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(
        spread(&xs) > 0.025,
        "kidney x barely varies: {}",
        spread(&xs)
    );
    assert!(
        spread(&depths) > 0.015,
        "depth barely varies: {}",
        spread(&depths)
    );
    assert!(
        spread(&tilts) > 8.0,
        "orientation barely varies: {}",
        spread(&tilts)
    );
}

#[test]
fn breathing_moves_kidney_cranio_caudally_with_amplitude_and_period() {
    let b = Breathing::new(0.015, 4.0).unwrap();
    let p = Phantom::from_seed(3, b);
    let c0 = p.kidney_centre(0.0);
    let mut lo = f64::MAX;
    let mut hi = f64::MIN;
    for i in 0..400 {
        let t = i as f64 * 0.01;
        let c = p.kidney_centre(t);
        assert!((c.y - c0.y).abs() < 1e-12 && (c.z - c0.z).abs() < 1e-12);
        lo = lo.min(c.x);
        hi = hi.max(c.x);
    }
    assert!(((hi - lo) - 0.03).abs() < 2e-4, "peak-to-peak {}", hi - lo);
    let c_next = p.kidney_centre(4.0);
    assert!((c_next - c0).norm() < 1e-9, "not periodic");
    // The skin does not move.
    assert_eq!(
        p.skin_height(0.01, 0.02),
        Phantom::from_seed(3, Breathing::none()).skin_height(0.01, 0.02)
    );
}

#[test]
fn breathing_out_of_range_is_a_named_error() {
    let e = Breathing::new(0.05, 4.0).unwrap_err().to_string();
    assert!(e.contains("amplitude_m") && e.contains("0.05"), "{e}");
    let e = Breathing::new(0.01, 1.5).unwrap_err().to_string();
    assert!(e.contains("period_s"), "{e}");
    assert!(Breathing::new(f64::NAN, 4.0).is_err());
}

/// Issue #16: patients differ. Each draws its amplitude and period from the configured ranges
/// by its seed alone; the anatomy does not change with the range.
#[test]
fn each_patient_draws_its_breath_from_the_configured_ranges() {
    let cfg = PhantomConfig {
        breathing_amplitude_m: 0.005,
        breathing_amplitude_max_m: Some(0.012),
        breathing_period_s: 3.0,
        breathing_period_max_s: Some(5.0),
        ..PhantomConfig::default()
    };
    let draws: Vec<Breathing> = (1000..1100)
        .map(|seed| Breathing::for_patient(&cfg, seed).unwrap())
        .collect();
    let amps: Vec<f64> = draws.iter().map(Breathing::amplitude_m).collect();
    let periods: Vec<f64> = draws.iter().map(Breathing::period_s).collect();
    assert!(amps.iter().all(|a| (0.005..=0.012).contains(a)));
    assert!(periods.iter().all(|t| (3.0..=5.0).contains(t)));
    // Spread over the range (100 uniform draws: each third of it is hit).
    for (v, lo, hi) in [(&amps, 0.005, 0.012), (&periods, 3.0, 5.0)] {
        for k in 0..3 {
            let (a, b) = (
                lo + (hi - lo) * k as f64 / 3.0,
                lo + (hi - lo) * (k + 1) as f64 / 3.0,
            );
            assert!(
                v.iter().any(|x| (a..b).contains(x)),
                "nothing in [{a}, {b})"
            );
        }
    }
    assert_eq!(
        Breathing::for_patient(&cfg, 1003).unwrap(),
        draws[3],
        "the seed decides"
    );
    // Without a range every patient breathes the configured breath.
    let fixed = PhantomConfig {
        breathing_amplitude_m: 0.01,
        ..PhantomConfig::default()
    };
    assert_eq!(
        Breathing::for_patient(&fixed, 1003).unwrap(),
        Breathing::new(0.01, 4.0).unwrap()
    );
    // The range does not move the anatomy.
    let a = Phantom::from_seed(1003, draws[3]);
    let b = Phantom::from_seed(1003, Breathing::none());
    assert_eq!(
        a.kidney_centre(0.0) - a.breathing_offset(0.0),
        b.kidney_centre(0.0)
    );
}

/// The breath-hold protocol: held at end-expiration (the kidney at its most cranial), then
/// whole breaths from end-expiration back to it, so the kidney never jumps.
#[test]
fn a_breath_hold_holds_at_end_expiration_and_breathes_between_holds() {
    let b = Breathing::new(0.01, 4.0)
        .unwrap()
        .with_pattern(BreathingPattern::BreathHold {
            hold_s: 12.0,
            breaths: 2,
        })
        .unwrap();
    for t in [0.0, 5.0, 11.99, 20.0, 31.0] {
        assert!(b.is_held(t), "{t}");
        assert_eq!(b.shift_m(t, 1.3), 0.01, "held at end-expiration at {t} s");
    }
    for t in [12.01, 14.0, 19.9, 32.5] {
        assert!(!b.is_held(t), "{t}");
    }
    assert!(
        (b.shift_m(14.0, 0.0) + 0.01).abs() < 1e-12,
        "end-inspiration mid-breath"
    );
    let mut last = b.shift_m(0.0, 0.0);
    for i in 1..4000 {
        let s = b.shift_m(i as f64 * 0.01, 0.0);
        assert!((s - last).abs() < 2e-4, "jump at {} s", i as f64 * 0.01);
        last = s;
    }
    let e = Breathing::none()
        .with_pattern(BreathingPattern::BreathHold {
            hold_s: 0.0,
            breaths: 2,
        })
        .unwrap_err()
        .to_string();
    assert!(e.contains("hold_s"), "{e}");
}

#[test]
fn skin_normal_matches_the_height_gradient_and_distance_sign() {
    let p = Phantom::from_seed(11, Breathing::none());
    for &(x, y) in &[(0.0, 0.0), (0.05, -0.08), (-0.12, 0.1)] {
        let h = 1e-6;
        let dx = (p.skin_height(x + h, y) - p.skin_height(x - h, y)) / (2.0 * h);
        let dy = (p.skin_height(x, y + h) - p.skin_height(x, y - h)) / (2.0 * h);
        let expect = Vector3::new(-dx, -dy, 1.0).normalize();
        let n = p.skin_normal(x, y);
        assert!(
            (n - expect).norm() < 1e-6 && (n.norm() - 1.0).abs() < 1e-12,
            "{n} vs {expect}"
        );
        let z = p.skin_height(x, y);
        // 1 cm straight above the skin is 1 cm x cos(slope) from it.
        let above = p.skin_signed_distance(&Point3::new(x, y, z + 0.01));
        let below = p.skin_signed_distance(&Point3::new(x, y, z - 0.01));
        assert!((above - 0.01 * n.z).abs() < 1e-12 && (below + 0.01 * n.z).abs() < 1e-12);
    }
    let top = p.skin_height(0.0, 0.0);
    assert!((0.11..=0.16).contains(&top), "skin top at {top}");
}

#[test]
fn skin_mesh_covers_the_patch_with_upward_triangles() {
    let p = Phantom::from_seed(2, Breathing::none());
    let m = p.skin_mesh(21, 16);
    assert_eq!(m.vertices.len(), 21 * 16);
    assert_eq!(m.indices.len(), 2 * 20 * 15);
    for v in &m.vertices {
        assert!(v.x >= SKIN_PATCH_X.0 - 1e-12 && v.x <= SKIN_PATCH_X.1 + 1e-12);
        assert!(v.y >= SKIN_PATCH_Y.0 - 1e-12 && v.y <= SKIN_PATCH_Y.1 + 1e-12);
        assert!((v.z - p.skin_height(v.x, v.y)).abs() < 1e-12);
    }
    for t in &m.indices {
        let [a, b, c] = t.map(|i| m.vertices[i as usize]);
        let n = (b - a).cross(&(c - a));
        assert!(n.z > 0.0, "triangle {t:?} faces down");
    }
    let hf = p.skin_heightfield(5, 4);
    let (x, y) = hf.grid_xy(2, 3);
    assert!((hf.heights[3 * 5 + 2] - p.skin_height(x, y)).abs() < 1e-12);
}

#[test]
fn tissues_are_layered_from_skin_to_kidney() {
    let p = Phantom::from_seed(5, Breathing::none());
    let c = p.kidney_centre(0.0);
    let top = p.skin_height(c.x, c.y);
    let at = |depth: f64| p.tissue_at(&Point3::new(c.x, c.y, top - depth), 0.0);
    assert_eq!(at(-0.001), Tissue::Air);
    assert_eq!(at(0.001), Tissue::Skin);
    assert!(matches!(at(0.006), Tissue::Fat | Tissue::Septum));
    assert_eq!(at(p.wall_thickness() - 0.002), Tissue::Muscle);
    // The kidney centre lies in the renal sinus (or its pelvis).
    assert!(matches!(
        p.tissue_at(&c, 0.0),
        Tissue::Sinus | Tissue::Blood
    ));
    assert!(p.is_in_kidney(&c, 0.0));
    // Going down from the skin, the first kidney tissue met is the capsule.
    let mut first = None;
    let mut d = 0.0;
    while d < 0.15 {
        let t = at(d);
        if t.is_kidney() {
            first = Some(t);
            break;
        }
        d += 0.0002;
    }
    assert_eq!(first, Some(Tissue::Capsule));
    // A rib's axis is bone.
    let r = p.ribs()[0];
    let y = 0.01;
    let q = Point3::new(r.x_at(y), y, p.skin_height(r.x_at(y), y) - r.depth_m);
    assert_eq!(p.tissue_at(&q, 0.0), Tissue::Bone);
}

#[test]
fn kidney_tissue_moves_with_breathing() {
    let p = Phantom::from_seed(4, Breathing::new(0.02, 4.0).unwrap());
    let c0 = p.kidney_centre(0.0);
    // Find a time with a large shift, then check the centre moved with it.
    let t = (0..40).map(|i| i as f64 * 0.1).max_by(|a, b| {
        (p.kidney_centre(*a).x - c0.x)
            .abs()
            .total_cmp(&(p.kidney_centre(*b).x - c0.x).abs())
    });
    let t = t.unwrap();
    let c1 = p.kidney_centre(t);
    assert!((c1.x - c0.x).abs() > 0.015);
    assert!(p.is_in_kidney(&c1, t));
    // A point just inside the trailing pole at t = 0 has left the kidney at t.
    let axis = p.kidney_long_axis();
    let dir = if c1.x > c0.x { -axis } else { axis };
    let semi = p.kidney_semi_axes().x;
    let edge = c0 + dir * (semi * 0.97);
    assert!(p.is_in_kidney(&edge, 0.0));
    assert!(!p.is_in_kidney(&edge, t));
}

#[test]
fn liver_tip_lies_cranial_to_the_kidney_in_the_standard_plane() {
    for seed in [0, 5, 12] {
        let p = Phantom::from_seed(seed, Breathing::none());
        let std = us_sim::ground_truth::standard_plane(&p, 0.0);
        let mut liver_x = Vec::new();
        for iz in 0..80 {
            for ix in -50..50 {
                let q = std * Point3::new(ix as f64 * 0.002, 0.0, iz as f64 * 0.002);
                if p.tissue_at(&q, 0.0) == Tissue::Liver {
                    liver_x.push(q.x);
                }
            }
        }
        assert!(
            liver_x.len() > 20,
            "seed {seed}: liver barely in the standard plane"
        );
        let mean = liver_x.iter().sum::<f64>() / liver_x.len() as f64;
        assert!(
            mean > p.kidney_centre(0.0).x,
            "seed {seed}: liver not cranial"
        );
    }
}
