//! Writes `docs/images/contact_sheet.png` from one sonographer
//! demonstration in the env (real contact, real coupling): its start, halfway,
//! at the standard plane; then a rib shadow (probe moved cranially over a rib)
//! and poor contact (the probe rolled so one end of the array lifts off the
//! skin). Each tile is also written as its own PNG with `--tiles DIR`.
//!
//! `cargo run --release -p us_sim --example contact_sheet -- [--seed S] [--out FILE] [--tiles DIR] [--zoom N]`

use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use us_core::config::Config;
use us_core::IMAGE_SIZE;
use us_sim::env::{Env, StartPose};
use us_sim::sonographer::Sonographer;
use us_sim::ultrasound::IMAGE_PIXELS;

fn write_png(path: &std::path::Path, w: usize, h: usize, data: &[u8]) -> std::io::Result<()> {
    let file = std::fs::File::create(path)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(std::io::Error::other)?;
    writer
        .write_image_data(data)
        .map_err(std::io::Error::other)?;
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut seed = 0u64;
    let mut out = PathBuf::from("docs/images/contact_sheet.png");
    let mut tiles: Option<PathBuf> = None;
    let mut zoom = 1usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seed" => seed = args.next().ok_or("--seed needs a value")?.parse()?,
            "--out" => out = args.next().ok_or("--out needs a value")?.into(),
            "--zoom" => zoom = args.next().ok_or("--zoom needs a value")?.parse()?,
            "--tiles" => tiles = Some(args.next().ok_or("--tiles needs a value")?.into()),
            other => return Err(format!("unknown argument {other:?}").into()),
        }
    }
    let cfg = Config::default();
    let mut env = Env::new(&cfg)?;
    let hz = cfg.sim.sample_rate_hz;
    env.set_control_rate_hz(hz)?;
    env.reset(seed, StartPose::Sampled { seed: 7 })?;
    let mut hand = Sonographer::at_sample_rate(&cfg.sonographer, hz, seed);
    // The whole demonstration, then its start, middle and end.
    let mut frames = vec![env.image().to_vec()];
    let mut first_acceptable = None;
    for _ in 0..(cfg.sim.max_episode_s * hz) as usize {
        let a = hand.action_for(&env.probe_in_base(), &env.standard_plane_in_base());
        let r = env.step(&a)?;
        frames.push(env.image().to_vec());
        if r.acceptable && first_acceptable.is_none() {
            first_acceptable = Some(frames.len() - 1);
        }
        if hand.is_holding() || r.done {
            break;
        }
    }
    let reached = first_acceptable.unwrap_or(frames.len() - 1);
    let at_plane = frames.last().expect("at least the start frame").clone();
    let std = env.standard_plane_in_world();
    // Rib shadow: the standard orientation moved cranially over the first rib.
    let rib = env.phantom().ribs()[0];
    let c = env.phantom().kidney_centre(0.0);
    let rx = rib.x_at(c.y) + 0.01;
    // Pressed in along the beam by about the indentation of the 8 N setpoint.
    let press = |p: Isometry3<f64>, d: f64| {
        Isometry3::from_parts(
            Translation3::from(p.translation.vector + p.rotation * Vector3::new(0.0, 0.0, d)),
            p.rotation,
        )
    };
    let rib_pose = press(
        Isometry3::from_parts(
            Translation3::new(rx, c.y, env.phantom().skin_height(rx, c.y)),
            std.rotation,
        ),
        0.012,
    );
    env.reset(seed, StartPose::InWorld(rib_pose))?;
    let rib_img = env.image().to_vec();
    // Poor contact: rolled 20 deg about the probe's y axis, so the +x end lifts off.
    let rolled = press(
        Isometry3::from_parts(
            std.translation,
            std.rotation * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 20f64.to_radians()),
        ),
        0.003,
    );
    env.reset(seed, StartPose::InWorld(rolled))?;
    let poor_img = env.image().to_vec();
    println!(
        "demonstration: {} samples, first acceptable at sample {reached}",
        frames.len()
    );
    let shots: [(&str, &[u8]); 5] = [
        ("start", &frames[0]),
        ("halfway", &frames[reached / 2]),
        ("standard_plane", &at_plane),
        ("rib_shadow", &rib_img),
        ("poor_contact", &poor_img),
    ];
    let gap = 4;
    let w = shots.len() * IMAGE_SIZE + (shots.len() - 1) * gap;
    let mut sheet = vec![0u8; w * IMAGE_SIZE];
    for (i, (name, img)) in shots.iter().enumerate() {
        debug_assert_eq!(img.len(), IMAGE_PIXELS);
        for r in 0..IMAGE_SIZE {
            let x0 = i * (IMAGE_SIZE + gap);
            sheet[r * w + x0..r * w + x0 + IMAGE_SIZE]
                .copy_from_slice(&img[r * IMAGE_SIZE..(r + 1) * IMAGE_SIZE]);
        }
        if let Some(dir) = &tiles {
            std::fs::create_dir_all(dir)?;
            let n = IMAGE_SIZE * zoom;
            let big: Vec<u8> = (0..n * n)
                .map(|i| img[(i / n / zoom) * IMAGE_SIZE + (i % n) / zoom])
                .collect();
            write_png(&dir.join(format!("{name}.png")), n, n, &big)?;
        }
    }
    for r in 0..IMAGE_SIZE {
        for i in 1..shots.len() {
            let x0 = i * (IMAGE_SIZE + gap) - gap;
            sheet[r * w + x0..r * w + x0 + gap].fill(128);
        }
    }
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    write_png(&out, w, IMAGE_SIZE, &sheet)?;
    println!("wrote {}", out.display());
    Ok(())
}
