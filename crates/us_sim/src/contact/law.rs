//! The soft-tissue laws of the contact model: pure functions, no geometry.
//!
//! The tissue under the probe is modelled as an elastic foundation (the
//! Winkler foundation of K. L. Johnson, *Contact Mechanics*, Cambridge
//! University Press, 1985, "elastic foundation model"): each area element of the transducer face carries a pressure
//! that depends only on its own indentation. The element law is scaled so that
//! a face pressed uniformly (flat skin, face parallel to it) follows the
//! configured whole-face law `F(d) = k d (1 + (d / d_ref)^p)`.

// The whole-face law lives in us_core, where the config validator and the
// controller's force guard need it too; the contact model uses it from here.
pub use us_core::tissue::{indentation_for_force_m, tissue_force_n, tissue_stiffness_n_per_m};

/// Pressure (Pa) at which the gel couples the element fully to the skin.
///
/// Modelling choice, not a measured constant: coupling gel needs a light but
/// definite pressure to squeeze out air. 2 kPa (15 mmHg) is a quarter of the
/// mean face pressure at a typical 8 N scan force on a 9.4 cm^2 convex face,
/// so the array ends lose coupling first when the probe is pressed lightly,
/// as they do on a real convex probe.
pub const COUPLING_FULL_PRESSURE_PA: f64 = 2.0e3;

/// Tangential displacement (m) of a stuck face point at which it starts to slip.
///
/// Regularisation length of the bristle (Dahl / Haessig-Friedland 1991)
/// friction model: the tangential spring of a stuck point is `mu f_n / delta`,
/// so the force reaches `mu f_n` after `delta` of pre-sliding displacement.
/// 0.5 mm is of the order of skin pre-sliding (skin stretch before slip) and
/// much larger than the 2-20 um a point moves in one 2 ms servo step, so stick
/// is resolved by the step.
pub const PRESLIDING_DISPLACEMENT_M: f64 = 0.5e-3;

/// Gel coupling in [0, 1] of a face region under mean contact pressure `pressure_pa`:
/// 0 without pressure, rising linearly to 1 at [`COUPLING_FULL_PRESSURE_PA`].
#[inline]
pub fn coupling_from_pressure(pressure_pa: f64) -> f32 {
    if pressure_pa <= 0.0 {
        0.0
    } else {
        (pressure_pa / COUPLING_FULL_PRESSURE_PA).min(1.0) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use us_core::config::ContactConfig;

    #[test]
    fn default_law_matches_hand_computed_values() {
        let cfg = ContactConfig::default();
        // 600 * 0.01 * (1 + (0.01/0.02)^2) = 6 * 1.25 = 7.5 N.
        assert!((tissue_force_n(0.01, &cfg) - 7.5).abs() < 1e-12);
        // 600 * 0.02 * (1 + 1) = 24 N.
        assert!((tissue_force_n(0.02, &cfg) - 24.0).abs() < 1e-12);
        assert_eq!(tissue_force_n(-0.001, &cfg), 0.0);
        assert_eq!(tissue_force_n(0.0, &cfg), 0.0);
    }

    #[test]
    fn stiffness_is_the_derivative_of_the_force() {
        let cfg = ContactConfig::default();
        for d in [0.001, 0.008, 0.02, 0.035] {
            let h = 1e-7;
            let fd = (tissue_force_n(d + h, &cfg) - tissue_force_n(d - h, &cfg)) / (2.0 * h);
            assert!(
                (fd - tissue_stiffness_n_per_m(d, &cfg)).abs() < 1e-4 * fd,
                "d = {d}"
            );
        }
        // Small-indentation stiffness is the configured k (0.6 N/mm).
        assert!((tissue_stiffness_n_per_m(0.0, &cfg) - 600.0).abs() < 1e-12);
    }

    #[test]
    fn indentation_inverts_the_force_law() {
        let cfg = ContactConfig::default();
        for f in [0.5, 8.0, 20.0, 35.0] {
            let d = indentation_for_force_m(f, &cfg);
            assert!((tissue_force_n(d, &cfg) - f).abs() < 1e-9, "f = {f}");
        }
        // DESIGN.md: tens of mm of indentation at 20 N.
        let d20 = indentation_for_force_m(20.0, &cfg);
        assert!(d20 > 0.015 && d20 < 0.03, "{d20}");
    }

    #[test]
    fn coupling_ramps_to_one_at_the_threshold() {
        assert_eq!(coupling_from_pressure(0.0), 0.0);
        assert_eq!(coupling_from_pressure(-5.0), 0.0);
        assert!((coupling_from_pressure(0.5 * COUPLING_FULL_PRESSURE_PA) - 0.5).abs() < 1e-6);
        assert_eq!(
            coupling_from_pressure(10.0 * COUPLING_FULL_PRESSURE_PA),
            1.0
        );
    }
}
