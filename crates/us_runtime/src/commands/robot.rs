//! `us-runtime robot fk|ik`: the robot model's kinematics, printed as JSON.
//!
//! The computations ([`fk_json`], [`ik_json`]) are pure and return the JSON
//! value; [`run`] only loads the robot and prints.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use nalgebra::{Isometry3, Translation3};
use serde_json::{json, Value};
use us_core::quat;
use us_core::robot::Robot;

/// Which robot model to use.
#[derive(Debug, Args)]
pub struct RobotSource {
    /// URDF of the robot; default: the shipped assets/ur5e_probe.urdf.
    #[arg(long, value_name = "PATH")]
    pub urdf: Option<PathBuf>,
}

/// Kinematics subcommands.
#[derive(Debug, Subcommand)]
pub enum RobotCommand {
    /// Forward kinematics: pose of a link in the root frame (`base`).
    Fk {
        /// Joint values (rad, or m for prismatic joints), comma separated, root to tip.
        #[arg(
            long,
            value_delimiter = ',',
            allow_hyphen_values = true,
            required = true
        )]
        joints: Vec<f64>,
        /// Link whose pose is printed.
        #[arg(long, default_value = "probe")]
        link: String,
        #[command(flatten)]
        source: RobotSource,
    },
    /// Inverse kinematics: joint values that put a link at a pose in the root frame.
    Ik {
        /// Target position x,y,z in the root frame, metres.
        #[arg(
            long,
            value_delimiter = ',',
            allow_hyphen_values = true,
            required = true
        )]
        position: Vec<f64>,
        /// Target orientation as a unit quaternion w,x,y,z.
        #[arg(
            long,
            value_delimiter = ',',
            allow_hyphen_values = true,
            required = true
        )]
        orientation: Vec<f64>,
        /// Seed joint values; the solution closest to it is returned
        /// (default: the middle of each joint's range, 0 where unlimited).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        seed_joints: Option<Vec<f64>>,
        /// Link to place at the target.
        #[arg(long, default_value = "probe")]
        link: String,
        #[command(flatten)]
        source: RobotSource,
    },
}

/// Loads the robot from `--urdf`, or the shipped UR5e + probe.
fn load(source: &RobotSource) -> anyhow::Result<Robot> {
    match &source.urdf {
        Some(path) => Ok(Robot::from_urdf_file(path)?),
        None => Ok(Robot::ur5e_probe()),
    }
}

/// `{"frame", "link", "position": [x,y,z], "orientation": [w,x,y,z]}` of `link` at `joints`.
pub fn fk_json(robot: &Robot, joints: &[f64], link: &str) -> anyhow::Result<Value> {
    let pose = robot.fk_pose(joints, link)?;
    Ok(json!({
        "frame": robot.root_frame(),
        "link": link,
        "position": pose.position_xyz(),
        "orientation": pose.orientation_wxyz(),
    }))
}

/// Default IK seed: the middle of each joint's range, 0 where a bound is infinite.
pub fn default_seed(robot: &Robot) -> Vec<f64> {
    robot
        .joint_limits()
        .iter()
        .map(|l| {
            let mid = 0.5 * (l.lower + l.upper);
            if mid.is_finite() {
                mid
            } else {
                0.0
            }
        })
        .collect()
}

/// `{"joints": [...]}` placing `link` at `position`/`orientation` (w,x,y,z), closest to `seed`.
pub fn ik_json(
    robot: &Robot,
    position: &[f64],
    orientation: &[f64],
    seed: Option<&[f64]>,
    link: &str,
) -> anyhow::Result<Value> {
    let [x, y, z] = <[f64; 3]>::try_from(position).map_err(|_| {
        anyhow::anyhow!(
            "--position has {} values: expected 3 (x,y,z in metres)",
            position.len()
        )
    })?;
    if ![x, y, z].iter().all(|v| v.is_finite()) {
        anyhow::bail!("--position {position:?} is not finite: expected 3 finite numbers");
    }
    let wxyz = <[f64; 4]>::try_from(orientation).map_err(|_| {
        anyhow::anyhow!(
            "--orientation has {} values: expected 4 (a unit quaternion w,x,y,z)",
            orientation.len()
        )
    })?;
    let norm = wxyz.iter().map(|v| v * v).sum::<f64>().sqrt();
    // Hand-typed quaternions carry rounding (0.7071); anything further off is a mistake.
    if !norm.is_finite() || (norm - 1.0).abs() > 1e-3 {
        anyhow::bail!("--orientation {wxyz:?} has norm {norm}: expected a unit quaternion w,x,y,z");
    }
    let rotation = quat::from_wxyz(wxyz).context("--orientation is not a valid quaternion")?;
    let target = Isometry3::from_parts(Translation3::new(x, y, z), rotation);
    let seed = seed.map_or_else(|| default_seed(robot), <[f64]>::to_vec);
    let q = robot
        .ik(&target, link, &seed)
        .with_context(|| format!("no IK solution for link `{link}`"))?;
    Ok(json!({ "joints": q }))
}

/// Runs a kinematics subcommand, printing one JSON object on stdout.
pub fn run(cmd: RobotCommand, _config: Option<&Path>) -> anyhow::Result<()> {
    let out = match cmd {
        RobotCommand::Fk {
            joints,
            link,
            source,
        } => fk_json(&load(&source)?, &joints, &link)?,
        RobotCommand::Ik {
            position,
            orientation,
            seed_joints,
            link,
            source,
        } => ik_json(
            &load(&source)?,
            &position,
            &orientation,
            seed_joints.as_deref(),
            &link,
        )?,
    };
    println!("{out}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ik_json_round_trips_through_fk_json() {
        let r = Robot::ur5e_probe();
        let fk = fk_json(&r, &[0.2, -1.4, 1.6, -1.8, -1.5, 0.1], "probe").unwrap();
        let p: Vec<f64> = serde_json::from_value(fk["position"].clone()).unwrap();
        let o: Vec<f64> = serde_json::from_value(fk["orientation"].clone()).unwrap();
        let ik = ik_json(&r, &p, &o, None, "probe").unwrap();
        let q: Vec<f64> = serde_json::from_value(ik["joints"].clone()).unwrap();
        let back = fk_json(&r, &q, "probe").unwrap();
        let p2: Vec<f64> = serde_json::from_value(back["position"].clone()).unwrap();
        for (a, b) in p.iter().zip(&p2) {
            assert!((a - b).abs() < 1e-9);
        }
    }

    #[test]
    fn bad_target_arguments_are_named() {
        let r = Robot::ur5e_probe();
        let e = ik_json(&r, &[0.1, 0.2], &[1.0, 0.0, 0.0, 0.0], None, "probe").unwrap_err();
        assert!(e.to_string().contains("--position has 2 values"), "{e}");
        let e = ik_json(&r, &[0.1, 0.2, 0.3], &[2.0, 0.0, 0.0, 0.0], None, "probe").unwrap_err();
        assert!(e.to_string().contains("norm 2"), "{e}");
    }
}
