//! The line tracer, point-spread function, receive chain and scan converter.

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use us_core::config::ProbeConfig;
use us_core::IMAGE_SIZE;

use super::geometry::FanGeometry;
use super::speckle::{
    field_correlation, ScattererField, F32_COORD_LIMIT, LATTICE_N, LATTICE_SPACING_M, NODE_QUANT,
};
use crate::phantom::{reflection_coefficient, Phantom, Tissue, TissueSample, TISSUE_COUNT};

/// Pixels of one image (`IMAGE_SIZE * IMAGE_SIZE`).
pub const IMAGE_PIXELS: usize = IMAGE_SIZE * IMAGE_SIZE;

/// Attenuation the time-gain compensation undoes, dB/cm/MHz: the liver value
/// of the tissue table (Duck 1990: 0.5-0.9), close to the ~0.5-0.7 average
/// of soft tissue a scanner's default TGC curve assumes (Szabo 2014, sec. 10.2).
pub const TGC_DB_PER_CM_MHZ: f64 = 0.7;

/// Envelope of a normal-incidence interface per unit `sqrt(R)`, in units of
/// the RMS diffuse echo of liver (after the PSF). Chosen so that a fat/muscle
/// fascia (R ~ 0.013) is ~12 dB above liver speckle and bone (R ~ 0.37)
/// saturates, as in clinical images.
const SPECULAR_GAIN: f32 = 35.0;
/// Incidence angle at which a specular echo has fallen to 1/e, radians: with a
/// ~2 cm aperture at 5-15 cm only interfaces within some 15-25 deg of normal
/// send their mirror echo back into the array.
const SPECULAR_ANGLE_RAD: f64 = 0.35;
/// Fraction of the specular echo kept at grazing incidence (rough surfaces).
const SPECULAR_FLOOR: f64 = 0.08;
/// Elevation taps (offset along probe y, metres; weight): integrating the
/// scatterer field over the slice thickness.
const ELEVATION_TAPS: [(f64, f32); 2] = [
    (-0.6e-3, std::f32::consts::FRAC_1_SQRT_2),
    (0.6e-3, std::f32::consts::FRAC_1_SQRT_2),
];
/// Axial PSF: a Gaussian envelope whose intensity FWHM is 1.1 mm (about half
/// a 3.5 MHz three-cycle pulse), so the amplitude's sigma is
/// `1.1 mm / 2.355 * sqrt(2)`; sampled at the sample spacing in 5 taps.
const AXIAL_INTENSITY_FWHM_M: f64 = 1.1e-3;
/// Taps of the axial PSF (centre tap 2).
const AXIAL_TAPS: usize = 5;
/// Half-width of the lateral PSF, in scan lines.
const LATERAL_HALF: usize = 3;
/// Lateral FWHM at the face, metres, and its growth per metre of depth:
/// ~lambda x f-number with a fixed elevation lens and a dynamic receive
/// aperture (Szabo 2014, ch. 7): 1.2 mm shallow, ~5.7 mm at 16 cm.
const LATERAL_FWHM_0_M: f64 = 1.2e-3;
const LATERAL_FWHM_SLOPE: f64 = 0.028;
/// Receiver noise amplitude before TGC, relative to a unit liver echo at the
/// face: about -40 dB below liver at 16 cm after TGC.
const NOISE_AMPLITUDE: f32 = 2.0e-6;
/// Residual power of the PSF-filtered field over the separable correlation
/// model below (measured: 1.40 +- 0.05 at every depth, homogeneous liver):
/// the model treats the lattice correlation as isotropic and separable, which
/// the normalised trilinear field is only approximately.
const FIELD_POWER_RESIDUAL: f64 = 1.40;
/// Pre-PSF echo amplitude (after gain) below which speckle is not computed:
/// ~-54 dB re liver, 20 dB under the -33 dB display floor even after the
/// PSF's coherent gain.
const SKIP_BELOW: f32 = 4.0e-4;
/// Samples classified per call of `ScanLine::sample`: after each block
/// the tracer checks whether anything further down the line can still show.
const TRACE_BLOCK: usize = 64;
/// A line is cut off where even a perfect reflector or the strongest scatterer
/// below would be this much under [`SKIP_BELOW`] (20 dB).
const TAIL_MARGIN: f32 = 0.1;
/// Bound on tissue scatter amplitude times its local texture scale (the
/// largest table value is 2.6, textures stay below 1.6x).
const MAX_SCATTER: f32 = 5.0;
/// Entries of the specular falloff table over `cos(incidence)` in [0, 1].
const FALLOFF_N: usize = 1024;
/// Display level of a unit-power (liver, fully compensated) echo: dB below white.
const UNIT_ECHO_DB_BELOW_WHITE: f32 = 27.0;

/// Bad input to the renderer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// The output buffer has the wrong length.
    #[error("output buffer has {got} elements, expected {expected}")]
    OutputSize {
        /// Length given.
        got: usize,
        /// Length expected.
        expected: usize,
    },
    /// No coupling values.
    #[error("coupling is empty: expected at least one value in [0, 1] along the array")]
    EmptyCoupling,
    /// A coupling value outside [0, 1] or not finite.
    #[error("coupling[{index}] = {value} is out of range: expected a number in [0, 1]")]
    CouplingOutOfRange {
        /// Position in the slice.
        index: usize,
        /// The value found.
        value: f32,
    },
    /// The probe pose has a non-finite entry.
    #[error("probe pose is not finite: expected a finite translation and unit quaternion")]
    NonFinitePose,
    /// The time is not finite.
    #[error("time t_s = {0} is not finite")]
    NonFiniteTime(f64),
}

/// One image of a batch.
#[derive(Clone, Copy, Debug)]
pub struct RenderJob<'a> {
    /// The patient.
    pub phantom: &'a Phantom,
    /// Probe pose in `world` (world <- probe).
    pub probe_in_world: Isometry3<f64>,
    /// Sim time, seconds (breathing).
    pub t_s: f64,
    /// Coupling along the array in [0, 1], at least one value.
    pub coupling: &'a [f32],
}

/// Scan-conversion entry: one in-fan pixel and its bilinear source.
#[derive(Clone, Copy, Debug)]
struct LutEntry {
    pixel: u32,
    base: u32,
    wl: f32,
    wk: f32,
}

/// Per-render working memory (allocated once).
#[derive(Clone, Debug)]
struct Scratch {
    re: Vec<f32>,
    im: Vec<f32>,
    env: Vec<f32>,
    /// A line of zeros (the lateral PSF beyond the fan's edges).
    zeros: Vec<f32>,
    /// One line with two zero samples at each end (axial PSF).
    pad: Vec<f32>,
    /// Axially filtered lines the lateral PSF of one line reads (a ring of
    /// `2 * LATERAL_HALF + 1` lines).
    ring_re: Vec<f32>,
    ring_im: Vec<f32>,
    /// Tissue along the current block of a line.
    line: Vec<TissueSample>,
    /// Speckle work of one line, per sample: lattice coordinates, weight
    /// (0 where the echo cannot show) and breathing shift (0 where the
    /// tissue does not move).
    gx: Vec<f32>,
    gy: Vec<f32>,
    gz: Vec<f32>,
    gw: Vec<f32>,
    gshift: Vec<f32>,
    /// Tissue interfaces of one line, in order.
    interfaces: Vec<Interface>,
}

/// A tissue interface met along a line: sample, tissues, and the echo
/// amplitude just past it.
#[derive(Clone, Copy, Debug)]
struct Interface {
    k: u32,
    from: Tissue,
    to: Tissue,
    amp: f32,
}

impl Scratch {
    fn new(n: usize, ns: usize) -> Self {
        Self {
            re: vec![0.0; n],
            im: vec![0.0; n],
            env: vec![0.0; n],
            zeros: vec![0.0; ns],
            pad: vec![0.0; ns + 4],
            ring_re: vec![0.0; (2 * LATERAL_HALF + 1) * ns],
            ring_im: vec![0.0; (2 * LATERAL_HALF + 1) * ns],
            line: vec![
                TissueSample {
                    tissue: Tissue::Air,
                    scatter_scale: 0.0,
                    moves: false,
                };
                ns
            ],
            gx: vec![0.0; ns],
            gy: vec![0.0; ns],
            gz: vec![0.0; ns],
            gw: vec![0.0; ns],
            gshift: vec![0.0; ns],
            interfaces: Vec::with_capacity(ns),
        }
    }
}

/// The immutable part of a renderer: geometry, tables, lookup.
#[derive(Clone, Debug)]
struct Core {
    geometry: FanGeometry,
    line_dirs: Vec<(f64, f64)>,
    /// Range from the apex of every sample, metres (f64 and f32).
    ranges: Vec<f64>,
    ranges32: Vec<f32>,
    /// Lateral PSF weights, `lateral[j * ns + k]` for tap j in 0..2*LATERAL_HALF+1.
    lateral: Vec<f32>,
    /// Axial PSF taps at the sample spacing (centre 1).
    axial: [f32; AXIAL_TAPS],
    /// Per-sample gain with TGC (calibration included).
    gain_tgc: Vec<f32>,
    /// Per-sample gain without TGC.
    gain_flat: Vec<f32>,
    /// Per-sample scale of a specular impulse so that its envelope after the
    /// PSF and calibration is `SPECULAR_GAIN sqrt(R)` liver units.
    spec_scale: Vec<f32>,
    /// `tail_gain[k]`: the largest gain (with TGC) times echo scale (specular
    /// or scatter) of any sample from `k` on (`tail_gain[ns] = 0`): an echo
    /// amplitude below `SKIP_BELOW / tail_gain[k]` cannot show from `k` on.
    tail_gain: Vec<f32>,
    /// Specular falloff with incidence, tabulated over `cos(incidence)`
    /// (`FALLOFF_N + 1` entries, linear interpolation).
    falloff: Vec<f32>,
    step_atten: [f32; TISSUE_COUNT],
    /// `sqrt(R)` and `1 - R` of the interface between tissues a and b (index
    /// `a * TISSUE_COUNT + b`).
    refl_amp: [f32; TISSUE_COUNT * TISSUE_COUNT],
    trans_amp: [f32; TISSUE_COUNT * TISSUE_COUNT],
    scatter: [f32; TISSUE_COUNT],
    lut: Vec<LutEntry>,
    db_floor: f32,
    grey_per_db: f32,
}

/// The B-mode renderer of one probe configuration.
#[derive(Clone, Debug)]
pub struct Renderer {
    core: Core,
    tgc: bool,
    scratch: Scratch,
}

/// `log2(x)` for positive normal `x`, to ~2e-5: exponent bits plus the
/// atanh series of the mantissa, `log2 m = 2/ln 2 (s + s^3/3 + s^5/5 + s^7/7)`
/// with `s = (m - 1) / (m + 1)` in [0, 1/3]. `f32::log2` cost a third of
/// the receive chain.
#[inline]
fn fast_log2(x: f32) -> f32 {
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let series = s * (1.0 + s2 * (1.0 / 3.0 + s2 * (0.2 + s2 * (1.0 / 7.0))));
    e as f32 + series * (2.0 / std::f32::consts::LN_2)
}

/// Axial PSF of one line `src` into `dst` (the same length), through `pad`, a
/// copy with two zeros at each end. (A function, not a closure, so that it
/// inlines into the AVX2 build of the pipeline.)
#[inline(always)]
fn axial_filter(a: &[f32; AXIAL_TAPS], src: &[f32], pad: &mut [f32], dst: &mut [f32]) {
    let ns = src.len();
    pad[..2].fill(0.0);
    pad[2..ns + 2].copy_from_slice(src);
    pad[ns + 2..ns + 4].fill(0.0);
    let pad = &pad[..ns + 4];
    for (v, w) in dst[..ns].iter_mut().zip(pad.windows(AXIAL_TAPS)) {
        *v = a[0] * w[0] + a[1] * w[1] + a[2] * w[2] + a[3] * w[3] + a[4] * w[4];
    }
}

impl Core {
    fn new(probe: &ProbeConfig) -> Self {
        let g = FanGeometry::new(probe);
        let nl = g.n_lines;
        let ns = g.n_samples;
        let line_dirs = (0..nl).map(|l| g.line_angle(l).sin_cos()).collect();
        let ds = g.sample_spacing_m();
        let dth = g.line_spacing_rad();
        let taps = 2 * LATERAL_HALF + 1;
        let mut lateral = vec![0.0f32; taps * ns];
        let mut gain_tgc = vec![0.0f32; ns];
        let mut gain_flat = vec![0.0f32; ns];
        let mut spec_scale = vec![0.0f32; ns];
        // Power of the field after the separable PSF, for unit-variance
        // inputs with the lattice correlation: dividing by its square root
        // makes a unit-scatter tissue give unit mean echo power at every depth.
        let corr = |d_m: f64| field_correlation(d_m / LATTICE_SPACING_M);
        let sigma_samples = AXIAL_INTENSITY_FWHM_M / 2.354_82 * std::f64::consts::SQRT_2 / ds;
        let axial: [f32; AXIAL_TAPS] = std::array::from_fn(|i| {
            let x = (i as f64 - (AXIAL_TAPS / 2) as f64) / sigma_samples;
            (-0.5 * x * x).exp() as f32
        });
        let ax_norm: f32 = axial.iter().map(|a| a * a).sum::<f32>().sqrt();
        let mut p_ax = 0.0;
        for (i, a) in axial.iter().enumerate() {
            for (j, b) in axial.iter().enumerate() {
                p_ax += (a * b / (ax_norm * ax_norm)) as f64 * corr((i as f64 - j as f64) * ds);
            }
        }
        let mut p_el = 0.0;
        for (oa, wa) in ELEVATION_TAPS {
            for (ob, wb) in ELEVATION_TAPS {
                p_el += (wa * wb) as f64 * corr(oa - ob);
            }
        }
        for k in 0..ns {
            let depth = (k as f64 + 0.5) * ds;
            let r = g.sample_range(k);
            let spacing = r * dth;
            let fwhm = LATERAL_FWHM_0_M + LATERAL_FWHM_SLOPE * depth;
            let sigma_lines = fwhm / 2.354_82 / spacing;
            let mut w = [0.0f64; 2 * LATERAL_HALF + 1];
            for (j, wj) in w.iter_mut().enumerate() {
                let x = j as f64 - LATERAL_HALF as f64;
                *wj = (-0.5 * (x / sigma_lines).powi(2)).exp();
            }
            let n2: f64 = w.iter().map(|v| v * v).sum::<f64>().sqrt();
            let mut p_lat = 0.0;
            for (i, wi) in w.iter().enumerate() {
                for (j, wj) in w.iter().enumerate() {
                    p_lat += wi * wj / (n2 * n2) * corr((i as f64 - j as f64) * spacing);
                }
            }
            for (j, wj) in w.iter().enumerate() {
                lateral[j * ns + k] = (wj / n2) as f32 / ax_norm;
            }
            // E|s|^2 = 2 for unit variance per component.
            let norm = 1.0 / (2.0 * p_ax * p_el * p_lat * FIELD_POWER_RESIDUAL).sqrt();
            let tgc = 10f64.powf(TGC_DB_PER_CM_MHZ * g.frequency_mhz * depth * 100.0 / 10.0);
            let gain = 10f64.powf(probe.gain_db / 20.0);
            gain_tgc[k] = (norm * tgc * gain) as f32;
            gain_flat[k] = (norm * gain) as f32;
            // A specular echo is coherent across lines: its peak after the
            // PSF is the sum of the lateral weights (axial centre tap = 1).
            let lat_sum: f64 = (0..taps).map(|j| lateral[j * ns + k] as f64).sum();
            spec_scale[k] = (SPECULAR_GAIN as f64 / (norm * lat_sum)) as f32;
        }
        let mut tail_gain = vec![0.0f32; ns + 1];
        for k in (0..ns).rev() {
            let scale = spec_scale[k].max(MAX_SCATTER);
            tail_gain[k] = tail_gain[k + 1].max(gain_tgc[k] * scale);
        }
        let falloff = (0..=FALLOFF_N)
            .map(|i| {
                let cos_i = i as f64 / FALLOFF_N as f64;
                let ang = cos_i.acos() / SPECULAR_ANGLE_RAD;
                (SPECULAR_FLOOR + (1.0 - SPECULAR_FLOOR) * (-ang * ang).exp()) as f32
            })
            .collect();
        let mut step_atten = [0.0f32; TISSUE_COUNT];
        let mut impedance = [0.0f64; TISSUE_COUNT];
        let mut scatter = [0.0f32; TISSUE_COUNT];
        for t in Tissue::ALL {
            let p = t.properties();
            // Two-way intensity loss over one sample is 10^(-2 alpha f ds / 10);
            // the echo amplitude is its square root.
            step_atten[t.index()] =
                10f64.powf(-p.attenuation_db_cm_mhz * g.frequency_mhz * ds * 100.0 / 10.0) as f32;
            impedance[t.index()] = p.impedance_mrayl;
            scatter[t.index()] = p.scatter as f32;
        }
        let mut refl_amp = [0.0f32; TISSUE_COUNT * TISSUE_COUNT];
        let mut trans_amp = [0.0f32; TISSUE_COUNT * TISSUE_COUNT];
        for a in Tissue::ALL {
            for b in Tissue::ALL {
                let rr = reflection_coefficient(impedance[a.index()], impedance[b.index()]);
                refl_amp[a.index() * TISSUE_COUNT + b.index()] = rr.sqrt() as f32;
                trans_amp[a.index() * TISSUE_COUNT + b.index()] = (1.0 - rr) as f32;
            }
        }
        let mut lut = Vec::new();
        for row in 0..IMAGE_SIZE {
            for col in 0..IMAGE_SIZE {
                let (x, z) = g.point_of(col, row);
                if !g.contains(x, z) {
                    continue;
                }
                let zc = z + g.radius_m;
                let th = x.atan2(zc);
                let r = (x * x + zc * zc).sqrt();
                let fl = ((th + g.half_angle_rad) / dth - 0.5).clamp(0.0, (nl - 1) as f64);
                let fk = ((r - g.radius_m) / ds - 0.5).clamp(0.0, (ns - 1) as f64);
                let l0 = (fl.floor() as usize).min(nl - 2);
                let k0 = (fk.floor() as usize).min(ns - 2);
                lut.push(LutEntry {
                    pixel: (row * IMAGE_SIZE + col) as u32,
                    base: (l0 * ns + k0) as u32,
                    wl: (fl - l0 as f64) as f32,
                    wk: (fk - k0 as f64) as f32,
                });
            }
        }
        let dr = probe.dynamic_range_db as f32;
        let ranges: Vec<f64> = (0..ns).map(|k| g.sample_range(k)).collect();
        // Lattice coordinates along a line are origin (< one period) + range
        // + breathing shift (< one period) + elevation tap: the f32 path needs
        // them within F32_COORD_LIMIT (a validated probe reaches ~630 of 896).
        let reach = (g.radius_m + g.depth_m) / LATTICE_SPACING_M + 2.0 * LATTICE_N as f64 + 2.0;
        assert!(
            reach < F32_COORD_LIMIT as f64,
            "probe radius + depth {} m is too long for the speckle lattice's f32 coordinates",
            g.radius_m + g.depth_m
        );
        let ranges32 = ranges.iter().map(|&r| r as f32).collect();
        Self {
            geometry: g,
            line_dirs,
            ranges,
            ranges32,
            lateral,
            axial,
            gain_tgc,
            gain_flat,
            spec_scale,
            tail_gain,
            falloff,
            step_atten,
            refl_amp,
            trans_amp,
            scatter,
            lut,
            db_floor: UNIT_ECHO_DB_BELOW_WHITE - dr,
            grey_per_db: 255.0 / dr,
        }
    }

    fn check(&self, job: &RenderJob<'_>) -> Result<(), RenderError> {
        if job.coupling.is_empty() {
            return Err(RenderError::EmptyCoupling);
        }
        for (index, &value) in job.coupling.iter().enumerate() {
            if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
                return Err(RenderError::CouplingOutOfRange { index, value });
            }
        }
        let p = &job.probe_in_world;
        let q = p.rotation.quaternion();
        if !(p.translation.vector.iter().all(|v| v.is_finite())
            && q.coords.iter().all(|v| v.is_finite()))
        {
            return Err(RenderError::NonFinitePose);
        }
        if !job.t_s.is_finite() {
            return Err(RenderError::NonFiniteTime(job.t_s));
        }
        Ok(())
    }

    /// Specular falloff at incidence `acos(cos_i)` (`cos_i` in [0, 1]):
    /// `SPECULAR_FLOOR + (1 - SPECULAR_FLOOR) exp(-(angle / SPECULAR_ANGLE_RAD)^2)`
    /// from the table (smooth in `cos_i`, so linear interpolation of 1024
    /// steps is within ~1e-6).
    #[inline(always)]
    fn falloff(&self, cos_i: f32) -> f32 {
        let u = cos_i.clamp(0.0, 1.0) * FALLOFF_N as f32;
        let i = (u as usize).min(FALLOFF_N - 1);
        let t = u - i as f32;
        let (a, b) = (self.falloff[i], self.falloff[i + 1]);
        a + (b - a) * t
    }

    /// Coupling of line `l`, interpolated along the array.
    fn line_coupling(&self, coupling: &[f32], l: usize) -> f32 {
        if coupling.len() == 1 {
            return coupling[0];
        }
        let u = (l as f32 + 0.5) / self.geometry.n_lines as f32 * (coupling.len() - 1) as f32;
        let i0 = (u.floor() as usize).min(coupling.len() - 2);
        let t = u - i0 as f32;
        coupling[i0] * (1.0 - t) + coupling[i0 + 1] * t
    }

    /// Traces every scan line into `s.re/s.im` (pre-PSF complex echoes).
    #[inline(always)]
    fn trace(&self, job: &RenderJob<'_>, s: &mut Scratch) {
        let g = &self.geometry;
        let ns = g.n_samples;
        let field = ScattererField::global();
        let ph = job.phantom;
        let pose = &job.probe_in_world;
        let shift = ph.breathing_offset(job.t_s).x;
        let apex = pose * Point3::new(0.0, 0.0, -g.radius_m);
        let ey = pose.rotation * Vector3::y();
        let inv = 1.0 / LATTICE_SPACING_M;
        let off = ph.speckle_offset() * LATTICE_N as f64;
        let elev: [Vector3<f64>; 2] = [
            ey * (ELEVATION_TAPS[0].0 * inv),
            ey * (ELEVATION_TAPS[1].0 * inv),
        ];
        // Receiver noise: a different stretch of the lattice for every time
        // and phantom, so frames differ but the same inputs give the same bytes.
        let mut h = job.t_s.to_bits() ^ ph.seed().wrapping_mul(0x9e37_79b9_7f4a_7c15);
        h ^= h >> 31;
        h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
        h ^= h >> 29;
        let noise_base = h as usize;
        let period = LATTICE_N as f64;
        // Breathing shift of moving tissue in lattice units (modulo the period).
        let shift_g = (shift * inv).rem_euclid(period) as f32;
        let taps = [
            (
                [elev[0].x as f32, elev[0].y as f32, elev[0].z as f32],
                ELEVATION_TAPS[0].1,
            ),
            (
                [elev[1].x as f32, elev[1].y as f32, elev[1].z as f32],
                ELEVATION_TAPS[1].1,
            ),
        ];
        let nq = NOISE_AMPLITUDE / NODE_QUANT;
        let classifier = ph.classifier(shift);
        for (l, &(sin_t, cos_t)) in self.line_dirs.iter().enumerate() {
            let re = &mut s.re[l * ns..(l + 1) * ns];
            let im = &mut s.im[l * ns..(l + 1) * ns];
            // Receiver noise everywhere (echoes are added to it below).
            let noise = field.node_run(noise_base.wrapping_add(l * ns), ns);
            for ((r, i), nz) in re.iter_mut().zip(im.iter_mut()).zip(noise) {
                *r = nq * nz[0] as f32;
                *i = nq * nz[1] as f32;
            }
            let mut amp = self.line_coupling(job.coupling, l);
            if amp <= 0.0 {
                // An air gap under this part of the face: no echo at all.
                continue;
            }
            let dir = pose.rotation * Vector3::new(sin_t, 0.0, cos_t);
            // Lattice coordinates along the line, `g0 + gdir * r`: the origin
            // reduced modulo the period keeps them small enough for f32
            // (|g| < 600 lattice units, resolution ~1e-4 of a cell).
            let g0 = (apex.coords * inv + off).map(|v| v.rem_euclid(period) as f32);
            let gdir = (dir * inv).map(|v| v as f32);
            // Sequential along depth, one block of samples at a time:
            // coupling, interfaces and attenuation, and the weight of every
            // sample's speckle (0 where its echo cannot show). Once the echo
            // amplitude is too small for anything further down the line to
            // show (behind bone or air), the rest of the line is left to noise.
            let scan = classifier.scan_line(&apex, &dir);
            let mut prev = Tissue::Gel;
            let mut entered = false;
            let mut k0 = 0;
            while k0 < ns {
                let k1 = (k0 + TRACE_BLOCK).min(ns);
                let line = &mut s.line[..k1 - k0];
                scan.sample(&self.ranges[k0..k1], line);
                let block = line
                    .iter()
                    .zip(s.gw[k0..k1].iter_mut().zip(&mut s.gshift[k0..k1]))
                    .zip(self.gain_tgc[k0..k1].iter().zip(k0..k1));
                for ((smp, (gw, gshift)), (&gain, k)) in block {
                    let mut tissue = smp.tissue;
                    if !entered {
                        // Where the contact model reports coupling, the skin
                        // conforms to the face: air under the face is gel.
                        if tissue == Tissue::Air {
                            tissue = Tissue::Gel;
                        } else {
                            entered = true;
                        }
                    }
                    if tissue != prev && amp > 0.0 {
                        let pair = prev.index() * TISSUE_COUNT + tissue.index();
                        // Transmitted intensity (1 - R) each way: amplitude (1 - R).
                        amp *= self.trans_amp[pair];
                        // Its specular echo is added after the line is traced.
                        s.interfaces.push(Interface {
                            k: k as u32,
                            from: prev,
                            to: tissue,
                            amp,
                        });
                    }
                    prev = tissue;
                    let a_sc = amp * (self.scatter[tissue.index()] * smp.scatter_scale);
                    // Echoes 20 dB below the display floor (shadows, beyond
                    // air) cannot change a pixel: no speckle for them.
                    *gw = if a_sc * gain > SKIP_BELOW { a_sc } else { 0.0 };
                    *gshift = if smp.moves { shift_g } else { 0.0 };
                    amp *= self.step_atten[tissue.index()];
                }
                k0 = k1;
                if amp * self.tail_gain[k0] < SKIP_BELOW * TAIL_MARGIN {
                    break;
                }
            }
            // Specular echoes of the interfaces, out of the sequential loop
            // (their incidence angles are independent of one another).
            for i in s.interfaces.drain(..) {
                let k = i.k as usize;
                let pair = i.from.index() * TISSUE_COUNT + i.to.index();
                let cos_i = scan.interface_cos(self.ranges[k], i.from, i.to);
                let spec = self.spec_scale[k] * (self.refl_amp[pair] * self.falloff(cos_i));
                re[k] += i.amp * spec;
            }
            // Speckle of the traced samples: lattice coordinates (moving
            // tissue carries its speckle along), then SIMD lattice reads.
            let n = k0;
            for ((((gx, gy), gz), &sh), &r32) in s.gx[..n]
                .iter_mut()
                .zip(&mut s.gy[..n])
                .zip(&mut s.gz[..n])
                .zip(&s.gshift[..n])
                .zip(&self.ranges32[..n])
            {
                *gx = (g0[0] + gdir[0] * r32) - sh;
                *gy = g0[1] + gdir[1] * r32;
                *gz = g0[2] + gdir[2] * r32;
            }
            field.accumulate(
                &s.gx[..n],
                &s.gy[..n],
                &s.gz[..n],
                &s.gw[..n],
                &taps,
                &mut re[..n],
                &mut im[..n],
            );
        }
    }

    /// Applies the PSF and receive gain: envelope into `s.env`. Written as
    /// plain slice loops over the samples of a line so that they vectorise.
    #[inline(always)]
    fn envelope(&self, tgc: bool, s: &mut Scratch) {
        let ns = self.geometry.n_samples;
        let nl = self.geometry.n_lines;
        let a = &self.axial;
        let taps = 2 * LATERAL_HALF + 1;
        let gain = &(if tgc { &self.gain_tgc } else { &self.gain_flat })[..ns];
        let ring_re = &mut s.ring_re[..taps * ns];
        let ring_im = &mut s.ring_im[..taps * ns];
        // Line `m` lives in ring slot `m % taps`; line m is filtered just before
        // line l = m - LATERAL_HALF, the first that needs it, is formed.
        for m in 0..nl + LATERAL_HALF {
            if m < nl {
                let slot = (m % taps) * ns;
                axial_filter(
                    a,
                    &s.re[m * ns..(m + 1) * ns],
                    &mut s.pad,
                    &mut ring_re[slot..slot + ns],
                );
                axial_filter(
                    a,
                    &s.im[m * ns..(m + 1) * ns],
                    &mut s.pad,
                    &mut ring_im[slot..slot + ns],
                );
            }
            let Some(l) = m.checked_sub(LATERAL_HALF) else {
                continue;
            };
            // The lateral PSF over the `taps` lines around l (zeros beyond
            // the fan's edges), all taps per sample in one pass.
            let zeros = &s.zeros[..ns];
            let mut rows_re = [zeros; 2 * LATERAL_HALF + 1];
            let mut rows_im = [zeros; 2 * LATERAL_HALF + 1];
            for j in 0..taps {
                let src = l as isize + j as isize - LATERAL_HALF as isize;
                if (0..nl as isize).contains(&src) {
                    let slot = (src as usize % taps) * ns;
                    rows_re[j] = &ring_re[slot..slot + ns];
                    rows_im[j] = &ring_im[slot..slot + ns];
                }
            }
            let w: [&[f32]; 2 * LATERAL_HALF + 1] =
                std::array::from_fn(|j| &self.lateral[j * ns..(j + 1) * ns]);
            let env = &mut s.env[l * ns..(l + 1) * ns];
            for (k, (e, &gk)) in env.iter_mut().zip(gain).enumerate() {
                let (mut x, mut y) = (0.0f32, 0.0f32);
                for j in 0..2 * LATERAL_HALF + 1 {
                    x += w[j][k] * rows_re[j][k];
                    y += w[j][k] * rows_im[j][k];
                }
                *e = (x * x + y * y).sqrt() * gk;
            }
        }
    }

    /// Log compression and scan conversion of `s.env` into `out`.
    #[inline(always)]
    fn compress_and_convert(&self, s: &mut Scratch, out: &mut [u8]) {
        // 20 log10(x) = 20 log10(2) log2(x).
        const DB_PER_LOG2: f32 = 6.020_6;
        for v in s.env.iter_mut() {
            let db = DB_PER_LOG2 * fast_log2(v.max(1e-12));
            *v = ((db - self.db_floor) * self.grey_per_db).clamp(0.0, 255.0);
        }
        out.fill(0);
        let ns = self.geometry.n_samples;
        let g = &s.env;
        for e in &self.lut {
            // The four samples around the pixel (one bounds check for all).
            let q = &g[e.base as usize..e.base as usize + ns + 2];
            let top = q[0] + (q[1] - q[0]) * e.wk;
            let bot = q[ns] + (q[ns + 1] - q[ns]) * e.wk;
            let v = top + (bot - top) * e.wl;
            out[e.pixel as usize] = (v + 0.5) as u8;
        }
    }
}

impl Core {
    /// Trace, PSF and receive chain into `s.env`, then (with `out`) log
    /// compression and scan conversion into `out`.
    #[inline(always)]
    fn process_generic(
        &self,
        job: &RenderJob<'_>,
        tgc: bool,
        s: &mut Scratch,
        out: Option<&mut [u8]>,
    ) {
        self.trace(job, s);
        self.envelope(tgc, s);
        if let Some(out) = out {
            self.compress_and_convert(s, out);
        }
    }

    /// The per-image pipeline (one non-inlined function around the inlined
    /// stages).
    fn process(&self, job: &RenderJob<'_>, tgc: bool, s: &mut Scratch, out: Option<&mut [u8]>) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                unsafe { self.process_avx2(job, tgc, s, out) };
                return;
            }
        }
        self.process_generic(job, tgc, s, out);
    }

    /// [`Core::process_generic`] compiled for AVX2 (wider vectors for the
    /// per-sample loops). No operation is fused, so the results are the same
    /// bits as the baseline build's.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn process_avx2(
        &self,
        job: &RenderJob<'_>,
        tgc: bool,
        s: &mut Scratch,
        out: Option<&mut [u8]>,
    ) {
        self.process_generic(job, tgc, s, out);
    }
}

impl Renderer {
    /// A renderer for `probe` (a validated config), with TGC as `probe.tgc` says.
    pub fn new(probe: &ProbeConfig) -> Self {
        let core = Core::new(probe);
        let n = core.geometry.n_lines * core.geometry.n_samples;
        let ns = core.geometry.n_samples;
        // Build the shared lattice now rather than inside the first render.
        let _ = ScattererField::global();
        Self {
            core,
            tgc: probe.tgc,
            scratch: Scratch::new(n, ns),
        }
    }

    /// Fan and image geometry (scale, line angles, sample ranges).
    pub fn geometry(&self) -> &FanGeometry {
        &self.core.geometry
    }

    /// Switches time-gain compensation on or off (`probe.tgc` at creation).
    pub fn set_tgc(&mut self, on: bool) {
        self.tgc = on;
    }

    /// Whether time-gain compensation is on.
    pub fn tgc(&self) -> bool {
        self.tgc
    }

    /// Length of the envelope buffer of [`Renderer::render_envelope`]
    /// (`n_lines * n_samples`).
    pub fn envelope_len(&self) -> usize {
        self.core.geometry.n_lines * self.core.geometry.n_samples
    }

    /// Renders the 8-bit B-mode image of the probe plane into `out`
    /// (`IMAGE_SIZE * IMAGE_SIZE`, row-major, row 0 at the face). `coupling`
    /// holds the acoustic coupling in [0, 1] at evenly spaced positions along
    /// the array (-x end first; any length >= 1, interpolated); echo
    /// amplitude scales with it, 0 is an air gap. Allocation-free.
    pub fn render(
        &mut self,
        phantom: &Phantom,
        probe_in_world: &Isometry3<f64>,
        t_s: f64,
        coupling: &[f32],
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        if out.len() != IMAGE_PIXELS {
            return Err(RenderError::OutputSize {
                got: out.len(),
                expected: IMAGE_PIXELS,
            });
        }
        let job = RenderJob {
            phantom,
            probe_in_world: *probe_in_world,
            t_s,
            coupling,
        };
        self.core.check(&job)?;
        self.core
            .process(&job, self.tgc, &mut self.scratch, Some(out));
        Ok(())
    }

    /// The linear envelope before log compression (after PSF, TGC and gain),
    /// on the polar grid: `out[l * n_samples + k]` for line `l`, sample `k`,
    /// length [`Renderer::envelope_len`]. A unit-scatter tissue (liver) with
    /// its attenuation compensated has unit mean envelope power.
    pub fn render_envelope(
        &mut self,
        phantom: &Phantom,
        probe_in_world: &Isometry3<f64>,
        t_s: f64,
        coupling: &[f32],
        out: &mut [f32],
    ) -> Result<(), RenderError> {
        if out.len() != self.envelope_len() {
            return Err(RenderError::OutputSize {
                got: out.len(),
                expected: self.envelope_len(),
            });
        }
        let job = RenderJob {
            phantom,
            probe_in_world: *probe_in_world,
            t_s,
            coupling,
        };
        self.core.check(&job)?;
        self.core.process(&job, self.tgc, &mut self.scratch, None);
        out.copy_from_slice(&self.scratch.env);
        Ok(())
    }

    /// Renders many images in parallel (rayon) into `out`, which holds
    /// `jobs.len()` consecutive images.
    pub fn render_batch(&self, jobs: &[RenderJob<'_>], out: &mut [u8]) -> Result<(), RenderError> {
        if out.len() != jobs.len() * IMAGE_PIXELS {
            return Err(RenderError::OutputSize {
                got: out.len(),
                expected: jobs.len() * IMAGE_PIXELS,
            });
        }
        for job in jobs {
            self.core.check(job)?;
        }
        let n = self.envelope_len();
        let ns = self.core.geometry.n_samples;
        out.par_chunks_mut(IMAGE_PIXELS)
            .zip(jobs.par_iter())
            .for_each_init(
                || Scratch::new(n, ns),
                |scratch, (img, job)| {
                    self.core.process(job, self.tgc, scratch, Some(img));
                },
            );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_log2_matches_std() {
        for &x in &[1e-9f32, 0.001, 0.3, 1.0, 1.5, 2.0, 3.7, 1000.0, 6.5e7] {
            let err = (fast_log2(x) - x.log2()).abs();
            assert!(err < 2e-4, "log2({x}): error {err}");
        }
    }
}
