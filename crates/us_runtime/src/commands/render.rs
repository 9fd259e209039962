//! `us-runtime render`: one B-mode image of a phantom as an 8-bit grayscale
//! 224x224 PNG, at a probe pose given by joint angles, by a pose in `base`,
//! or (with neither) at the phantom's standard plane. Coupling is perfect
//! (a rendered pose assumes good contact). Prints a JSON line with the pose
//! and its ground-truth errors.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::Args;
use nalgebra::Isometry3;
use serde_json::json;

use us_core::config::Config;
use us_core::robot::Robot;
use us_core::{quat, IMAGE_SIZE};
use us_sim::ground_truth::{is_acceptable, standard_plane, GroundTruth};
use us_sim::phantom::{Breathing, Phantom};
use us_sim::scene;
use us_sim::ultrasound::{Renderer, IMAGE_PIXELS};

/// Arguments of `us-runtime render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Phantom seed (default: `phantom.seed` of the config); >= 1000 are evaluation phantoms.
    #[arg(long, value_name = "S")]
    pub phantom_seed: Option<u64>,
    /// Joint angles q1..q6, radians, comma separated (probe pose by forward kinematics).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, conflicts_with_all = ["position", "orientation"])]
    pub joints: Option<Vec<f64>>,
    /// Probe position in `base`, metres: x,y,z.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        requires = "orientation"
    )]
    pub position: Option<Vec<f64>>,
    /// Probe orientation in `base`, unit quaternion w,x,y,z.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        requires = "position"
    )]
    pub orientation: Option<Vec<f64>>,
    /// Sim time, seconds (breathing phase).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub time: f64,
    /// Output PNG file.
    #[arg(short = 'o', long, value_name = "FILE")]
    pub out: PathBuf,
}

/// Where the probe is, as chosen on the command line.
#[derive(Clone, Debug, PartialEq)]
pub enum PoseSource {
    /// The phantom's standard plane.
    StandardPlane,
    /// Forward kinematics of these joint angles.
    Joints(Vec<f64>),
    /// A pose in `base`: position (m) and `[w, x, y, z]` orientation.
    Base([f64; 3], [f64; 4]),
}

impl PoseSource {
    /// Parses the pose options of `args`, naming what is wrong.
    pub fn from_args(args: &RenderArgs) -> anyhow::Result<Self> {
        if let Some(q) = &args.joints {
            if q.len() != 6 {
                bail!(
                    "--joints needs 6 comma-separated angles (q1..q6, radians), got {}",
                    q.len()
                );
            }
            return Ok(Self::Joints(q.clone()));
        }
        match (&args.position, &args.orientation) {
            (Some(p), Some(o)) => {
                if p.len() != 3 {
                    bail!(
                        "--position needs 3 comma-separated values x,y,z (metres), got {}",
                        p.len()
                    );
                }
                if o.len() != 4 {
                    bail!(
                        "--orientation needs 4 comma-separated values w,x,y,z, got {}",
                        o.len()
                    );
                }
                Ok(Self::Base([p[0], p[1], p[2]], [o[0], o[1], o[2], o[3]]))
            }
            (None, None) => Ok(Self::StandardPlane),
            _ => bail!("--position and --orientation must be given together"),
        }
    }
}

/// The probe pose in `world` for `source`.
pub fn probe_in_world(
    source: &PoseSource,
    phantom: &Phantom,
    t_s: f64,
) -> anyhow::Result<Isometry3<f64>> {
    match source {
        PoseSource::StandardPlane => Ok(standard_plane(phantom, t_s)),
        PoseSource::Joints(q) => {
            let robot = Robot::ur5e_probe();
            let in_base = robot
                .fk(q, "probe")
                .context("forward kinematics of --joints")?;
            Ok(scene::base_to_world(&in_base))
        }
        PoseSource::Base(p, o) => {
            if p.iter().any(|v| !v.is_finite()) {
                bail!("--position {p:?} is not finite");
            }
            let in_base = quat::pose(*p, *o).with_context(|| {
                format!("--orientation {o:?} is not a usable quaternion: expected 4 finite values w,x,y,z with non-zero norm")
            })?;
            Ok(scene::base_to_world(&in_base))
        }
    }
}

/// Encodes an `IMAGE_SIZE` x `IMAGE_SIZE` 8-bit grayscale image as PNG bytes.
pub fn encode_png(image: &[u8]) -> anyhow::Result<Vec<u8>> {
    if image.len() != IMAGE_PIXELS {
        bail!(
            "image has {} pixels, expected {}",
            image.len(),
            IMAGE_PIXELS
        );
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, IMAGE_SIZE as u32, IMAGE_SIZE as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header()?;
        w.write_image_data(image)?;
    }
    Ok(bytes)
}

/// Runs `us-runtime render`.
pub fn run(args: &RenderArgs, config: Option<&Path>) -> anyhow::Result<()> {
    let cfg = match config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    if !args.time.is_finite() {
        bail!("--time {} is not finite", args.time);
    }
    let source = PoseSource::from_args(args)?;
    let seed = args.phantom_seed.unwrap_or(cfg.phantom.seed);
    let phantom = Phantom::from_seed(seed, Breathing::for_patient(&cfg.phantom, seed)?);
    let pose = probe_in_world(&source, &phantom, args.time)?;
    let mut renderer = Renderer::new(&cfg.probe);
    let mut image = vec![0u8; IMAGE_PIXELS];
    renderer.render(&phantom, &pose, args.time, &[1.0], &mut image)?;
    let png = encode_png(&image)?;
    std::fs::write(&args.out, png)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let errors = GroundTruth::new(&phantom, &cfg.probe).errors(&phantom, &pose, args.time);
    let in_base = scene::world_to_base(&pose);
    let t = in_base.translation.vector;
    println!(
        "{}",
        json!({
            "out": args.out.display().to_string(),
            "phantom_seed": seed,
            "time_s": args.time,
            "probe_in_base": {
                "position": [t.x, t.y, t.z],
                "orientation": quat::to_wxyz(&in_base.rotation),
            },
            "pixels_per_metre": renderer.geometry().pixels_per_metre(),
            "errors": {
                "distance_m": errors.distance_m,
                "angle_rad": errors.angle_rad,
                "centroid_offset_m": errors.centroid_offset_m,
                "centroid_offset_fraction": errors.centroid_offset_fraction,
                "out_of_plane_m": errors.out_of_plane_m,
                "kidney_visible_fraction": errors.kidney_visible_fraction,
                "acceptable": is_acceptable(&errors, true),
            },
        })
    );
    Ok(())
}
