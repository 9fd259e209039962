//! Ground truth: the standard plane, continuous errors and the acceptance rule.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use us_core::config::ProbeConfig;
use us_sim::ground_truth::{is_acceptable, standard_plane, GroundTruth, ACCEPT_ANGLE_RAD};
use us_sim::phantom::{Breathing, Phantom};

fn moved(p: &Isometry3<f64>, probe_dx: f64, probe_dy: f64) -> Isometry3<f64> {
    let d = p.rotation * Vector3::new(probe_dx, probe_dy, 0.0);
    Isometry3::from_parts(Translation3::from(p.translation.vector + d), p.rotation)
}

fn turned(p: &Isometry3<f64>, axis: Vector3<f64>, angle: f64) -> Isometry3<f64> {
    let r = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
    Isometry3::from_parts(p.translation, p.rotation * r)
}

#[test]
fn standard_plane_centres_the_kidney_with_its_long_axis_in_plane() {
    for seed in [0, 1, 17, 1000] {
        let p = Phantom::from_seed(seed, Breathing::none());
        let std = standard_plane(&p, 0.0);
        // On the skin, beam through the kidney centre, long axis in the image plane.
        let t = std.translation.vector;
        assert!((t.z - p.skin_height(t.x, t.y)).abs() < 1e-12);
        let c = std.inverse_transform_point(&p.kidney_centre(0.0));
        assert!(
            c.x.abs() < 1e-9 && c.y.abs() < 1e-9 && c.z > 0.05,
            "seed {seed}: centre at {c}"
        );
        let axis = std.inverse_transform_vector(&p.kidney_long_axis());
        assert!(
            axis.y.abs() < 1e-9,
            "seed {seed}: long axis leaves the plane"
        );
        // Cranial pole on the image's left (probe -x).
        let up = std.inverse_transform_vector(&Vector3::x());
        assert!(up.x < 0.0);
        let gt = GroundTruth::new(&p, &ProbeConfig::default());
        let e = gt.errors(&p, &std, 0.0);
        assert!(e.distance_m < 1e-12 && e.angle_rad < 1e-6 && e.centroid_offset_m.abs() < 1e-9);
        assert!((e.kidney_visible_fraction - 1.0).abs() < 1e-12);
        assert!(
            gt.reference_area_m2() > 0.002,
            "kidney section only {} m^2",
            gt.reference_area_m2()
        );
        assert!(is_acceptable(&e, true));
        assert!(
            !is_acceptable(&e, false),
            "poor contact must not be acceptable"
        );
    }
}

#[test]
fn errors_grow_continuously_with_translation() {
    let p = Phantom::from_seed(3, Breathing::none());
    let gt = GroundTruth::new(&p, &ProbeConfig::default());
    let std = standard_plane(&p, 0.0);
    let mut last = -1.0;
    for mm in [0.0, 1.0, 2.0, 4.0, 8.0, 16.0] {
        let e = gt.errors(&p, &moved(&std, mm * 1e-3, 0.0), 0.0);
        assert!(
            (e.distance_m - mm * 1e-3).abs() < 2e-4,
            "{mm} mm: distance {}",
            e.distance_m
        );
        // Moving the probe towards +x puts the kidney at -x in the image.
        assert!(
            (e.centroid_offset_m + mm * 1e-3).abs() < 1e-4,
            "{mm} mm: offset {}",
            e.centroid_offset_m
        );
        assert!(
            (e.centroid_offset_fraction - e.centroid_offset_m / gt.geometry().image_width_m())
                .abs()
                < 1e-12
        );
        assert!(e.distance_m > last);
        last = e.distance_m;
    }
    assert!(is_acceptable(
        &gt.errors(&p, &moved(&std, 0.004, 0.0), 0.0),
        true
    ));
    assert!(!is_acceptable(
        &gt.errors(&p, &moved(&std, 0.01, 0.0), 0.0),
        true
    ));
    // Out of plane: centred in the image but the section shrinks.
    let e = gt.errors(&p, &moved(&std, 0.0, 0.015), 0.0);
    assert!((e.out_of_plane_m - 0.015).abs() < 1e-4);
    assert!(
        e.kidney_visible_fraction < 0.9 && e.kidney_visible_fraction > 0.1,
        "{}",
        e.kidney_visible_fraction
    );
    assert!(!is_acceptable(&e, true));
    // Far away nothing of the kidney is seen.
    assert_eq!(
        gt.errors(&p, &moved(&std, 0.0, 0.1), 0.0)
            .kidney_visible_fraction,
        0.0
    );
}

#[test]
fn errors_measure_rotation_against_the_ten_degree_tolerance() {
    let p = Phantom::from_seed(4, Breathing::none());
    let gt = GroundTruth::new(&p, &ProbeConfig::default());
    let std = standard_plane(&p, 0.0);
    let e5 = gt.errors(&p, &turned(&std, Vector3::z(), 5f64.to_radians()), 0.0);
    assert!((e5.angle_rad - 5f64.to_radians()).abs() < 1e-9);
    assert!(is_acceptable(&e5, true));
    let e15 = gt.errors(&p, &turned(&std, Vector3::z(), 15f64.to_radians()), 0.0);
    assert!(e15.angle_rad > ACCEPT_ANGLE_RAD && !is_acceptable(&e15, true));
    // Rotating about the beam keeps the centre on the centre line; tilting moves it.
    assert!(e15.centroid_offset_m.abs() < 1e-9);
    let tilt = gt.errors(&p, &turned(&std, Vector3::y(), 8f64.to_radians()), 0.0);
    assert!(tilt.centroid_offset_m.abs() > 0.005);
    // Flipping the array (180 deg about the beam) mirrors the image: not the standard plane.
    let flip = gt.errors(&p, &turned(&std, Vector3::z(), std::f64::consts::PI), 0.0);
    assert!(!is_acceptable(&flip, true));
}

#[test]
fn breathing_moves_the_standard_plane_with_the_kidney() {
    let p = Phantom::from_seed(6, Breathing::new(0.012, 4.0).unwrap());
    let gt = GroundTruth::new(&p, &ProbeConfig::default());
    let held = standard_plane(&p, 0.0);
    let shift_at = |t: f64| (p.kidney_centre(t) - p.kidney_centre(0.0)).norm();
    let t = (0..40)
        .map(|i| i as f64 * 0.1)
        .max_by(|a, b| shift_at(*a).total_cmp(&shift_at(*b)))
        .unwrap();
    let e = gt.errors(&p, &held, t);
    assert!(
        (e.distance_m - shift_at(t)).abs() < 1e-3,
        "distance {} vs shift {}",
        e.distance_m,
        shift_at(t)
    );
    assert!(e.centroid_offset_m.abs() > 0.015);
    let now = standard_plane(&p, t);
    assert!(gt.errors(&p, &now, t).distance_m < 1e-12);
    let c = now.inverse_transform_point(&p.kidney_centre(t));
    assert!(c.x.abs() < 1e-9);
}

#[test]
fn ground_truth_is_deterministic() {
    let p = Phantom::from_seed(8, Breathing::new(0.01, 3.5).unwrap());
    let q = Phantom::from_seed(8, Breathing::new(0.01, 3.5).unwrap());
    let pose = moved(&standard_plane(&p, 0.0), 0.007, -0.003);
    let a = GroundTruth::new(&p, &ProbeConfig::default()).errors(&p, &pose, 1.7);
    let b = GroundTruth::new(&q, &ProbeConfig::default()).errors(&q, &pose, 1.7);
    assert_eq!(a, b);
}

#[test]
fn kidney_in_frame_agrees_with_the_world_point_test() {
    // The section area tests probe-frame points through one affine map; it must classify
    // every point as the world-point test does, breathing included.
    let p = Phantom::from_seed(5, Breathing::new(0.01, 4.0).unwrap());
    let std = standard_plane(&p, 0.0);
    let (mut inside, mut tested) = (0, 0);
    for (k, t_s) in [0.0, 0.7, 1.9].into_iter().enumerate() {
        let pose = turned(
            &moved(&std, 0.004 * k as f64, -0.006),
            Vector3::new(1.0, 2.0, 0.5),
            0.1,
        );
        let kidney = p.kidney_in_frame(&pose, t_s).expect("a kidney phantom");
        for ix in -40..=40 {
            for iz in 0..80 {
                let local = nalgebra::Point3::new(ix as f64 * 1.3e-3, 0.0, iz as f64 * 1.9e-3);
                let world = pose * local;
                assert_eq!(
                    kidney.contains(&local),
                    p.is_in_kidney(&world, t_s),
                    "t = {t_s} s, point {local}"
                );
                inside += usize::from(kidney.contains(&local));
                tested += 1;
            }
        }
    }
    assert!(
        inside > 500 && inside < tested,
        "{inside} of {tested} inside: not a boundary test"
    );
}
