//! The scatterer field: complex Gaussian amplitudes on a periodic 3-D lattice
//! fixed in phantom coordinates, interpolated trilinearly.
//!
//! Many sub-resolution scatterers per resolution cell sum to a circular
//! complex Gaussian echo (Goodman, "Speckle Phenomena in Optics", 2007,
//! ch. 2), so the lattice stores that sum directly. Interpolation keeps the
//! field continuous in space, so a small probe motion samples almost the same
//! values (correlated images) and a large one samples independent ones. The
//! interpolated value is divided by the RMS of the interpolation weights so
//! that its variance is 1 everywhere, not only at lattice nodes: otherwise the
//! envelope would be a mixture of Rayleigh laws with a lattice-periodic scale.
//!
//! One lattice serves every phantom (built once per process); each phantom
//! reads it at its own seeded offset. The period (128 x 0.8 mm = 10.2 cm
//! along each axis) is larger than anything a single organ shows.

use std::sync::OnceLock;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Lattice nodes per axis (power of two: wrapping is a mask).
pub const LATTICE_N: usize = 128;
/// Node spacing, metres. It must not be finer than the lateral spacing of
/// scan lines at depth (1.4 mm at 16 cm with 160 lines) by much, or lines
/// would sample unrelated values and a 1 mm move would decorrelate the image;
/// 0.8 mm also sets the axial speckle size near the textbook 0.5-1 mm.
pub const LATTICE_SPACING_M: f64 = 0.0008;

const MASK: usize = LATTICE_N - 1;
/// Quantisation scale of the stored i8 values (standard deviation 32 levels).
const QUANT: f32 = 32.0;

/// Spreads the 7 low bits of `v` to every third bit (Morton order).
const fn spread3(v: usize) -> u32 {
    let mut out = 0u32;
    let mut b = 0;
    while b < 7 {
        out |= (((v >> b) & 1) as u32) << (3 * b);
        b += 1;
    }
    out
}

/// `SPREAD[i]` = bits of i interleaved for Morton indexing.
const SPREAD: [u32; LATTICE_N] = {
    let mut t = [0u32; LATTICE_N];
    let mut i = 0;
    while i < LATTICE_N {
        t[i] = spread3(i);
        i += 1;
    }
    t
};

/// Added to lattice coordinates so that truncation is flooring (a multiple
/// of the period, so the field is unchanged).
const POSITIVE_SHIFT: f64 = (LATTICE_N * 8192) as f64;
/// The same for the single-precision path, whose coordinates the caller keeps
/// within +-`F32_COORD_LIMIT` of zero.
const POSITIVE_SHIFT_F32: f32 = (LATTICE_N * 8) as f32;
/// Largest magnitude of a lattice coordinate [`ScattererField::sample_f32`]
/// accepts (beyond it the shift above no longer makes truncation a floor).
pub const F32_COORD_LIMIT: f32 = (LATTICE_N * 7) as f32;
/// Nodes per axis of the padded storage: one extra plane repeats the first,
/// so the 8 corners of every cell sit at fixed offsets from its first corner.
const P: usize = LATTICE_N + 1;
/// Offsets of the 8 cell corners from corner (0, 0, 0) in the padded storage.
const CORNER: [usize; 8] = [0, 1, P, P + 1, P * P, P * P + 1, P * P + P, P * P + P + 1];

/// The periodic complex Gaussian lattice.
pub struct ScattererField {
    /// Interleaved (re, im) per node, node (ix, iy, iz) at `(iz P + iy) P + ix`
    /// for indices 0..=LATTICE_N (index LATTICE_N repeats 0): a cell's corners
    /// are then one base index plus constants, with no wrapping or Morton
    /// tables in the inner loop (the renderer reads 16 corners per sample).
    values: Vec<[i8; 2]>,
}

impl ScattererField {
    /// Builds the lattice from a fixed seed (identical in every process).
    fn build() -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(0x7370_6563_6b6c_6521);
        let n = LATTICE_N * LATTICE_N * LATTICE_N;
        // Generation order is the Morton order of the node (the layout of
        // earlier versions), so every node keeps its value.
        let mut morton = Vec::with_capacity(n);
        // Box-Muller: each pair of uniforms gives one complex Gaussian with
        // unit variance per component (the scale cancels in the renderer).
        for _ in 0..n {
            let u1: f32 = 1.0 - rng.random::<f32>();
            let u2: f32 = rng.random::<f32>();
            let r = (-2.0 * u1.ln()).sqrt();
            let (s, c) = (std::f32::consts::TAU * u2).sin_cos();
            let q = |v: f32| (v * QUANT).round().clamp(-127.0, 127.0) as i8;
            morton.push([q(r * c), q(r * s)]);
        }
        let mut values = vec![[0i8; 2]; P * P * P];
        for iz in 0..P {
            for iy in 0..P {
                for ix in 0..P {
                    let m = SPREAD[ix & MASK] | SPREAD[iy & MASK] << 1 | SPREAD[iz & MASK] << 2;
                    values[(iz * P + iy) * P + ix] = morton[m as usize];
                }
            }
        }
        Self { values }
    }

    /// The process-wide lattice.
    pub fn global() -> &'static ScattererField {
        static FIELD: OnceLock<ScattererField> = OnceLock::new();
        FIELD.get_or_init(Self::build)
    }

    /// Raw node value (re, im) by node number (any `usize`, wrapped to the
    /// `LATTICE_N^3` distinct nodes), unit variance per component (used as a
    /// table of independent Gaussian pairs).
    #[inline]
    pub fn node(&self, index: usize) -> [f32; 2] {
        const BITS: u32 = LATTICE_N.trailing_zeros();
        let ix = index & MASK;
        let iy = (index >> BITS) & MASK;
        let iz = (index >> (2 * BITS)) & MASK;
        let v = self.values[(iz * P + iy) * P + ix];
        [v[0] as f32 / QUANT, v[1] as f32 / QUANT]
    }

    /// Trilinear interpolation in cell `(ix, iy, iz)` (each in 0..LATTICE_N)
    /// at fractions `t`, normalised to unit variance per component.
    #[inline(always)]
    fn interpolate(&self, ix: usize, iy: usize, iz: usize, tx: f32, ty: f32, tz: f32) -> [f32; 2] {
        let base = (iz * P + iy) * P + ix;
        // One bounds check for the whole cell.
        let cell = &self.values[base..base + CORNER[7] + 1];
        let at = |c: usize| {
            let e = cell[CORNER[c]];
            [e[0] as f32, e[1] as f32]
        };
        let lerp =
            |a: [f32; 2], b: [f32; 2], t: f32| [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t];
        let c00 = lerp(at(0), at(1), tx);
        let c10 = lerp(at(2), at(3), tx);
        let c01 = lerp(at(4), at(5), tx);
        let c11 = lerp(at(6), at(7), tx);
        let c0 = lerp(c00, c10, ty);
        let c1 = lerp(c01, c11, ty);
        let c = lerp(c0, c1, tz);
        let w2 = |t: f32| t * t + (1.0 - t) * (1.0 - t);
        let norm = 1.0 / (QUANT * (w2(tx) * w2(ty) * w2(tz)).sqrt());
        [c[0] * norm, c[1] * norm]
    }

    /// Field at continuous lattice coordinates `g` (metres / spacing, any
    /// sign), normalised to unit variance per component.
    #[inline]
    pub fn sample(&self, g: [f64; 3]) -> [f32; 2] {
        let gx = g[0] + POSITIVE_SHIFT;
        let gy = g[1] + POSITIVE_SHIFT;
        let gz = g[2] + POSITIVE_SHIFT;
        let ix = gx as i64;
        let iy = gy as i64;
        let iz = gz as i64;
        let tx = (gx - ix as f64) as f32;
        let ty = (gy - iy as f64) as f32;
        let tz = (gz - iz as f64) as f32;
        self.interpolate(
            ix as usize & MASK,
            iy as usize & MASK,
            iz as usize & MASK,
            tx,
            ty,
            tz,
        )
    }

    /// As [`ScattererField::sample`] in single precision, for coordinates
    /// within +-[`F32_COORD_LIMIT`] (the renderer reduces each scan line's
    /// origin modulo the period, so its samples stay within a few hundred).
    #[inline(always)]
    pub fn sample_f32(&self, g: [f32; 3]) -> [f32; 2] {
        let gx = g[0] + POSITIVE_SHIFT_F32;
        let gy = g[1] + POSITIVE_SHIFT_F32;
        let gz = g[2] + POSITIVE_SHIFT_F32;
        let ix = gx as i32;
        let iy = gy as i32;
        let iz = gz as i32;
        self.interpolate(
            ix as usize & MASK,
            iy as usize & MASK,
            iz as usize & MASK,
            gx - ix as f32,
            gy - iy as f32,
            gz - iz as f32,
        )
    }
}

/// Correlation of the normalised interpolated field between two points `u`
/// lattice spacings apart along one axis, averaged over positions: for linear
/// interpolation of white noise it is the B-spline autocorrelation
/// (2/3 - u^2 + |u|^3 / 2) / (2/3) for |u| <= 1 and (2 - |u|)^3 / 4 for
/// 1 < |u| <= 2 (Unser et al., IEEE TSP 41, 1993: B-spline signal processing).
pub fn field_correlation(u: f64) -> f64 {
    let a = u.abs();
    if a <= 1.0 {
        (2.0 / 3.0 - a * a + a * a * a / 2.0) * 1.5
    } else if a <= 2.0 {
        (2.0 - a).powi(3) / 4.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_has_unit_variance_between_nodes() {
        let f = ScattererField::global();
        let mut acc = 0.0f64;
        let n = 20_000;
        for i in 0..n {
            let g = [
                i as f64 * 0.37 + 0.5,
                i as f64 * 0.11 + 0.5,
                3.5 + (i % 97) as f64,
            ];
            let s = f.sample(g);
            acc += (s[0] * s[0] + s[1] * s[1]) as f64;
        }
        let var = acc / n as f64;
        assert!(
            (var - 2.0).abs() < 0.1,
            "E|s|^2 = {var}, expected 2 (unit per component)"
        );
    }

    #[test]
    fn single_precision_sample_matches_double() {
        let f = ScattererField::global();
        for i in 0..2000 {
            let g = [
                i as f64 * 0.173 - 150.0,
                i as f64 * 0.051 + 3.3,
                300.0 - i as f64 * 0.29,
            ];
            let a = f.sample(g);
            let b = f.sample_f32([g[0] as f32, g[1] as f32, g[2] as f32]);
            assert!(
                (a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3,
                "at {g:?}: {a:?} vs {b:?}"
            );
        }
    }

    #[test]
    fn nodes_cover_the_lattice_once() {
        // Node numbers 0..N^3 are distinct nodes: their values are not periodic
        // with a short stride (a wrapped padding plane would repeat values).
        let f = ScattererField::global();
        let n = LATTICE_N * LATTICE_N * LATTICE_N;
        assert_eq!(f.node(5), f.node(5 + n));
        let mut same = 0;
        for i in 0..n / 64 {
            if f.node(i * 64) == f.node(i * 64 + LATTICE_N) {
                same += 1;
            }
        }
        assert!(same < n / 64 / 50, "{same} repeated node values");
    }

    #[test]
    fn field_is_continuous_and_periodic() {
        let f = ScattererField::global();
        let a = f.sample([10.3, 20.7, 5.2]);
        let b = f.sample([10.3001, 20.7, 5.2]);
        assert!((a[0] - b[0]).abs() < 0.01 && (a[1] - b[1]).abs() < 0.01);
        let c = f.sample([10.3 + LATTICE_N as f64, 20.7 - LATTICE_N as f64, 5.2]);
        assert!((a[0] - c[0]).abs() < 1e-4 && (a[1] - c[1]).abs() < 1e-4);
    }

    #[test]
    fn correlation_model_is_one_at_zero_and_vanishes_at_two() {
        assert!((field_correlation(0.0) - 1.0).abs() < 1e-12);
        assert!(field_correlation(2.0).abs() < 1e-12);
        assert!((field_correlation(1.0) - 0.25).abs() < 1e-12);
    }
}
