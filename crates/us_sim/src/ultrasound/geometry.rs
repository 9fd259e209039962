//! Geometry of the convex-array fan and of the scan-converted image.
//!
//! Probe frame: origin at the centre of the transducer face, +z along the
//! beam into the tissue, +x along the array. The scan lines fan out from a
//! virtual apex at (0, 0, -radius) with angles `theta` in
//! [-fov/2, fov/2] (theta > 0 towards +x); a sample at range `r` from the
//! apex lies at (r sin theta, 0, r cos theta - radius). Range runs from the
//! face (`r = radius`) to `radius + depth`.
//!
//! Image: `IMAGE_SIZE` x `IMAGE_SIZE`, square pixels of `1 / pixels_per_metre`.
//! Column `c` covers probe x in `[(c - N/2), (c + 1 - N/2)] / ppm`, so the
//! image centre line (between columns N/2 - 1 and N/2) is probe x = 0. Row 0
//! starts at the top of the curved face (z = radius cos(fov/2) - radius, the
//! fan's highest point) and rows grow with depth. The scale fits the whole
//! fan: `ppm = N / max(fan width, fan height)`; with the default probe
//! (50 mm radius, 60 deg, 16 cm) the fan is 0.21 m wide and 0.167 m high, so
//! `ppm = 224 / 0.21 = 1066.7` pixels per metre (0.94 mm per pixel).

use us_core::config::ProbeConfig;
use us_core::IMAGE_SIZE;

/// Scan lines across the fan: the line count of a 128-element convex array.
/// The lateral PSF (1.2 mm FWHM at the face, 5.7 mm at 16 cm) spans about
/// three lines at every depth, so the lines sample it without aliasing.
pub const N_LINES: usize = 128;
/// Samples along each scan line: 0.83 mm apart over the default 16 cm, finer
/// than the 0.94 mm pixel rows they are scan-converted to, and 0.8 sigma of
/// the axial PSF's amplitude apart (sampled without aliasing).
pub const N_SAMPLES: usize = 192;

/// Fan and image geometry derived from a [`ProbeConfig`].
#[derive(Clone, Debug, PartialEq)]
pub struct FanGeometry {
    /// Centre frequency, MHz.
    pub frequency_mhz: f64,
    /// Half the angular field of view, radians.
    pub half_angle_rad: f64,
    /// Imaging depth below the face, metres.
    pub depth_m: f64,
    /// Radius of curvature of the array (apex behind the face), metres.
    pub radius_m: f64,
    /// Scan lines.
    pub n_lines: usize,
    /// Samples per scan line.
    pub n_samples: usize,
    pixels_per_metre: f64,
    z_top_m: f64,
}

impl FanGeometry {
    /// The geometry of `probe` (a validated config: see `us_core::config`).
    pub fn new(probe: &ProbeConfig) -> Self {
        let half = probe.field_of_view_deg.to_radians() / 2.0;
        let r0 = probe.radius_m;
        let rmax = r0 + probe.depth_m;
        let width = 2.0 * rmax * half.sin();
        let z_top = r0 * half.cos() - r0;
        let height = probe.depth_m - z_top;
        let ppm = IMAGE_SIZE as f64 / width.max(height);
        Self {
            frequency_mhz: probe.frequency_mhz,
            half_angle_rad: half,
            depth_m: probe.depth_m,
            radius_m: r0,
            n_lines: N_LINES,
            n_samples: N_SAMPLES,
            pixels_per_metre: ppm,
            z_top_m: z_top,
        }
    }

    /// Image scale, pixels per metre (the same along rows and columns).
    pub fn pixels_per_metre(&self) -> f64 {
        self.pixels_per_metre
    }

    /// Width of the image, metres (`IMAGE_SIZE / pixels_per_metre`).
    pub fn image_width_m(&self) -> f64 {
        IMAGE_SIZE as f64 / self.pixels_per_metre
    }

    /// Probe-frame z of the top edge of row 0, metres (<= 0).
    pub fn z_top_m(&self) -> f64 {
        self.z_top_m
    }

    /// Angle of scan line `l` from the probe z axis, radians (> 0 towards +x).
    pub fn line_angle(&self, l: usize) -> f64 {
        let step = 2.0 * self.half_angle_rad / self.n_lines as f64;
        -self.half_angle_rad + (l as f64 + 0.5) * step
    }

    /// Angular spacing of scan lines, radians.
    pub fn line_spacing_rad(&self) -> f64 {
        2.0 * self.half_angle_rad / self.n_lines as f64
    }

    /// Axial spacing of samples, metres.
    pub fn sample_spacing_m(&self) -> f64 {
        self.depth_m / self.n_samples as f64
    }

    /// Range from the apex of sample `k`, metres.
    pub fn sample_range(&self, k: usize) -> f64 {
        self.radius_m + (k as f64 + 0.5) * self.sample_spacing_m()
    }

    /// Probe-frame (x, z) of sample `k` on line `l`, metres.
    pub fn sample_point(&self, l: usize, k: usize) -> (f64, f64) {
        let th = self.line_angle(l);
        let r = self.sample_range(k);
        (r * th.sin(), r * th.cos() - self.radius_m)
    }

    /// True when probe-frame (x, z) lies inside the imaged fan.
    pub fn contains(&self, x: f64, z: f64) -> bool {
        let zc = z + self.radius_m;
        let r = (x * x + zc * zc).sqrt();
        let th = x.atan2(zc);
        r >= self.radius_m && r <= self.radius_m + self.depth_m && th.abs() <= self.half_angle_rad
    }

    /// Continuous image coordinates (column, row) of probe-frame (x, z);
    /// pixel (c, r) covers [c, c + 1) x [r, r + 1).
    pub fn pixel_of(&self, x: f64, z: f64) -> (f64, f64) {
        (
            x * self.pixels_per_metre + IMAGE_SIZE as f64 / 2.0,
            (z - self.z_top_m) * self.pixels_per_metre,
        )
    }

    /// Probe-frame (x, z) of the centre of pixel (col, row), metres.
    pub fn point_of(&self, col: usize, row: usize) -> (f64, f64) {
        (
            (col as f64 + 0.5 - IMAGE_SIZE as f64 / 2.0) / self.pixels_per_metre,
            self.z_top_m + (row as f64 + 0.5) / self.pixels_per_metre,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scale_fits_the_fan_width() {
        let g = FanGeometry::new(&ProbeConfig::default());
        assert!((g.pixels_per_metre() - 224.0 / 0.21).abs() < 1e-6);
        // The deepest centre sample and the outer fan corners are in the image.
        let (c, r) = g.pixel_of(0.0, g.depth_m);
        assert!(c > 0.0 && c < 224.0 && r < 224.0);
        let (x, z) = g.sample_point(0, g.n_samples - 1);
        let (c, _) = g.pixel_of(x, z);
        assert!(c >= -0.5, "left fan corner at column {c}");
    }

    #[test]
    fn pixel_and_point_are_inverse() {
        let g = FanGeometry::new(&ProbeConfig::default());
        let (x, z) = g.point_of(37, 150);
        let (c, r) = g.pixel_of(x, z);
        assert!((c - 37.5).abs() < 1e-9 && (r - 150.5).abs() < 1e-9);
        assert!(g.contains(0.0, 0.05));
        assert!(!g.contains(0.0, -0.001));
        assert!(!g.contains(0.15, 0.05));
    }
}
