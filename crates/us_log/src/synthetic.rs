//! Deterministic synthetic recordings: every field of sample `i` of episode
//! `e` is a closed-form function of `(e, i)`, so a test (Rust or Python) can
//! check a log it did not write itself value by value.
//!
//! Image pixel at row `r`, column `c` (all integer arithmetic, no overflow):
//! `(7 r + 13 c + 31 i + 101 e + ((2654435761 r c + 40503 i) >> 7)) mod 256`.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use us_core::{Label, Sample};

use crate::writer::{
    EpisodeStart, LinkTransform, LogOptions, LogWriter, LoggedAction, SampleView, WriteStats,
};
use crate::LogError;

/// Joint names of the synthetic arm (those of the UR5e URDF).
pub const JOINT_NAMES: [&str; 6] = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
];

/// Sample interval of the synthetic recording: 10 Hz, the reference sample rate.
pub const SAMPLE_PERIOD_NS: u64 = 100_000_000;

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticSpec {
    /// Episodes.
    pub episodes: u32,
    /// Samples per episode.
    pub samples: u32,
    /// Image side, pixels.
    pub image_size: u32,
    /// Log q(s) on `/us/quality`.
    pub with_quality: bool,
    /// Fill images with log-compressed Rayleigh speckle (as incompressible as
    /// real B-mode; for benchmarks) instead of the closed-form pattern.
    pub speckle: bool,
}

impl Default for SyntheticSpec {
    fn default() -> Self {
        Self {
            episodes: 2,
            samples: 20,
            image_size: 224,
            with_quality: true,
            speckle: false,
        }
    }
}

/// One synthetic sample with what the writer takes beside it.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticSample {
    /// The sample, its time on the log's clock; what a log does not write (normal force,
    /// motion since the previous sample, the command's outcome) is left at zero.
    pub sample: Sample,
    /// Image, `size * size`.
    pub image: Vec<u8>,
    /// Image side.
    pub size: u32,
    /// Action and its execution.
    pub action: LoggedAction,
    /// q(s).
    pub quality: Option<f64>,
}

/// Start time of episode `e`, ns: episodes follow each other with a one-sample gap.
pub fn episode_start_ns(spec: &SyntheticSpec, e: u32) -> u64 {
    u64::from(e) * (u64::from(spec.samples) + 2) * SAMPLE_PERIOD_NS
}

/// Pixel `(r, c)` of sample `i` of episode `e` (see the module docs).
pub fn pixel(e: u32, i: u32, r: u32, c: u32) -> u8 {
    let (e, i, r, c) = (u64::from(e), u64::from(i), u64::from(r), u64::from(c));
    ((7 * r + 13 * c + 31 * i + 101 * e + ((2_654_435_761 * r * c + 40_503 * i) >> 7)) % 256) as u8
}

/// splitmix64: a fast, well-mixed deterministic stream (Steele et al. 2014).
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Fully developed speckle over a smooth brightness map: the envelope is
/// Rayleigh distributed (shared/reference/ultrasound-physics.md), then log
/// compressed over a 40 dB window into 8 bits, as a B-mode image is.
fn speckle_image(e: u32, i: u32, n: u32) -> Vec<u8> {
    let mut state = (u64::from(e) << 32) | u64::from(i);
    let mut image = Vec::with_capacity((n * n) as usize);
    for r in 0..n {
        for c in 0..n {
            let u = ((splitmix64(&mut state) >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
            let rayleigh = (-2.0 * u.ln()).sqrt();
            let tissue = 0.6 + 0.4 * (f64::from(r) / 20.0).sin() * (f64::from(c) / 30.0).cos();
            let db = 20.0 * (rayleigh * tissue).log10();
            image.push(((db + 30.0) / 40.0 * 255.0).clamp(0.0, 255.0) as u8);
        }
    }
    image
}

/// Orientation of sample `i` of episode `e`: a small tilt about x and y.
fn orientation(e: u32, i: u32) -> [f64; 4] {
    let q = UnitQuaternion::from_euler_angles(
        std::f64::consts::PI - 0.01 * f64::from(i),
        0.02 * f64::from(e),
        0.003 * f64::from(i),
    );
    us_core::quat::to_wxyz(&q)
}

/// Sample `i` of episode `e`.
pub fn sample(spec: &SyntheticSpec, e: u32, i: u32) -> SyntheticSample {
    let n = spec.image_size;
    let image = if spec.speckle {
        speckle_image(e, i, n)
    } else {
        let mut image = Vec::with_capacity((n * n) as usize);
        for r in 0..n {
            for c in 0..n {
                image.push(pixel(e, i, r, c));
            }
        }
        image
    };
    let fi = f64::from(i);
    let fe = f64::from(e);
    let mut joint_positions = [0.0; 6];
    let mut joint_velocities = [0.0; 6];
    for j in 0..6 {
        joint_positions[j] = -1.5 + 0.5 * j as f64 + 0.001 * fi + 0.01 * fe;
        joint_velocities[j] = 0.01 * (j as f64 + 1.0) * (fi * 0.3).sin();
    }
    let o = orientation(e, i);
    let o_next = orientation(e, i + 1);
    SyntheticSample {
        sample: Sample {
            time_ns: episode_start_ns(spec, e) + (u64::from(i) + 1) * SAMPLE_PERIOD_NS,
            position: [0.4 + 0.001 * fi, -0.1 + 0.05 * fe, 0.12 - 0.0001 * fi],
            orientation: o,
            joints: joint_positions,
            joint_velocities,
            wrench: [
                0.1 * (fi * 0.7).sin(),
                -0.2 + 0.01 * fe,
                -(5.0 + f64::from(i % 10)),
                0.001 * fi,
                -0.002,
                1e-4 * fe,
            ],
            label: Label {
                acceptable: i % 3 == 0,
                distance_m: 0.001 * f64::from(i % 3),
                angle_rad: 0.01 * f64::from(i % 5),
                centroid_offset_mm: 0.5 * f64::from(i % 4),
            },
            ..Sample::default()
        },
        image,
        size: n,
        action: LoggedAction {
            action: [
                0.001,
                -0.0005 * fe,
                1e-4,
                o_next[0] - o[0],
                o_next[1] - o[1],
                o_next[2] - o[2],
                o_next[3] - o[3],
            ],
            executed: i % 7 != 0,
            translation_clamps: u32::from(i % 7 == 0),
            rotation_clamps: 0,
        },
        quality: spec
            .with_quality
            .then(|| f64::from(i) / f64::from(spec.samples.max(1))),
    }
}

/// Link transforms of the synthetic arm: world -> base -> shoulder ... -> probe.
pub fn transforms(i: u32) -> Vec<(String, String, Isometry3<f64>)> {
    let chain = [
        "world",
        "base",
        "shoulder_link",
        "upper_arm_link",
        "forearm_link",
        "wrist_1_link",
        "wrist_2_link",
        "wrist_3_link",
        "flange",
        "ft_sensor",
        "probe",
    ];
    chain
        .windows(2)
        .enumerate()
        .map(|(k, w)| {
            let iso = Isometry3::from_parts(
                Translation3::new(0.01 * k as f64, 0.1, 0.001 * f64::from(i)),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1 * k as f64),
            );
            (w[0].to_string(), w[1].to_string(), iso)
        })
        .collect()
}

/// Wall-clock start of every synthetic recording, ns since the Unix epoch
/// (2027-01-15T08:00:00Z): pinned, so that a synthetic file is the same bytes every time.
pub const START_TIME_NS: u64 = 1_800_000_000_000_000_000;

/// Options the synthetic recordings are written with.
pub fn options(compression: crate::Compression, chunk_size_bytes: u64) -> LogOptions {
    LogOptions {
        compression,
        chunk_size_bytes,
        joint_names: JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
        config_toml: Some("[sim]\nseed = 7\n".to_string()),
        quality: true,
        start_time_ns: Some(START_TIME_NS),
        ..LogOptions::default()
    }
}

/// Writes one synthetic sample with its link transforms.
pub fn write_sample(
    w: &mut LogWriter,
    s: &SyntheticSample,
    tf: &[(String, String, Isometry3<f64>)],
) -> Result<(), LogError> {
    let links: Vec<LinkTransform<'_>> = tf
        .iter()
        .map(|(p, c, iso)| LinkTransform {
            parent: p,
            child: c,
            transform: *iso,
        })
        .collect();
    w.write_sample(&SampleView {
        time_ns: s.sample.time_ns,
        sample: &s.sample,
        image: &s.image,
        width: s.size,
        height: s.size,
        transforms: &links,
        action: s.action,
        quality: s.quality,
    })
}

/// Writes the episodes of `spec` into an open writer; with `end_last = false`
/// the last episode is left open (as a crashed recorder would).
pub fn write_episodes(
    w: &mut LogWriter,
    spec: &SyntheticSpec,
    end_last: bool,
) -> Result<(), LogError> {
    for e in 0..spec.episodes {
        let first = sample(spec, e, 0);
        w.begin_episode(EpisodeStart {
            index: e,
            time_ns: episode_start_ns(spec, e),
            phantom_seed: 100 + u64::from(e),
            start_position: first.sample.position,
            start_orientation: first.sample.orientation,
        })?;
        for i in 0..spec.samples {
            write_sample(w, &sample(spec, e, i), &transforms(i))?;
        }
        if end_last || e + 1 < spec.episodes {
            let end = episode_start_ns(spec, e) + (u64::from(spec.samples) + 1) * SAMPLE_PERIOD_NS;
            w.end_episode(end, if e % 2 == 0 { "reached" } else { "timeout" })?;
        }
    }
    Ok(())
}

/// Writes a complete synthetic recording to `path`.
pub fn write_synthetic(
    path: &Path,
    spec: &SyntheticSpec,
    options: &LogOptions,
) -> Result<WriteStats, LogError> {
    let options = LogOptions {
        quality: spec.with_quality,
        ..options.clone()
    };
    let mut w = LogWriter::create(path, &options)?;
    write_episodes(&mut w, spec, true)?;
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speckle_is_deterministic_and_changes_between_samples() {
        let a = speckle_image(1, 2, 64);
        assert_eq!(a, speckle_image(1, 2, 64));
        assert_ne!(a, speckle_image(1, 3, 64));
        // Log-compressed Rayleigh speckle: std 5.57 dB (DESIGN.md) = 35.5 levels
        // of the 40 dB window; the brightness map and clipping widen it a little.
        let m = a.iter().map(|&v| f64::from(v)).sum::<f64>() / a.len() as f64;
        let sd =
            (a.iter().map(|&v| (f64::from(v) - m).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
        assert!((30.0..50.0).contains(&sd), "std {sd}");
    }

    #[test]
    fn pixel_formula_matches_the_documented_one() {
        assert_eq!(pixel(0, 0, 0, 0), 0);
        assert_eq!(
            pixel(1, 2, 3, 4),
            ((21 + 52 + 62 + 101 + ((2_654_435_761u64 * 12 + 81_006) >> 7)) % 256) as u8
        );
    }
}
