//! The env run for real: UR5e model, force-limited controller, rapier-backed
//! contact, renderer and ground truth, on seeded phantoms.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use us_core::config::{Config, RegulatedForce, SonographerConfig};
use us_core::controller::axial_force_n;
use us_core::{quat, Action};
use us_sim::env::{Env, EnvError, StartPose};
use us_sim::ground_truth::standard_plane;
use us_sim::phantom::{Phantom, Tissue};
use us_sim::scene::base_to_world;
use us_sim::sonographer::Sonographer;

fn env() -> Env {
    Env::new(&Config::default()).expect("default config builds an env")
}

/// A random action of ordinary size (a sonographer's or a policy's).
fn ordinary(rng: &mut impl Rng) -> Action {
    Action {
        dp: std::array::from_fn(|_| rng.random_range(-1e-3..1e-3)),
        d_o: std::array::from_fn(|_| rng.random_range(-5e-3..5e-3)),
    }
}

#[test]
fn sampled_starts_are_on_the_skin_in_the_annulus_with_a_few_degrees_of_tilt() {
    let mut env = env();
    let st = env.config().start.clone();
    let (d0, d1) = (st.distance_min_m, st.distance_max_m);
    let (t0, t1) = (st.tilt_min_rad, st.tilt_max_rad);
    for seed in 0..6 {
        env.reset(3, StartPose::Sampled { seed }).unwrap();
        let std = standard_plane(env.phantom(), 0.0);
        let p = env.probe_in_world();
        let e = env.errors();
        // Tangential distance: the annulus, give or take the press along a tilted beam.
        assert!(
            e.distance_m > d0 - 2e-3 && e.distance_m < d1 + 2e-3,
            "seed {seed}: start {} m from the standard position",
            e.distance_m
        );
        let angle = p.rotation.angle_to(&std.rotation);
        assert!(
            angle > t0 - 1e-6 && angle < t1 + 1e-6,
            "seed {seed}: tilt {angle} rad"
        );
        let c = env.contact_state();
        assert!(c.contact_fraction > 0.0, "seed {seed}: not in contact");
        assert!(
            c.normal_force_n > 1.0 && c.normal_force_n < 20.0,
            "seed {seed}: start force {} N",
            c.normal_force_n
        );
        assert_eq!(env.time_ns(), 0);
    }
}

#[test]
fn the_start_annulus_and_tilt_come_from_the_config() {
    // Starts beyond the training range (issue #13): 4-5 cm and 8-10 deg.
    let mut cfg = Config::default();
    cfg.start.distance_min_m = 0.04;
    cfg.start.distance_max_m = 0.05;
    cfg.start.tilt_min_rad = 8f64.to_radians();
    cfg.start.tilt_max_rad = 10f64.to_radians();
    let mut env = Env::new(&cfg).unwrap();
    for seed in 0..4 {
        env.reset(3, StartPose::Sampled { seed }).unwrap();
        let std = standard_plane(env.phantom(), 0.0);
        let d = env.errors().distance_m;
        assert!(d > 0.04 - 2e-3 && d < 0.05 + 2e-3, "seed {seed}: {d} m");
        let angle = env.probe_in_world().rotation.angle_to(&std.rotation);
        assert!(angle > 8f64.to_radians() - 1e-6 && angle < 10f64.to_radians() + 1e-6);
    }
    let mut bad = Config::default();
    bad.start.distance_max_m = 0.005; // below distance_min_m
    let msg = bad.validate().unwrap_err().to_string();
    assert!(msg.contains("start.distance_max_m"), "{msg}");
}

#[test]
fn the_env_is_deterministic_given_seeds_and_actions() {
    let run = || {
        let mut env = env();
        env.set_control_rate_hz(10.0).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut out = Vec::new();
        let first = env.reset(7, StartPose::Sampled { seed: 9 }).unwrap();
        out.push((first.image, first.wrench.map(f64::to_bits)));
        for _ in 0..6 {
            let r = env.step(&ordinary(&mut rng)).unwrap();
            out.push((r.observation.image, r.observation.wrench.map(f64::to_bits)));
        }
        out
    };
    let a = run();
    assert_eq!(a, run());
    // And the images are real images, not a blank buffer.
    assert!(a[3].0.iter().any(|&v| v > 0));
}

#[test]
fn snapshot_and_restore_continue_bit_identically() {
    let mut env = env();
    env.set_control_rate_hz(10.0).unwrap();
    env.reset(11, StartPose::Sampled { seed: 4 }).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for _ in 0..3 {
        env.step(&ordinary(&mut rng)).unwrap();
    }
    let snap = env.snapshot();
    let actions: Vec<Action> = (0..10).map(|_| ordinary(&mut rng)).collect();
    let run = |env: &mut Env| {
        actions
            .iter()
            .map(|a| {
                let r = env.step(a).unwrap();
                (
                    r.observation.image,
                    r.observation.wrench.map(f64::to_bits),
                    r.observation.time_ns,
                    env.joints().map(f64::to_bits),
                    r.samples.len(),
                )
            })
            .collect::<Vec<_>>()
    };
    let first = run(&mut env);
    // Go somewhere else entirely (another patient) before restoring.
    env.reset(12, StartPose::Sampled { seed: 1 }).unwrap();
    env.step(&ordinary(&mut rng)).unwrap();
    env.restore(&snap).unwrap();
    let second = run(&mut env);
    assert_eq!(first, second);
}

#[test]
fn nan_and_infinite_actions_never_produce_non_finite_observations() {
    let mut env = env();
    env.set_control_rate_hz(10.0).unwrap();
    env.reset(2, StartPose::Sampled { seed: 3 }).unwrap();
    let bad = [
        Action {
            dp: [f64::NAN; 3],
            d_o: [f64::NAN; 4],
        },
        Action {
            dp: [f64::INFINITY, 0.0, f64::NEG_INFINITY],
            d_o: [0.0; 4],
        },
        Action {
            dp: [0.0; 3],
            d_o: [f64::NAN, 0.0, 0.0, 0.0],
        },
    ];
    for a in bad.iter().cycle().take(9) {
        let r = env.step(a).unwrap();
        let o = &r.observation;
        assert!(o
            .wrench
            .iter()
            .chain(&o.orientation)
            .chain(&o.position)
            .all(|v| v.is_finite()));
        assert!(o.orientation[0] >= 0.0);
        assert!(r
            .samples
            .iter()
            .all(|s| s.joints.iter().all(|v| v.is_finite())));
    }
    assert_eq!(env.controller().counters().rejected_non_finite, 9);
}

#[test]
fn force_loop_tracks_the_setpoint_within_one_newton_on_a_flat_phantom() {
    let cfg = Config::default();
    let mut env = Env::new(&cfg).unwrap();
    env.set_render_images(false);
    env.set_phantom(Phantom::homogeneous(Tissue::Liver, 21))
        .unwrap();
    env.set_control_rate_hz(10.0).unwrap();
    env.reset(21, StartPose::Sampled { seed: 2 }).unwrap();
    let ft_in_probe = {
        let r = env.robot();
        let q = env.joints();
        let ft = r.fk(&q, "ft_sensor").unwrap();
        let probe = r.fk(&q, "probe").unwrap();
        (ft.inverse() * probe).rotation.inverse()
    };
    let mut worst: f64 = 0.0;
    let mut sum = 0.0;
    let mut n = 0.0;
    for k in 0..40 {
        // Slow sideways strokes, ~5 mm/s, with the orientation held.
        let s = if (k / 10) % 2 == 0 { 5e-4 } else { -5e-4 };
        let r = env
            .step(&Action {
                dp: [s, 0.5 * s, 0.0],
                d_o: [0.0; 4],
            })
            .unwrap();
        if k >= 15 {
            // Control rate = sample rate: the step's one sample is its last tick, whose
            // contact (true wrench included) the step returns.
            assert_eq!(r.samples.len(), 1);
            let f = axial_force_n(&r.contact.true_wrench, &ft_in_probe);
            let e = (f - cfg.controller.force_setpoint_n).abs();
            worst = worst.max(e);
            sum += e;
            n += 1.0;
        }
    }
    eprintln!("flat phantom: worst {worst:.3} N, mean {:.3} N", sum / n);
    assert!(worst < 1.0, "tracking error {worst} N");
}

/// Worst |true normal force - setpoint| after the first second of strokes of +-36 mm along
/// base x at 12 mm/s (a 10 Hz policy's pace), orientation held, from x = 0.345 m: over the
/// skin patch's curved edge, where the skin under a probe held as it started slopes by up
/// to ~0.2 and rises or falls under it as it goes.
fn worst_normal_force_error_over_the_sloping_edge(cfg: &Config, phantom: u64) -> f64 {
    let mut env = Env::new(cfg).unwrap();
    env.set_render_images(false);
    env.set_control_rate_hz(10.0).unwrap();
    let o = env.reset(phantom, StartPose::Sampled { seed: 0 }).unwrap();
    let start = quat::pose([0.345, o.position[1], o.position[2]], o.orientation).unwrap();
    env.reset(phantom, StartPose::InWorld(base_to_world(&start)))
        .unwrap();
    let mut worst: f64 = 0.0;
    for k in 0..120 {
        let s = if (k / 30) % 2 == 0 { 1.2e-3 } else { -1.2e-3 };
        let r = env
            .step(&Action {
                dp: [s, 0.0, 0.0],
                d_o: [0.0; 4],
            })
            .unwrap();
        if k >= 10 {
            let sp = r.outcome.force_setpoint_n;
            worst = worst
                .max((r.max_normal_force_n - sp).abs())
                .max((r.min_normal_force_n - sp).abs());
        }
    }
    worst
}

#[test]
fn force_loop_holds_the_normal_force_within_one_newton_sliding_over_the_sloping_edge() {
    // The axial share at the earlier default gain (0.002) lets the normal force run 1.2-1.5 N
    // over: the skin tilted against the beam carries more normal force than the beam sees, and
    // a gain that low lags a surface rising at a few mm/s by (speed / gain) newtons.
    let mut axial = Config::default();
    axial.controller.regulated_force = RegulatedForce::Axial;
    axial.controller.admittance_gain = 0.002;
    for phantom in [3, 21] {
        let held = worst_normal_force_error_over_the_sloping_edge(&Config::default(), phantom);
        let before = worst_normal_force_error_over_the_sloping_edge(&axial, phantom);
        eprintln!("phantom {phantom}: worst {held:.2} N (axial share, gain 0.002: {before:.2} N)");
        assert!(
            held < 1.0,
            "phantom {phantom}: normal force {held:.2} N off its setpoint"
        );
        assert!(
            before > 1.0,
            "phantom {phantom}: the case no longer tests the slope ({before:.2} N)"
        );
    }
}

#[test]
fn steps_report_samples_at_the_sample_rate_and_end_the_episode_on_time() {
    let mut cfg = Config::default();
    cfg.sim.max_episode_s = 1.0;
    let mut env = Env::new(&cfg).unwrap();
    env.set_render_images(false);
    env.reset(0, StartPose::Sampled { seed: 0 }).unwrap();
    let r1 = env.step(&Action::default()).unwrap();
    // 2 Hz control, 10 Hz samples: five samples per step, 100 ms apart.
    let times: Vec<u64> = r1.samples.iter().map(|s| s.time_ns).collect();
    assert_eq!(
        times,
        [
            100_000_000,
            200_000_000,
            300_000_000,
            400_000_000,
            500_000_000
        ]
    );
    assert_eq!(r1.observation.time_ns, 500_000_000);
    assert!(!r1.done);
    let r2 = env.step(&Action::default()).unwrap();
    assert!(r2.done);
    // The logged motion is the executed one: the sum of the sample motions is the pose change.
    let moved: Vector3<f64> = r2
        .samples
        .iter()
        .map(|s| Vector3::from(s.motion_since_previous.dp))
        .sum();
    let p1 = Vector3::from(r1.observation.position);
    let p2 = Vector3::from(r2.observation.position);
    assert!((moved - (p2 - p1)).norm() < 1e-12);
    let o = r2.samples[4].orientation;
    let prev = r2.samples[3].orientation;
    assert_eq!(
        quat::delta(prev, o),
        r2.samples[4].motion_since_previous.d_o
    );
}

#[test]
fn bad_starts_and_stepping_before_reset_are_clear_errors() {
    let mut env = env();
    assert!(matches!(
        env.step(&Action::default()),
        Err(EnvError::NotReset)
    ));
    let far = nalgebra::Isometry3::translation(5.0, 0.0, 0.0);
    let err = env.reset(0, StartPose::InWorld(far)).unwrap_err();
    assert!(matches!(err, EnvError::Unreachable(_)), "{err}");
    let err = env
        .reset(0, StartPose::Joints([0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]))
        .unwrap_err();
    assert!(err.to_string().contains("not finite"), "{err}");
    let mut cfg = Config::default();
    cfg.controller.force_limit_n = 500.0;
    let err = Env::new(&cfg)
        .err()
        .expect("out-of-range config is rejected");
    assert!(
        err.to_string().contains("controller.force_limit_n"),
        "{err}"
    );
}

#[test]
fn sonographer_reaches_and_holds_the_standard_plane_from_ten_seeded_starts() {
    let cfg = Config::default();
    let mut env = Env::new(&cfg).unwrap();
    // The sonographer sees ground truth, not pixels: skip the images for speed.
    env.set_render_images(false);
    env.set_control_rate_hz(cfg.sim.sample_rate_hz).unwrap();
    let max_steps = (cfg.sim.max_episode_s * cfg.sim.sample_rate_hz) as usize;
    let hold_steps = 20;
    let mut successes = 0;
    let mut steps_to_accept = Vec::new();
    for ep in 0..10u64 {
        env.reset(ep, StartPose::Sampled { seed: 1000 + ep })
            .unwrap();
        let mut son = Sonographer::new(&cfg.sonographer, 77 + ep);
        let mut first = None;
        let mut held = 0;
        for k in 0..max_steps {
            let a = son.action_for(&env.probe_in_base(), &env.standard_plane_in_base());
            let r = env.step(&a).unwrap();
            if first.is_some() {
                held = if r.acceptable { held + 1 } else { 0 };
                if held >= hold_steps {
                    break;
                }
            } else if r.acceptable {
                first = Some(k + 1);
            }
        }
        if held >= hold_steps {
            successes += 1;
            steps_to_accept.push(first.unwrap() as f64);
        } else {
            eprintln!(
                "episode {ep}: reached at {first:?}, final errors {:?}",
                env.errors()
            );
        }
    }
    let mean = steps_to_accept.iter().sum::<f64>() / steps_to_accept.len().max(1) as f64;
    eprintln!("sonographer: {successes}/10 reached and held, mean {mean:.1} steps (10 Hz) to the first acceptable state");
    assert!(
        successes >= 9,
        "only {successes}/10 episodes reached and held the standard plane"
    );
}

/// Runs `n` adversarial actions (one servo tick each, no images) over many
/// short episodes; returns the largest true normal and axial force seen.
/// `US_FORCE_PROPERTY_ACTIONS` and `US_FORCE_PROPERTY_SEED` change the size
/// and the draw; on a violation the last 60 ticks are printed.
fn adversarial_force_run(n: usize, control_rate_hz: f64, hold_max: usize) -> (f64, f64) {
    let mut cfg = Config::default();
    cfg.sim.control_rate_hz = control_rate_hz;
    let limit = cfg.controller.force_limit_n;
    let mut env = Env::new(&cfg).unwrap();
    env.set_render_images(false);
    let seed = std::env::var("US_FORCE_PROPERTY_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2024);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut worst_normal: f64 = 0.0;
    let mut worst_axial: f64 = 0.0;
    let per_episode = (10.0 * control_rate_hz) as usize;
    let mut done = 0;
    let mut episode = 0u64;
    while done < n {
        env.reset(
            episode % 7,
            StartPose::Sampled {
                seed: seed ^ episode,
            },
        )
        .unwrap();
        episode += 1;
        let mut held = Action::default();
        let mut hold_left = 0;
        let mut trace = Vec::new();
        for _ in 0..per_episode.min(n - done) {
            if hold_left == 0 {
                // Adversarial actions are held for a while so they can build up.
                hold_left = rng.random_range(1..hold_max);
                let big = |rng: &mut ChaCha8Rng| rng.random_range(-10.0..10.0);
                held = match rng.random_range(0..7) {
                    0 => Action {
                        dp: [0.0, 0.0, -1.0],
                        d_o: [0.0; 4],
                    },
                    1 => Action {
                        dp: [f64::NAN, 0.0, 0.0],
                        d_o: [0.0, f64::INFINITY, 0.0, 0.0],
                    },
                    2 => Action::from_array(std::array::from_fn(|_| big(&mut rng))),
                    3 => Action {
                        dp: [0.0; 3],
                        d_o: [0.0, big(&mut rng), big(&mut rng), 0.0],
                    },
                    4 => Action {
                        dp: [big(&mut rng), big(&mut rng), -1.0],
                        d_o: [0.0; 4],
                    },
                    5 => Action::from_array(std::array::from_fn(|_| {
                        [f64::NAN, f64::INFINITY, 1e300, -1e300, 0.0][rng.random_range(0..5)]
                    })),
                    _ => ordinary(&mut rng),
                };
            }
            hold_left -= 1;
            let r = env.step(&held).unwrap();
            worst_normal = worst_normal.max(r.max_normal_force_n);
            worst_axial = worst_axial.max(r.max_axial_force_n);
            let measured = Vector3::from_column_slice(&r.observation.wrench[..3]).norm();
            trace.push((
                r.max_normal_force_n,
                measured,
                r.counters.force_hold_ticks,
                env.probe_in_base(),
            ));
            if trace.len() > 60 {
                trace.remove(0);
            }
            if r.max_normal_force_n > limit || r.max_axial_force_n > limit {
                for (n, m, h, p) in &trace {
                    eprintln!(
                        "normal {n:.3} measured |F| {m:.3} hold ticks {h} p {:?} beam {:?}",
                        p.translation.vector.as_slice(),
                        (p.rotation * Vector3::z()).as_slice()
                    );
                }
            }
            assert!(
                r.max_normal_force_n <= limit && r.max_axial_force_n <= limit,
                "action {held:?} at t = {} s: normal {} N, axial {} N over the {limit} N limit",
                env.time_s(),
                r.max_normal_force_n,
                r.max_axial_force_n
            );
            assert!(r.observation.wrench.iter().all(|v| v.is_finite()));
            // The period's force range holds its last tick's force.
            let last = r.contact.normal_force_n;
            assert!(r.min_normal_force_n <= last && last <= r.max_normal_force_n);
            done += 1;
        }
    }
    (worst_normal, worst_axial)
}

#[test]
fn force_never_exceeds_the_limit_under_100k_adversarial_actions() {
    let n = std::env::var("US_FORCE_PROPERTY_ACTIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let t = std::time::Instant::now();
    let (normal, axial) = adversarial_force_run(n, 500.0, 400);
    eprintln!(
        "{n} adversarial actions: worst true normal force {normal:.2} N, axial {axial:.2} N, {:.1} s",
        t.elapsed().as_secs_f64()
    );
    assert!(
        normal > 10.0,
        "the adversary never pressed hard ({normal} N): the test is not testing"
    );
}

#[test]
fn force_never_exceeds_the_limit_under_adversarial_actions_at_10_hz_control() {
    // 50 servo ticks per action: the interpolation and the admittance carry
    // each action over a whole control period.
    let (normal, axial) = adversarial_force_run(2000, 10.0, 20);
    eprintln!("2000 adversarial actions at 10 Hz: worst true normal force {normal:.2} N, axial {axial:.2} N");
    assert!(
        normal > 10.0,
        "the adversary never pressed hard ({normal} N)"
    );
}

#[test]
fn rendering_into_a_caller_buffer_gives_the_same_images_as_the_env_buffer() {
    let run = |zero_copy: bool| {
        let mut env = env();
        env.reset(4, StartPose::Sampled { seed: 6 }).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut images = Vec::new();
        for _ in 0..2 {
            let a = ordinary(&mut rng);
            if zero_copy {
                env.step_rendering_into(&a, |_, img| {
                    let mut out = vec![0u8; us_core::IMAGE_SIZE * us_core::IMAGE_SIZE];
                    img.render_into(&mut out).unwrap();
                    images.push(out);
                })
                .unwrap();
            } else {
                env.step_with(&a, |_, img| images.push(img.to_vec()))
                    .unwrap();
            }
        }
        (images, env.joints().map(f64::to_bits))
    };
    let (a, qa) = run(false);
    let (b, qb) = run(true);
    assert_eq!(a.len(), 10);
    assert_eq!(qa, qb);
    assert!(a == b, "zero-copy images differ from the env's");
}

#[test]
fn step_renders_only_the_observed_image_and_it_is_the_last_tick_s() {
    // `step` skips the images nobody sees; the one it keeps must be the byte
    // copy of the last sample tick's image from `step_with`, which renders all.
    let mut env = env();
    env.reset(5, StartPose::Sampled { seed: 8 }).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..3 {
        let a = ordinary(&mut rng);
        let snap = env.snapshot();
        let mut every = Vec::new();
        let with = env
            .step_with(&a, |_, img| every.push(img.to_vec()))
            .unwrap();
        env.restore(&snap).unwrap();
        let plain = env.step(&a).unwrap();
        assert_eq!(every.len(), 5, "five sample ticks per 2 Hz step");
        assert!(every[0] != every[4], "the probe moved: ticks differ");
        assert!(plain.observation.image == *every.last().unwrap());
        assert!(plain.observation.image == with.observation.image);
        assert_eq!(plain.samples, with.samples);
    }
}

/// An explicit start replays bit for bit in any env: its sensor-noise stream follows from the
/// pose, never from how many episodes the env ran before (issue #15: the runtime's env runs
/// a list of scans, Python's replay a fresh env per scan).
#[test]
fn an_explicit_start_replays_identically_whatever_ran_before() {
    let mut probe = env();
    probe.reset(1003, StartPose::Sampled { seed: 4 }).unwrap();
    let start = StartPose::InWorld(probe.probe_in_world());
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let actions: Vec<Action> = (0..4).map(|_| ordinary(&mut rng)).collect();
    let run = |env: &mut Env| {
        let first = env.reset(1003, start).unwrap();
        let mut wrenches = vec![first.wrench];
        for a in &actions {
            wrenches.push(env.step(a).unwrap().observation.wrench);
        }
        (wrenches, env.probe_in_world())
    };
    let (fresh, fresh_end) = run(&mut env());
    let mut used = env();
    for seed in 0..3 {
        used.reset(1001, StartPose::Sampled { seed }).unwrap();
    }
    let (again, again_end) = run(&mut used);
    assert_eq!(fresh, again, "the noisy wrench readings are the same");
    assert_eq!(fresh_end, again_end);
    // A different pose gets a different noise stream.
    let moved =
        StartPose::InWorld(nalgebra::Translation3::new(1e-4, 0.0, 0.0) * probe.probe_in_world());
    let other = env().reset(1003, moved).unwrap();
    assert_ne!(other.wrench, fresh[0]);
}

/// Issue #16: on a freely breathing patient (10 mm / 4 s) the sonographer's own 10 Hz loop
/// holds the moving plane: the tracking hand (reaction lag, extrapolation, feed-forward)
/// keeps >= 80 % of the last breath acceptable, and tracks far closer than the same ideal
/// hand without tracking (the stateless `expert_action`, which only chases the plane); the
/// predictive hand (`sonographer.predictive_tracking`) closer still, through the controller
/// and the contact.
#[test]
fn the_tracking_sonographer_holds_the_plane_of_a_breathing_patient() {
    use us_sim::metrics::{scan_metrics, Judgement, ScanTrace};
    use us_sim::sonographer::{expert_action, ExpertParams};
    let mut cfg = Config::default();
    cfg.phantom.breathing_amplitude_m = 0.01;
    cfg.sim.control_rate_hz = 10.0;
    let lagged_cfg = cfg.sonographer.without_imperfections();
    let params = ExpertParams::from_config(&lagged_cfg, 0.1);
    let run = |tracking: Option<&SonographerConfig>| {
        let mut env = Env::new(&cfg).unwrap();
        env.reset(1004, StartPose::Sampled { seed: 2 }).unwrap();
        assert_eq!(env.judgement(), Judgement::LastCycle { steps: 40 });
        let mut hand = tracking.map(|c| Sonographer::with_params(c, params, 0));
        let mut trace = ScanTrace {
            judgement: env.judgement(),
            start_distance_m: env.errors().distance_m,
            ..ScanTrace::default()
        };
        for _ in 0..300 {
            let (probe, plane) = (env.probe_in_base(), env.standard_plane_in_base());
            let a = match hand.as_mut() {
                Some(hand) => hand.action_for(&probe, &plane),
                None => expert_action(&probe, &plane, &params),
            };
            let r = env.step(&a).unwrap();
            trace.acceptable.push(r.acceptable);
            trace.distance_m.push(r.errors.distance_m);
            trace.force_n.push(r.max_normal_force_n);
            trace.visible.push(r.errors.kidney_visible_fraction);
            trace.contact.push(env.contact_state().contact_fraction);
        }
        trace.final_distance_m = env.errors().distance_m;
        scan_metrics(&trace)
    };
    let predictive_cfg = SonographerConfig {
        predictive_tracking: true,
        ..lagged_cfg.clone()
    };
    let tracked = run(Some(&lagged_cfg));
    let predicted = run(Some(&predictive_cfg));
    let chased = run(None);
    assert!(tracked.success, "{tracked:?}");
    assert!(predicted.success, "{predicted:?}");
    let (t, p, c) = (
        tracked.tracking_rms_m.unwrap(),
        predicted.tracking_rms_m.unwrap(),
        chased.tracking_rms_m.unwrap(),
    );
    assert!(t < 0.003, "tracking RMS {t} m");
    assert!(c > 1.5 * t, "tracking {t} m vs chasing {c} m");
    // Measured: lagged 2.6 mm, predictive 0.69 mm, chasing 5.4 mm.
    assert!(p < 0.5 * t, "predictive {p} m vs lagged {t} m");
}
