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
//! `shift(t) = amplitude * sin(2 pi t / period + phase)` under free breathing, phase from the
//! seed, or the breath-hold protocol's holds at end-expiration ([`BreathingPattern`]); each
//! patient's amplitude and period are drawn from the configured ranges by its seed
//! ([`Breathing::for_patient`]). What the model keeps fixed: the ribs, the skin and the
//! abdominal wall, and the kidney's orientation and shape (it translates rigidly). In a
//! patient the diaphragm also pushes the liver and kidney along with some rotation, the
//! abdominal wall rises a few millimetres with each breath and the ribs swing; none of that
//! is modelled, so the probe's contact does not feel the breath.
//!
//! Seeds `>= EVALUATION_SEED_START` (1000) are reserved for evaluation:
//! training and demonstrations must use seeds below it.

mod classify;
mod surface;
mod tissue;

pub use classify::{Classifier, ScanLine};
pub use tissue::{reflection_coefficient, AcousticProperties, Tissue, TISSUE_COUNT};

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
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

/// How a patient breathes during the scan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BreathingPattern {
    /// Quiet free breathing throughout: `shift(t) = A sin(2 pi t / T + phase)`.
    Free,
    /// The breath-hold protocol: at the start the patient holds at end-expiration (the kidney
    /// at its most cranial, `+A`) for `hold_s`, then takes `breaths` breaths (each from
    /// end-expiration to end-expiration, `A cos(2 pi tau / T)`), then holds again, and so on.
    BreathHold {
        /// Length of each hold, s.
        hold_s: f64,
        /// Breaths between two holds.
        breaths: u32,
    },
}

/// Cranio-caudal breathing motion of kidney and liver, one patient's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Breathing {
    amplitude_m: f64,
    period_s: f64,
    pattern: BreathingPattern,
}

/// Breathing periods the model accepts, s: 7.5 to 30 breaths a minute, beyond the 12-20 of a
/// resting adult (3-5 s) on both sides, so that held-out patients can breathe outside the
/// training range.
pub const BREATHING_PERIOD_RANGE_S: (f64, f64) = (2.0, 8.0);
/// Largest breathing amplitude the model accepts (half the peak-to-peak excursion), m.
pub const BREATHING_AMPLITUDE_MAX_M: f64 = 0.02;

impl Breathing {
    /// No breathing (breath held).
    pub fn none() -> Self {
        Self {
            amplitude_m: 0.0,
            period_s: 4.0,
            pattern: BreathingPattern::Free,
        }
    }

    /// Free breathing: amplitude (half the peak-to-peak excursion) 0-0.02 m, period 2-8 s.
    pub fn new(amplitude_m: f64, period_s: f64) -> Result<Self, PhantomError> {
        if !(amplitude_m.is_finite() && (0.0..=BREATHING_AMPLITUDE_MAX_M).contains(&amplitude_m)) {
            return Err(PhantomError::Breathing {
                what: "amplitude_m",
                value: amplitude_m,
                allowed: "a number in [0, 0.02] m",
            });
        }
        let (lo, hi) = BREATHING_PERIOD_RANGE_S;
        if !(period_s.is_finite() && (lo..=hi).contains(&period_s)) {
            return Err(PhantomError::Breathing {
                what: "period_s",
                value: period_s,
                allowed: "a number in [2, 8] s",
            });
        }
        Ok(Self {
            amplitude_m,
            period_s,
            pattern: BreathingPattern::Free,
        })
    }

    /// The same breathing under `pattern` (a hold of 1-120 s, 1-100 breaths between holds).
    pub fn with_pattern(self, pattern: BreathingPattern) -> Result<Self, PhantomError> {
        if let BreathingPattern::BreathHold { hold_s, breaths } = pattern {
            if !(hold_s.is_finite() && (1.0..=120.0).contains(&hold_s)) {
                return Err(PhantomError::Breathing {
                    what: "hold_s",
                    value: hold_s,
                    allowed: "a number in [1, 120] s",
                });
            }
            if !(1..=100).contains(&breaths) {
                return Err(PhantomError::Breathing {
                    what: "breaths between holds",
                    value: f64::from(breaths),
                    allowed: "a whole number in [1, 100]",
                });
            }
        }
        Ok(Self { pattern, ..self })
    }

    /// The breathing of patient `phantom_seed` under the `[phantom]` section: amplitude and
    /// period drawn uniformly from their configured ranges (`breathing_amplitude_m` ..
    /// `breathing_amplitude_max_m`, `breathing_period_s` .. `breathing_period_max_s`) by the
    /// phantom seed alone, and the configured pattern.
    pub fn for_patient(cfg: &PhantomConfig, phantom_seed: u64) -> Result<Self, PhantomError> {
        // Its own stream: the anatomy's draws (Phantom::from_seed) do not move.
        let mut rng = ChaCha8Rng::seed_from_u64(phantom_seed ^ 0x6272_6561_7468_696e);
        let draw = |rng: &mut ChaCha8Rng, lo: f64, hi: Option<f64>| match hi {
            Some(hi) if hi > lo => uniform(rng, lo, hi),
            _ => lo,
        };
        let amplitude = draw(
            &mut rng,
            cfg.breathing_amplitude_m,
            cfg.breathing_amplitude_max_m,
        );
        let period = draw(&mut rng, cfg.breathing_period_s, cfg.breathing_period_max_s);
        let pattern = match cfg.breathing_pattern.as_str() {
            "breath_hold" => BreathingPattern::BreathHold {
                hold_s: cfg.breath_hold_s,
                breaths: cfg.breaths_between_holds,
            },
            _ => BreathingPattern::Free,
        };
        Self::new(amplitude, period)?.with_pattern(pattern)
    }

    /// Amplitude, metres (half peak-to-peak).
    pub fn amplitude_m(&self) -> f64 {
        self.amplitude_m
    }

    /// Period, seconds.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The pattern.
    pub fn pattern(&self) -> BreathingPattern {
        self.pattern
    }

    /// True when kidney and liver move at all.
    pub fn moves(&self) -> bool {
        self.amplitude_m > 0.0
    }

    /// Cranio-caudal shift of kidney and liver at `t_s` (`+x`, cranial), m; `phase_rad` is the
    /// patient's free-breathing phase at t = 0 (a breath-hold scan starts at its first hold).
    pub fn shift_m(&self, t_s: f64, phase_rad: f64) -> f64 {
        if !self.moves() {
            return 0.0;
        }
        let w = std::f64::consts::TAU / self.period_s;
        match (self.pattern, self.breathing_since_hold(t_s)) {
            (BreathingPattern::Free, _) => self.amplitude_m * (w * t_s + phase_rad).sin(),
            (BreathingPattern::BreathHold { .. }, None) => self.amplitude_m,
            (BreathingPattern::BreathHold { .. }, Some(tau)) => self.amplitude_m * (w * tau).cos(),
        }
    }

    /// True while the patient holds their breath at `t_s` (never under free breathing).
    pub fn is_held(&self, t_s: f64) -> bool {
        matches!(self.pattern, BreathingPattern::BreathHold { .. })
            && self.breathing_since_hold(t_s).is_none()
    }

    /// Under the breath-hold protocol, the time since the last hold ended at `t_s` (None while
    /// the breath is held, and under free breathing).
    fn breathing_since_hold(&self, t_s: f64) -> Option<f64> {
        let BreathingPattern::BreathHold { hold_s, breaths } = self.pattern else {
            return None;
        };
        let cycle = hold_s + f64::from(breaths) * self.period_s;
        let tau = t_s.rem_euclid(cycle) - hold_s;
        (tau >= 0.0).then_some(tau)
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
        if !self.breathing.moves() {
            return Vector3::zeros();
        }
        Vector3::new(
            self.breathing.shift_m(t_s, self.breathing_phase_rad),
            0.0,
            0.0,
        )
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

    /// The kidney capsule at time `t_s` as a test of points given in `frame` (world <- frame),
    /// [`Phantom::is_in_kidney`] with the frame change folded into one affine map, for tests
    /// of many points of one frame (the section area); `None` for a phantom without a kidney.
    pub fn kidney_in_frame(&self, frame: &Isometry3<f64>, t_s: f64) -> Option<KidneyInFrame> {
        if matches!(self.anatomy, Anatomy::Homogeneous(_)) {
            return None;
        }
        let c = self.kidney_centre0 + self.breathing_offset(t_s);
        Some(KidneyInFrame {
            linear: self.kidney_rot_inv.matrix() * frame.rotation.to_rotation_matrix().matrix(),
            offset: self.kidney_rot_inv * (frame.translation.vector - c),
            inv_semi2: self.kidney_inv_semi2,
        })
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
}

/// The kidney capsule seen from one frame at one time ([`Phantom::kidney_in_frame`]).
#[derive(Clone, Copy, Debug)]
pub struct KidneyInFrame {
    linear: Matrix3<f64>,
    offset: Vector3<f64>,
    inv_semi2: Vector3<f64>,
}

impl KidneyInFrame {
    /// True when `p` (in the frame) lies inside the kidney capsule.
    #[inline]
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let u = self.linear * p.coords + self.offset;
        u.component_mul(&u).dot(&self.inv_semi2) <= 1.0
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
