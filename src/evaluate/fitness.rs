//! Built-in fitness functions. Higher is better.

use crate::error::Error;
use crate::evaluate::gains::Gains;
use crate::physics::modes::BandGap;
use crate::scene::objective::{Objective, ObjectiveForm};
use crate::scene::{Case, FitnessKind, Named};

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

/// AND-ness `G11 / ((G10 + G01)/2)`, computed as `2 G11 / (G10 + G01)`.
pub fn and_ness(g11: f64, g10: f64, g01: f64) -> f64 {
    safe_ratio(2.0 * g11, g10 + g01)
}

/// XOR-ness `((G10 + G01)/2) / G11`, computed as `(G10 + G01) / (2 G11)`.
pub fn xor_ness(g11: f64, g10: f64, g01: f64) -> f64 {
    safe_ratio(g10 + g01, 2.0 * g11)
}

/// The fitness `kind` of a set of gains and a band gap; a gain or band gap
/// the fitness reads that is missing or not a finite number is an error, so
/// that no NaN or infinity is ever ranked as a fitness.
pub fn value(kind: FitnessKind, gains: &Gains, gap: Option<BandGap>) -> Result<f64, Error> {
    let not_finite = |what: String, v: f64| Error::Numerical {
        context: format!("the {} fitness", kind.name()),
        message: format!("{what} is {v}, not a finite number"),
    };
    let g = |c: Case| {
        let v = gains.require(c)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(not_finite(format!("the gain {}", c.gain_key()), v))
        }
    };
    let value = match kind {
        FitnessKind::AndNess => and_ness(g(Case::C11)?, g(Case::C10)?, g(Case::C01)?),
        FitnessKind::XorNess => xor_ness(g(Case::C11)?, g(Case::C10)?, g(Case::C01)?),
        FitnessKind::G11 => g(Case::C11)?,
        FitnessKind::BandGap => {
            gap.ok_or_else(|| Error::Invalid("no band gap (the modes were not computed or have one frequency)".into()))?
                .width
        }
    };
    if value.is_finite() {
        Ok(value)
    } else {
        Err(not_finite("its value".into(), value))
    }
}

/// The values of [`crate::scene::objective::EXPRESSION_NAMES`] for a set
/// of gains, a band gap and, in steady state, the number of periodic cases
/// (a missing one is NaN).
pub fn expression_values(gains: &Gains, gap: Option<BandGap>, periodic: Option<usize>) -> [(&'static str, f64); 7] {
    let g = |c: Case| gains.get(c).unwrap_or(f64::NAN);
    [
        ("G11", g(Case::C11)),
        ("G10", g(Case::C10)),
        ("G01", g(Case::C01)),
        ("band_gap", gap.map_or(f64::NAN, |b| b.width)),
        ("gap_low", gap.map_or(f64::NAN, |b| b.low)),
        ("gap_high", gap.map_or(f64::NAN, |b| b.high)),
        ("periodic", periodic.map_or(f64::NAN, |n| n as f64)),
    ]
}

impl Objective {
    /// Its value for a set of gains, a band gap and, in steady state, the
    /// number of periodic cases: an error, never NaN or an infinity, when it
    /// cannot be computed.
    pub fn value(&self, gains: &Gains, gap: Option<BandGap>, periodic: Option<usize>) -> Result<f64, Error> {
        use evalexpr::{ContextWithMutableVariables, HashMapContext, Value};
        let tree = match &self.form {
            ObjectiveForm::Kind(k) => return value(*k, gains, gap),
            ObjectiveForm::Expression(t) => t,
        };
        let mut ctx = HashMapContext::<evalexpr::DefaultNumericTypes>::new();
        for (k, v) in expression_values(gains, gap, periodic) {
            ctx.set_value(k.into(), Value::Float(v)).expect("settable");
        }
        let bad = |m: String| Error::Numerical { context: format!("the objective {:?}", self.text()), message: m };
        let v = tree.eval_with_context(&ctx).map_err(|e| bad(e.to_string()))?;
        let v = v.as_number().map_err(|e| bad(format!("not a number: {e}")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(bad(format!("gives {v}, not a finite number")))
        }
    }
}
