//! TEMPORARY: render a fixed set of poses/phantoms and write raw images + envelopes.
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use us_core::config::ProbeConfig;
use us_sim::ground_truth::standard_plane;
use us_sim::phantom::{Breathing, Phantom};
use us_sim::ultrasound::{Renderer, IMAGE_PIXELS};
fn main() {
    let out = std::env::args().nth(1).unwrap();
    let mut r = Renderer::new(&ProbeConfig::default());
    let mut imgs = Vec::new();
    let mut envs: Vec<f32> = Vec::new();
    let mut img = vec![0u8; IMAGE_PIXELS];
    let mut env = vec![0f32; r.envelope_len()];
    for seed in [0u64, 3, 1001, 1007] {
        let ph = Phantom::from_seed(seed, Breathing::new(0.01, 4.0).unwrap());
        let std = standard_plane(&ph, 0.0);
        for i in 0..12 {
            let d = std.rotation * Vector3::new((i as f64 - 6.0) * 0.004, (i % 5) as f64 * 0.006 - 0.012, 0.0);
            let rot = std.rotation * UnitQuaternion::from_euler_angles(0.05 * (i % 3) as f64, 0.08 * (i % 4) as f64 - 0.1, 0.0);
            let p = Isometry3::from_parts(Translation3::from(std.translation.vector + d), rot);
            let coupling: Vec<f32> = if i % 4 == 3 { vec![0.0, 0.3, 1.0, 1.0] } else { vec![1.0; 8] };
            r.render(&ph, &p, i as f64 * 0.3, &coupling, &mut img).unwrap();
            imgs.extend_from_slice(&img);
            r.render_envelope(&ph, &p, i as f64 * 0.3, &coupling, &mut env).unwrap();
            envs.extend_from_slice(&env);
        }
    }
    std::fs::write(format!("{out}.u8"), &imgs).unwrap();
    let b: Vec<u8> = envs.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(format!("{out}.f32"), &b).unwrap();
}
