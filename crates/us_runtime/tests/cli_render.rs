//! `us-runtime render` run as a real process: the PNG it writes decodes to a
//! 224x224 8-bit grayscale B-mode image; the pose options agree.

use std::path::Path;

use serde_json::Value;

mod common;
use common::{json_stdout, scratch, us_runtime};

fn decode(path: &Path) -> (png::OutputInfo, Vec<u8>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0u8; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info, buf)
}

fn csv(v: &Value) -> String {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| format!("{}", x.as_f64().unwrap()))
        .collect::<Vec<_>>()
        .join(",")
}

#[test]
fn render_writes_the_standard_plane_as_grayscale_png() {
    let dir = scratch();
    let out = dir.path().join("std.png");
    let j = json_stdout(&us_runtime(&[
        "render",
        "--phantom-seed",
        "3",
        "-o",
        out.to_str().unwrap(),
    ]));
    let (info, img) = decode(&out);
    assert_eq!((info.width, info.height), (224, 224));
    assert_eq!(info.color_type, png::ColorType::Grayscale);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    assert_eq!(img.len(), 224 * 224);
    assert_eq!(img[0], 0, "corner outside the fan must be black");
    let centre: f64 = (80..140)
        .flat_map(|r| (90..134).map(move |c| (r, c)))
        .map(|(r, c)| img[r * 224 + c] as f64)
        .sum::<f64>()
        / (60.0 * 44.0);
    assert!(centre > 40.0, "image centre mean {centre}");
    assert_eq!(j["errors"]["acceptable"], Value::Bool(true));
    assert!(j["errors"]["distance_m"].as_f64().unwrap() < 1e-9);

    // The same pose given in `base` renders the same bytes.
    let again = dir.path().join("std_again.png");
    let pos = csv(&j["probe_in_base"]["position"]);
    let ori = csv(&j["probe_in_base"]["orientation"]);
    let j2 = json_stdout(&us_runtime(&[
        "render",
        "--phantom-seed",
        "3",
        "--position",
        &pos,
        "--orientation",
        &ori,
        "-o",
        again.to_str().unwrap(),
    ]));
    assert!(j2["errors"]["distance_m"].as_f64().unwrap() < 1e-6);
    assert_eq!(decode(&again).1, img);
}

#[test]
fn render_accepts_joints_and_rejects_bad_poses() {
    let dir = scratch();
    let out = dir.path().join("joints.png");
    let j = json_stdout(&us_runtime(&[
        "render",
        "--phantom-seed",
        "1",
        "--joints",
        "0,-1.5708,1.5708,-1.5708,-1.5708,0",
        "-o",
        out.to_str().unwrap(),
    ]));
    assert_eq!(decode(&out).1.len(), 224 * 224);
    assert!(j["probe_in_base"]["position"].as_array().unwrap().len() == 3);

    let bad = us_runtime(&[
        "render",
        "--position",
        "0.4,0.1,0.3",
        "--orientation",
        "0,0,0,0",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("--orientation"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
    let short = us_runtime(&["render", "--joints", "0,1,2", "-o", out.to_str().unwrap()]);
    assert!(!short.status.success());
    assert!(String::from_utf8_lossy(&short.stderr).contains("6"));
}
