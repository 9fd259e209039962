//! The transducer face sampled as area elements in the `probe` frame.

use nalgebra::{Point3, Vector3};
use us_core::config::ProbeConfig;

use super::ContactError;

/// Default elevation (probe +y) width of a convex abdominal transducer face, m.
///
/// Abdominal convex probes (e.g. GE C1-5, Philips C5-1) have a lens about
/// 15-20 mm wide in elevation; 18 mm is in the middle of that range.
pub const DEFAULT_ELEVATION_WIDTH_M: f64 = 0.018;

/// Default number of face samples along the array (probe +x): one per lateral coupling value.
pub const DEFAULT_LATERAL_SAMPLES: usize = 16;

/// Default number of face samples across the array (probe +y).
pub const DEFAULT_ELEVATION_SAMPLES: usize = 5;

/// Most lateral samples a face may have (sizes the allocation-free [`super::ContactState`]).
pub const MAX_LATERAL_SAMPLES: usize = 64;

/// Most samples in total a face may have.
pub const MAX_FACE_POINTS: usize = 4096;

/// Distance behind the face centre (m, along probe -z) where the housing
/// (handle) starts: tissue indented this deep is beyond the face model.
const HANDLE_START_BEHIND_FACE_M: f64 = 0.03;

/// Length of the handle along probe -z, m (a typical abdominal probe is ~15 cm long).
const HANDLE_LENGTH_M: f64 = 0.12;

/// The transducer face as weighted area elements, with the handle behind it.
///
/// Points are ordered lateral-major (`index = lateral * n_elevation + elevation`);
/// lateral sample `i` sits at the fraction `(i + 0.5) / n_lateral` of the array
/// from its -x end to its +x end.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeFace {
    points: Vec<Point3<f64>>,
    n_lateral: usize,
    n_elevation: usize,
    area_m2: f64,
    lateral_x: Vec<f64>,
    handle_half_extents: Vector3<f64>,
    handle_center_z: f64,
}

fn check_counts(n_lateral: usize, n_elevation: usize) -> Result<(), ContactError> {
    if !(2..=MAX_LATERAL_SAMPLES).contains(&n_lateral) {
        return Err(ContactError::InvalidFace(format!(
            "n_lateral = {n_lateral}; expected 2..={MAX_LATERAL_SAMPLES}"
        )));
    }
    if n_elevation < 1 || n_lateral * n_elevation > MAX_FACE_POINTS {
        return Err(ContactError::InvalidFace(format!(
            "n_elevation = {n_elevation} (with n_lateral = {n_lateral}); expected >= 1 and at most {MAX_FACE_POINTS} points in total"
        )));
    }
    Ok(())
}

fn check_positive(name: &str, v: f64, hi: f64) -> Result<(), ContactError> {
    if v.is_finite() && v > 0.0 && v <= hi {
        Ok(())
    } else {
        Err(ContactError::InvalidFace(format!(
            "{name} = {v}; expected a finite number in (0, {hi}]"
        )))
    }
}

impl ProbeFace {
    /// A convex (curvilinear) array: an arc of `radius_m` spanning
    /// `field_of_view_rad` about probe +y, `elevation_width_m` wide along +y,
    /// sampled at equal arc-length and elevation steps (equal area weights).
    ///
    /// The arc bulges along +z: the face centre is the probe origin and the
    /// array ends sit `radius (1 - cos(fov/2))` behind it.
    pub fn convex(
        radius_m: f64,
        field_of_view_rad: f64,
        elevation_width_m: f64,
        n_lateral: usize,
        n_elevation: usize,
    ) -> Result<Self, ContactError> {
        check_positive("radius_m", radius_m, 1.0)?;
        check_positive("field_of_view_rad", field_of_view_rad, std::f64::consts::PI)?;
        check_positive("elevation_width_m", elevation_width_m, 0.2)?;
        check_counts(n_lateral, n_elevation)?;
        let half = 0.5 * field_of_view_rad;
        let mut points = Vec::with_capacity(n_lateral * n_elevation);
        let mut lateral_x = Vec::with_capacity(n_lateral);
        for i in 0..n_lateral {
            let theta = -half + (i as f64 + 0.5) * field_of_view_rad / n_lateral as f64;
            let x = radius_m * theta.sin();
            let z = -radius_m * (1.0 - theta.cos());
            lateral_x.push(x);
            for j in 0..n_elevation {
                let y = elevation_offset(j, n_elevation, elevation_width_m);
                points.push(Point3::new(x, y, z));
            }
        }
        let chord = 2.0 * radius_m * half.sin();
        Ok(Self::with_handle(
            points,
            n_lateral,
            n_elevation,
            radius_m * field_of_view_rad * elevation_width_m,
            lateral_x,
            chord,
            elevation_width_m,
            radius_m * (1.0 - half.cos()),
        ))
    }

    /// The convex face of the configured probe (`probe.radius_m`,
    /// `probe.field_of_view_deg`), [`DEFAULT_ELEVATION_WIDTH_M`] wide, sampled
    /// [`DEFAULT_LATERAL_SAMPLES`] x [`DEFAULT_ELEVATION_SAMPLES`].
    pub fn from_probe_config(cfg: &ProbeConfig) -> Result<Self, ContactError> {
        Self::convex(
            cfg.radius_m,
            cfg.field_of_view_deg.to_radians(),
            DEFAULT_ELEVATION_WIDTH_M,
            DEFAULT_LATERAL_SAMPLES,
            DEFAULT_ELEVATION_SAMPLES,
        )
    }

    /// A flat rectangular face `length_x_m` x `width_y_m` in the probe z = 0
    /// plane (a linear array; also the reference case for the tissue law).
    pub fn flat(
        length_x_m: f64,
        width_y_m: f64,
        n_lateral: usize,
        n_elevation: usize,
    ) -> Result<Self, ContactError> {
        check_positive("length_x_m", length_x_m, 0.5)?;
        check_positive("width_y_m", width_y_m, 0.2)?;
        check_counts(n_lateral, n_elevation)?;
        let mut points = Vec::with_capacity(n_lateral * n_elevation);
        let mut lateral_x = Vec::with_capacity(n_lateral);
        for i in 0..n_lateral {
            let x = -0.5 * length_x_m + (i as f64 + 0.5) * length_x_m / n_lateral as f64;
            lateral_x.push(x);
            for j in 0..n_elevation {
                points.push(Point3::new(
                    x,
                    elevation_offset(j, n_elevation, width_y_m),
                    0.0,
                ));
            }
        }
        Ok(Self::with_handle(
            points,
            n_lateral,
            n_elevation,
            length_x_m * width_y_m,
            lateral_x,
            length_x_m,
            width_y_m,
            0.0,
        ))
    }

    #[allow(clippy::too_many_arguments)]
    fn with_handle(
        points: Vec<Point3<f64>>,
        n_lateral: usize,
        n_elevation: usize,
        area_m2: f64,
        lateral_x: Vec<f64>,
        length_x: f64,
        width_y: f64,
        sag: f64,
    ) -> Self {
        // The housing is a little narrower than the face footprint so that a
        // face pressed flat into the skin does not also count as housing contact.
        let half = Vector3::new(0.4 * length_x, 0.4 * width_y, 0.5 * HANDLE_LENGTH_M);
        Self {
            points,
            n_lateral,
            n_elevation,
            area_m2,
            lateral_x,
            handle_half_extents: half,
            handle_center_z: -(sag.max(HANDLE_START_BEHIND_FACE_M) + half.z),
        }
    }

    /// Face sample points in the `probe` frame, lateral-major.
    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }

    /// Number of samples along the array (= length of the coupling vector).
    pub fn n_lateral(&self) -> usize {
        self.n_lateral
    }

    /// Number of samples across the array.
    pub fn n_elevation(&self) -> usize {
        self.n_elevation
    }

    /// Total face area, m^2 (each sample carries `area / len(points)`).
    pub fn area_m2(&self) -> f64 {
        self.area_m2
    }

    /// Probe-frame x (m) of each lateral sample, increasing (-x end first).
    pub fn lateral_x_m(&self) -> &[f64] {
        &self.lateral_x
    }

    /// Half extents (m) of the handle cuboid behind the face, in the probe frame.
    pub fn handle_half_extents_m(&self) -> Vector3<f64> {
        self.handle_half_extents
    }

    /// Probe-frame z (m) of the handle cuboid's centre (negative: behind the face).
    pub fn handle_center_z_m(&self) -> f64 {
        self.handle_center_z
    }

    /// Largest distance (m) of a face sample from the probe origin.
    pub fn bound_radius_m(&self) -> f64 {
        self.points
            .iter()
            .map(|p| p.coords.norm())
            .fold(0.0, f64::max)
    }
}

/// Elevation offset of sample `j` of `n` across a face `width` wide (cell centres).
fn elevation_offset(j: usize, n: usize, width: f64) -> f64 {
    -0.5 * width + (j as f64 + 0.5) * width / n as f64
}
