//! Tissue classification: which tissue every sample of a scan line lies in,
//! with its local texture, for the renderer.
//!
//! The renderer asks for the tissue at every sample of every line (~25 000
//! per image), so the anatomy is compiled once per image into a
//! single-precision [`Classifier`] and points are classified 64 at a time in
//! branch-free passes that vectorise (8 lanes of f32). A point's result does
//! not depend on the others, so [`Phantom::sample`] (one point) and
//! [`ScanLine::sample`] (a line) agree exactly. Single precision resolves
//! positions to ~2e-8 m, far below any anatomical scale here.

use nalgebra::{Point3, Vector3};

use super::{Anatomy, Phantom, Tissue, TissueSample};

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

/// Lanes of the blocks the per-sample loops run in.
const LANES: usize = 8;

/// The span `[lo, hi)` widened to whole blocks of [`LANES`] within a chunk
/// (empty stays empty).
#[inline(always)]
fn lane_blocks(lo: usize, hi: usize) -> (usize, usize) {
    let hi = hi.min(CHUNK);
    if lo >= hi {
        return (0, 0);
    }
    // (The `min`s tell the compiler the span is within the chunk's arrays,
    // so the loops over it have no bounds checks and vectorise.)
    (
        (lo / LANES * LANES).min(CHUNK),
        (hi.div_ceil(LANES) * LANES).min(CHUNK),
    )
}

/// Which samples of a chunk the kidney tests run on (the others cannot be
/// in it): index spans `[lo, hi)`, of the kidney and of each pyramid.
#[derive(Clone, Copy, Debug)]
struct KidneyWork {
    kidney: (usize, usize),
    pyramids: [(usize, usize); MAX_PYRAMIDS],
}

impl KidneyWork {
    /// Every test, for a chunk of one point.
    const ALL_OF_ONE: Self = Self {
        kidney: (0, 1),
        pyramids: [(0, 1); MAX_PYRAMIDS],
    };
}

/// Region codes of [`Classifier::classify_chunk`] (index into [`REGION_TABLE`]).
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
/// Fraction of each septa period that is septum: 0.8-1.4 mm for the 4-7 mm
/// spacing, about one axial sample (0.83 mm), so that every septum a line
/// crosses is sampled (thinner ones would be hit on some lines and missed
/// on the next, an aliasing pattern no scanner shows).
const SEPTUM_FRACTION: f32 = 0.2;
/// Pyramids [`ScanLine`] keeps intervals for (the phantom has at most 10).
const MAX_PYRAMIDS: usize = 16;
/// Samples classified together by [`ScanLine::sample`].
const CHUNK: usize = 64;

/// The anatomy of one phantom at one breathing shift, in single precision
/// (world metres): what its per-chunk classification reads per sample.
/// Built once per image ([`Phantom::classifier`]) and shared by its lines
/// ([`Classifier::scan_line`]).
#[derive(Clone, Debug)]
pub struct Classifier<'a> {
    phantom: &'a Phantom,
    shift_x: f64,
    /// The tissue below the skin of a homogeneous phantom.
    pub(super) homogeneous: Option<Tissue>,
    pub(super) skin_z0: f32,
    pub(super) inv_skin_a: f32,
    pub(super) skin_b: f32,
    pub(super) skin_slope_x: f32,
    /// Depths below the skin where dermis, fat and wall end.
    dermis: f32,
    fat_end: f32,
    wall: f32,
    /// Up to four ribs (a radius of 0 never contains a point).
    pub(super) rib_x: [f32; 4],
    pub(super) rib_dxdy: [f32; 4],
    pub(super) rib_depth: [f32; 4],
    rib_r2: [f32; 4],
    pub(super) n_ribs: usize,
    rib_reach: f32,
    liver_x: f32,
    pub(super) liver_slope: f32,
    pub(super) liver_tip_depth: f32,
    liver_end: f32,
    deep_muscle_depth: f32,
    septa_phase: [f32; 4],
    inv_septa_spacing: f32,
    kidney_centre: [f32; 3],
    /// World -> kidney-local rotation, row-major.
    kidney_rot_inv: [[f32; 3]; 3],
    pub(super) kidney_inv_semi2: [f32; 3],
    /// `rho^2` inside which the kidney is not capsule.
    capsule_inner2: f32,
    pub(super) sinus_inv: [f32; 3],
    pelvis2: f32,
    pelvis_z: f32,
    pub(super) pyramids: [[f32; 3]; MAX_PYRAMIDS],
    pub(super) n_pyramids: usize,
    pyramid_r2: f32,
}

impl Phantom {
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
        self.classifier(shift_x).classify_chunk(
            (&[p.x; CHUNK], &[p.y; CHUNK], &[p.z; CHUNK]),
            &KidneyWork::ALL_OF_ONE,
            &mut out,
        );
        out[0]
    }

    /// The anatomy in single precision at breathing shift `shift_x`, for
    /// [`Classifier::scan_line`].
    pub fn classifier(&self, shift_x: f64) -> Classifier<'_> {
        let f = |v: f64| v as f32;
        let v3 = |v: &Vector3<f64>| [f(v.x), f(v.y), f(v.z)];
        let homogeneous = match self.anatomy {
            Anatomy::Homogeneous(t) => Some(t),
            Anatomy::Flank => None,
        };
        let mut rib_x = [0.0f32; 4];
        let mut rib_dxdy = [0.0f32; 4];
        let mut rib_depth = [0.0f32; 4];
        let mut rib_r2 = [0.0f32; 4];
        for (j, rib) in self.ribs.iter().take(4).enumerate() {
            rib_x[j] = f(rib.x_m);
            rib_dxdy[j] = f(rib.dx_dy);
            rib_depth[j] = f(rib.depth_m);
            rib_r2[j] = f(rib.radius_m * rib.radius_m);
        }
        let rib_reach = self.ribs.first().map_or(0.0, |r| f(r.depth_m + 0.008));
        let m = self.kidney_rot_inv.matrix();
        let mut pyramids = [[0.0f32; 3]; MAX_PYRAMIDS];
        for (dst, p) in pyramids.iter_mut().zip(&self.pyramids) {
            *dst = v3(p);
        }
        // Outer 1.2 mm (of the local z semi-axis) is capsule.
        let inner = 1.0 - 0.0012 / self.kidney_semi.z;
        Classifier {
            phantom: self,
            shift_x,
            homogeneous,
            skin_z0: f(self.skin_z0),
            inv_skin_a: f(1.0 / self.skin_a),
            skin_b: f(self.skin_b),
            skin_slope_x: f(self.skin_slope_x),
            dermis: f(self.dermis_m),
            fat_end: f(self.dermis_m + self.fat_m),
            wall: f(self.dermis_m + self.fat_m + self.muscle_m),
            rib_x,
            rib_dxdy,
            rib_depth,
            rib_r2,
            n_ribs: self.ribs.len().min(4),
            rib_reach,
            liver_x: f(shift_x + self.liver_tip_x),
            liver_slope: f(self.liver_slope),
            liver_tip_depth: f(self.liver_tip_depth),
            liver_end: f(self.liver_tip_depth + 0.12),
            deep_muscle_depth: f(self.deep_muscle_depth),
            septa_phase: self.septa_phase.map(f),
            inv_septa_spacing: f(1.0 / self.septa_spacing_m),
            kidney_centre: v3(&(self.kidney_centre0 + Vector3::new(shift_x, 0.0, 0.0))),
            kidney_rot_inv: [0, 1, 2].map(|r| [f(m[(r, 0)]), f(m[(r, 1)]), f(m[(r, 2)])]),
            kidney_inv_semi2: v3(&self.kidney_inv_semi2),
            capsule_inner2: f(inner * inner),
            sinus_inv: v3(&self.sinus_inv),
            pelvis2: f(self.pelvis_radius_m * self.pelvis_radius_m),
            pelvis_z: f(0.2 * self.kidney_semi.z),
            pyramids,
            n_pyramids: self.pyramids.len().min(MAX_PYRAMIDS),
            pyramid_r2: f(self.pyramid_radius_m * self.pyramid_radius_m),
        }
    }

    /// The tissue at `apex + dir * ranges[k]` for every `k` into `out[k]`
    /// (equal to [`Phantom::sample_with_shift`] at each point), for a scan
    /// line of the renderer. (For many calls along one line, and many lines
    /// of one image, [`Phantom::classifier`] and [`Classifier::scan_line`] do
    /// the per-image and per-line work once.)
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
        self.classifier(shift_x)
            .scan_line(apex, dir)
            .sample(ranges, out);
    }
}

impl<'a> Classifier<'a> {
    /// The line `apex + dir * r` prepared for [`ScanLine::sample`]: where
    /// along it the kidney and each pyramid can be.
    #[inline(always)]
    pub fn scan_line(&self, apex: &Point3<f64>, dir: &Vector3<f64>) -> ScanLine<'_> {
        let (ph, shift_x) = (self.phantom, self.shift_x);
        // Ranges of r where the line can be inside the kidney and inside each
        // pyramid: the line is affine in kidney-local coordinates, so each is
        // a quadratic in r. Widened (1e-4 of rho^2 and 10 um of range, far
        // more than the ~3e-6 of rho^2 single precision can be off by) so
        // that rounding can never make the per-point test disagree: outside
        // them the kidney (or pyramid) tests are skipped.
        const WIDEN: f64 = 1e-4;
        const WIDEN_R: f64 = 1e-5;
        let c = ph.kidney_centre0 + Vector3::new(shift_x, 0.0, 0.0);
        let u0 = ph.kidney_rot_inv * (apex.coords - c);
        let ud = ph.kidney_rot_inv * dir;
        let interval = |qa: f64, qb: f64, qc: f64| {
            let disc = qb * qb - qa * qc;
            if disc > 0.0 && qa > 0.0 {
                let sq = disc.sqrt();
                ((-qb - sq) / qa - WIDEN_R, (-qb + sq) / qa + WIDEN_R)
            } else {
                (f64::INFINITY, f64::NEG_INFINITY)
            }
        };
        let w = &ph.kidney_inv_semi2;
        let kidney_r = interval(
            ud.component_mul(&ud).dot(w),
            u0.component_mul(&ud).dot(w),
            u0.component_mul(&u0).dot(w) - (1.0 + WIDEN),
        );
        let r2p = ph.pyramid_radius_m * ph.pyramid_radius_m * (1.0 + WIDEN);
        let mut pyramid_r = [(f64::INFINITY, f64::NEG_INFINITY); MAX_PYRAMIDS];
        let mut pyramids = 0u32;
        if kidney_r.0 <= kidney_r.1 {
            for (j, py) in ph.pyramids.iter().enumerate().take(MAX_PYRAMIDS) {
                let o = u0 - py;
                pyramid_r[j] = interval(ud.dot(&ud), o.dot(&ud), o.dot(&o) - r2p);
                if pyramid_r[j].0 <= pyramid_r[j].1 {
                    pyramids |= 1 << j;
                }
            }
        }
        let f3 = |v: &Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
        ScanLine {
            classifier: self,
            apex: *apex,
            dir: *dir,
            kidney_r,
            pyramid_r,
            pyramids,
            apex32: f3(&apex.coords),
            dir32: f3(dir),
            kidney_apex: f3(&u0),
            kidney_dir: f3(&ud),
        }
    }

    /// The kidney parts at the points `(x[k], y[k], z[k])` (world) of the
    /// spans in `work`: where `reg[k]` is a region below the wall outside the
    /// kidney (liver, deep muscle, perirenal fat) and the point lies in the
    /// kidney, `reg[k]` becomes its kidney region (`R_CAPSULE..`).
    /// Branch-free over each span (the loops vectorise); kidney-local
    /// coordinates (for the sinus texture) go to `ux, uy, uz`.
    #[inline(always)]
    fn kidney_chunk(
        &self,
        (x, y, z): (&[f32; CHUNK], &[f32; CHUNK], &[f32; CHUNK]),
        work: &KidneyWork,
        reg: &mut [i32; CHUNK],
        (ux, uy, uz): (&mut [f32; CHUNK], &mut [f32; CHUNK], &mut [f32; CHUNK]),
    ) {
        let (lo, hi) = lane_blocks(work.kidney.0, work.kidney.1);
        let c = self.kidney_centre;
        let m = &self.kidney_rot_inv;
        let w = self.kidney_inv_semi2;
        let si = self.sinus_inv;
        let mut kr = [R_COUNT; CHUNK];
        for k in lo..hi {
            let (rx, ry, rz) = (x[k] - c[0], y[k] - c[1], z[k] - c[2]);
            let a = m[0][0] * rx + m[0][1] * ry + m[0][2] * rz;
            let b = m[1][0] * rx + m[1][1] * ry + m[1][2] * rz;
            let cc = m[2][0] * rx + m[2][1] * ry + m[2][2] * rz;
            let rho2 = a * a * w[0] + b * b * w[1] + cc * cc * w[2];
            let (sx, sy, sz) = (a * si[0], b * si[1], cc * si[2]);
            let in_sinus = (sx * sx + sy * sy + sz * sz < 1.0)
                // The sinus opens medially (local -z, deep) at the hilum.
                | ((cc < 0.0) & (sx.abs() < 0.35) & (sy.abs() < 0.6));
            // Renal pelvis / vein: fluid tube from the centre to the hilum.
            let blood = (cc < self.pelvis_z) & (a * a + b * b < self.pelvis2);
            let mut r = R_CORTEX;
            if in_sinus {
                r = if blood { R_BLOOD } else { R_SINUS };
            }
            if rho2 > self.capsule_inner2 {
                r = R_CAPSULE;
            }
            if rho2 > 1.0 {
                r = R_COUNT;
            }
            kr[k] = r;
            ux[k] = a;
            uy[k] = b;
            uz[k] = cc;
        }
        // Medullary pyramids, each over the samples that may lie in it.
        for (p, &(plo, phi)) in self.pyramids[..self.n_pyramids].iter().zip(&work.pyramids) {
            let (plo, phi) = lane_blocks(plo, phi);
            for k in plo..phi {
                let (da, db, dc) = (ux[k] - p[0], uy[k] - p[1], uz[k] - p[2]);
                let inside = da * da + db * db + dc * dc < self.pyramid_r2;
                if inside && kr[k] == R_CORTEX {
                    kr[k] = R_MEDULLA;
                }
            }
        }
        for k in lo..hi {
            let below_wall = (R_LIVER..=R_PERIRENAL).contains(&reg[k]);
            if kr[k] != R_COUNT && below_wall {
                reg[k] = kr[k];
            }
        }
    }

    /// The tissue at the points `(x[k], y[k], z[k])` into `out[k]`
    /// (`work`: the samples the kidney tests run on, as in
    /// [`Classifier::kidney_chunk`]). The layers, ribs, liver and kidney are
    /// told apart in branch-free passes over all points (plain slice loops
    /// that vectorise), then the texture terms over the run of samples of
    /// each texture at once. The result of a point does not depend on the
    /// others.
    #[inline(always)]
    fn classify_chunk(
        &self,
        (x, y, z): (&[f64; CHUNK], &[f64; CHUNK], &[f64; CHUNK]),
        work: &KidneyWork,
        out: &mut [TissueSample],
    ) {
        // Every pass runs over whole blocks of 8 lanes (the padding past
        // `out.len()` is computed and dropped): no scalar remainder loops.
        let n = out.len().min(CHUNK);
        let x32 = x.map(|v| v as f32);
        let y32 = y.map(|v| v as f32);
        let z32 = z.map(|v| v as f32);
        // Depth below the skin straight above each point.
        let mut d32 = [0.0f32; CHUNK];
        for k in 0..CHUNK {
            d32[k] = self.depth_below_skin(x32[k], y32[k], z32[k]);
        }
        let mut reg = [R_AIR; CHUNK];
        let mut ux = [0.0f32; CHUNK];
        let mut uy = [0.0f32; CHUNK];
        let mut uz = [0.0f32; CHUNK];
        let mut table = REGION_TABLE;
        if let Some(t) = self.homogeneous {
            table[R_HOMOG as usize].0 = t;
            for k in 0..CHUNK {
                reg[k] = if d32[k] < 0.0 { R_AIR } else { R_HOMOG };
            }
        } else {
            // Later tests take precedence (skin over bone over fat ...).
            for k in 0..CHUNK {
                let (px, dk) = (x32[k], d32[k]);
                let mut c = R_PERIRENAL;
                if dk > self.deep_muscle_depth {
                    c = R_DEEP;
                }
                // Liver: a wedge whose inferior tip points caudally.
                if px - self.liver_x > self.liver_slope * (dk - self.liver_tip_depth).abs()
                    && dk < self.liver_end
                {
                    c = R_LIVER;
                }
                if dk < self.wall {
                    c = R_WALL;
                }
                if dk < self.fat_end {
                    c = R_FAT;
                }
                if dk < self.dermis {
                    c = R_SKIN;
                }
                if dk < 0.0 {
                    c = R_AIR;
                }
                reg[k] = c;
            }
            // Ribs (under the skin, over the rest), where any point is shallow enough.
            if d32[..n].iter().any(|&dk| dk < self.rib_reach) {
                for k in 0..CHUNK {
                    let (px, py, dk) = (x32[k], y32[k], d32[k]);
                    let mut bone = false;
                    for j in 0..4 {
                        let dx = px - (self.rib_x[j] + self.rib_dxdy[j] * py);
                        let dd = dk - self.rib_depth[j];
                        bone |= dx * dx + dd * dd < self.rib_r2[j];
                    }
                    if bone && dk < self.rib_reach && dk >= self.dermis {
                        reg[k] = R_BONE;
                    }
                }
            }
            // The kidney lies below the wall, in front of liver and the rest.
            if work.kidney.0 < work.kidney.1.min(n) {
                self.kidney_chunk(
                    (&x32, &y32, &z32),
                    work,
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
            Some(lane_blocks(lo, hi + 1))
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
            let sp = self.septa_phase;
            for k in a..b {
                let (px, py) = (x32[k], y32[k]);
                let wav = 0.0025 * fast_sin(px * 60.0 + sp[0]) * fast_sin(py * 45.0 + sp[1])
                    + 0.0012 * fast_sin(px * 150.0 + sp[2])
                    + 0.0008 * fast_sin(py * 170.0 + sp[3]);
                // Offset keeps s positive in the fat (d >= dermis, |wav| < 4.5 mm);
                // elsewhere the value is not used.
                let s = ((d32[k] + wav) * self.inv_septa_spacing + 16.0).max(0.0);
                tex[k] = s - floor_pos(s);
            }
            for k in a..b {
                reg[k] = if reg[k] == R_FAT && tex[k] < SEPTUM_FRACTION {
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
}

/// One scan line through a [`Phantom`], from [`Classifier::scan_line`].
#[derive(Clone, Debug)]
pub struct ScanLine<'c> {
    pub(super) classifier: &'c Classifier<'c>,
    apex: Point3<f64>,
    dir: Vector3<f64>,
    /// Ranges along the line that can be inside the kidney, and inside each
    /// pyramid (bit `j` of `pyramids` set where pyramid `j`'s is not empty).
    kidney_r: (f64, f64),
    pyramid_r: [(f64, f64); MAX_PYRAMIDS],
    pyramids: u32,
    /// The line in single precision: apex and direction in `world`, and in
    /// kidney-local coordinates (`u = kidney_apex + kidney_dir * r`).
    pub(super) apex32: [f32; 3],
    pub(super) dir32: [f32; 3],
    pub(super) kidney_apex: [f32; 3],
    pub(super) kidney_dir: [f32; 3],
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
            let mut r = [0.0f64; CHUNK];
            match <&[f64; CHUNK]>::try_from(rs) {
                // (A whole chunk: a copy of constant length, not a memmove call.)
                Ok(whole) => r = *whole,
                Err(_) => r[..n].copy_from_slice(rs),
            }
            for k in 0..CHUNK {
                // The same operations as `apex + dir * r`.
                x[k] = apex.x + dir.x * r[k];
                y[k] = apex.y + dir.y * r[k];
                z[k] = apex.z + dir.z * r[k];
            }
            // The samples (first to last) whose range lies in an interval.
            let span = |(r_in, r_out): (f64, f64)| {
                let inside = |r: &f64| *r >= r_in && *r <= r_out;
                match rs.iter().position(inside) {
                    Some(lo) => (lo, rs.iter().rposition(inside).unwrap_or(lo) + 1),
                    None => (0, 0),
                }
            };
            let mut work = KidneyWork {
                kidney: span(self.kidney_r),
                pyramids: [(0, 0); MAX_PYRAMIDS],
            };
            if work.kidney.0 < work.kidney.1 {
                let mut a = self.pyramids;
                while a != 0 {
                    let j = a.trailing_zeros() as usize;
                    a &= a - 1;
                    let (lo, hi) = span(self.pyramid_r[j]);
                    work.pyramids[j] = (lo.max(work.kidney.0), hi.min(work.kidney.1));
                }
            }
            self.classifier
                .classify_chunk((&x, &y, &z), &work, &mut os[..n]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::fast_sin;
    use crate::phantom::{Breathing, Phantom, Tissue, TissueSample};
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
