//! Built-in fitness functions. Higher is better.

use crate::scene::{Case, FitnessKind};

/// A ratio whose zero denominator gives a defined value: 0 when the
/// numerator is 0 too, and `num / f64::MIN_POSITIVE` capped at `1e300`
/// otherwise. Never NaN for finite, non-negative inputs.
pub fn safe_ratio(num: f64, den: f64) -> f64 {
    if den > 0.0 {
        num / den
    } else if num == 0.0 {
        0.0
    } else {
        1e300
    }
}

/// The cases a fitness reads.
pub fn cases_read(kind: FitnessKind) -> Vec<Case> {
    match kind {
        FitnessKind::AndNess | FitnessKind::XorNess => Case::ALL.to_vec(),
        FitnessKind::G11 => vec![Case::C11],
        FitnessKind::BandGap => Vec::new(),
    }
}

/// Whether a fitness reads the modes.
pub fn reads_modes(kind: FitnessKind) -> bool {
    kind == FitnessKind::BandGap
}

/// AND-ness `G11 / ((G10 + G01)/2)`, computed as `2 G11 / (G10 + G01)`.
pub fn and_ness(g11: f64, g10: f64, g01: f64) -> f64 {
    safe_ratio(2.0 * g11, g10 + g01)
}

/// XOR-ness `((G10 + G01)/2) / G11`, computed as `(G10 + G01) / (2 G11)`.
pub fn xor_ness(g11: f64, g10: f64, g01: f64) -> f64 {
    safe_ratio(g10 + g01, 2.0 * g11)
}
