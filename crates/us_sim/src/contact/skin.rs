//! The skin surface that the probe presses into, as a triangle mesh in `world`.

use nalgebra::Point3;

use super::ContactError;

/// Most vertices a skin mesh may have (u32 indices, and a bound on memory).
pub const MAX_SKIN_VERTICES: usize = 4_000_000;

/// The skin as a triangle mesh in the `world` frame, tissue on the inner side.
///
/// Triangles are wound counter-clockwise seen from outside the body, so each
/// triangle's right-hand normal points out of the tissue. Only the surface
/// near the probe matters: a patch is enough.
#[derive(Clone, Debug, PartialEq)]
pub struct SkinSurface {
    vertices: Vec<Point3<f64>>,
    indices: Vec<[u32; 3]>,
}

impl SkinSurface {
    /// A skin mesh from vertices (`world`, m) and counter-clockwise (seen from
    /// outside) triangles; rejects empty meshes, out-of-range indices,
    /// non-finite vertices and degenerate triangles, naming the offender.
    pub fn from_mesh(
        vertices: Vec<Point3<f64>>,
        indices: Vec<[u32; 3]>,
    ) -> Result<Self, ContactError> {
        if vertices.len() < 3 || vertices.len() > MAX_SKIN_VERTICES {
            return Err(ContactError::InvalidSkin(format!(
                "{} vertices; expected 3..={MAX_SKIN_VERTICES}",
                vertices.len()
            )));
        }
        if indices.is_empty() {
            return Err(ContactError::InvalidSkin(
                "no triangles; expected at least one".into(),
            ));
        }
        if let Some((i, v)) = vertices
            .iter()
            .enumerate()
            .find(|(_, v)| !v.coords.iter().all(|c| c.is_finite()))
        {
            return Err(ContactError::InvalidSkin(format!(
                "vertex {i} = {:?} is not finite; expected finite metres",
                v.coords.as_slice()
            )));
        }
        let n = vertices.len() as u32;
        for (t, tri) in indices.iter().enumerate() {
            if let Some(bad) = tri.iter().find(|&&k| k >= n) {
                return Err(ContactError::InvalidSkin(format!(
                    "triangle {t} uses vertex index {bad}; expected < {n} (the vertex count)"
                )));
            }
            let [a, b, c] = tri.map(|k| vertices[k as usize]);
            // 1e-12 m^2 = (1 um)^2: smaller triangles have no usable normal in f32.
            if 0.5 * (b - a).cross(&(c - a)).norm() < 1e-12 {
                return Err(ContactError::InvalidSkin(format!(
                    "triangle {t} = {tri:?} is degenerate (area < 1e-12 m^2); expected three distinct, non-collinear vertices"
                )));
            }
        }
        Ok(Self { vertices, indices })
    }

    /// A skin `z = height(x, y)` (world, m) over `[x0, x1] x [y0, y1]`,
    /// sampled on `nx x ny` vertices; the tissue lies below (normals +z-ish).
    pub fn from_height_fn(
        x_range_m: (f64, f64),
        y_range_m: (f64, f64),
        nx: usize,
        ny: usize,
        height: impl Fn(f64, f64) -> f64,
    ) -> Result<Self, ContactError> {
        for (name, (lo, hi)) in [("x_range_m", x_range_m), ("y_range_m", y_range_m)] {
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return Err(ContactError::InvalidSkin(format!(
                    "{name} = ({lo}, {hi}); expected finite bounds with lo < hi"
                )));
            }
        }
        if nx < 2 || ny < 2 || nx.saturating_mul(ny) > MAX_SKIN_VERTICES {
            return Err(ContactError::InvalidSkin(format!(
                "grid {nx} x {ny}; expected at least 2 x 2 and at most {MAX_SKIN_VERTICES} vertices"
            )));
        }
        let mut vertices = Vec::with_capacity(nx * ny);
        for i in 0..nx {
            let x = x_range_m.0 + (x_range_m.1 - x_range_m.0) * i as f64 / (nx - 1) as f64;
            for j in 0..ny {
                let y = y_range_m.0 + (y_range_m.1 - y_range_m.0) * j as f64 / (ny - 1) as f64;
                vertices.push(Point3::new(x, y, height(x, y)));
            }
        }
        let mut indices = Vec::with_capacity(2 * (nx - 1) * (ny - 1));
        for i in 0..nx - 1 {
            for j in 0..ny - 1 {
                let v00 = (i * ny + j) as u32;
                let v10 = ((i + 1) * ny + j) as u32;
                let v01 = (i * ny + j + 1) as u32;
                let v11 = ((i + 1) * ny + j + 1) as u32;
                // Counter-clockwise seen from +z, so normals point up, out of the tissue.
                indices.push([v00, v10, v11]);
                indices.push([v00, v11, v01]);
            }
        }
        Self::from_mesh(vertices, indices)
    }

    /// A horizontal skin plane `z = height_m`, `2 half_size_m` square about the world origin.
    pub fn flat(height_m: f64, half_size_m: f64) -> Result<Self, ContactError> {
        let h = half_size_m;
        Self::from_height_fn((-h, h), (-h, h), 2, 2, |_, _| height_m)
    }

    /// Vertices in `world`, metres.
    pub fn vertices(&self) -> &[Point3<f64>] {
        &self.vertices
    }

    /// Triangles, counter-clockwise seen from outside the tissue.
    pub fn indices(&self) -> &[[u32; 3]] {
        &self.indices
    }
}
