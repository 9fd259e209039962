//! Writes `docs/images/contact_sheet.png`: standard plane, 1 cm and 2 cm off,
//! a rib shadow, and poor contact (coupling zero on one half), side by side,
//! plus each tile as its own PNG when `--tiles DIR` is given.
//!
//! `cargo run --release -p us_sim --example contact_sheet -- [--seed S] [--out FILE] [--tiles DIR] [--zoom N]`

use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, Vector3};
use us_core::config::ProbeConfig;
use us_core::IMAGE_SIZE;
use us_sim::ground_truth::standard_plane;
use us_sim::phantom::{Breathing, Phantom};
use us_sim::ultrasound::{Renderer, IMAGE_PIXELS};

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

/// The standard pose moved by `d` metres along its own probe x axis.
fn shifted(p: &Isometry3<f64>, d: f64) -> Isometry3<f64> {
    let dx = p.rotation * Vector3::new(d, 0.0, 0.0);
    Isometry3::from_parts(Translation3::from(p.translation.vector + dx), p.rotation)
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
    let phantom = Phantom::from_seed(seed, Breathing::none());
    let mut renderer = Renderer::new(&ProbeConfig::default());
    let std = standard_plane(&phantom, 0.0);
    // Rib shadow: the standard orientation moved cranially over the first rib.
    let rib = phantom.ribs()[0];
    let c = phantom.kidney_centre(0.0);
    let rx = rib.x_at(c.y) + 0.01;
    let rib_pose = Isometry3::from_parts(
        Translation3::new(rx, c.y, phantom.skin_height(rx, c.y)),
        std.rotation,
    );
    let mut half = vec![1.0f32; 16];
    half[8..].fill(0.0);
    let ones = [1.0f32];
    let shots: [(&str, Isometry3<f64>, &[f32]); 5] = [
        ("standard", std, &ones),
        ("off_1cm", shifted(&std, 0.01), &ones),
        ("off_2cm", shifted(&std, 0.02), &ones),
        ("rib_shadow", rib_pose, &ones),
        ("poor_contact", std, &half),
    ];
    let gap = 4;
    let w = shots.len() * IMAGE_SIZE + (shots.len() - 1) * gap;
    let mut sheet = vec![0u8; w * IMAGE_SIZE];
    let mut img = vec![0u8; IMAGE_PIXELS];
    for (i, (name, pose, coupling)) in shots.iter().enumerate() {
        renderer.render(&phantom, pose, 0.0, coupling, &mut img)?;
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
