//! The surfaces the tissues meet on (skin, ribs, kidney outline, pyramids,
//! sinus, liver), in double and in single precision side by side.
//!
//! Both exist because they serve different callers with different numbers.
//! The `f64` forms on [`Phantom`] ([`Phantom::skin_height`],
//! [`Phantom::skin_normal`], [`Phantom::skin_signed_distance`],
//! [`Phantom::interface_normal`]) are what the contact model, the env, the
//! sonographer and the ground truth use; the `f32` forms (the classifier's
//! depth below the skin, [`ScanLine::interface_cos`]) run at every sample and
//! interface of the renderer, in 8-lane blocks, from the reciprocals the
//! classifier precomputes (`y * (1 / a)` for `y / a`) and without normalising
//! a normal (`|n . d|` directly). One generic implementation would have to
//! pick one sequence of operations: `y / a` and `y * (1 / a)` differ in the
//! last bit for about a quarter of the inputs in `f64` (a third in `f32`), and
//! computing in `f64` and casting changes the `f32` bits too (and halves the
//! lanes). Either way the images, the contact and everything recorded from
//! them would change, which tests and the Rust = Python comparison take bit
//! for bit; so each keeps its own arithmetic, the [`Surface`] dispatch is
//! shared, and `interface_cos_matches_the_interface_normal` keeps the two in
//! agreement (to 1e-3 in `|cos|`).

use nalgebra::{Point3, Vector3};

use super::classify::{Classifier, ScanLine};
use super::{Anatomy, Phantom, Tissue, TISSUE_COUNT};

/// The surface an interface between two tissues lies on (one case each of
/// [`Phantom::interface_normal`] and [`ScanLine::interface_cos`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Surface {
    Skin,
    Rib,
    KidneyOuter,
    Pyramid,
    Sinus,
    Liver,
}

/// [`Surface`] of the interface between tissues `a` and `b`.
const fn surface_between(a: Tissue, b: Tissue) -> Surface {
    const fn has(a: Tissue, b: Tissue, t: Tissue) -> bool {
        a as usize == t as usize || b as usize == t as usize
    }
    const fn kidney(t: Tissue) -> bool {
        matches!(
            t,
            Tissue::Capsule | Tissue::Cortex | Tissue::Medulla | Tissue::Sinus | Tissue::Blood
        )
    }
    if has(a, b, Tissue::Bone) {
        Surface::Rib
    } else if kidney(a) != kidney(b) || has(a, b, Tissue::Capsule) {
        Surface::KidneyOuter
    } else if has(a, b, Tissue::Medulla) {
        Surface::Pyramid
    } else if has(a, b, Tissue::Sinus) || has(a, b, Tissue::Blood) {
        Surface::Sinus
    } else if has(a, b, Tissue::Liver) {
        Surface::Liver
    } else {
        Surface::Skin
    }
}

/// `SURFACE[a * TISSUE_COUNT + b]`: [`surface_between`] of every pair.
const SURFACE: [Surface; TISSUE_COUNT * TISSUE_COUNT] = {
    let mut t = [Surface::Skin; TISSUE_COUNT * TISSUE_COUNT];
    let mut i = 0;
    while i < TISSUE_COUNT {
        let mut j = 0;
        while j < TISSUE_COUNT {
            t[i * TISSUE_COUNT + j] = surface_between(Tissue::ALL[i], Tissue::ALL[j]);
            j += 1;
        }
        i += 1;
    }
    t
};

/// `|a . b| / |b|`, or `fallback` where `b` is (numerically) zero.
#[inline(always)]
fn abs_cos(a: [f32; 3], b: [f32; 3], fallback: f32) -> f32 {
    let n2 = b[0] * b[0] + b[1] * b[1] + b[2] * b[2];
    if n2 > 1e-24 {
        (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).abs() / n2.sqrt()
    } else {
        fallback
    }
}

/// Double precision: the skin and the interface normals of the model.
impl Phantom {
    /// World z of the skin above (x, y), metres.
    #[inline]
    pub fn skin_height(&self, x: f64, y: f64) -> f64 {
        let u = (y / self.skin_a).clamp(-0.98, 0.98);
        self.skin_z0 + self.skin_b * (1.0 - u * u).sqrt() + self.skin_slope_x * x
    }

    /// Outward unit normal of the skin above (x, y), `world`.
    #[inline]
    pub fn skin_normal(&self, _x: f64, y: f64) -> Vector3<f64> {
        let u = (y / self.skin_a).clamp(-0.98, 0.98);
        let dh_dy = -self.skin_b * u / (self.skin_a * (1.0 - u * u).sqrt());
        let inv_norm = 1.0 / (self.skin_slope_x * self.skin_slope_x + dh_dy * dh_dy + 1.0).sqrt();
        Vector3::new(-self.skin_slope_x, -dh_dy, 1.0) * inv_norm
    }

    /// Signed distance of `p` (world) from the skin: positive outside (air),
    /// negative inside. First order in the distance (exact for a plane; the
    /// skin's radii of curvature are > 0.2 m, so it is within 1 % for |d| < 2 cm).
    pub fn skin_signed_distance(&self, p: &Point3<f64>) -> f64 {
        let n = self.skin_normal(p.x, p.y);
        (p.z - self.skin_height(p.x, p.y)) * n.z
    }

    /// Unit normal (world, either orientation) of the interface between
    /// tissues `a` and `b` at `p`, used for the incidence-angle falloff of
    /// specular reflection.
    #[inline]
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
        let surface = surface_between(a, b);
        if surface == Surface::Rib {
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
        if surface == Surface::KidneyOuter {
            let g = u.component_mul(&self.kidney_inv_semi2);
            return (self.kidney_rot * g)
                .try_normalize(1e-12)
                .unwrap_or_else(Vector3::z);
        }
        if surface == Surface::Pyramid {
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
        if surface == Surface::Sinus {
            let s = self.kidney_semi.component_mul(&self.sinus_frac);
            let g = u.component_div(&s.component_mul(&s));
            return (self.kidney_rot * g)
                .try_normalize(1e-12)
                .unwrap_or_else(Vector3::z);
        }
        if surface == Surface::Liver {
            let d = self.skin_height(p.x, p.y) - p.z;
            let sgn = if d > self.liver_tip_depth { 1.0 } else { -1.0 };
            return Vector3::new(1.0, 0.0, self.liver_slope * sgn).normalize();
        }
        skin_n()
    }
}

/// Single precision: the classifier's depth below the skin, and the renderer's
/// incidence cosine along one scan line.
impl Classifier<'_> {
    /// `y / a` of the skin's elliptic profile at lateral position `y`,
    /// clamped as [`Phantom::skin_height`] clamps it.
    #[inline(always)]
    pub(super) fn skin_u(&self, y: f32) -> f32 {
        (y * self.inv_skin_a).clamp(-0.98, 0.98)
    }

    /// Depth of `(x, y, z)` (world) below the skin straight above it.
    #[inline(always)]
    pub(super) fn depth_below_skin(&self, x: f32, y: f32, z: f32) -> f32 {
        let u = self.skin_u(y);
        self.skin_z0 + self.skin_b * (1.0 - u * u).sqrt() + self.skin_slope_x * x - z
    }
}

impl ScanLine<'_> {
    /// `|cos|` of the angle between the line and the interface between
    /// tissues `a` and `b` at range `r`: `|Phantom::interface_normal . dir|`
    /// computed in single precision from the line's own frames (the
    /// renderer asks for it at every interface, ~2 000 per image).
    #[inline]
    pub fn interface_cos(&self, r: f64, a: Tissue, b: Tissue) -> f32 {
        let c = &self.classifier;
        let r = r as f32;
        let d = self.dir32;
        let p: [f32; 3] = std::array::from_fn(|i| self.apex32[i] + d[i] * r);
        // The fallback of every degenerate normal is +z.
        let fallback = d[2].abs();
        let skin = || {
            // n ~ (-s, -h', 1) with h' = -K u / sqrt(Q), K = b / a, Q = 1 - u^2:
            // |n . d| = |A sqrt(Q) + B| / sqrt(N) with A = dz - s dx,
            // B = K u dy, N = (s^2 + 1) Q + K^2 u^2 (two square roots that
            // do not wait for each other, one division).
            let u = c.skin_u(p[1]);
            let k = c.skin_b * c.inv_skin_a;
            let s = c.skin_slope_x;
            let q = 1.0 - u * u;
            let a = d[2] - s * d[0];
            let b = k * u * d[1];
            let n = (s * s + 1.0) * q + k * k * u * u;
            (a * q.sqrt() + b).abs() / n.sqrt()
        };
        if c.homogeneous.is_some() {
            return skin();
        }
        let surface = SURFACE[a.index() * TISSUE_COUNT + b.index()];
        if surface == Surface::Rib {
            // Nearest rib: radial direction in the (x, depth) plane.
            let depth = c.depth_below_skin(p[0], p[1], p[2]);
            let mut best = (f32::INFINITY, [0.0f32, 0.0, 1.0]);
            for j in 0..c.n_ribs {
                let dx = p[0] - (c.rib_x[j] + c.rib_dxdy[j] * p[1]);
                let dd = depth - c.rib_depth[j];
                let r2 = dx * dx + dd * dd;
                if r2 < best.0 {
                    best = (r2, [dx, 0.0, -dd]);
                }
            }
            return abs_cos(d, best.1, fallback);
        }
        let u: [f32; 3] = std::array::from_fn(|i| self.kidney_apex[i] + self.kidney_dir[i] * r);
        let ud = self.kidney_dir;
        if surface == Surface::KidneyOuter {
            let w = c.kidney_inv_semi2;
            return abs_cos(ud, [u[0] * w[0], u[1] * w[1], u[2] * w[2]], fallback);
        }
        if surface == Surface::Pyramid {
            let mut best = (f32::INFINITY, [0.0f32; 3]);
            for py in &c.pyramids[..c.n_pyramids] {
                let v = [u[0] - py[0], u[1] - py[1], u[2] - py[2]];
                let d2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
                if d2 < best.0 {
                    best = (d2, v);
                }
            }
            return abs_cos(ud, best.1, fallback);
        }
        if surface == Surface::Sinus {
            let s = c.sinus_inv;
            return abs_cos(
                ud,
                [u[0] * s[0] * s[0], u[1] * s[1] * s[1], u[2] * s[2] * s[2]],
                fallback,
            );
        }
        if surface == Surface::Liver {
            let depth = c.depth_below_skin(p[0], p[1], p[2]);
            let sgn = if depth > c.liver_tip_depth { 1.0 } else { -1.0 };
            return abs_cos(d, [1.0, 0.0, c.liver_slope * sgn], fallback);
        }
        skin()
    }
}

#[cfg(test)]
mod tests {
    use crate::phantom::{Breathing, Phantom, Tissue};
    use nalgebra::{Point3, Vector3};

    #[test]
    fn interface_cos_matches_the_interface_normal() {
        // Every interface along fans of lines through the anatomy, of every
        // kind (layers, septa, ribs, liver, capsule, pyramids, sinus).
        let mut kinds = std::collections::HashSet::new();
        for seed in [0u64, 7, 31] {
            let p = Phantom::from_seed(seed, Breathing::new(0.015, 4.0).unwrap());
            let c = p.kidney_centre(0.0);
            let rib = p.ribs()[0];
            let ranges: Vec<f64> = (0..2000).map(|k| 0.05 + k as f64 * 0.0001).collect();
            let mut out = vec![p.sample(&Point3::origin(), 0.0); ranges.len()];
            for i in 0..60 {
                let a = (i as f64 - 30.0) * 0.012;
                let dir = Vector3::new(a.sin(), 0.2 * a.cos() * a, -1.0).normalize();
                // Half the lines over the kidney, half over the first rib.
                let x = if i % 2 == 0 { c.x } else { rib.x_at(c.y) };
                let top = p.skin_height(x, c.y) + 0.01;
                let apex = Point3::new(x - 0.02 + i as f64 * 0.0007, c.y, top + 0.05);
                let shift = p.breathing_offset(i as f64 * 0.37).x;
                let classifier = p.classifier(shift);
                let line = classifier.scan_line(&apex, &dir);
                line.sample(&ranges, &mut out);
                for k in 1..ranges.len() {
                    let (ta, tb) = (out[k - 1].tissue, out[k].tissue);
                    if ta == tb {
                        continue;
                    }
                    let q = apex + dir * ranges[k];
                    let want = p.interface_normal(&q, shift, ta, tb).dot(&dir).abs() as f32;
                    let got = line.interface_cos(ranges[k], ta, tb);
                    assert!(
                        (got - want).abs() < 1e-3,
                        "seed {seed} line {i} {ta:?}/{tb:?}: {got} vs {want}"
                    );
                    kinds.insert((ta.min(tb), ta.max(tb)));
                }
            }
        }
        for t in [
            Tissue::Septum,
            Tissue::Bone,
            Tissue::Liver,
            Tissue::Capsule,
            Tissue::Medulla,
            Tissue::Sinus,
        ] {
            assert!(
                kinds.iter().any(|&(a, b)| a == t || b == t),
                "no interface of {t:?} tested: {kinds:?}"
            );
        }
    }
}
