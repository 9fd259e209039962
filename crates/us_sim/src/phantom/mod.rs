//! Procedural right-flank phantom in the `world` frame.
//!
//! `world`: z up, origin on the table top under the flank, +x cranio-caudal
//! (towards the head), +y lateral (docs/ARCHITECTURE.md). The skin is part of
//! an elliptic cylinder along x, its top about 0.13 m above the table. Below
//! it, following the skin: dermis (2 mm), subcutaneous fat with fibrous septa,
//! abdominal-wall muscle with the lower ribs embedded in it (cranial), then
//! perirenal fat holding the right kidney (capsule, cortex, medullary
//! pyramids, renal sinus with the renal pelvis/vein), the liver's inferior
//! tip cranial and superficial to the upper pole, and posterior muscle deep.
//!
//! Breathing moves the kidney and the liver (and their speckle) along +x:
//! `shift(t) = amplitude * sin(2 pi t / period + phase)`, phase from the seed;
//! ribs, skin and wall are held still.
//!
//! Seeds `>= EVALUATION_SEED_START` (1000) are reserved for evaluation:
//! training and demonstrations must use seeds below it.

mod tissue;

pub use tissue::{reflection_coefficient, AcousticProperties, Tissue, TISSUE_COUNT};

use nalgebra::{Point3, Rotation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use us_core::config::PhantomConfig;

/// First phantom seed reserved for evaluation; seeds below it are for training.
pub const EVALUATION_SEED_START: u64 = 1000;

/// Extent of the skin patch the contact model meshes, `world` x range, metres.
pub const SKIN_PATCH_X: (f64, f64) = (-0.20, 0.20);
/// Extent of the skin patch the contact model meshes, `world` y range, metres.
pub const SKIN_PATCH_Y: (f64, f64) = (-0.15, 0.15);

/// Nominal kidney semi-axes along its local x (long axis), y (thickness,
/// antero-posterior) and z (width, towards the skin), metres: an adult kidney
/// is about 11 x 5 x 4 cm (Rumack, "Diagnostic Ultrasound", 5th ed.).
pub const KIDNEY_NOMINAL_SEMI_AXES_M: [f64; 3] = [0.055, 0.020, 0.025];

/// A phantom parameter that was out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PhantomError {
    /// Breathing amplitude or period outside what the model supports.
    #[error("breathing {what} = {value} is out of range: expected {allowed}")]
    Breathing {
        /// `amplitude_m` or `period_s`.
        what: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
}

/// Cranio-caudal breathing motion of kidney and liver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Breathing {
    amplitude_m: f64,
    period_s: f64,
}

impl Breathing {
    /// No breathing (breath held).
    pub fn none() -> Self {
        Self {
            amplitude_m: 0.0,
            period_s: 4.0,
        }
    }

    /// Amplitude (half the peak-to-peak excursion) 0-0.02 m, period 3-5 s.
    pub fn new(amplitude_m: f64, period_s: f64) -> Result<Self, PhantomError> {
        if !(amplitude_m.is_finite() && (0.0..=0.02).contains(&amplitude_m)) {
            return Err(PhantomError::Breathing {
                what: "amplitude_m",
                value: amplitude_m,
                allowed: "a number in [0, 0.02] m",
            });
        }
        if !(period_s.is_finite() && (3.0..=5.0).contains(&period_s)) {
            return Err(PhantomError::Breathing {
                what: "period_s",
                value: period_s,
                allowed: "a number in [3, 5] s",
            });
        }
        Ok(Self {
            amplitude_m,
            period_s,
        })
    }

    /// From the `[phantom]` section of the run configuration.
    pub fn from_config(cfg: &PhantomConfig) -> Result<Self, PhantomError> {
        Self::new(cfg.breathing_amplitude_m, cfg.breathing_period_s)
    }

    /// Amplitude, metres (half peak-to-peak).
    pub fn amplitude_m(&self) -> f64 {
        self.amplitude_m
    }

    /// Period, seconds.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }
}

/// Cross-section of one rib: a cylinder along roughly `world` y that follows
/// the skin at a fixed depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rib {
    /// `world` x of the rib axis at y = 0, metres.
    pub x_m: f64,
    /// Change of the axis' x per metre of y (obliquity).
    pub dx_dy: f64,
    /// Depth of the axis below the skin, metres.
    pub depth_m: f64,
    /// Radius, metres.
    pub radius_m: f64,
}

impl Rib {
    /// `world` x of the rib axis at lateral position `y`.
    pub fn x_at(&self, y: f64) -> f64 {
        self.x_m + self.dx_dy * y
    }
}

/// What a point is made of: the tissue, a local multiplier of its scatter
/// amplitude (striation, texture), and whether its speckle moves with breathing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TissueSample {
    /// The tissue class.
    pub tissue: Tissue,
    /// Multiplier of the tissue's scatter amplitude at this point.
    pub scatter_scale: f32,
    /// True for tissue that moves with breathing (kidney, liver).
    pub moves: bool,
}

#[derive(Clone, Debug, PartialEq)]
enum Anatomy {
    /// The full right-flank anatomy.
    Flank,
    /// One tissue everywhere below a flat skin surface (for measurements).
    Homogeneous(Tissue),
}

/// The procedural patient.
#[derive(Clone, Debug, PartialEq)]
pub struct Phantom {
    seed: u64,
    anatomy: Anatomy,
    breathing: Breathing,
    breathing_phase_rad: f64,
    // Skin: z = skin_z0 + skin_b * sqrt(1 - (y / skin_a)^2) + skin_slope_x * x.
    skin_z0: f64,
    skin_a: f64,
    skin_b: f64,
    skin_slope_x: f64,
    dermis_m: f64,
    fat_m: f64,
    muscle_m: f64,
    septa_spacing_m: f64,
    septa_phase: [f64; 4],
    ribs: Vec<Rib>,
    liver_tip_x: f64,
    liver_tip_depth: f64,
    liver_slope: f64,
    deep_muscle_depth: f64,
    kidney_centre0: Vector3<f64>,
    kidney_rot: Rotation3<f64>,
    kidney_rot_inv: Rotation3<f64>,
    kidney_semi: Vector3<f64>,
    kidney_inv_semi2: Vector3<f64>,
    sinus_frac: Vector3<f64>,
    /// `1 / (kidney_semi * sinus_frac)` per axis.
    sinus_inv: Vector3<f64>,
    pyramids: Vec<Vector3<f64>>,
    pyramid_radius_m: f64,
    pelvis_radius_m: f64,
    speckle_offset: Vector3<f64>,
}

/// Triangle mesh of a skin patch (for a rapier trimesh collider).
#[derive(Clone, Debug, PartialEq)]
pub struct SkinMesh {
    /// Vertices in `world`, metres.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices, counter-clockwise seen from above (normals up, out of the body).
    pub indices: Vec<[u32; 3]>,
}

/// Skin heights on a regular grid (for a heightfield collider).
#[derive(Clone, Debug, PartialEq)]
pub struct SkinHeightfield {
    /// `world` x of the first and last grid column, metres.
    pub x_range: (f64, f64),
    /// `world` y of the first and last grid row, metres.
    pub y_range: (f64, f64),
    /// Samples along x.
    pub nx: usize,
    /// Samples along y.
    pub ny: usize,
    /// `world` z of the skin, row-major: `heights[iy * nx + ix]`.
    pub heights: Vec<f64>,
}

/// `sin(x)` to ~1e-3 (parabolic approximation with one refinement step), in
/// single precision for `|x| < 2^24`: texture only (libm's `sin` was a sixth
/// of the render time). Plain arithmetic, so loops of it vectorise and give
/// the same bits as the scalar form.
#[inline(always)]
fn fast_sin(x: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    const INV_TAU: f32 = 1.0 / TAU;
    // Wrap to [-pi, pi] without libm's round or a saturating float-to-int
    // cast: adding 1.5 * 2^23 rounds to an integer (|turns| < 2^22).
    const MAGIC: f32 = 12_582_912.0;
    let turns = x * INV_TAU;
    let f = turns - ((turns + MAGIC) - MAGIC);
    let y = f * TAU;
    let p = y * (4.0 / PI) - y * y.abs() * (4.0 / (PI * PI));
    p + 0.225 * (p * p.abs() - p)
}

/// `floor(x)` for `x` in [0, 2^22) (at an exact integer it may give `x - 1`):
/// adding 2^23 rounds to an integer, so it vectorises without SSE4.1.
#[inline(always)]
fn floor_pos(x: f32) -> f32 {
    const MAGIC: f32 = 8_388_608.0;
    ((x - 0.5) + MAGIC) - MAGIC
}

/// Candidate bits of [`Phantom::kidney_chunk`]: the kidney, and all of it.
const KIDNEY_BIT: u32 = 1 << 31;
const KIDNEY_ALL: u32 = u32::MAX;
/// Region codes of [`Phantom::classify_chunk`] (index into [`REGION_TABLE`]).
const R_AIR: i32 = 0;
const R_SKIN: i32 = 1;
const R_BONE: i32 = 2;
const R_FAT: i32 = 3;
const R_WALL: i32 = 4;
const R_LIVER: i32 = 5;
const R_DEEP: i32 = 6;
const R_PERIRENAL: i32 = 7;
const R_HOMOG: i32 = 8;
const R_CAPSULE: i32 = 9;
const R_BLOOD: i32 = 10;
const R_SINUS: i32 = 11;
const R_MEDULLA: i32 = 12;
const R_CORTEX: i32 = 13;
/// Not a region (outside the kidney); also the number of regions other than `R_SEPTUM`.
const R_COUNT: i32 = 14;
const R_SEPTUM: i32 = 14;
/// Tissue and whether it moves with breathing, per region (`R_HOMOG`'s
/// tissue is the homogeneous phantom's).
const REGION_TABLE: [(Tissue, bool); R_COUNT as usize + 1] = [
    (Tissue::Air, false),
    (Tissue::Skin, false),
    (Tissue::Bone, false),
    // Fat or septum (`R_SEPTUM`): decided by the septa texture.
    (Tissue::Fat, false),
    (Tissue::Muscle, false),
    (Tissue::Liver, true),
    (Tissue::Muscle, false),
    (Tissue::PerirenalFat, false),
    (Tissue::Air, false),
    (Tissue::Capsule, true),
    (Tissue::Blood, true),
    (Tissue::Sinus, true),
    (Tissue::Medulla, true),
    (Tissue::Cortex, true),
    (Tissue::Septum, false),
];
/// Pyramids [`ScanLine`] keeps intervals for (the phantom has at most 10).
const MAX_PYRAMIDS: usize = 16;
/// Samples classified together by [`Phantom::sample_line`].
const CHUNK: usize = 32;

fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

impl Phantom {
    /// True for seeds reserved for evaluation (`>= EVALUATION_SEED_START`).
    pub fn is_evaluation_seed(seed: u64) -> bool {
        seed >= EVALUATION_SEED_START
    }

    /// The patient for `seed`: kidney position +-2 cm (x, y), depth of its
    /// centre 6-8.5 cm below the skin (pushed deeper if needed to clear the
    /// muscle), orientation +-15 deg about each axis, size +-15 %, fat 12-25 mm,
    /// muscle 10-18 mm, three ribs whose first axis lies 5-8 cm cranial.
    pub fn from_seed(seed: u64, breathing: Breathing) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6b69_646e_6579_2121);
        let skin_a = uniform(&mut rng, 0.23, 0.28);
        let skin_b = uniform(&mut rng, 0.08, 0.11);
        let skin_top = uniform(&mut rng, 0.12, 0.15);
        let skin_z0 = skin_top - skin_b;
        let skin_slope_x = uniform(&mut rng, -0.05, 0.05);
        let dermis_m = 0.002;
        let fat_m = uniform(&mut rng, 0.012, 0.025);
        let muscle_m = uniform(&mut rng, 0.010, 0.018);
        let septa_spacing_m = uniform(&mut rng, 0.004, 0.007);
        let septa_phase = [
            uniform(&mut rng, 0.0, std::f64::consts::TAU),
            uniform(&mut rng, 0.0, std::f64::consts::TAU),
            uniform(&mut rng, 0.0, std::f64::consts::TAU),
            uniform(&mut rng, 0.0, std::f64::consts::TAU),
        ];
        let rib_x0 = uniform(&mut rng, 0.05, 0.08);
        let rib_spacing = uniform(&mut rng, 0.022, 0.030);
        let rib_dxdy = uniform(&mut rng, -0.25, 0.25);
        let rib_depth = dermis_m + fat_m + 0.5 * muscle_m;
        let ribs = (0..3)
            .map(|i| Rib {
                x_m: rib_x0 + i as f64 * rib_spacing + uniform(&mut rng, -0.003, 0.003),
                dx_dy: rib_dxdy,
                depth_m: rib_depth + uniform(&mut rng, -0.002, 0.002),
                radius_m: uniform(&mut rng, 0.005, 0.0065),
            })
            .collect();

        let scale = uniform(&mut rng, 0.85, 1.15);
        let n = KIDNEY_NOMINAL_SEMI_AXES_M;
        let kidney_semi = Vector3::new(
            n[0] * scale * uniform(&mut rng, 0.96, 1.04),
            n[1] * scale * uniform(&mut rng, 0.96, 1.04),
            n[2] * scale * uniform(&mut rng, 0.96, 1.04),
        );
        let deg = std::f64::consts::PI / 180.0;
        let roll = uniform(&mut rng, -15.0, 15.0) * deg;
        let pitch = uniform(&mut rng, -15.0, 15.0) * deg;
        let yaw = uniform(&mut rng, -15.0, 15.0) * deg;
        let kidney_rot = Rotation3::from_euler_angles(roll, pitch, yaw);
        let kx = uniform(&mut rng, -0.02, 0.02);
        let ky = uniform(&mut rng, -0.02, 0.02);
        let mut depth_c = uniform(&mut rng, 0.06, 0.085);
        // Half-height of the rotated ellipsoid along world z.
        let m = kidney_rot.matrix();
        let half_h = ((m[(2, 0)] * kidney_semi.x).powi(2)
            + (m[(2, 1)] * kidney_semi.y).powi(2)
            + (m[(2, 2)] * kidney_semi.z).powi(2))
        .sqrt();
        let wall = dermis_m + fat_m + muscle_m;
        depth_c = depth_c.max(wall + 0.006 + half_h);

        let mut phantom = Self {
            seed,
            anatomy: Anatomy::Flank,
            breathing,
            breathing_phase_rad: 0.0,
            skin_z0,
            skin_a,
            skin_b,
            skin_slope_x,
            dermis_m,
            fat_m,
            muscle_m,
            septa_spacing_m,
            septa_phase,
            ribs,
            liver_tip_x: 0.0,
            liver_tip_depth: 0.0,
            liver_slope: uniform(&mut rng, 0.6, 1.0),
            deep_muscle_depth: depth_c + half_h + uniform(&mut rng, 0.008, 0.02),
            kidney_centre0: Vector3::zeros(),
            kidney_rot,
            kidney_rot_inv: kidney_rot.inverse(),
            kidney_semi,
            kidney_inv_semi2: kidney_semi.map(|s| 1.0 / (s * s)),
            sinus_frac: Vector3::new(
                uniform(&mut rng, 0.55, 0.65),
                uniform(&mut rng, 0.40, 0.50),
                uniform(&mut rng, 0.30, 0.38),
            ),
            sinus_inv: Vector3::zeros(),
            pyramids: Vec::new(),
            pyramid_radius_m: uniform(&mut rng, 0.007, 0.009) * scale,
            pelvis_radius_m: uniform(&mut rng, 0.003, 0.0045),
            speckle_offset: Vector3::new(
                uniform(&mut rng, 0.0, 1.0),
                uniform(&mut rng, 0.0, 1.0),
                uniform(&mut rng, 0.0, 1.0),
            ),
        };
        let skin_c = phantom.skin_height(kx, ky);
        phantom.kidney_centre0 = Vector3::new(kx, ky, skin_c - depth_c);
        // Liver tip: cranial of the kidney centre, at the depth of the upper
        // pole's anterior surface (hepatorenal recess).
        phantom.liver_tip_x = kx + kidney_semi.x * uniform(&mut rng, -0.1, 0.3);
        phantom.liver_tip_depth = wall + uniform(&mut rng, 0.005, 0.012);
        phantom.breathing_phase_rad = uniform(&mut rng, 0.0, std::f64::consts::TAU);
        // Pyramids: a ring around the sinus in the kidney's long-axis plane
        // (local x-z) plus a few out of it, in local metric coordinates.
        let mut pyramids = Vec::new();
        let count = 10;
        for i in 0..count {
            let phi =
                (i as f64 + uniform(&mut rng, -0.2, 0.2)) / count as f64 * std::f64::consts::TAU;
            let rr = uniform(&mut rng, 0.66, 0.74);
            let yy = uniform(&mut rng, -0.35, 0.35);
            if phi.sin() < -0.85 {
                // No pyramid in front of the hilum.
                continue;
            }
            pyramids.push(Vector3::new(
                rr * phi.cos() * kidney_semi.x,
                yy * kidney_semi.y,
                rr * phi.sin() * kidney_semi.z,
            ));
        }
        phantom.pyramids = pyramids;
        phantom.sinus_inv = kidney_semi
            .component_mul(&phantom.sinus_frac)
            .map(|v| 1.0 / v);
        phantom
    }

    /// A phantom of one tissue below a flat skin surface at z = 0.13 m, for
    /// measurements of speckle statistics and attenuation (no skin layer, no
    /// anatomy); the seed moves the speckle field.
    pub fn homogeneous(tissue: Tissue, seed: u64) -> Self {
        let mut p = Self::from_seed(seed, Breathing::none());
        p.anatomy = Anatomy::Homogeneous(tissue);
        p.skin_z0 = 0.13;
        p.skin_b = 0.0;
        p.skin_slope_x = 0.0;
        p
    }

    /// The seed this phantom was built from.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The breathing model.
    pub fn breathing(&self) -> Breathing {
        self.breathing
    }

    /// Breathing phase at t = 0, radians.
    pub fn breathing_phase_rad(&self) -> f64 {
        self.breathing_phase_rad
    }

    /// Cranio-caudal displacement of kidney and liver at time `t_s`, `world` metres.
    pub fn breathing_offset(&self, t_s: f64) -> Vector3<f64> {
        let b = &self.breathing;
        if b.amplitude_m == 0.0 {
            return Vector3::zeros();
        }
        let s = b.amplitude_m
            * (std::f64::consts::TAU * t_s / b.period_s + self.breathing_phase_rad).sin();
        Vector3::new(s, 0.0, 0.0)
    }

    /// World z of the skin above (x, y), metres.
    #[inline]
    pub fn skin_height(&self, x: f64, y: f64) -> f64 {
        let u = (y / self.skin_a).clamp(-0.98, 0.98);
        self.skin_z0 + self.skin_b * (1.0 - u * u).sqrt() + self.skin_slope_x * x
    }

    /// Outward unit normal of the skin above (x, y), `world`.
    pub fn skin_normal(&self, _x: f64, y: f64) -> Vector3<f64> {
        let u = (y / self.skin_a).clamp(-0.98, 0.98);
        let dh_dy = -self.skin_b * u / (self.skin_a * (1.0 - u * u).sqrt());
        Vector3::new(-self.skin_slope_x, -dh_dy, 1.0).normalize()
    }

    /// Signed distance of `p` (world) from the skin: positive outside (air),
    /// negative inside. First order in the distance (exact for a plane; the
    /// skin's radii of curvature are > 0.2 m, so it is within 1 % for |d| < 2 cm).
    pub fn skin_signed_distance(&self, p: &Point3<f64>) -> f64 {
        let n = self.skin_normal(p.x, p.y);
        (p.z - self.skin_height(p.x, p.y)) * n.z
    }

    /// The skin patch (`SKIN_PATCH_X` x `SKIN_PATCH_Y`) as a triangle mesh with
    /// `nx` x `ny` vertices (each at least 2).
    pub fn skin_mesh(&self, nx: usize, ny: usize) -> SkinMesh {
        let hf = self.skin_heightfield(nx, ny);
        let (nx, ny) = (hf.nx, hf.ny);
        let mut vertices = Vec::with_capacity(nx * ny);
        for iy in 0..ny {
            for ix in 0..nx {
                let (x, y) = hf.grid_xy(ix, iy);
                vertices.push(Point3::new(x, y, hf.heights[iy * nx + ix]));
            }
        }
        let mut indices = Vec::with_capacity(2 * (nx - 1) * (ny - 1));
        for iy in 0..ny - 1 {
            for ix in 0..nx - 1 {
                let a = (iy * nx + ix) as u32;
                let b = a + 1;
                let c = a + nx as u32;
                let d = c + 1;
                indices.push([a, b, d]);
                indices.push([a, d, c]);
            }
        }
        SkinMesh { vertices, indices }
    }

    /// Skin heights of the patch on an `nx` x `ny` grid (each at least 2).
    pub fn skin_heightfield(&self, nx: usize, ny: usize) -> SkinHeightfield {
        let nx = nx.max(2);
        let ny = ny.max(2);
        let mut hf = SkinHeightfield {
            x_range: SKIN_PATCH_X,
            y_range: SKIN_PATCH_Y,
            nx,
            ny,
            heights: Vec::with_capacity(nx * ny),
        };
        for iy in 0..ny {
            for ix in 0..nx {
                let (x, y) = hf.grid_xy(ix, iy);
                hf.heights.push(self.skin_height(x, y));
            }
        }
        hf
    }

    /// The ribs.
    pub fn ribs(&self) -> &[Rib] {
        if matches!(self.anatomy, Anatomy::Homogeneous(_)) {
            return &[];
        }
        &self.ribs
    }

    /// Kidney centre in `world` at time `t_s` (breathing included).
    pub fn kidney_centre(&self, t_s: f64) -> Point3<f64> {
        Point3::from(self.kidney_centre0 + self.breathing_offset(t_s))
    }

    /// Kidney orientation in `world`: its local x is the long axis, local z
    /// its width (roughly world z, the beam direction of a flank scan), and
    /// the hilum on its deep (local -z, medial) side.
    pub fn kidney_orientation(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_rotation_matrix(&self.kidney_rot)
    }

    /// Kidney long axis (unit, `world`), pointing cranially (+x).
    pub fn kidney_long_axis(&self) -> Vector3<f64> {
        let a = self.kidney_rot * Vector3::x();
        if a.x < 0.0 {
            -a
        } else {
            a
        }
    }

    /// Kidney semi-axes (long, lateral, antero-posterior), metres.
    pub fn kidney_semi_axes(&self) -> Vector3<f64> {
        self.kidney_semi
    }

    /// Depth of the kidney centre below the skin straight above it, metres.
    pub fn kidney_depth(&self) -> f64 {
        let c = self.kidney_centre0;
        self.skin_height(c.x, c.y) - c.z
    }

    /// Depth of the bottom of the abdominal-wall muscle below the skin, metres.
    pub fn wall_thickness(&self) -> f64 {
        self.dermis_m + self.fat_m + self.muscle_m
    }

    /// True when `p` (world) lies inside the kidney capsule at time `t_s`.
    pub fn is_in_kidney(&self, p: &Point3<f64>, t_s: f64) -> bool {
        if matches!(self.anatomy, Anatomy::Homogeneous(_)) {
            return false;
        }
        let u = self.kidney_local(p, t_s);
        u.component_mul(&u).dot(&self.kidney_inv_semi2) <= 1.0
    }

    /// Offset of this phantom's speckle lattice (fractions of one lattice period).
    pub fn speckle_offset(&self) -> Vector3<f64> {
        self.speckle_offset
    }

    /// The tissue at `p` (world) at time `t_s`.
    pub fn tissue_at(&self, p: &Point3<f64>, t_s: f64) -> Tissue {
        self.sample(p, t_s).tissue
    }

    /// Kidney-local metric coordinates of a world point.
    fn kidney_local(&self, p: &Point3<f64>, t_s: f64) -> Vector3<f64> {
        let c = self.kidney_centre0 + self.breathing_offset(t_s);
        self.kidney_rot_inv * (p.coords - c)
    }

    /// The tissue at `p` (world) at time `t_s`, with its local scatter scale.
    pub fn sample(&self, p: &Point3<f64>, t_s: f64) -> TissueSample {
        self.sample_with_shift(p, self.breathing_offset(t_s).x)
    }

    /// As [`Phantom::sample`], with the breathing shift along x given (the
    /// renderer computes it once per image).
    pub fn sample_with_shift(&self, p: &Point3<f64>, shift_x: f64) -> TissueSample {
        let mut out = [TissueSample {
            tissue: Tissue::Air,
            scatter_scale: 1.0,
            moves: false,
        }];
        self.classify_chunk(&[p.x], &[p.y], &[p.z], &[KIDNEY_ALL], shift_x, &mut out);
        out[0]
    }

    /// The kidney parts at the points `(x[k], y[k], z[k])` (world): where
    /// `reg[k]` is a region below the wall outside the kidney (liver, deep
    /// muscle, perirenal fat) and the point lies in the kidney, `reg[k]`
    /// becomes its kidney region (`R_CAPSULE..`). `kidney[k]` is a set of
    /// candidates the caller has not ruled out: bit [`KIDNEY_BIT`] the
    /// kidney, bit `j` below it pyramid `j` ([`KIDNEY_ALL`]: test
    /// everything); `any` is their union. Branch-free over all points (the
    /// loops vectorise); kidney-local coordinates (for the sinus texture) go
    /// to `ux, uy, uz`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn kidney_chunk(
        &self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        kidney: &[u32],
        any: u32,
        shift_x: f64,
        reg: &mut [i32; CHUNK],
        (ux, uy, uz): (&mut [f32; CHUNK], &mut [f32; CHUNK], &mut [f32; CHUNK]),
    ) {
        let n = x.len().min(CHUNK);
        let c = self.kidney_centre0 + Vector3::new(shift_x, 0.0, 0.0);
        let m = self.kidney_rot_inv.matrix();
        let w = &self.kidney_inv_semi2;
        // Outer 1.2 mm (of the local z semi-axis) is capsule.
        let inner = 1.0 - 0.0012 / self.kidney_semi.z;
        let inner2 = inner * inner;
        let si = &self.sinus_inv;
        let pelvis2 = self.pelvis_radius_m * self.pelvis_radius_m;
        let pelvis_z = 0.2 * self.kidney_semi.z;
        let mut ua = [0.0f64; CHUNK];
        let mut ub = [0.0f64; CHUNK];
        let mut uc = [0.0f64; CHUNK];
        let mut kr = [R_COUNT; CHUNK];
        for k in 0..n {
            let (rx, ry, rz) = (x[k] - c.x, y[k] - c.y, z[k] - c.z);
            let a = m[(0, 0)] * rx + m[(0, 1)] * ry + m[(0, 2)] * rz;
            let b = m[(1, 0)] * rx + m[(1, 1)] * ry + m[(1, 2)] * rz;
            let cc = m[(2, 0)] * rx + m[(2, 1)] * ry + m[(2, 2)] * rz;
            let rho2 = a * a * w.x + b * b * w.y + cc * cc * w.z;
            let (sx, sy, sz) = (a * si.x, b * si.y, cc * si.z);
            let in_sinus = (sx * sx + sy * sy + sz * sz < 1.0)
                // The sinus opens medially (local -z, deep) at the hilum.
                | ((cc < 0.0) & (sx.abs() < 0.35) & (sy.abs() < 0.6));
            // Renal pelvis / vein: fluid tube from the centre to the hilum.
            let blood = (cc < pelvis_z) & (a * a + b * b < pelvis2);
            let mut r = R_CORTEX;
            if in_sinus {
                r = if blood { R_BLOOD } else { R_SINUS };
            }
            if rho2 > inner2 {
                r = R_CAPSULE;
            }
            if rho2 > 1.0 {
                r = R_COUNT;
            }
            kr[k] = r;
            ua[k] = a;
            ub[k] = b;
            uc[k] = cc;
        }
        // Medullary pyramids: only those some point may lie in.
        let r2p = self.pyramid_radius_m * self.pyramid_radius_m;
        let all = (1u32 << self.pyramids.len().min(31)) - 1;
        let mut pm = any & all;
        while pm != 0 {
            let j = pm.trailing_zeros();
            pm &= pm - 1;
            let p = self.pyramids[j as usize];
            for k in 0..n {
                let (da, db, dc) = (ua[k] - p.x, ub[k] - p.y, uc[k] - p.z);
                let inside = (kidney[k] >> j) & 1 != 0 && da * da + db * db + dc * dc < r2p;
                if inside && kr[k] == R_CORTEX {
                    kr[k] = R_MEDULLA;
                }
            }
        }
        for k in 0..n {
            let below_wall = (R_LIVER..=R_PERIRENAL).contains(&reg[k]);
            if kidney[k] & KIDNEY_BIT != 0 && kr[k] != R_COUNT && below_wall {
                reg[k] = kr[k];
            }
            ux[k] = ua[k] as f32;
            uy[k] = ub[k] as f32;
            uz[k] = uc[k] as f32;
        }
    }

    /// The tissue at the points `(x[k], y[k], z[k])` into `out[k]`
    /// (`kidney[k]`: the kidney parts not ruled out, as in
    /// [`Phantom::kidney_chunk`]). The layers, ribs and liver are told apart
    /// in branch-free single-precision passes over all points (plain slice
    /// loops that vectorise), the kidney per point in f64 where it is
    /// possible, then the texture terms over the run of samples of each
    /// texture at once. The result of a point does not depend on the others.
    #[inline(always)]
    fn classify_chunk(
        &self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        kidney: &[u32],
        shift_x: f64,
        out: &mut [TissueSample],
    ) {
        let n = x.len();
        assert!(n <= CHUNK && y.len() == n && z.len() == n && kidney.len() == n && out.len() >= n);
        let mut d = [0.0f64; CHUNK];
        for k in 0..n {
            d[k] = self.skin_height(x[k], y[k]) - z[k];
        }
        let mut x32 = [0.0f32; CHUNK];
        let mut y32 = [0.0f32; CHUNK];
        let mut d32 = [0.0f32; CHUNK];
        for k in 0..n {
            x32[k] = x[k] as f32;
            y32[k] = y[k] as f32;
            d32[k] = d[k] as f32;
        }
        let mut reg = [R_AIR; CHUNK];
        let mut ux = [0.0f32; CHUNK];
        let mut uy = [0.0f32; CHUNK];
        let mut uz = [0.0f32; CHUNK];
        let mut table = REGION_TABLE;
        debug_assert!(self.pyramids.len() <= MAX_PYRAMIDS);
        if let Anatomy::Homogeneous(t) = self.anatomy {
            table[R_HOMOG as usize].0 = t;
            for k in 0..n {
                reg[k] = if d32[k] < 0.0 { R_AIR } else { R_HOMOG };
            }
        } else {
            let dermis = self.dermis_m as f32;
            let fat_end = (self.dermis_m + self.fat_m) as f32;
            let wall = (self.dermis_m + self.fat_m + self.muscle_m) as f32;
            let rib_reach = (self.ribs[0].depth_m + 0.008) as f32;
            // Up to four ribs (a radius of 0 never contains a point).
            let mut rib_x = [0.0f32; 4];
            let mut rib_dxdy = [0.0f32; 4];
            let mut rib_depth = [0.0f32; 4];
            let mut rib_r2 = [0.0f32; 4];
            for (j, rib) in self.ribs.iter().take(4).enumerate() {
                rib_x[j] = rib.x_m as f32;
                rib_dxdy[j] = rib.dx_dy as f32;
                rib_depth[j] = rib.depth_m as f32;
                rib_r2[j] = (rib.radius_m * rib.radius_m) as f32;
            }
            let liver_x = (shift_x + self.liver_tip_x) as f32;
            let slope = self.liver_slope as f32;
            let tip_d = self.liver_tip_depth as f32;
            let liver_end = (self.liver_tip_depth + 0.12) as f32;
            let deep = self.deep_muscle_depth as f32;
            // Later tests take precedence (skin over bone over fat ...).
            for k in 0..n {
                let (px, py, dk) = (x32[k], y32[k], d32[k]);
                let mut c = R_PERIRENAL;
                if dk > deep {
                    c = R_DEEP;
                }
                // Liver: a wedge whose inferior tip points caudally.
                if px - liver_x > slope * (dk - tip_d).abs() && dk < liver_end {
                    c = R_LIVER;
                }
                if dk < wall {
                    c = R_WALL;
                }
                if dk < fat_end {
                    c = R_FAT;
                }
                let mut bone = false;
                for j in 0..4 {
                    let dx = px - (rib_x[j] + rib_dxdy[j] * py);
                    let dd = dk - rib_depth[j];
                    bone |= dx * dx + dd * dd < rib_r2[j];
                }
                if bone && dk < rib_reach {
                    c = R_BONE;
                }
                if dk < dermis {
                    c = R_SKIN;
                }
                if dk < 0.0 {
                    c = R_AIR;
                }
                reg[k] = c;
            }
            // The kidney lies below the wall, in front of liver and the rest.
            let any = kidney[..n].iter().fold(0u32, |a, &m| a | m);
            if any != 0 {
                self.kidney_chunk(
                    x,
                    y,
                    z,
                    kidney,
                    any,
                    shift_x,
                    &mut reg,
                    (&mut ux, &mut uy, &mut uz),
                );
            }
        }
        // Regions present (bit per region code).
        let mut present = 0u32;
        for &c in &reg[..n] {
            present |= 1 << c;
        }
        // The index range holding the samples of region `c`, if any: each
        // texture is evaluated over its range only.
        let span = |reg: &[i32; CHUNK], c: i32| {
            if present & (1 << c) == 0 {
                return None;
            }
            let lo = reg[..n].iter().position(|&r| r == c)?;
            let hi = reg[..n].iter().rposition(|&r| r == c)?;
            Some((lo, hi + 1))
        };
        let mut scale = [1.0f32; CHUNK];
        let mut tex = [0.0f32; CHUNK];
        // Sets `scale` to `tex` for the samples of region `c`.
        let apply = |scale: &mut [f32; CHUNK],
                     tex: &[f32; CHUNK],
                     reg: &[i32; CHUNK],
                     c: i32,
                     (a, b): (usize, usize)| {
            for k in a..b {
                scale[k] = if reg[k] == c { tex[k] } else { scale[k] };
            }
        };
        if let Some((a, b)) = span(&reg, R_FAT) {
            let sp = self.septa_phase.map(|v| v as f32);
            let inv = (1.0 / self.septa_spacing_m) as f32;
            for k in a..b {
                let (px, py) = (x32[k], y32[k]);
                let wav = 0.0025 * fast_sin(px * 60.0 + sp[0]) * fast_sin(py * 45.0 + sp[1])
                    + 0.0012 * fast_sin(px * 150.0 + sp[2])
                    + 0.0008 * fast_sin(py * 170.0 + sp[3]);
                // Offset keeps s positive in the fat (d >= dermis, |wav| < 4.5 mm);
                // elsewhere the value is not used.
                let s = ((d32[k] + wav) * inv + 16.0).max(0.0);
                tex[k] = s - floor_pos(s);
            }
            for k in a..b {
                reg[k] = if reg[k] == R_FAT && tex[k] < 0.11 {
                    R_SEPTUM
                } else {
                    reg[k]
                };
            }
        }
        if let Some((a, b)) = span(&reg, R_WALL) {
            // Fibre bundles roughly parallel to the skin give the striated look.
            const K: f32 = (std::f64::consts::TAU / 0.0018) as f32;
            for k in a..b {
                let s = (d32[k] + 0.0006 * fast_sin(x32[k] * 400.0)) * K;
                tex[k] = 1.0 + 0.55 * fast_sin(s);
            }
            apply(&mut scale, &tex, &reg, R_WALL, (a, b));
        }
        if let Some((a, b)) = span(&reg, R_SINUS) {
            // Sinus fat is lobulated: a slow texture keeps it from being uniform.
            for k in a..b {
                tex[k] = 1.0
                    + 0.35 * (fast_sin(ux[k] * 700.0) * fast_sin(uz[k] * 900.0 + uy[k] * 300.0));
            }
            apply(&mut scale, &tex, &reg, R_SINUS, (a, b));
        }
        if let Some((a, b)) = span(&reg, R_DEEP) {
            const K: f32 = (std::f64::consts::TAU / 0.0022) as f32;
            for k in a..b {
                let s = (d32[k] + 0.0008 * fast_sin(x32[k] * 300.0)) * K;
                tex[k] = 1.0 + 0.5 * fast_sin(s);
            }
            apply(&mut scale, &tex, &reg, R_DEEP, (a, b));
        }
        if let Some((a, b)) = span(&reg, R_PERIRENAL) {
            for k in a..b {
                tex[k] = 1.0
                    + 0.4 * (fast_sin(x32[k] * 250.0) * fast_sin(y32[k] * 310.0 + d32[k] * 200.0));
            }
            apply(&mut scale, &tex, &reg, R_PERIRENAL, (a, b));
        }
        for k in 0..n {
            let (tissue, moves) = table[reg[k] as usize];
            out[k] = TissueSample {
                tissue,
                scatter_scale: scale[k],
                moves,
            };
        }
    }

    /// The tissue at `apex + dir * ranges[k]` for every `k` into `out[k]`
    /// (equal to [`Phantom::sample_with_shift`] at each point), for a scan
    /// line of the renderer. (For many calls along one line,
    /// [`Phantom::scan_line`] does the per-line work once.)
    ///
    /// # Panics
    /// When `out` is shorter than `ranges`.
    #[inline(always)]
    pub fn sample_line(
        &self,
        apex: &Point3<f64>,
        dir: &Vector3<f64>,
        ranges: &[f64],
        shift_x: f64,
        out: &mut [TissueSample],
    ) {
        self.scan_line(apex, dir, shift_x).sample(ranges, out);
    }

    /// The line `apex + dir * r` (breathing shift `shift_x`) prepared for
    /// [`ScanLine::sample`]: where along it the kidney and each pyramid can be.
    #[inline(always)]
    pub fn scan_line(&self, apex: &Point3<f64>, dir: &Vector3<f64>, shift_x: f64) -> ScanLine<'_> {
        // Ranges of r where the line can be inside the kidney and inside each
        // pyramid: the line is affine in kidney-local coordinates, so each is
        // a quadratic in r. Widened (1e-6 of rho^2 and 1 um of range) so that
        // rounding can never make the per-point test disagree: outside them
        // the kidney (or pyramid) tests are skipped.
        let c = self.kidney_centre0 + Vector3::new(shift_x, 0.0, 0.0);
        let u0 = self.kidney_rot_inv * (apex.coords - c);
        let ud = self.kidney_rot_inv * dir;
        let interval = |qa: f64, qb: f64, qc: f64| {
            let disc = qb * qb - qa * qc;
            if disc > 0.0 && qa > 0.0 {
                let sq = disc.sqrt();
                ((-qb - sq) / qa - 1e-6, (-qb + sq) / qa + 1e-6)
            } else {
                (f64::INFINITY, f64::NEG_INFINITY)
            }
        };
        let w = &self.kidney_inv_semi2;
        let kidney_r = interval(
            ud.component_mul(&ud).dot(w),
            u0.component_mul(&ud).dot(w),
            u0.component_mul(&u0).dot(w) - (1.0 + 1e-6),
        );
        let r2p = self.pyramid_radius_m * self.pyramid_radius_m * (1.0 + 1e-6);
        let mut pyramid_r = [(f64::INFINITY, f64::NEG_INFINITY); MAX_PYRAMIDS];
        let mut pyramids = 0u32;
        if kidney_r.0 <= kidney_r.1 {
            for (j, py) in self.pyramids.iter().enumerate().take(MAX_PYRAMIDS) {
                let o = u0 - py;
                pyramid_r[j] = interval(ud.dot(&ud), o.dot(&ud), o.dot(&o) - r2p);
                if pyramid_r[j].0 <= pyramid_r[j].1 {
                    pyramids |= 1 << j;
                }
            }
        }
        ScanLine {
            phantom: self,
            apex: *apex,
            dir: *dir,
            shift_x,
            kidney_r,
            pyramid_r,
            pyramids,
        }
    }

    /// Unit normal (world, either orientation) of the interface between
    /// tissues `a` and `b` at `p`, used for the incidence-angle falloff of
    /// specular reflection.
    pub fn interface_normal(
        &self,
        p: &Point3<f64>,
        shift_x: f64,
        a: Tissue,
        b: Tissue,
    ) -> Vector3<f64> {
        let skin_n = || self.skin_normal(p.x, p.y);
        if matches!(self.anatomy, Anatomy::Homogeneous(_)) {
            return skin_n();
        }
        let has = |t: Tissue| a == t || b == t;
        if has(Tissue::Bone) {
            // Nearest rib: radial direction in the (x, depth) plane; depth grows downwards.
            let d = self.skin_height(p.x, p.y) - p.z;
            let mut best = (f64::INFINITY, Vector3::z());
            for rib in &self.ribs {
                let dx = p.x - rib.x_at(p.y);
                let dd = d - rib.depth_m;
                let r = (dx * dx + dd * dd).sqrt();
                if r < best.0 {
                    best = (r, Vector3::new(dx, 0.0, -dd));
                }
            }
            return best.1.try_normalize(1e-12).unwrap_or_else(Vector3::z);
        }
        let c = self.kidney_centre0 + Vector3::new(shift_x, 0.0, 0.0);
        let u = self.kidney_rot_inv * (p.coords - c);
        let a_k = a.is_kidney();
        let b_k = b.is_kidney();
        if a_k != b_k || has(Tissue::Capsule) {
            let g = u.component_mul(&self.kidney_inv_semi2);
            return (self.kidney_rot * g)
                .try_normalize(1e-12)
                .unwrap_or_else(Vector3::z);
        }
        if has(Tissue::Medulla) {
            let nearest = self
                .pyramids
                .iter()
                .min_by(|x, y| (u - *x).norm_squared().total_cmp(&(u - *y).norm_squared()))
                .copied()
                .unwrap_or_else(Vector3::zeros);
            return (self.kidney_rot * (u - nearest))
                .try_normalize(1e-12)
                .unwrap_or_else(Vector3::z);
        }
        if has(Tissue::Sinus) || has(Tissue::Blood) {
            let s = self.kidney_semi.component_mul(&self.sinus_frac);
            let g = u.component_div(&s.component_mul(&s));
            return (self.kidney_rot * g)
                .try_normalize(1e-12)
                .unwrap_or_else(Vector3::z);
        }
        if has(Tissue::Liver) {
            let d = self.skin_height(p.x, p.y) - p.z;
            let sgn = if d > self.liver_tip_depth { 1.0 } else { -1.0 };
            return Vector3::new(1.0, 0.0, self.liver_slope * sgn).normalize();
        }
        skin_n()
    }
}

/// One scan line through a [`Phantom`], from [`Phantom::scan_line`].
#[derive(Clone, Debug)]
pub struct ScanLine<'a> {
    phantom: &'a Phantom,
    apex: Point3<f64>,
    dir: Vector3<f64>,
    shift_x: f64,
    /// Ranges along the line that can be inside the kidney, and inside each
    /// pyramid (bit `j` of `pyramids` set where pyramid `j`'s is not empty).
    kidney_r: (f64, f64),
    pyramid_r: [(f64, f64); MAX_PYRAMIDS],
    pyramids: u32,
}

impl ScanLine<'_> {
    /// The tissue at `apex + dir * ranges[k]` for every `k` into `out[k]`
    /// (equal to [`Phantom::sample_with_shift`] at each point).
    ///
    /// # Panics
    /// When `out` is shorter than `ranges`.
    #[inline(always)]
    pub fn sample(&self, ranges: &[f64], out: &mut [TissueSample]) {
        assert!(
            out.len() >= ranges.len(),
            "sample_line: out has {} entries, expected at least {}",
            out.len(),
            ranges.len()
        );
        let (apex, dir) = (&self.apex, &self.dir);
        for (rs, os) in ranges.chunks(CHUNK).zip(out.chunks_mut(CHUNK)) {
            let n = rs.len();
            let mut x = [0.0f64; CHUNK];
            let mut y = [0.0f64; CHUNK];
            let mut z = [0.0f64; CHUNK];
            let mut kid = [0u32; CHUNK];
            for (k, &r) in rs.iter().enumerate() {
                // The same operations as `apex + dir * r`.
                x[k] = apex.x + dir.x * r;
                y[k] = apex.y + dir.y * r;
                z[k] = apex.z + dir.z * r;
            }
            let (r_in, r_out) = self.kidney_r;
            for (k, &r) in rs.iter().enumerate() {
                if r >= r_in && r <= r_out {
                    let mut m = KIDNEY_BIT;
                    let mut a = self.pyramids;
                    while a != 0 {
                        let j = a.trailing_zeros() as usize;
                        a &= a - 1;
                        let (p_in, p_out) = self.pyramid_r[j];
                        if r >= p_in && r <= p_out {
                            m |= 1 << j;
                        }
                    }
                    kid[k] = m;
                }
            }
            self.phantom
                .classify_chunk(&x[..n], &y[..n], &z[..n], &kid[..n], self.shift_x, os);
        }
    }
}

impl SkinHeightfield {
    /// `world` (x, y) of grid sample (ix, iy).
    pub fn grid_xy(&self, ix: usize, iy: usize) -> (f64, f64) {
        let fx = ix as f64 / (self.nx - 1) as f64;
        let fy = iy as f64 / (self.ny - 1) as f64;
        (
            self.x_range.0 + fx * (self.x_range.1 - self.x_range.0),
            self.y_range.0 + fy * (self.y_range.1 - self.y_range.0),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::{fast_sin, Breathing, Phantom, Tissue, TissueSample};
    use nalgebra::{Point3, Vector3};

    #[test]
    fn sample_line_agrees_with_sample_at_every_point() {
        // Fans of lines from above the skin through the whole anatomy, some
        // through the kidney (where the bounding-sphere interval matters).
        let mut kidney = 0;
        for seed in [0u64, 7, 31] {
            let p = Phantom::from_seed(seed, Breathing::new(0.015, 4.0).unwrap());
            let c = p.kidney_centre(0.0);
            let ranges: Vec<f64> = (0..256).map(|k| 0.05 + k as f64 * 0.000625).collect();
            let mut out = vec![
                TissueSample {
                    tissue: Tissue::Air,
                    scatter_scale: 0.0,
                    moves: false,
                };
                ranges.len()
            ];
            for i in 0..40 {
                let a = (i as f64 - 20.0) * 0.02;
                let dir = Vector3::new(a.sin(), 0.3 * a.cos() * a, -1.0).normalize();
                let top = p.skin_height(c.x, c.y) + 0.01;
                let apex = Point3::new(c.x - 0.02 + i as f64 * 0.001, c.y, top + 0.05);
                let shift = p.breathing_offset(i as f64 * 0.37).x;
                p.sample_line(&apex, &dir, &ranges, shift, &mut out);
                for (k, &r) in ranges.iter().enumerate() {
                    let q = apex + dir * r;
                    assert_eq!(
                        out[k],
                        p.sample_with_shift(&q, shift),
                        "seed {seed} line {i} sample {k}"
                    );
                    kidney += out[k].tissue.is_kidney() as usize;
                }
            }
        }
        assert!(kidney > 1000, "only {kidney} kidney samples tested");
    }

    #[test]
    fn fast_sin_is_close_to_sin() {
        for i in -2000..2000 {
            let x = i as f32 * 0.0137;
            assert!((fast_sin(x) - x.sin()).abs() < 2e-3, "sin({x})");
        }
    }
}
