//! The task's ground truth: the kidney's standard plane and how far a probe
//! pose is from it, computed from the phantom's geometry (never from pixels).
//!
//! Standard plane (long-axis view, kidney centred), at time t:
//! - position: the skin point straight above the kidney centre
//!   (`(cx, cy, skin_height(cx, cy))`, breathing included);
//! - beam (+z of `probe`): from that point through the kidney centre;
//! - array (+x of `probe`): the kidney's long axis projected perpendicular to
//!   the beam, pointing caudally (-x of `world`), so the upper pole shows on
//!   the image's left as in the clinical convention (probe marker cranial,
//!   marker side on the left of the screen);
//! - +y = z x x.
//!
//! In that pose the whole long axis lies in the image plane and the kidney
//! centre is on the centre line of the image at its depth.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use us_core::config::ProbeConfig;

use crate::phantom::Phantom;
use crate::ultrasound::FanGeometry;

/// Largest |kidney centre offset from the image centre line| of an acceptable plane, metres.
pub const ACCEPT_CENTROID_M: f64 = 0.005;
/// Largest tangential distance from the standard position of an acceptable plane, metres.
pub const ACCEPT_DISTANCE_M: f64 = 0.005;
/// Largest orientation difference from the standard plane of an acceptable plane, radians (10 deg).
pub const ACCEPT_ANGLE_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;
/// Smallest visible fraction of the kidney's standard-plane section of an acceptable plane.
pub const ACCEPT_VISIBLE_FRACTION: f64 = 0.8;

/// Grid step of the area integration of the kidney section, metres.
const AREA_STEP_M: f64 = 0.002;

/// Centres of the `AREA_STEP_M` grid's cells that lie inside the fan, probe frame (y = 0).
fn area_cells(g: &FanGeometry) -> Vec<Point3<f64>> {
    let rmax = g.radius_m + g.depth_m;
    let half_w = rmax * g.half_angle_rad.sin();
    let nx = (2.0 * half_w / AREA_STEP_M).ceil() as usize;
    let nz = ((g.depth_m - g.z_top_m()) / AREA_STEP_M).ceil() as usize;
    let mut cells = Vec::with_capacity(nx * nz);
    for iz in 0..nz {
        let z = g.z_top_m() + (iz as f64 + 0.5) * AREA_STEP_M;
        for ix in 0..nx {
            let x = -half_w + (ix as f64 + 0.5) * AREA_STEP_M;
            if g.contains(x, z) {
                cells.push(Point3::new(x, 0.0, z));
            }
        }
    }
    cells
}

/// How far a probe pose is from the standard plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Errors {
    /// Distance of the probe origin from the standard position, tangential to
    /// the skin (depth is the force loop's business), metres.
    pub distance_m: f64,
    /// Rotation angle between the probe orientation and the standard one, radians.
    pub angle_rad: f64,
    /// Signed offset of the kidney centre from the image centre line along
    /// probe +x (image columns), metres.
    pub centroid_offset_m: f64,
    /// `centroid_offset_m` as a fraction of the image width.
    pub centroid_offset_fraction: f64,
    /// Distance of the kidney centre from the image plane (probe y), metres.
    pub out_of_plane_m: f64,
    /// Area of the kidney section inside the fan, relative to the standard
    /// plane's (clamped to [0, 1]).
    pub kidney_visible_fraction: f64,
}

impl Errors {
    /// `centroid_offset_m` in millimetres.
    pub fn centroid_offset_mm(&self) -> f64 {
        self.centroid_offset_m * 1000.0
    }
}

/// The standard-plane probe pose in `world` (world <- probe) at time `t_s`.
pub fn standard_plane(phantom: &Phantom, t_s: f64) -> Isometry3<f64> {
    let c = phantom.kidney_centre(t_s);
    let s = Point3::new(c.x, c.y, phantom.skin_height(c.x, c.y));
    let z = (c - s).try_normalize(1e-9).unwrap_or(-Vector3::z());
    let u = phantom.kidney_long_axis();
    let mut x = (u - z * u.dot(&z))
        .try_normalize(1e-9)
        .unwrap_or_else(Vector3::x);
    if x.x > 0.0 {
        x = -x;
    }
    let y = z.cross(&x);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(s.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// Measures probe poses against one phantom's standard plane.
#[derive(Clone, Debug)]
pub struct GroundTruth {
    geometry: FanGeometry,
    /// Centres of the area grid's cells inside the fan (probe frame, y = 0): fixed by the
    /// probe, so the fan test runs once per phantom instead of at every sample tick.
    area_cells: Vec<Point3<f64>>,
    reference_area_m2: f64,
}

impl GroundTruth {
    /// Ground truth for `phantom` seen through `probe`.
    pub fn new(phantom: &Phantom, probe: &ProbeConfig) -> Self {
        let geometry = FanGeometry::new(probe);
        let mut gt = Self {
            area_cells: area_cells(&geometry),
            geometry,
            reference_area_m2: 0.0,
        };
        let std0 = standard_plane(phantom, 0.0);
        gt.reference_area_m2 = gt.section_area(phantom, &std0, 0.0);
        gt
    }

    /// The fan geometry used for visibility.
    pub fn geometry(&self) -> &FanGeometry {
        &self.geometry
    }

    /// Area of the kidney section inside the standard plane's fan, m^2.
    pub fn reference_area_m2(&self) -> f64 {
        self.reference_area_m2
    }

    /// Area of the kidney's section by the image plane inside the fan, m^2.
    pub fn section_area(
        &self,
        phantom: &Phantom,
        probe_in_world: &Isometry3<f64>,
        t_s: f64,
    ) -> f64 {
        let Some(kidney) = phantom.kidney_in_frame(probe_in_world, t_s) else {
            return 0.0;
        };
        let count = self
            .area_cells
            .iter()
            .filter(|p| kidney.contains(p))
            .count();
        count as f64 * AREA_STEP_M * AREA_STEP_M
    }

    /// The errors of `probe_in_world` (world <- probe) at time `t_s`.
    pub fn errors(&self, phantom: &Phantom, probe_in_world: &Isometry3<f64>, t_s: f64) -> Errors {
        let std = standard_plane(phantom, t_s);
        let s = std.translation.vector;
        let n = phantom.skin_normal(s.x, s.y);
        let d = probe_in_world.translation.vector - s;
        let tangential = d - n * d.dot(&n);
        let angle_rad = std.rotation.angle_to(&probe_in_world.rotation);
        let c = probe_in_world.inverse_transform_point(&phantom.kidney_centre(t_s));
        let width = self.geometry.image_width_m();
        let area = self.section_area(phantom, probe_in_world, t_s);
        let visible = if self.reference_area_m2 > 0.0 {
            (area / self.reference_area_m2).min(1.0)
        } else {
            0.0
        };
        Errors {
            distance_m: tangential.norm(),
            angle_rad,
            centroid_offset_m: c.x,
            centroid_offset_fraction: c.x / width,
            out_of_plane_m: c.y.abs(),
            kidney_visible_fraction: visible,
        }
    }
}

/// True for an acceptable standard plane: kidney centred
/// (|offset| <= `ACCEPT_CENTROID_M`), probe within `ACCEPT_DISTANCE_M` and
/// `ACCEPT_ANGLE_RAD` of the standard pose, at least
/// `ACCEPT_VISIBLE_FRACTION` of the kidney section visible, and adequate
/// contact (`contact_ok`, from the contact model).
pub fn is_acceptable(errors: &Errors, contact_ok: bool) -> bool {
    contact_ok
        && errors.centroid_offset_m.abs() <= ACCEPT_CENTROID_M
        && errors.distance_m <= ACCEPT_DISTANCE_M
        && errors.angle_rad <= ACCEPT_ANGLE_RAD
        && errors.kidney_visible_fraction >= ACCEPT_VISIBLE_FRACTION
}
