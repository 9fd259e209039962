//! The B-mode renderer against textbook image physics: speckle fixed to the
//! tissue, Rayleigh statistics, TGC, specular interfaces, rib shadows,
//! coupling, determinism and input checks.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use us_core::config::ProbeConfig;
use us_core::IMAGE_SIZE;
use us_sim::ground_truth::standard_plane;
use us_sim::phantom::{Breathing, Phantom, Tissue};
use us_sim::ultrasound::{RenderError, RenderJob, Renderer, IMAGE_PIXELS};

/// Probe face centre at (x, y, z) in world, beam straight down, array along world +x.
fn looking_down(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

fn image(r: &mut Renderer, p: &Phantom, pose: &Isometry3<f64>, coupling: &[f32]) -> Vec<u8> {
    let mut out = vec![0u8; IMAGE_PIXELS];
    r.render(p, pose, 0.0, coupling, &mut out).unwrap();
    out
}

/// Pearson correlation of two images over a window of rows and columns.
fn correlation(
    a: &[u8],
    b: &[u8],
    rows: std::ops::Range<usize>,
    cols: std::ops::Range<usize>,
) -> f64 {
    let mut v = Vec::new();
    for r in rows {
        for c in cols.clone() {
            v.push((a[r * IMAGE_SIZE + c] as f64, b[r * IMAGE_SIZE + c] as f64));
        }
    }
    let n = v.len() as f64;
    let (ma, mb) = v
        .iter()
        .fold((0.0, 0.0), |s, x| (s.0 + x.0 / n, s.1 + x.1 / n));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in v {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

fn mean_window(a: &[u8], rows: std::ops::Range<usize>, cols: std::ops::Range<usize>) -> f64 {
    let mut s = 0.0;
    let mut n = 0.0;
    for r in rows {
        for c in cols.clone() {
            s += a[r * IMAGE_SIZE + c] as f64;
            n += 1.0;
        }
    }
    s / n
}

#[test]
fn speckle_is_fixed_in_the_tissue() {
    let p = Phantom::homogeneous(Tissue::Liver, 1);
    let mut r = Renderer::new(&ProbeConfig::default());
    let a = image(&mut r, &p, &looking_down(0.0, 0.0, 0.13), &[1.0]);
    let b = image(&mut r, &p, &looking_down(0.001, 0.0, 0.13), &[1.0]);
    let c = image(&mut r, &p, &looking_down(0.02, 0.0, 0.13), &[1.0]);
    let e = image(&mut r, &p, &looking_down(0.0, 0.001, 0.13), &[1.0]);
    let (rows, cols) = (40..170, 80..144);
    let near = correlation(&a, &b, rows.clone(), cols.clone());
    let far = correlation(&a, &c, rows.clone(), cols.clone());
    let elev = correlation(&a, &e, rows.clone(), cols.clone());
    eprintln!(
        "speckle correlation: 1 mm lateral {near:.3}, 20 mm {far:.3}, 1 mm elevation {elev:.3}"
    );
    assert!(near > 0.6, "1 mm lateral move: correlation {near}");
    assert!(far.abs() < 0.15, "20 mm move: correlation {far}");
    assert!(near > far + 0.45);
    // Out of plane the slice integrates the field: a 1 mm move keeps some correlation.
    assert!(
        elev > 0.2 && elev > far + 0.15,
        "1 mm elevation move: correlation {elev}"
    );
}

#[test]
fn envelope_of_fully_developed_speckle_is_rayleigh() {
    let mut r = Renderer::new(&ProbeConfig::default());
    let ns = r.geometry().n_samples;
    let nl = r.geometry().n_lines;
    let mut env = vec![0.0f32; r.envelope_len()];
    let mut v = Vec::new();
    for (i, x) in [0.0, 0.03, 0.06, 0.09].iter().enumerate() {
        let p = Phantom::homogeneous(Tissue::Liver, 10 + i as u64);
        r.render_envelope(&p, &looking_down(*x, 0.0, 0.13), 0.0, &[1.0], &mut env)
            .unwrap();
        // 2.5-12.5 cm deep, clear of the skin interface and the line ends.
        for l in 10..nl - 10 {
            for k in (ns * 5 / 32)..(ns * 25 / 32) {
                v.push(env[l * ns + k] as f64);
            }
        }
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let std = (v.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
    let snr = mean / std;
    eprintln!("envelope: mean/std {snr:.3} over {n} samples");
    assert!(
        (snr - 1.91).abs() < 0.06,
        "mean/std = {snr}, Rayleigh: 1.91"
    );
    let db: Vec<f64> = v.iter().map(|e| 20.0 * e.max(1e-30).log10()).collect();
    let md = db.iter().sum::<f64>() / n;
    let sd = (db.iter().map(|x| (x - md).powi(2)).sum::<f64>() / n).sqrt();
    eprintln!("envelope: std of 20 log10 {sd:.3} dB");
    assert!(
        (sd - 5.57).abs() < 0.25,
        "std of 20 log10(env) = {sd} dB, Rayleigh: 5.57"
    );
    // Calibration: liver with its attenuation compensated has unit mean power.
    let power = v.iter().map(|e| e * e).sum::<f64>() / n;
    assert!((power - 1.0).abs() < 0.2, "mean envelope power {power}");
}

#[test]
fn tgc_compensates_depth_attenuation() {
    let p = Phantom::homogeneous(Tissue::Liver, 3);
    let pose = looking_down(0.0, 0.0, 0.13);
    let mut r = Renderer::new(&ProbeConfig::default());
    let on = image(&mut r, &p, &pose, &[1.0]);
    r.set_tgc(false);
    let off = image(&mut r, &p, &pose, &[1.0]);
    let cols = 100..124;
    let (shallow, deep) = (15..45, 140..170);
    let on_drop = mean_window(&on, shallow.clone(), cols.clone())
        - mean_window(&on, deep.clone(), cols.clone());
    let off_drop = mean_window(&off, shallow, cols.clone()) - mean_window(&off, deep, cols);
    eprintln!("TGC: shallow-minus-deep mean {on_drop:.1} grey with TGC, {off_drop:.1} without");
    assert!(
        on_drop.abs() < 12.0,
        "with TGC the mean changes by {on_drop} grey levels with depth"
    );
    // 0.7 dB/cm/MHz x 3.5 MHz x ~11.7 cm two-way = ~29 dB, ~120 grey levels at
    // 60 dB before the deep speckle starts clipping at black.
    assert!(
        off_drop > 60.0,
        "without TGC the mean only falls by {off_drop}"
    );
}

#[test]
fn kidney_capsule_is_a_bright_specular_interface() {
    // Averaged over phantoms: one speckle realisation of a 3 x 16 pixel
    // window is too noisy a measure of the interface's brightness.
    let mut r = Renderer::new(&ProbeConfig::default());
    let (mut cap, mut above, mut below) = (0.0, 0.0, 0.0);
    let seeds = 0..6u64;
    let n = seeds.clone().count() as f64;
    for seed in seeds {
        let p = Phantom::from_seed(seed, Breathing::none());
        let pose = standard_plane(&p, 0.0);
        let img = image(&mut r, &p, &pose, &[1.0]);
        // Depth where the centre line enters the kidney, from the geometry.
        let mut z = 0.0;
        while !p.is_in_kidney(&(pose * Point3::new(0.0, 0.0, z)), 0.0) {
            z += 0.0001;
        }
        let row = r.geometry().pixel_of(0.0, z).1 as usize;
        let cols = 104..120;
        let c = mean_window(&img, row - 1..row + 2, cols.clone());
        let a = mean_window(&img, row - 9..row - 4, cols.clone());
        let b = mean_window(&img, row + 4..row + 9, cols);
        eprintln!("phantom {seed}: capsule {c:.1}, above {a:.1}, below {b:.1} grey");
        cap += c / n;
        above += a / n;
        below += b / n;
    }
    assert!(
        cap > above + 15.0 && cap > below + 15.0,
        "mean capsule {cap}, above {above}, below {below}"
    );
}

#[test]
fn a_rib_casts_an_acoustic_shadow() {
    let p = Phantom::from_seed(0, Breathing::none());
    let rib = p.ribs()[0];
    let y = p.kidney_centre(0.0).y;
    let x = rib.x_at(y);
    let pose = looking_down(x, y, p.skin_height(x, y));
    let mut r = Renderer::new(&ProbeConfig::default());
    let g = r.geometry().clone();
    let mut env = vec![0.0f32; r.envelope_len()];
    r.render_envelope(&p, &pose, 0.0, &[1.0], &mut env).unwrap();
    // Classify scan lines by whether they cross bone, from the geometry.
    let (mut shadow, mut clear) = (Vec::new(), Vec::new());
    for l in 0..g.n_lines {
        let hits = (0..g.n_samples).any(|k| {
            let (px, pz) = g.sample_point(l, k);
            p.tissue_at(&(pose * Point3::new(px, 0.0, pz)), 0.0) == Tissue::Bone
        });
        // Skip lines near the shadow edge (the lateral PSF blurs it).
        let neighbours_agree = (l.saturating_sub(4)..(l + 5).min(g.n_lines)).all(|m| {
            (0..g.n_samples).any(|k| {
                let (px, pz) = g.sample_point(m, k);
                p.tissue_at(&(pose * Point3::new(px, 0.0, pz)), 0.0) == Tissue::Bone
            }) == hits
        });
        if neighbours_agree {
            if hits {
                shadow.push(l)
            } else {
                clear.push(l)
            }
        }
    }
    assert!(
        shadow.len() >= 5 && clear.len() >= 20,
        "shadow {} clear {}",
        shadow.len(),
        clear.len()
    );
    let ns = g.n_samples;
    // Samples 7.5-13.75 cm deep: well below the rib (~2-4 cm).
    let deep = (ns * 15 / 32)..(ns * 55 / 64);
    let mean = |lines: &[usize]| {
        let mut s = 0.0;
        let mut n = 0.0;
        for &l in lines {
            for k in deep.clone() {
                s += env[l * ns + k] as f64;
                n += 1.0;
            }
        }
        s / n
    };
    let ratio = mean(&shadow) / mean(&clear);
    eprintln!("rib shadow: echo below/beside the rib {ratio:.4}");
    assert!(
        ratio < 0.05,
        "echo below the rib is {ratio} of that beside it"
    );
}

#[test]
fn zero_coupling_darkens_its_side_of_the_image() {
    let p = Phantom::from_seed(0, Breathing::none());
    let pose = standard_plane(&p, 0.0);
    let mut r = Renderer::new(&ProbeConfig::default());
    let mut half = vec![1.0f32; 10];
    half[5..].fill(0.0);
    let good = image(&mut r, &p, &pose, &[1.0]);
    let poor = image(&mut r, &p, &pose, &half);
    let (left, right) = (60..105, 119..164);
    let rows = 60..150;
    assert!(mean_window(&good, rows.clone(), right.clone()) > 60.0);
    assert!(
        mean_window(&poor, rows.clone(), right) < 5.0,
        "uncoupled side still bright"
    );
    let keep = mean_window(&poor, rows.clone(), left.clone()) - mean_window(&good, rows, left);
    assert!(keep.abs() < 3.0, "coupled side changed by {keep}");
}

#[test]
fn rendering_is_deterministic_and_batch_matches_single() {
    let p = Phantom::from_seed(9, Breathing::new(0.01, 4.0).unwrap());
    let pose = standard_plane(&p, 0.3);
    let cfg = ProbeConfig::default();
    let mut r1 = Renderer::new(&cfg);
    let mut r2 = Renderer::new(&cfg);
    let a = {
        let mut o = vec![0u8; IMAGE_PIXELS];
        r1.render(&p, &pose, 0.3, &[1.0, 0.5], &mut o).unwrap();
        o
    };
    let mut b = vec![0u8; IMAGE_PIXELS];
    r2.render(&p, &pose, 0.3, &[1.0, 0.5], &mut b).unwrap();
    assert_eq!(a, b);
    let jobs = [
        RenderJob {
            phantom: &p,
            probe_in_world: pose,
            t_s: 0.3,
            coupling: &[1.0, 0.5],
        },
        RenderJob {
            phantom: &p,
            probe_in_world: pose,
            t_s: 1.3,
            coupling: &[1.0],
        },
    ];
    let mut batch = vec![0u8; 2 * IMAGE_PIXELS];
    r1.render_batch(&jobs, &mut batch).unwrap();
    assert_eq!(&batch[..IMAGE_PIXELS], &a[..]);
    let mut c = vec![0u8; IMAGE_PIXELS];
    r1.render(&p, &pose, 1.3, &[1.0], &mut c).unwrap();
    assert_eq!(&batch[IMAGE_PIXELS..], &c[..]);
}

#[test]
fn breathing_changes_the_image_and_repeats_with_the_period() {
    let p = Phantom::from_seed(2, Breathing::new(0.015, 4.0).unwrap());
    let pose = standard_plane(&p, 0.0);
    let mut r = Renderer::new(&ProbeConfig::default());
    let mut at = |t: f64| {
        let mut o = vec![0u8; IMAGE_PIXELS];
        r.render(&p, &pose, t, &[1.0], &mut o).unwrap();
        o
    };
    let a = at(0.0);
    let b = at(1.0);
    let d: f64 = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .sum::<f64>()
        / a.len() as f64;
    assert!(
        d > 5.0,
        "a quarter breath changed the image by only {d} grey levels on average"
    );
    // One period later the anatomy and speckle are back (only receiver noise differs).
    let c = at(4.0);
    assert!(correlation(&a, &c, 20..170, 40..184) > 0.97);
}

#[test]
fn outside_the_fan_is_black() {
    let p = Phantom::from_seed(0, Breathing::none());
    let mut r = Renderer::new(&ProbeConfig::default());
    let img = image(&mut r, &p, &standard_plane(&p, 0.0), &[1.0]);
    let g = r.geometry().clone();
    for row in (0..IMAGE_SIZE).step_by(3) {
        for col in (0..IMAGE_SIZE).step_by(3) {
            let (x, z) = g.point_of(col, row);
            if !g.contains(x, z) {
                assert_eq!(
                    img[row * IMAGE_SIZE + col],
                    0,
                    "pixel ({row}, {col}) outside the fan"
                );
            }
        }
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let p = Phantom::from_seed(0, Breathing::none());
    let pose = looking_down(0.0, 0.0, 0.13);
    let mut r = Renderer::new(&ProbeConfig::default());
    let mut small = vec![0u8; 100];
    let e = r.render(&p, &pose, 0.0, &[1.0], &mut small).unwrap_err();
    assert_eq!(
        e,
        RenderError::OutputSize {
            got: 100,
            expected: IMAGE_PIXELS
        }
    );
    assert!(e.to_string().contains("50176"), "{e}");
    let mut out = vec![0u8; IMAGE_PIXELS];
    let e = r.render(&p, &pose, 0.0, &[1.0, 1.5], &mut out).unwrap_err();
    assert!(e.to_string().contains("coupling[1] = 1.5"), "{e}");
    assert_eq!(
        r.render(&p, &pose, 0.0, &[], &mut out).unwrap_err(),
        RenderError::EmptyCoupling
    );
    let bad = Isometry3::from_parts(Translation3::new(f64::NAN, 0.0, 0.0), pose.rotation);
    assert_eq!(
        r.render(&p, &bad, 0.0, &[1.0], &mut out).unwrap_err(),
        RenderError::NonFinitePose
    );
    assert!(matches!(
        r.render(&p, &pose, f64::INFINITY, &[1.0], &mut out),
        Err(RenderError::NonFiniteTime(_))
    ));
}
