//! Tissue classes of the phantom and their acoustic properties.
//!
//! Values are typical literature values gathered in
//! `shared/reference/ultrasound-physics.md`; the source of each is cited next
//! to it. `scatter` is this simulator's relative backscatter amplitude
//! (liver = 1, the usual reference grey of abdominal scanning), chosen to give
//! the textbook relative echogenicities (Szabo, "Diagnostic Ultrasound
//! Imaging", 2nd ed. 2014, ch. 8; Rumack, "Diagnostic Ultrasound", 5th ed.,
//! kidney chapter: cortex iso/hypoechoic to liver, pyramids darker, sinus
//! hyperechoic, blood anechoic).

/// One tissue class of the phantom.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Tissue {
    /// Outside the body: no transmission.
    Air = 0,
    /// Coupling gel between the transducer face and the skin.
    Gel,
    /// Epidermis and dermis.
    Skin,
    /// Subcutaneous fat.
    Fat,
    /// Fibrous septa inside the subcutaneous fat.
    Septum,
    /// Skeletal muscle (abdominal wall, posterior muscles).
    Muscle,
    /// Liver parenchyma.
    Liver,
    /// Perirenal and retroperitoneal fat around the kidney.
    PerirenalFat,
    /// Fibrous renal capsule.
    Capsule,
    /// Renal cortex.
    Cortex,
    /// Medullary pyramids.
    Medulla,
    /// Renal sinus (fat, vessels, collecting system).
    Sinus,
    /// Blood or urine in large vessels and the renal pelvis (fluid).
    Blood,
    /// Rib (cortical bone).
    Bone,
}

/// Number of tissue classes (length of per-tissue lookup tables).
pub const TISSUE_COUNT: usize = 14;

/// Acoustic properties of one tissue.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AcousticProperties {
    /// Speed of sound, m/s.
    pub speed_m_s: f64,
    /// Characteristic acoustic impedance, MRayl (10^6 kg m^-2 s^-1).
    pub impedance_mrayl: f64,
    /// Amplitude attenuation coefficient, dB/cm/MHz (one way).
    pub attenuation_db_cm_mhz: f64,
    /// Relative backscatter (speckle) amplitude; liver = 1.
    pub scatter: f64,
}

impl Tissue {
    /// Every tissue, in discriminant order.
    pub const ALL: [Tissue; TISSUE_COUNT] = [
        Tissue::Air,
        Tissue::Gel,
        Tissue::Skin,
        Tissue::Fat,
        Tissue::Septum,
        Tissue::Muscle,
        Tissue::Liver,
        Tissue::PerirenalFat,
        Tissue::Capsule,
        Tissue::Cortex,
        Tissue::Medulla,
        Tissue::Sinus,
        Tissue::Blood,
        Tissue::Bone,
    ];

    /// Index into per-tissue tables.
    pub fn index(self) -> usize {
        self as usize
    }

    /// True for the tissues that belong to the kidney (they move with it).
    pub fn is_kidney(self) -> bool {
        matches!(
            self,
            Tissue::Capsule | Tissue::Cortex | Tissue::Medulla | Tissue::Sinus | Tissue::Blood
        )
    }

    /// The tissue's acoustic properties.
    pub fn properties(self) -> AcousticProperties {
        let (speed_m_s, impedance_mrayl, attenuation_db_cm_mhz, scatter) = match self {
            // Air at 20 C: c = 343 m/s, Z = 413 Rayl (Kinsler et al., "Fundamentals
            // of Acoustics", 4th ed., table); the attenuation only has to block.
            Tissue::Air => (343.0, 0.000_413, 1000.0, 0.0),
            // Aquasonic-type coupling gel is impedance-matched to soft tissue
            // (Szabo 2014, sec. 3.4: ~1.5 MRayl); treated as lossless here.
            Tissue::Gel => (1540.0, 1.54, 0.0, 0.0),
            // Skin: c ~1615 m/s, density ~1090 kg/m^3 (Duck 1990, "Physical
            // Properties of Tissue", ch. 4), attenuation ~2 dB/cm/MHz (Duck 1990).
            Tissue::Skin => (1615.0, 1.76, 2.0, 1.3),
            // Subcutaneous fat: c 1450-1480, Z 1.33-1.38, 0.5-0.6 dB/cm/MHz
            // (Duck 1990; Goss et al. 1978/1980 compilations); hypoechoic.
            Tissue::Fat => (1465.0, 1.36, 0.55, 0.25),
            // Fibrous (collagen-rich) connective tissue: stiffer and denser than
            // muscle, c ~1600+ m/s (Duck 1990, tendon/connective tissue ~1700);
            // thin bright septa.
            Tissue::Septum => (1620.0, 1.75, 1.5, 2.0),
            // Muscle: c 1580-1590, Z 1.65-1.74, 1.0-1.3 dB/cm/MHz (Duck 1990;
            // Goss et al. 1978).
            Tissue::Muscle => (1585.0, 1.70, 1.1, 0.5),
            // Liver: c 1570-1580, Z 1.65-1.69, 0.5-0.9 dB/cm/MHz (Duck 1990;
            // Goss et al. 1980); the reference grey.
            Tissue::Liver => (1575.0, 1.67, 0.7, 1.0),
            // Perirenal fat: fat values (Duck 1990); in vivo it is interspersed
            // with fibrous strands and looks moderately echogenic.
            Tissue::PerirenalFat => (1465.0, 1.38, 0.6, 1.8),
            // Renal capsule: fibrous connective tissue (as Septum, Duck 1990).
            Tissue::Capsule => (1620.0, 1.75, 1.5, 1.8),
            // Kidney cortex: c 1560-1570, Z 1.62-1.65, 0.8-1.0 dB/cm/MHz
            // (Duck 1990; Goss et al. 1978); iso/hypoechoic to liver.
            Tissue::Cortex => (1565.0, 1.635, 0.9, 0.6),
            // Medullary pyramids: c ~1560, Z ~1.62, ~0.8 dB/cm/MHz (Duck 1990);
            // darker than cortex.
            Tissue::Medulla => (1560.0, 1.62, 0.8, 0.18),
            // Renal sinus (fat, vessels): c ~1450-1480, Z ~1.4, ~0.6 dB/cm/MHz
            // (Duck 1990, fat); bright because of its many fat/fibrous interfaces.
            Tissue::Sinus => (1465.0, 1.40, 0.6, 2.6),
            // Blood: c 1570-1585, Z 1.61-1.66, 0.15-0.2 dB/cm/MHz (Duck 1990);
            // anechoic, so what lies behind it is enhanced.
            Tissue::Blood => (1578.0, 1.63, 0.18, 0.02),
            // Cortical bone: c 3000-4000, Z 6-8 MRayl, 10-20 dB/cm/MHz
            // (Duck 1990, ch. 5; Szabo 2014 appendix B).
            Tissue::Bone => (3500.0, 7.0, 15.0, 1.5),
        };
        AcousticProperties {
            speed_m_s,
            impedance_mrayl,
            attenuation_db_cm_mhz,
            scatter,
        }
    }
}

/// Intensity reflection coefficient at normal incidence between two media,
/// `R = ((Z2 - Z1) / (Z2 + Z1))^2` (Szabo 2014, eq. 3.32).
pub fn reflection_coefficient(z1_mrayl: f64, z2_mrayl: f64) -> f64 {
    let r = (z2_mrayl - z1_mrayl) / (z2_mrayl + z1_mrayl);
    r * r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_is_in_discriminant_order() {
        for (i, t) in Tissue::ALL.iter().enumerate() {
            assert_eq!(t.index(), i);
        }
    }

    #[test]
    fn reflection_of_bone_and_air_dominates_soft_tissue() {
        let muscle = Tissue::Muscle.properties().impedance_mrayl;
        let fat = Tissue::Fat.properties().impedance_mrayl;
        let bone = Tissue::Bone.properties().impedance_mrayl;
        let air = Tissue::Air.properties().impedance_mrayl;
        let soft = reflection_coefficient(fat, muscle);
        assert!(soft > 0.005 && soft < 0.03, "fat/muscle R = {soft}");
        assert!(reflection_coefficient(muscle, bone) > 0.3);
        assert!(reflection_coefficient(muscle, air) > 0.99);
    }
}
