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
//! reads it at its own seeded offset. The period (128 x 1 mm = 12.8 cm
//! along each axis) is larger than anything a single organ shows.
//!
//! Speed: the renderer reads the field at ~40 000 points per image, two
//! elevation taps each. Nodes are stored in a padded linear layout (a cell's
//! 8 corners are one base index plus constants) and
//! [`ScattererField::accumulate`] evaluates eight points at a time in single
//! precision (AVX2 where the CPU has it, with a portable path that
//! gives the same bits).

use std::sync::OnceLock;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Lattice nodes per axis (power of two: wrapping is a mask).
pub const LATTICE_N: usize = 128;
/// Node spacing, metres. It must not be finer than the lateral spacing of
/// scan lines at mid-depth (1.06 mm at 8 cm with 128 lines), or lines would
/// sample unrelated values and a 1 mm move would decorrelate the image (with
/// 0.8 mm the 1 mm correlation fell to 0.56); 1 mm also sets the axial
/// speckle grain near the textbook 0.5-1 mm.
pub const LATTICE_SPACING_M: f64 = 0.001;

const MASK: usize = LATTICE_N - 1;
/// Quantisation scale of the stored i8 values (standard deviation 32 levels).
const QUANT: f32 = 32.0;
/// Stored levels per unit of a node value (see `ScattererField::node_run`).
pub(crate) const NODE_QUANT: f32 = QUANT;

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
/// The same for the single-precision path (which floors, then casts the
/// floor to an unsigned cell index), whose coordinates the caller keeps within
/// +-`F32_COORD_LIMIT` of zero.
const POSITIVE_SHIFT_F32: f32 = (LATTICE_N * 8) as f32;
/// Largest magnitude of a lattice coordinate [`ScattererField::sample_f32`]
/// accepts (beyond it a shifted coordinate could still be negative).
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
        // One spare node at the end: the AVX2 path reads 4 bytes per node.
        let mut values = vec![[0i8; 2]; P * P * P + 1];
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

    /// `len` consecutive stored node values (re, im), in units of
    /// 1 / [`NODE_QUANT`] (unit variance per component), from storage
    /// position `start` wrapped into the table: a run of independent Gaussian
    /// pairs for receiver noise (the padding planes repeat 2 % of the nodes,
    /// far apart along the run).
    pub(crate) fn node_run(&self, start: usize, len: usize) -> &[[i8; 2]] {
        let n = self.values.len() - len;
        let s = start % n;
        &self.values[s..s + len]
    }

    /// Nodes `i` and `i + 1` as one little-endian word: (re, im) of `i` in
    /// the low 16 bits, of `i + 1` in the high 16 bits.
    #[inline(always)]
    fn pair(&self, i: usize) -> i32 {
        let v = &self.values[i..i + 2];
        i32::from_le_bytes([v[0][0] as u8, v[0][1] as u8, v[1][0] as u8, v[1][1] as u8])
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
    /// origin modulo the period, so its samples stay within a few hundred),
    /// interpolating in 16-bit fixed point as the batched path does: this is
    /// its point-wise reference (within ~1e-3 of [`ScattererField::sample`]).
    #[inline(always)]
    pub fn sample_f32(&self, g: [f32; 3]) -> [f32; 2] {
        let (ix, tx) = floor_frac(g[0] + POSITIVE_SHIFT_F32);
        let (iy, ty) = floor_frac(g[1] + POSITIVE_SHIFT_F32);
        let (iz, tz) = floor_frac(g[2] + POSITIVE_SHIFT_F32);
        self.interpolate_q15(cell_base(ix, iy, iz), [tx, ty, tz])
    }

    /// Trilinear interpolation of the cell at storage index `base` at
    /// fractions `t` (each in [0, 1)), in Q15 fixed point on node values
    /// scaled by [`NODE_SCALE`], normalised to unit variance per component:
    /// the arithmetic of [`ScattererField::chunk_avx2`], one lane.
    #[inline(always)]
    fn interpolate_q15(&self, base: u32, t: [f32; 3]) -> [f32; 2] {
        let [qx, qy, qz] = t.map(q15);
        let edge = |c: usize| {
            let v = self.pair(base as usize + CORNER[2 * c]).to_le_bytes();
            let node = |b: u8| (b as i8 as i16) * NODE_SCALE;
            [
                lerp_q15(node(v[0]), node(v[2]), qx),
                lerp_q15(node(v[1]), node(v[3]), qx),
            ]
        };
        let (e0, e1, e2, e3) = (edge(0), edge(1), edge(2), edge(3));
        let mut out = [0.0f32; 2];
        for (c, o) in out.iter_mut().enumerate() {
            let f0 = lerp_q15(e0[c], e1[c], qy);
            let f1 = lerp_q15(e2[c], e3[c], qy);
            *o = lerp_q15(f0, f1, qz) as f32;
        }
        let norm =
            FIXED_NORM / ((weight_power(t[0]) * weight_power(t[1])) * weight_power(t[2])).sqrt();
        [out[0] * norm, out[1] * norm]
    }

    /// Adds `w[i] * sum_t tap_w[t] * field(g[i] + tap_off[t])` to `(re[i],
    /// im[i])` for every `i`, with `g[i] = (x[i], y[i], z[i])` within
    /// +-[`F32_COORD_LIMIT`] minus the tap offsets. The same values as
    /// [`ScattererField::sample_f32`] per point, eight points at a time so
    /// the arithmetic runs in SIMD lanes (AVX2 when the CPU has it; the
    /// results are bit-identical either way, as no operation is fused).
    ///
    /// # Panics
    /// When the slices differ in length.
    #[allow(clippy::too_many_arguments)]
    pub fn accumulate(
        &self,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        w: &[f32],
        taps: &[([f32; 3], f32); 2],
        re: &mut [f32],
        im: &mut [f32],
    ) {
        let n = x.len();
        assert!(
            y.len() == n && z.len() == n && w.len() == n && re.len() == n && im.len() == n,
            "accumulate: slices of different lengths"
        );
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                unsafe { self.accumulate_avx2(x, y, z, w, taps, re, im) };
                return;
            }
        }
        self.accumulate_portable(x, y, z, w, taps, re, im);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn accumulate_avx2(
        &self,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        w: &[f32],
        taps: &[([f32; 3], f32); 2],
        re: &mut [f32],
        im: &mut [f32],
    ) {
        // The closure inherits this function's AVX2 target feature.
        self.accumulate_with(x, y, z, w, taps, re, im, |cx, cy, cz, off| {
            self.chunk_avx2(cx, cy, cz, off)
        });
    }

    /// [`ScattererField::chunk`] in AVX2 intrinsics: the same operations in
    /// the same order (so the same bits). Each corner read is 4 bytes, the
    /// corner and its +x neighbour, so a cell takes 4 reads per point; the
    /// interpolation runs in 16-bit lanes, (re, im) of eight points at once.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn chunk_avx2(
        &self,
        x: &[f32; LANES],
        y: &[f32; LANES],
        z: &[f32; LANES],
        off: &[f32; 3],
    ) -> ([f32; LANES], [f32; LANES]) {
        use std::arch::x86_64::*;
        // SAFETY: `values` holds P^3 + 1 nodes of 2 bytes and every index is
        // at most (P^3 - 1) - (P^2 + P + 1) + CORNER[7] = P^3 - 1, so each
        // 4-byte read ends within the buffer; loads and stores of the arrays
        // are unaligned-safe intrinsics on [f32; 8].
        unsafe {
            let mask = _mm256_set1_epi32(MASK as i32);
            let q = _mm256_set1_ps(Q15_ONE);
            // Cell and Q15 fraction of one axis (the fraction in both 16-bit
            // halves of each lane, for the (re, im) pairs), and the fraction.
            let ff = |v: &[f32; LANES], o: f32| {
                let g = _mm256_add_ps(
                    _mm256_add_ps(_mm256_loadu_ps(v.as_ptr()), _mm256_set1_ps(o)),
                    _mm256_set1_ps(POSITIVE_SHIFT_F32),
                );
                let f = _mm256_round_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(g);
                let t = _mm256_sub_ps(g, f);
                let tq = _mm256_cvttps_epi32(_mm256_mul_ps(t, q));
                let cell = _mm256_and_si256(_mm256_cvttps_epi32(f), mask);
                (cell, _mm256_or_si256(tq, _mm256_slli_epi32::<16>(tq)), t)
            };
            let (ix, qx, tx) = ff(x, off[0]);
            let (iy, qy, ty) = ff(y, off[1]);
            let (iz, qz, tz) = ff(z, off[2]);
            // base = iz P^2 + iy P + ix: (iy, iz) as 16-bit halves, one madd.
            let base = _mm256_add_epi32(
                _mm256_madd_epi16(
                    _mm256_or_si256(iy, _mm256_slli_epi32::<16>(iz)),
                    _mm256_set1_epi32((P as i32) | ((P * P) as i32) << 16),
                ),
                ix,
            );
            let ptr = self.values.as_ptr() as *const u8;
            let mut b = [0i32; LANES];
            _mm256_storeu_si256(b.as_mut_ptr() as *mut __m256i, base);
            // Bytes (re, im) of a corner and of its +x neighbour, each moved
            // to the high byte of a 16-bit lane then shifted down one bit:
            // node value x NODE_SCALE (128).
            let lo = _mm256_setr_epi8(
                -128, 0, -128, 1, -128, 4, -128, 5, -128, 8, -128, 9, -128, 12, -128, 13, -128, 0,
                -128, 1, -128, 4, -128, 5, -128, 8, -128, 9, -128, 12, -128, 13,
            );
            let hi = _mm256_setr_epi8(
                -128, 2, -128, 3, -128, 6, -128, 7, -128, 10, -128, 11, -128, 14, -128, 15, -128,
                2, -128, 3, -128, 6, -128, 7, -128, 10, -128, 11, -128, 14, -128, 15,
            );
            let lerp = |a: __m256i, b: __m256i, t: __m256i| {
                _mm256_add_epi16(a, _mm256_mulhrs_epi16(_mm256_sub_epi16(b, a), t))
            };
            let edge = |c: usize| {
                // Eight plain loads: where gathers are microcoded (AMD Zen
                // 1/2) this is cheaper than vpgatherdd.
                let at = |j: usize| {
                    ptr.add(2 * (b[j] as usize + CORNER[2 * c]))
                        .cast::<i32>()
                        .read_unaligned()
                };
                let v = _mm256_setr_epi32(at(0), at(1), at(2), at(3), at(4), at(5), at(6), at(7));
                let a0 = _mm256_srai_epi16::<1>(_mm256_shuffle_epi8(v, lo));
                let a1 = _mm256_srai_epi16::<1>(_mm256_shuffle_epi8(v, hi));
                lerp(a0, a1, qx)
            };
            let (e0, e1, e2, e3) = (edge(0), edge(1), edge(2), edge(3));
            let v = lerp(lerp(e0, e1, qy), lerp(e2, e3, qy), qz);
            let re = _mm256_cvtepi32_ps(_mm256_srai_epi32::<16>(_mm256_slli_epi32::<16>(v)));
            let im = _mm256_cvtepi32_ps(_mm256_srai_epi32::<16>(v));
            let one = _mm256_set1_ps(1.0);
            let w2 = |t: __m256| {
                let u = _mm256_sub_ps(one, t);
                _mm256_add_ps(_mm256_mul_ps(t, t), _mm256_mul_ps(u, u))
            };
            let prod = _mm256_mul_ps(_mm256_mul_ps(w2(tx), w2(ty)), w2(tz));
            let norm = _mm256_div_ps(_mm256_set1_ps(FIXED_NORM), _mm256_sqrt_ps(prod));
            let mut outr = [0.0f32; LANES];
            let mut outi = [0.0f32; LANES];
            _mm256_storeu_ps(outr.as_mut_ptr(), _mm256_mul_ps(re, norm));
            _mm256_storeu_ps(outi.as_mut_ptr(), _mm256_mul_ps(im, norm));
            (outr, outi)
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn accumulate_portable(
        &self,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        w: &[f32],
        taps: &[([f32; 3], f32); 2],
        re: &mut [f32],
        im: &mut [f32],
    ) {
        self.accumulate_with(x, y, z, w, taps, re, im, |cx, cy, cz, off| {
            self.chunk(cx, cy, cz, off)
        });
    }

    /// The batching of [`ScattererField::accumulate`] around a `chunk`
    /// implementation (portable or AVX2).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn accumulate_with<F>(
        &self,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        w: &[f32],
        taps: &[([f32; 3], f32); 2],
        re: &mut [f32],
        im: &mut [f32],
        chunk: F,
    ) where
        F: Fn(
            &[f32; LANES],
            &[f32; LANES],
            &[f32; LANES],
            &[f32; 3],
        ) -> ([f32; LANES], [f32; LANES]),
    {
        // Batches of LANES points (the last padded with zero weights), read
        // as whole arrays: no copy loop on the full batches.
        let load = |v: &[f32], i: usize, m: usize| -> [f32; LANES] {
            if m == LANES {
                v[i..i + LANES].try_into().expect("a whole batch")
            } else {
                let mut out = [0.0f32; LANES];
                out[..m].copy_from_slice(&v[i..i + m]);
                out
            }
        };
        let n = x.len();
        let mut i = 0;
        while i < n {
            let m = (n - i).min(LANES);
            let cw = load(w, i, m);
            if cw == [0.0; LANES] {
                // Nothing to add (shadowed samples): skip the lattice reads.
                i += m;
                continue;
            }
            let (cx, cy, cz) = (load(x, i, m), load(y, i, m), load(z, i, m));
            let mut ar = [0.0f32; LANES];
            let mut ai = [0.0f32; LANES];
            for (off, tw) in taps {
                let (vr, vi) = chunk(&cx, &cy, &cz, off);
                for j in 0..LANES {
                    ar[j] += tw * vr[j];
                    ai[j] += tw * vi[j];
                }
            }
            let (mut r, mut q) = (load(re, i, m), load(im, i, m));
            for j in 0..LANES {
                r[j] += cw[j] * ar[j];
                q[j] += cw[j] * ai[j];
            }
            if m == LANES {
                // (A constant length: two vector stores, not a memmove call.)
                re[i..i + LANES].copy_from_slice(&r);
                im[i..i + LANES].copy_from_slice(&q);
            } else {
                re[i..i + m].copy_from_slice(&r[..m]);
                im[i..i + m].copy_from_slice(&q[..m]);
            }
            i += m;
        }
    }

    /// Field at `LANES` points offset by `off`: the body of `sample_f32`
    /// written lane-wise.
    #[inline(always)]
    fn chunk(
        &self,
        x: &[f32; LANES],
        y: &[f32; LANES],
        z: &[f32; LANES],
        off: &[f32; 3],
    ) -> ([f32; LANES], [f32; LANES]) {
        let mut outr = [0.0f32; LANES];
        let mut outi = [0.0f32; LANES];
        for j in 0..LANES {
            let (ix, tx) = floor_frac((x[j] + off[0]) + POSITIVE_SHIFT_F32);
            let (iy, ty) = floor_frac((y[j] + off[1]) + POSITIVE_SHIFT_F32);
            let (iz, tz) = floor_frac((z[j] + off[2]) + POSITIVE_SHIFT_F32);
            [outr[j], outi[j]] = self.interpolate_q15(cell_base(ix, iy, iz), [tx, ty, tz]);
        }
        (outr, outi)
    }
}

/// Storage index of the first corner of cell `(ix, iy, iz)`.
#[inline(always)]
fn cell_base(ix: u32, iy: u32, iz: u32) -> u32 {
    (iz * (P * P) as u32 + iy * P as u32) + ix
}

/// Scale of node values in the fixed-point interpolation: i8 x 128 keeps the
/// difference of two nodes within i16.
const NODE_SCALE: i16 = 128;
/// Q15 unit: a fraction t in [0, 1) becomes `trunc(t * 2^15)` <= 32767.
const Q15_ONE: f32 = 32768.0;
/// Normalisation numerator of the fixed-point path: one unit of variance is
/// `QUANT * NODE_SCALE` stored levels.
const FIXED_NORM: f32 = 1.0 / (QUANT * NODE_SCALE as f32);

/// `t` in [0, 1) as a Q15 integer.
#[inline(always)]
fn q15(t: f32) -> i16 {
    (t * Q15_ONE) as i16
}

/// `a + (b - a) t` with `t` in Q15, rounding as `_mm256_mulhrs_epi16`:
/// `(d t + 2^14) >> 15`.
#[inline(always)]
fn lerp_q15(a: i16, b: i16, t: i16) -> i16 {
    let d = b.wrapping_sub(a) as i32;
    a.wrapping_add(((d * t as i32 + 0x4000) >> 15) as i16)
}

/// Sum of the squared linear-interpolation weights, `t^2 + (1 - t)^2`.
#[inline(always)]
fn weight_power(t: f32) -> f32 {
    let u = 1.0 - t;
    t * t + u * u
}

/// Lattice cell (wrapped to 0..LATTICE_N) and fraction in [0, 1) of a
/// coordinate `g` in [0, 2^23): the floor is exact, and so is `g - floor(g)`.
#[inline(always)]
fn floor_frac(g: f32) -> (u32, f32) {
    let f = g.floor();
    ((f as u32) & MASK as u32, g - f)
}

/// Points per SIMD batch of [`ScattererField::accumulate`].
const LANES: usize = 8;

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
    fn batched_accumulation_matches_single_samples() {
        let f = ScattererField::global();
        let n = 37;
        let x: Vec<f32> = (0..n).map(|i| i as f32 * 0.71 - 9.0).collect();
        let y: Vec<f32> = (0..n).map(|i| 50.0 - i as f32 * 0.33).collect();
        let z: Vec<f32> = (0..n).map(|i| i as f32 * 1.9 + 0.2).collect();
        let w: Vec<f32> = (0..n).map(|i| 0.5 + i as f32 * 0.1).collect();
        let taps = [([0.1, -0.7, 0.2], 0.6f32), ([-0.1, 0.7, -0.2], 0.8f32)];
        let mut re = vec![1.0f32; n];
        let mut im = vec![-1.0f32; n];
        f.accumulate(&x, &y, &z, &w, &taps, &mut re, &mut im);
        for i in 0..n {
            let mut er = 0.0f32;
            let mut ei = 0.0f32;
            for (o, tw) in &taps {
                let s = f.sample_f32([x[i] + o[0], y[i] + o[1], z[i] + o[2]]);
                er += tw * s[0];
                ei += tw * s[1];
            }
            assert!((re[i] - (1.0 + w[i] * er)).abs() < 1e-5, "re[{i}]");
            assert!((im[i] - (-1.0 + w[i] * ei)).abs() < 1e-5, "im[{i}]");
        }
    }

    #[test]
    fn simd_and_portable_paths_give_the_same_bits() {
        let f = ScattererField::global();
        let n = 203;
        let x: Vec<f32> = (0..n).map(|i| i as f32 * 0.93 - 90.0).collect();
        let y: Vec<f32> = (0..n).map(|i| 127.5 - i as f32 * 0.61).collect();
        let z: Vec<f32> = (0..n).map(|i| (i as f32 * 2.7) % 300.0).collect();
        let w: Vec<f32> = (0..n).map(|i| 0.1 + i as f32).collect();
        let taps = [([0.3, -0.5, 0.1], 0.7f32), ([-0.3, 0.5, -0.1], 0.7f32)];
        let (mut r1, mut i1) = (vec![0.0f32; n], vec![0.0f32; n]);
        let (mut r2, mut i2) = (vec![0.0f32; n], vec![0.0f32; n]);
        f.accumulate(&x, &y, &z, &w, &taps, &mut r1, &mut i1);
        f.accumulate_portable(&x, &y, &z, &w, &taps, &mut r2, &mut i2);
        assert_eq!(r1, r2);
        assert_eq!(i1, i2);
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
