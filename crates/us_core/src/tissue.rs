//! The whole-face soft-tissue law `F(d) = k d (1 + (d / d_ref)^p)`: pure functions of
//! [`ContactConfig`], shared by the contact model (`us_sim::contact::law`), the config
//! validator (the stiffness the force limit must hold against) and the controller docs.

use crate::config::ContactConfig;

/// Whole-face quasi-static tissue reaction `F(d) = k d (1 + (d / d_ref)^p)` in N
/// for an indentation `d` (m); zero for `d <= 0` (the tissue cannot pull).
///
/// Defaults (k = 600 N/m, p = 2, d_ref = 20 mm) give 0.6 N/mm at small
/// indentation (abdominal soft tissue: 0.3-2 N/mm, DESIGN.md "Known facts"),
/// 8 N at 10.5 mm and 24 N at 20 mm (tens of mm at 20 N).
#[inline]
pub fn tissue_force_n(depth_m: f64, cfg: &ContactConfig) -> f64 {
    if depth_m <= 0.0 {
        return 0.0;
    }
    let ratio = depth_m / cfg.stiffening_depth_m;
    cfg.stiffness_n_per_m * depth_m * (1.0 + pow(ratio, cfg.stiffening_exponent))
}

/// `x^p` for `x >= 0`, by repeated multiplication for the common small
/// integer exponents (several times faster than `powf` in the servo loop).
#[inline]
fn pow(x: f64, p: f64) -> f64 {
    if p == 2.0 {
        x * x
    } else if p == 1.0 {
        x
    } else if p == 3.0 {
        x * x * x
    } else {
        x.powf(p)
    }
}

/// Tangent stiffness `dF/dd` (N/m) of [`tissue_force_n`] at indentation `d`.
#[inline]
pub fn tissue_stiffness_n_per_m(depth_m: f64, cfg: &ContactConfig) -> f64 {
    let d = depth_m.max(0.0);
    let ratio = d / cfg.stiffening_depth_m;
    cfg.stiffness_n_per_m
        * (1.0 + (1.0 + cfg.stiffening_exponent) * ratio.powf(cfg.stiffening_exponent))
}

/// Indentation (m) at which [`tissue_force_n`] equals `force_n` (bisection; 0 for `force_n <= 0`).
pub fn indentation_for_force_m(force_n: f64, cfg: &ContactConfig) -> f64 {
    if force_n <= 0.0 {
        return 0.0;
    }
    // F(d) >= k d, so d <= force / k brackets the root.
    let (mut lo, mut hi) = (0.0, force_n / cfg.stiffness_n_per_m);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if tissue_force_n(mid, cfg) < force_n {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}
