//! Shared helpers of the us_infer integration tests: the committed vectors in tests/data/infer.

#![allow(dead_code)]

use std::path::PathBuf;

use us_core::Observation;

/// tests/data/infer at the repository root.
pub fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/infer")
}

/// A minimal `.npy` reader (format 1.0/2.0, C order, little-endian `<f4` or `|u1`): the
/// committed vectors are written by numpy.save in python/train/scripts/make_test_vectors.py.
pub struct Npy {
    /// Shape from the header.
    pub shape: Vec<usize>,
    /// numpy dtype string (`<f4`, `|u1`).
    pub descr: String,
    /// Raw little-endian data.
    pub data: Vec<u8>,
}

impl Npy {
    /// Reads `tests/data/infer/<name>`.
    pub fn read(name: &str) -> Npy {
        let path = data_dir().join(name);
        let b = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(&b[..6], b"\x93NUMPY", "{name}: not an .npy file");
        let (hlen, start) = if b[6] == 1 {
            (u16::from_le_bytes([b[8], b[9]]) as usize, 10)
        } else {
            (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12)
        };
        let header = std::str::from_utf8(&b[start..start + hlen]).unwrap();
        assert!(
            header.contains("'fortran_order': False"),
            "{name}: {header}"
        );
        let descr = header
            .split("'descr': '")
            .nth(1)
            .unwrap()
            .split('\'')
            .next()
            .unwrap();
        let shape_s = header
            .split("'shape': (")
            .nth(1)
            .unwrap()
            .split(')')
            .next()
            .unwrap();
        let shape = shape_s
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| s.parse().unwrap())
            .collect();
        Npy {
            shape,
            descr: descr.to_string(),
            data: b[start + hlen..].to_vec(),
        }
    }

    /// The data as f64 (`<f8` only).
    pub fn f64(&self) -> Vec<f64> {
        assert_eq!(self.descr, "<f8");
        self.data
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(std::array::from_fn(|i| c[i])))
            .collect()
    }

    /// The data as f32 (`<f4` only).
    pub fn f32(&self) -> Vec<f32> {
        assert_eq!(self.descr, "<f4");
        self.data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    }
}

/// The committed input samples as observations, and the number of samples.
pub fn observations() -> Vec<Observation> {
    observations_in("")
}

/// The observations of `tests/data/infer/<dir>` (with `position.npy` where it has one).
pub fn observations_in(dir: &str) -> Vec<Observation> {
    let at = |f: &str| {
        if dir.is_empty() {
            f.to_string()
        } else {
            format!("{dir}/{f}")
        }
    };
    let img = Npy::read(&at("image.npy"));
    let o = Npy::read(&at("orientation.npy")).f32();
    let w = Npy::read(&at("wrench.npy")).f32();
    let p = data_dir()
        .join(at("position.npy"))
        .is_file()
        .then(|| Npy::read(&at("position.npy")).f64());
    assert_eq!(img.descr, "|u1");
    let n = img.shape[0];
    let px = img.shape[1] * img.shape[2];
    (0..n)
        .map(|i| Observation {
            time_ns: i as u64,
            image: img.data[i * px..(i + 1) * px].to_vec(),
            orientation: std::array::from_fn(|k| f64::from(o[i * 4 + k])),
            wrench: std::array::from_fn(|k| f64::from(w[i * 6 + k])),
            position: p
                .as_ref()
                .map_or([0.0; 3], |p| std::array::from_fn(|k| p[i * 3 + k])),
        })
        .collect()
}
