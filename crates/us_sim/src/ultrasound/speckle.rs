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

/// The periodic complex Gaussian lattice.
pub struct ScattererField {
    /// Interleaved (re, im) per node, in Morton (Z-curve) order so that the 8
    /// corners of a cell mostly share one 64-byte cache line.
    values: Vec<[i8; 2]>,
}

impl ScattererField {
    /// Builds the lattice from a fixed seed (identical in every process).
    fn build() -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(0x7370_6563_6b6c_6521);
        let n = LATTICE_N * LATTICE_N * LATTICE_N;
        let mut values = Vec::with_capacity(n);
        // Box-Muller: each pair of uniforms gives one complex Gaussian with
        // unit variance per component (the scale cancels in the renderer).
        for _ in 0..n {
            let u1: f32 = 1.0 - rng.random::<f32>();
            let u2: f32 = rng.random::<f32>();
            let r = (-2.0 * u1.ln()).sqrt();
            let (s, c) = (std::f32::consts::TAU * u2).sin_cos();
            let q = |v: f32| (v * QUANT).round().clamp(-127.0, 127.0) as i8;
            values.push([q(r * c), q(r * s)]);
        }
        Self { values }
    }

    /// The process-wide lattice.
    pub fn global() -> &'static ScattererField {
        static FIELD: OnceLock<ScattererField> = OnceLock::new();
        FIELD.get_or_init(Self::build)
    }

    /// Raw node value (re, im) by storage index, unit variance per component
    /// (used as a table of independent Gaussian pairs).
    #[inline]
    pub fn node(&self, index: usize) -> [f32; 2] {
        let v = self.values[index & (LATTICE_N * LATTICE_N * LATTICE_N - 1)];
        [v[0] as f32 / QUANT, v[1] as f32 / QUANT]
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
        let (ix, iy, iz) = (ix as usize & MASK, iy as usize & MASK, iz as usize & MASK);
        let x0 = SPREAD[ix];
        let x1 = SPREAD[(ix + 1) & MASK];
        let y0 = SPREAD[iy] << 1;
        let y1 = SPREAD[(iy + 1) & MASK] << 1;
        let z0 = SPREAD[iz] << 2;
        let z1 = SPREAD[(iz + 1) & MASK] << 2;
        let v = &self.values;
        let at = |m: u32| {
            let e = v[m as usize];
            [e[0] as f32, e[1] as f32]
        };
        let lerp =
            |a: [f32; 2], b: [f32; 2], t: f32| [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t];
        let c00 = lerp(at(x0 | y0 | z0), at(x1 | y0 | z0), tx);
        let c10 = lerp(at(x0 | y1 | z0), at(x1 | y1 | z0), tx);
        let c01 = lerp(at(x0 | y0 | z1), at(x1 | y0 | z1), tx);
        let c11 = lerp(at(x0 | y1 | z1), at(x1 | y1 | z1), tx);
        let c0 = lerp(c00, c10, ty);
        let c1 = lerp(c01, c11, ty);
        let c = lerp(c0, c1, tz);
        let w2 = |t: f32| t * t + (1.0 - t) * (1.0 - t);
        let norm = 1.0 / (QUANT * (w2(tx) * w2(ty) * w2(tz)).sqrt());
        [c[0] * norm, c[1] * norm]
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
