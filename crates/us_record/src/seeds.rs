//! The seeds of demonstration `k`: its phantom (a training patient from a training
//! `phantom.seed`), its start pose and its sonographer.

use us_core::config::Config;

/// Phantom seeds below this are training patients (config docs: >= 1000 are evaluation).
pub const TRAINING_PHANTOMS: u64 = us_sim::phantom::EVALUATION_SEED_START;

/// SplitMix64 finaliser: independent seeds for each demonstration and role.
pub fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Seeds of demonstration (or session episode) `k`: (phantom, start pose, sonographer).
///
/// Phantoms count up from `phantom.seed` and stay in its range: from a training seed
/// they wrap within the training phantoms, from an evaluation seed (>= 1000) they go on
/// through held-out phantoms and never reach a training one.
pub fn demo_seeds(cfg: &Config, seed: u64, k: u32) -> (u64, u64, u64) {
    let base = cfg.phantom.seed;
    let phantom = if base < TRAINING_PHANTOMS {
        (base + u64::from(k)) % TRAINING_PHANTOMS
    } else {
        base + u64::from(k)
    };
    let start = mix(mix(seed, 0x7374_6172_7473), u64::from(k));
    let hand = mix(mix(seed, 0x736f_6e6f), u64::from(k));
    (phantom, start, hand)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_seeds_differ_per_demo_and_stay_training_patients() {
        let cfg = Config::default();
        let a = demo_seeds(&cfg, 0, 0);
        let b = demo_seeds(&cfg, 0, 1);
        assert_ne!(a, b);
        assert_ne!(a.1, a.2, "start and hand seeds must be independent");
        assert_eq!(demo_seeds(&cfg, 0, 0), a, "seeds are a pure function");
        for k in 0..2000 {
            assert!(demo_seeds(&cfg, 5, k).0 < TRAINING_PHANTOMS);
        }
        assert_ne!(
            demo_seeds(&cfg, 1, 0),
            a,
            "the recording seed changes the draws"
        );
    }
}
