//! Behaviour of the probe-tissue contact model against hand-derived physics.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use us_core::config::{ContactConfig, ProbeConfig};
use us_core::types::Wrench;
use us_sim::contact::law::{self, tissue_force_n, PRESLIDING_DISPLACEMENT_M};
use us_sim::contact::{sample_coupling, ContactError, ContactModel, ProbeFace, SkinSurface};

/// Counts heap allocations of the current thread, to show a step makes none.
struct CountingAlloc;

thread_local! {
    static ALLOCATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

unsafe impl std::alloc::GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// Servo step (500 Hz, `sim.servo_rate_hz`).
const DT: f64 = 0.002;

/// Sensor 12 cm behind the face centre along the probe axis, axes aligned with the probe.
fn sensor_aligned() -> Isometry3<f64> {
    Isometry3::translation(0.0, 0.0, 0.12)
}

/// Same offset, sensor axes turned 90 deg about the probe axis (as a flange mount may be).
fn sensor_rotated() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.12),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
    )
}

fn quiet() -> ContactConfig {
    ContactConfig {
        force_noise_n: 0.0,
        torque_noise_nm: 0.0,
        force_bias_n: 0.0,
        ..ContactConfig::default()
    }
}

fn flat_face() -> ProbeFace {
    ProbeFace::flat(0.05, 0.018, 16, 5).unwrap()
}

fn convex_face() -> ProbeFace {
    ProbeFace::from_probe_config(&ProbeConfig::default()).unwrap()
}

fn flat_skin() -> SkinSurface {
    SkinSurface::flat(0.0, 0.5).unwrap()
}

/// Probe pointing straight down (probe +z = world -z, probe +x = world +x)
/// with its face centre `depth` below the skin plane z = 0, at (x, y).
fn pressed(x: f64, y: f64, depth: f64) -> Isometry3<f64> {
    tilted(x, y, depth, 0.0)
}

/// As [`pressed`], then rotated by `alpha` about the probe's own +y axis through the face centre.
fn tilted(x: f64, y: f64, depth: f64, alpha: f64) -> Isometry3<f64> {
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), alpha);
    Isometry3::from_parts(Translation3::new(x, y, -depth), down * tilt)
}

/// Force of the true wrench in `world` (undoing the sensor rotation).
fn world_force(probe: &Isometry3<f64>, model: &ContactModel, w: &Wrench) -> Vector3<f64> {
    let sensor_in_world = probe * model.probe_in_sensor().inverse();
    sensor_in_world.rotation * w.force
}

/// Steps twice at the same pose from a fresh state: the second step has zero
/// indentation rate and unstretched friction springs, i.e. the quasi-static reaction.
fn quasi_static(model: &mut ContactModel, probe: &Isometry3<f64>) -> us_sim::contact::ContactState {
    model.reset();
    model.step(probe, DT);
    model.step(probe, DT)
}

#[test]
fn flat_face_follows_the_configured_stiffness_curve_and_rises_monotonically() {
    let cfg = quiet();
    let mut m = ContactModel::new(flat_skin(), flat_face(), sensor_aligned(), &cfg, 1).unwrap();
    let mut previous = 0.0;
    for i in 1..=60 {
        let d = 0.0005 * i as f64; // 0.5 .. 30 mm
        let probe = pressed(0.0, 0.0, d);
        let s = quasi_static(&mut m, &probe);
        let f = world_force(&probe, &m, &s.true_wrench);
        let expected = tissue_force_n(d, &cfg);
        // Tissue pushes the probe up, out of the body.
        assert!(f.z > 0.0, "d = {d}: {f:?}");
        assert!(
            (f.z - expected).abs() <= 0.05 * expected,
            "d = {d}: {} N vs F(d) = {expected} N",
            f.z
        );
        assert!(
            f.z > previous,
            "not monotonic at d = {d}: {} <= {previous}",
            f.z
        );
        assert!((s.normal_force_n - f.z).abs() < 1e-9);
        assert!(
            (s.max_penetration_m - d).abs() < 1e-6,
            "{}",
            s.max_penetration_m
        );
        assert_eq!(s.contact_fraction, 1.0);
        previous = f.z;
    }
}

#[test]
fn convex_face_force_matches_a_hand_computed_value() {
    // Default convex face: R = 0.05 m, 60 deg fan, 16 lateral samples at
    // theta_i = -30 deg + (i + 0.5) * 3.75 deg. Pressed 10 mm into flat skin,
    // sample i sits d_i = 10 mm - R (1 - cos theta_i) deep and the whole-face
    // law is shared equally: F = (1/16) sum_i 600 d_i (1 + (d_i / 0.02)^2).
    // Summed by hand (python, 16 terms): 5.48313 N.
    let cfg = quiet();
    let mut m = ContactModel::new(flat_skin(), convex_face(), sensor_aligned(), &cfg, 1).unwrap();
    let probe = pressed(0.0, 0.0, 0.010);
    let s = quasi_static(&mut m, &probe);
    let f = world_force(&probe, &m, &s.true_wrench);
    assert!((f.z - 5.48313).abs() < 2e-3, "{} N", f.z);
    assert!(f.x.abs() < 1e-6 && f.y.abs() < 1e-6, "{f:?}");

    // The 16-sample face is within 1 % of the continuous elastic-foundation
    // integral over the arc (midpoint rule with 4000 strips).
    let r = 0.05;
    let half = std::f64::consts::FRAC_PI_6;
    for d in [0.003, 0.006, 0.010, 0.015, 0.020] {
        let n = 4000;
        let continuous: f64 = (0..n)
            .map(|i| {
                let theta = -half + (i as f64 + 0.5) * 2.0 * half / n as f64;
                tissue_force_n(d - r * (1.0 - theta.cos()), &cfg)
            })
            .sum::<f64>()
            / n as f64;
        let probe = pressed(0.0, 0.0, d);
        let s = quasi_static(&mut m, &probe);
        let fz = world_force(&probe, &m, &s.true_wrench).z;
        assert!(
            (fz - continuous).abs() < 0.01 * continuous,
            "d = {d}: {fz} N vs continuous {continuous} N"
        );
        // A convex face touches on part of its footprint: softer than the flat face.
        assert!(fz < tissue_force_n(d, &cfg));
    }
}

/// Torque about probe +y (in probe axes) of a quasi-static press at `depth`, tilted by `alpha`.
fn tilt_torque_y(face: ProbeFace, probe_in_sensor: Isometry3<f64>, depth: f64, alpha: f64) -> f64 {
    let mut m = ContactModel::new(flat_skin(), face, probe_in_sensor, &quiet(), 1).unwrap();
    let s = quasi_static(&mut m, &tilted(0.0, 0.0, depth, alpha));
    (probe_in_sensor.rotation.inverse() * s.true_wrench.torque).y
}

#[test]
fn tilting_about_probe_y_gives_the_torque_physics_predicts() {
    // Tilt by +alpha about probe +y through the face centre. In the untilted
    // probe frame R_y(alpha) maps probe +x to (cos a, 0, -sin a): the +x end
    // moves to probe -z (out of the tissue), the -x end presses deeper. On flat
    // skin the tissue pushes along world up, which in the tilted probe frame is
    // u = (sin a, 0, -cos a). An element at r = (x, y, z) (probe frame, from
    // the moment's reference point) with force f u gives
    // tau_y = r_z f_x - r_x f_z = f (z sin a + x cos a).
    //
    // About the face centre (sensor at the probe origin, z ~ 0) this is
    // sum x f cos a: the deeper -x end (x < 0) carries more force, so tau_y < 0
    // for alpha > 0 -- the tissue turns the probe back upright. For a convex
    // face the same holds: its element forces pass near the arc centre
    // (0, 0, -R), giving tau_y ~ -R F sin a < 0.
    //
    // About a sensor a distance h behind the face (z = +h for every element),
    // the lateral component F sin a acts on the lever h: tau_y gains
    // +h F sin a, which dominates for h = 12 cm, so there tau_y > 0.
    let at_face = Isometry3::identity();
    for alpha in [0.03, 0.08] {
        for face in [flat_face(), convex_face()] {
            let plus = tilt_torque_y(face.clone(), at_face, 0.010, alpha);
            let minus = tilt_torque_y(face.clone(), at_face, 0.010, -alpha);
            assert!(
                plus < -1e-3,
                "alpha = {alpha}: tau_y about the face = {plus}"
            );
            assert!(
                (plus + minus).abs() < 1e-3 * plus.abs(),
                "not antisymmetric: {plus} {minus}"
            );
            for sensor in [sensor_aligned(), sensor_rotated()] {
                let behind = tilt_torque_y(face.clone(), sensor, 0.010, alpha);
                assert!(
                    behind > 1e-3,
                    "alpha = {alpha}: tau_y at the sensor = {behind}"
                );
            }
        }
    }

    // Flat face, hand-computed: element i at x_i = -0.025 + (i + 0.5) 0.05/16 sits
    // d_i = d - x_i sin a deep and carries F(d_i) / 16 (5 elements of 1/80 per
    // column), so tau_y about the face centre = cos a sum_i x_i F(d_i) / 16.
    let cfg = quiet();
    let (d, a) = (0.010, 0.05f64);
    let expected: f64 = (0..16)
        .map(|i| {
            let x = -0.025 + (i as f64 + 0.5) * 0.05 / 16.0;
            x * tissue_force_n(d - x * a.sin(), &cfg) / 16.0
        })
        .sum::<f64>()
        * a.cos();
    let got = tilt_torque_y(flat_face(), at_face, d, a);
    assert!(
        (got - expected).abs() < 1e-3 * expected.abs(),
        "{got} vs {expected}"
    );

    // Moving the reference point h behind the face adds h F sin a (moment transport).
    let mut m = ContactModel::new(flat_skin(), flat_face(), sensor_aligned(), &cfg, 1).unwrap();
    let s = quasi_static(&mut m, &tilted(0.0, 0.0, d, a));
    let f_up = s.normal_force_n;
    let transported = expected + 0.12 * f_up * a.sin();
    let at_sensor = tilt_torque_y(flat_face(), sensor_aligned(), d, a);
    assert!(
        (at_sensor - transported).abs() < 1e-3 * transported,
        "{at_sensor} vs {transported}"
    );

    // The -x end presses deeper: its coupling is at least the +x end's.
    let mut m = ContactModel::new(flat_skin(), convex_face(), sensor_aligned(), &cfg, 1).unwrap();
    let c = quasi_static(&mut m, &tilted(0.0, 0.0, 0.005, 0.1))
        .coupling()
        .to_vec();
    assert!(c[0] > c[c.len() - 1], "{c:?}");
    // Untilted: no torque at all.
    let level = quasi_static(&mut m, &pressed(0.0, 0.0, 0.010));
    assert!(
        level.true_wrench.torque.norm() < 1e-6,
        "{:?}",
        level.true_wrench
    );
}

#[test]
fn the_sensor_frame_only_rotates_the_wrench() {
    let cfg = quiet();
    let mut a = ContactModel::new(flat_skin(), convex_face(), sensor_aligned(), &cfg, 1).unwrap();
    let mut b = ContactModel::new(flat_skin(), convex_face(), sensor_rotated(), &cfg, 1).unwrap();
    let probe = tilted(0.01, 0.02, 0.012, 0.05);
    let wa = quasi_static(&mut a, &probe).true_wrench;
    let wb = quasi_static(&mut b, &probe).true_wrench;
    let r = sensor_rotated().rotation;
    // Same origin, axes turned by R (sensor_in_probe = R^-1): w_b = R w_a.
    assert!((r.inverse() * wb.force - wa.force).norm() < 1e-9);
    assert!((r.inverse() * wb.torque - wa.torque).norm() < 1e-9);
    // Pressing along the probe axis reads as force along sensor -z (aligned mount).
    assert!(wa.force.z < -1.0, "{wa:?}");
}

#[test]
fn lifting_off_gives_exactly_zero_force_and_coupling() {
    let cfg = ContactConfig::default(); // with sensor noise
    let mut m = ContactModel::new(flat_skin(), convex_face(), sensor_aligned(), &cfg, 3).unwrap();
    let pressed_state = quasi_static(&mut m, &pressed(0.0, 0.0, 0.01));
    assert!(pressed_state.normal_force_n > 1.0);
    assert!(pressed_state.coupling().iter().all(|&c| c > 0.0));
    // Just clear of the skin (the convex face's lowest point is its centre),
    // and far above it (the early-out path).
    for height in [1e-4, 0.003, 0.2] {
        let s = m.step(&pressed(0.0, 0.0, -height), DT);
        assert_eq!(s.true_wrench, Wrench::default(), "height {height}");
        assert_eq!(s.normal_force_n, 0.0);
        assert_eq!(s.friction_force_n, 0.0);
        assert_eq!(s.max_penetration_m, 0.0);
        assert_eq!(s.contact_fraction, 0.0);
        assert!(s.coupling().iter().all(|&c| c == 0.0), "{:?}", s.coupling());
        assert!(m.coupling().iter().all(|&c| c == 0.0));
        // The sensor still reads noise.
        assert_ne!(s.measured_wrench, Wrench::default());
    }
}

#[test]
fn friction_opposes_sliding_and_saturates_at_mu_n() {
    let cfg = quiet();
    let mu = cfg.friction_coefficient;
    let mut m = ContactModel::new(flat_skin(), flat_face(), sensor_aligned(), &cfg, 1).unwrap();
    let depth = 0.010;
    m.step(&pressed(0.0, 0.0, depth), DT);
    // Slide along world +x at 10 mm/s for 0.4 s (4 mm >> pre-sliding 0.5 mm).
    let v = 0.01;
    let mut saw_stick = false;
    let mut last = None;
    for k in 1..=200 {
        let x = v * DT * k as f64;
        let probe = pressed(x, 0.0, depth);
        let s = m.step(&probe, DT);
        let f = world_force(&probe, &m, &s.true_wrench);
        let n = f.z;
        let ft = Vector3::new(f.x, f.y, 0.0);
        assert!(
            ft.norm() <= mu * n * (1.0 + 1e-9),
            "k = {k}: |Ft| = {} > mu N = {}",
            ft.norm(),
            mu * n
        );
        assert!(f.x < 0.0, "friction must oppose +x sliding: {f:?}");
        assert!(f.y.abs() < 1e-6 * n);
        if x < 0.5 * PRESLIDING_DISPLACEMENT_M {
            // Still stuck: the bristle spring is stretched x / delta of the way.
            assert_eq!(s.sliding_fraction, 0.0);
            let expected = mu * n * x / PRESLIDING_DISPLACEMENT_M;
            assert!(
                (ft.norm() - expected).abs() < 1e-3 * mu * n,
                "{} vs {expected}",
                ft.norm()
            );
            saw_stick = true;
        }
        last = Some((s, n, ft));
    }
    assert!(saw_stick);
    let (s, n, ft) = last.unwrap();
    assert_eq!(s.sliding_fraction, 1.0);
    assert!(
        (ft.norm() - mu * n).abs() < 1e-3 * mu * n,
        "{} vs mu N = {}",
        ft.norm(),
        mu * n
    );
    assert!((s.friction_force_n - ft.norm()).abs() < 1e-6);
    // Normal force unchanged by sliding at constant depth.
    assert!((n - tissue_force_n(depth, &cfg)).abs() < 1e-3 * n);

    // Reversing: the spring unloads through zero and friction flips sign
    // after less than two pre-sliding displacements.
    let x_end = v * DT * 200.0;
    let mut flipped = false;
    for k in 1..=100 {
        let probe = pressed(x_end - v * DT * k as f64, 0.0, depth);
        let w = m.step(&probe, DT).true_wrench;
        let f = world_force(&probe, &m, &w);
        if f.x > 0.0 {
            assert!(v * DT * k as f64 <= 2.0 * PRESLIDING_DISPLACEMENT_M + 1e-9);
            flipped = true;
            break;
        }
    }
    assert!(flipped);
}

#[test]
fn damping_adds_force_pressing_in_and_subtracts_releasing() {
    let cfg = quiet();
    let c = cfg.damping_n_s_per_m;
    let mut m = ContactModel::new(flat_skin(), flat_face(), sensor_aligned(), &cfg, 1).unwrap();
    let v = 0.01; // 10 mm/s
    let mut d = 0.002;
    m.step(&pressed(0.0, 0.0, d), DT);
    for _ in 0..200 {
        d += v * DT;
        let probe = pressed(0.0, 0.0, d);
        let w = m.step(&probe, DT).true_wrench;
        let fz = world_force(&probe, &m, &w).z;
        // Every element indents at v: the face feels F(d) + c v exactly.
        let expected = tissue_force_n(d, &cfg) + c * v;
        assert!(
            (fz - expected).abs() < 5e-3,
            "pressing d = {d}: {fz} vs {expected}"
        );
        assert!(fz > tissue_force_n(d, &cfg) + 0.5 * c * v);
    }
    for _ in 0..200 {
        d -= v * DT;
        let probe = pressed(0.0, 0.0, d);
        let w = m.step(&probe, DT).true_wrench;
        let fz = world_force(&probe, &m, &w).z;
        let expected = tissue_force_n(d, &cfg) - c * v;
        assert!(
            (fz - expected).abs() < 5e-3,
            "releasing d = {d}: {fz} vs {expected}"
        );
        assert!(fz < tissue_force_n(d, &cfg) - 0.5 * c * v);
    }
    // Releasing faster than the tissue recovers: it cannot pull on the probe.
    let probe = pressed(0.0, 0.0, 0.0005);
    let s = m.step(&probe, DT);
    assert_eq!(world_force(&probe, &m, &s.true_wrench).z, 0.0);
}

/// A scripted pose sequence: approach, press, tilt, slide, lift.
fn trajectory(k: usize) -> Isometry3<f64> {
    let t = k as f64 * DT;
    let depth = -0.005 + 0.03 * (t / 0.4).min(1.0) - 0.01 * (t * 3.0).sin().abs();
    tilted(0.02 * (t * 2.0).sin(), 0.003, depth, 0.03 * (t * 1.5).sin())
}

#[test]
fn snapshot_restore_continues_bit_identically() {
    let cfg = ContactConfig::default();
    let mut m = ContactModel::new(flat_skin(), convex_face(), sensor_rotated(), &cfg, 42).unwrap();
    for k in 0..300 {
        m.step(&trajectory(k), DT);
    }
    let snap = m.snapshot();
    assert_eq!(snap.steps(), 300);
    let reference: Vec<_> = (300..700).map(|k| m.step(&trajectory(k), DT)).collect();
    assert!(reference
        .iter()
        .any(|s| s.sliding_fraction > 0.0 && s.normal_force_n > 1.0));
    assert!(reference
        .iter()
        .any(|s| s.sliding_fraction < 1.0 && s.normal_force_n > 1.0));

    // The same model, rewound.
    m.restore(&snap).unwrap();
    let again: Vec<_> = (300..700).map(|k| m.step(&trajectory(k), DT)).collect();
    assert_eq!(reference, again);

    // A fresh model of the same scene, given the snapshot.
    let mut other =
        ContactModel::new(flat_skin(), convex_face(), sensor_rotated(), &cfg, 7).unwrap();
    other.restore(&snap).unwrap();
    let fresh: Vec<_> = (300..700).map(|k| other.step(&trajectory(k), DT)).collect();
    assert_eq!(reference, fresh);

    // Reset replays from the start with the construction seed.
    m.reset();
    let first: Vec<_> = (0..10).map(|k| m.step(&trajectory(k), DT)).collect();
    let mut replay =
        ContactModel::new(flat_skin(), convex_face(), sensor_rotated(), &cfg, 42).unwrap();
    let second: Vec<_> = (0..10).map(|k| replay.step(&trajectory(k), DT)).collect();
    assert_eq!(first, second);

    // A snapshot of a model with another face does not fit.
    let mut flat = ContactModel::new(flat_skin(), flat_face(), sensor_rotated(), &cfg, 7).unwrap();
    let small = ProbeFace::flat(0.05, 0.018, 8, 3).unwrap();
    let snap_small = ContactModel::new(flat_skin(), small, sensor_rotated(), &cfg, 7)
        .unwrap()
        .snapshot();
    assert!(matches!(
        flat.restore(&snap_small),
        Err(ContactError::SnapshotMismatch(_))
    ));
}

#[test]
fn sensor_noise_and_bias_match_the_config() {
    let cfg = ContactConfig {
        force_noise_n: 0.05,
        torque_noise_nm: 0.002,
        force_bias_n: 0.3,
        ..ContactConfig::default()
    };
    let mut m = ContactModel::new(flat_skin(), convex_face(), sensor_aligned(), &cfg, 11).unwrap();
    let probe = pressed(0.0, 0.0, 0.012);
    m.step(&probe, DT);
    let n = 20_000;
    let mut sum = [0.0f64; 6];
    let mut sum2 = [0.0f64; 6];
    for _ in 0..n {
        let s = m.step(&probe, DT);
        let err = (s.measured_wrench.to_array(), s.true_wrench.to_array());
        for a in 0..6 {
            let e = err.0[a] - err.1[a];
            sum[a] += e;
            sum2[a] += e * e;
        }
    }
    for a in 0..6 {
        let mean = sum[a] / n as f64;
        let std = (sum2[a] / n as f64 - mean * mean).sqrt();
        let (sigma, bias) = if a < 3 {
            (cfg.force_noise_n, cfg.force_bias_n)
        } else {
            (cfg.torque_noise_nm, 0.0)
        };
        assert!(
            (std - sigma).abs() < 0.1 * sigma,
            "axis {a}: std {std} vs {sigma}"
        );
        // 5 standard errors of the mean.
        assert!(
            (mean - bias).abs() < 5.0 * sigma / (n as f64).sqrt(),
            "axis {a}: mean {mean} vs bias {bias}"
        );
    }

    // Same seed -> same noise; another seed -> different noise.
    let run = |seed| {
        let mut m =
            ContactModel::new(flat_skin(), convex_face(), sensor_aligned(), &cfg, seed).unwrap();
        (0..5)
            .map(|_| m.step(&probe, DT).measured_wrench)
            .collect::<Vec<_>>()
    };
    assert_eq!(run(5), run(5));
    assert_ne!(run(5), run(6));
}

#[test]
fn zero_noise_and_bias_measure_the_true_wrench() {
    let cfg = quiet();
    let mut m = ContactModel::new(flat_skin(), convex_face(), sensor_rotated(), &cfg, 11).unwrap();
    for k in 0..400 {
        let s = m.step(&trajectory(k), DT);
        assert_eq!(s.measured_wrench, s.true_wrench, "step {k}");
    }
}

/// Skin of a horizontal cylinder of radius `r` along world x, axis at the origin:
/// z = sqrt(r^2 - y^2) (a flank-like curved surface).
fn cylinder_skin(r: f64) -> SkinSurface {
    SkinSurface::from_height_fn((-0.1, 0.1), (-0.12, 0.12), 41, 193, |_, y| {
        (r * r - y * y).sqrt()
    })
    .unwrap()
}

#[test]
fn force_on_a_curved_skin_follows_the_local_normal() {
    let r = 0.15;
    let cfg = quiet();
    let mut m =
        ContactModel::new(cylinder_skin(r), convex_face(), sensor_rotated(), &cfg, 1).unwrap();
    for phi_deg in [0.0f64, 20.0, 35.0] {
        let phi = phi_deg.to_radians();
        let normal = Vector3::new(0.0, phi.sin(), phi.cos());
        let tangent = Vector3::new(0.0, phi.cos(), -phi.sin());
        let surface = Point3::from(normal * r);
        // Array along the cylinder axis, then across it (along the circumference).
        for x_axis in [Vector3::x(), tangent] {
            let z_axis = -normal;
            let y_axis = z_axis.cross(&x_axis);
            let rot =
                Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x_axis, y_axis, z_axis]));
            let probe = Isometry3::from_parts(
                Translation3::from((surface - normal * 0.010).coords),
                UnitQuaternion::from_rotation_matrix(&rot),
            );
            let s = quasi_static(&mut m, &probe);
            let f = world_force(&probe, &m, &s.true_wrench);
            let angle = f.angle(&normal).to_degrees();
            assert!(f.norm() > 1.0, "phi = {phi_deg}: {f:?}");
            assert!(
                angle < 0.5,
                "phi = {phi_deg}, array {x_axis:?}: force {f:?} is {angle} deg off the normal"
            );
            if phi_deg > 10.0 {
                // Not simply vertical: the skin normal is tilted by phi.
                assert!((f.angle(&Vector3::z()).to_degrees() - phi_deg).abs() < 0.5);
            }
        }
    }
    // The skin query used for depth agrees with the cylinder geometry.
    let (d, n) = m
        .skin_penetration(&Point3::new(0.0, 0.0, r - 0.01))
        .unwrap();
    assert!(
        (d - 0.01).abs() < 1e-5 && (n - Vector3::z()).norm() < 1e-3,
        "{d} {n:?}"
    );
}

#[test]
fn coupling_needs_contact_pressure_and_grows_from_the_centre() {
    let cfg = quiet();
    let mut m = ContactModel::new(flat_skin(), convex_face(), sensor_aligned(), &cfg, 1).unwrap();
    let n = m.face().n_lateral();
    // 3 mm: the array ends (5.9 mm behind the centre) are off the skin.
    let light = quasi_static(&mut m, &pressed(0.0, 0.0, 0.003));
    let c = light.coupling();
    assert_eq!(c.len(), n);
    assert_eq!(c[0], 0.0);
    assert_eq!(c[n - 1], 0.0);
    assert!(c[n / 2] > 0.9, "{c:?}");
    for i in 0..n / 2 {
        assert!(c[i] <= c[i + 1], "not rising towards the centre: {c:?}");
        assert!((c[i] - c[n - 1 - i]).abs() < 1e-4, "not symmetric: {c:?}");
    }
    assert!(light.contact_fraction > 0.2 && light.contact_fraction < 1.0);
    // Centre column pressure by hand: F(3 mm) / face area = 1.8405 N / 9.4248e-4 m^2.
    let centre_pressure = tissue_force_n(0.003, &cfg) / m.face().area_m2();
    let theta = (0.5 / 16.0) * std::f64::consts::FRAC_PI_3; // half a column off the centre
    let expected = law::coupling_from_pressure(
        tissue_force_n(0.003 - 0.05 * (1.0 - theta.cos()), &cfg) / m.face().area_m2(),
    );
    assert!(centre_pressure < law::COUPLING_FULL_PRESSURE_PA);
    assert!(
        (c[n / 2] - expected).abs() < 1e-3,
        "{} vs {expected}",
        c[n / 2]
    );
    // Pressed firmly, the whole array couples.
    let firm = quasi_static(&mut m, &pressed(0.0, 0.0, 0.015));
    assert!(
        firm.coupling().iter().all(|&c| c == 1.0),
        "{:?}",
        firm.coupling()
    );
    assert_eq!(sample_coupling(firm.coupling(), 0.5), 1.0);
    assert_eq!(sample_coupling(c, 0.0), 0.0);
}

#[test]
fn housing_contact_flags_indentation_beyond_the_face() {
    let cfg = quiet();
    let mut m = ContactModel::new(flat_skin(), convex_face(), sensor_aligned(), &cfg, 1).unwrap();
    assert!(!quasi_static(&mut m, &pressed(0.0, 0.0, 0.015)).housing_contact);
    assert!(quasi_static(&mut m, &pressed(0.0, 0.0, 0.045)).housing_contact);
}

#[test]
fn bad_input_is_rejected_with_a_named_reason() {
    let cfg = quiet();
    let err = SkinSurface::from_mesh(
        vec![
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ],
        vec![[0, 1, 3]],
    )
    .unwrap_err();
    assert!(err.to_string().contains("vertex index 3"), "{err}");
    let err = SkinSurface::from_mesh(
        vec![
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
        ],
        vec![[0, 1, 2]],
    )
    .unwrap_err();
    assert!(err.to_string().contains("degenerate"), "{err}");
    let err = ProbeFace::convex(0.05, 1.0, 0.018, 1, 5).unwrap_err();
    assert!(err.to_string().contains("n_lateral"), "{err}");
    let err = ProbeFace::convex(f64::NAN, 1.0, 0.018, 16, 5).unwrap_err();
    assert!(err.to_string().contains("radius_m"), "{err}");

    let bad = ContactConfig {
        stiffness_n_per_m: -1.0,
        ..cfg.clone()
    };
    let err = ContactModel::new(flat_skin(), flat_face(), sensor_aligned(), &bad, 1)
        .err()
        .unwrap();
    assert!(
        err.to_string().contains("contact.stiffness_n_per_m"),
        "{err}"
    );

    let mut m = ContactModel::new(flat_skin(), flat_face(), sensor_aligned(), &cfg, 1).unwrap();
    assert_eq!(
        m.try_step(&pressed(0.0, 0.0, 0.01), 0.0).unwrap_err(),
        ContactError::InvalidDt(0.0)
    );
    let nan_pose = Isometry3::translation(f64::NAN, 0.0, 0.0);
    let err = m.try_step(&nan_pose, DT).unwrap_err();
    assert!(err.to_string().contains("probe_in_world"), "{err}");
}

#[test]
fn a_step_allocates_nothing() {
    let cfg = ContactConfig::default();
    let mut m = ContactModel::new(
        cylinder_skin(0.15),
        convex_face(),
        sensor_rotated(),
        &cfg,
        9,
    )
    .unwrap();
    let poses: Vec<_> = (0..500)
        .map(|k| {
            let p = trajectory(k);
            Isometry3::from_parts(
                Translation3::new(p.translation.x, p.translation.y, p.translation.z + 0.15),
                p.rotation,
            )
        })
        .collect();
    m.step(&poses[0], DT);
    let before = ALLOCATIONS.with(|c| c.get());
    let mut touched = 0;
    for p in &poses[1..] {
        touched += (m.step(p, DT).normal_force_n > 0.0) as usize;
    }
    let after = ALLOCATIONS.with(|c| c.get());
    assert!(
        touched > 100,
        "the trajectory should press the skin: {touched}"
    );
    assert_eq!(after - before, 0, "allocations during 499 steps");
}

#[test]
fn replacing_the_skin_and_reseeding_take_effect() {
    let cfg = ContactConfig::default();
    let mut m = ContactModel::new(flat_skin(), convex_face(), sensor_aligned(), &cfg, 1).unwrap();
    let probe = pressed(0.0, 0.0, 0.0);
    // Face centre on the skin plane: no indentation.
    assert_eq!(m.step(&probe, DT).true_wrench, Wrench::default());
    // The new patient's skin is 1 cm higher: the same pose now indents 10 mm.
    m.replace_skin(SkinSurface::flat(0.01, 0.5).unwrap())
        .unwrap();
    assert_eq!(m.snapshot().steps(), 0);
    m.step(&probe, DT);
    let s = m.step(&probe, DT);
    // Deepest samples: the two central columns, R (1 - cos 1.875 deg) behind the centre.
    let sag = 0.05 * (1.0 - 1.875f64.to_radians().cos());
    assert!(
        (s.max_penetration_m - (0.01 - sag)).abs() < 1e-9,
        "{}",
        s.max_penetration_m
    );
    assert!(
        (s.normal_force_n - 5.48313).abs() < 2e-3,
        "{}",
        s.normal_force_n
    );
    // Reseeding changes the noise stream, resetting to the same seed repeats it.
    m.reset_with_seed(77);
    let a = m.step(&probe, DT).measured_wrench;
    m.reset_with_seed(78);
    let b = m.step(&probe, DT).measured_wrench;
    m.reset_with_seed(77);
    assert_eq!(m.step(&probe, DT).measured_wrench, a);
    assert_ne!(a, b);
}
