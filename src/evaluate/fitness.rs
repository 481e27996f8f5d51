//! Built-in fitness functions. Higher is better.

use crate::error::Error;
use crate::evaluate::gains::{at_output, AtFrequency, Gains};
use crate::physics::modes::BandGap;
use crate::scene::objective::{Objective, ObjectiveForm};
use crate::scene::{Case, CaseSet, FitnessKind, Named};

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
    // With other than two inputs, AND-ness and XOR-ness are the gates over
    // the cases with an input driven, and `g11` reads every input driven.
    let n = gains.inputs();
    let driven = || CaseSet { inputs: n, bias: false }.all();
    let table =
        |gate: &dyn Fn(usize) -> bool| -> Vec<(Case, bool)> { driven().iter().map(|&c| (c, gate(c.ones()))).collect() };
    let value = match kind {
        FitnessKind::AndNess if n != 2 && n != 0 => gate_ness(&table(&|ones| ones == n), gains)?,
        FitnessKind::XorNess if n != 2 && n != 0 => gate_ness(&table(&|ones| ones % 2 == 1), gains)?,
        FitnessKind::G11 if n != 2 && n != 0 => g(driven()[0])?,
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

/// The values of the names an expression reads
/// ([`crate::scene::objective::EXPRESSION_NAMES`] and every measured
/// gain) for a set of gains, a band gap and, in steady state, the number of
/// periodic cases (a missing one is NaN).
pub fn expression_values(gains: &Gains, gap: Option<BandGap>, periodic: Option<usize>) -> Vec<(&'static str, f64)> {
    let g = |c: Case| gains.get(c).unwrap_or(f64::NAN);
    let mut v = vec![
        ("G11", g(Case::C11)),
        ("G10", g(Case::C10)),
        ("G01", g(Case::C01)),
        ("band_gap", gap.map_or(f64::NAN, |b| b.width)),
        ("gap_low", gap.map_or(f64::NAN, |b| b.low)),
        ("gap_high", gap.map_or(f64::NAN, |b| b.high)),
        ("periodic", periodic.map_or(f64::NAN, |n| n as f64)),
    ];
    v.extend(gains.iter().filter(|(c, _)| c.inputs() != 2 || *c == Case::C00).map(|(c, g)| (c.gain_key(), g)));
    v
}

/// A gate's fitness: the mean gain of the cases whose output it wants
/// loud over the mean gain of those it wants quiet, computed as
/// `n_quiet * sum(loud) / (n_loud * sum(quiet))`, which for the tables of
/// AND (100) and XOR (011) is [`and_ness`] and [`xor_ness`] bit for bit.
pub fn gate_ness(table: &[(Case, bool)], gains: &Gains) -> Result<f64, Error> {
    let (mut loud, mut quiet) = (None::<f64>, None::<f64>);
    let (mut n_loud, mut n_quiet) = (0.0, 0.0);
    for &(c, wanted) in table {
        let g = gains.require(c)?;
        let (sum, n) = if wanted { (&mut loud, &mut n_loud) } else { (&mut quiet, &mut n_quiet) };
        *sum = Some(sum.map_or(g, |s| s + g));
        *n += 1.0;
    }
    Ok(safe_ratio(n_quiet * loud.unwrap_or(0.0), n_loud * quiet.unwrap_or(0.0)))
}

impl Objective {
    /// Its value for the gains at each of the drive's frequencies (the
    /// first is the drive's first component, which the built-in fitnesses
    /// and the names G11, G10, G01 read), a band gap and, in steady state,
    /// the number of periodic cases: an error, never NaN or an infinity,
    /// when it cannot be computed.
    pub fn value(&self, spectrum: &[AtFrequency], gap: Option<BandGap>, periodic: Option<usize>) -> Result<f64, Error> {
        use evalexpr::{ContextWithMutableFunctions, ContextWithMutableVariables, Function, HashMapContext, Value};
        let first = spectrum.first().map(|a| a.gains).unwrap_or_default();
        let bad = |m: String| Error::Numerical { context: format!("the objective {:?}", self.text()), message: m };
        let tree = match &self.form {
            ObjectiveForm::Kind(k) => return value(*k, &first, gap),
            ObjectiveForm::Gate { omega, table, output } => {
                let g = at_output(spectrum, *omega, *output)
                    .ok_or_else(|| bad(not_a_reading(*omega, *output, spectrum)))?;
                let v = gate_ness(table, g)?;
                return if v.is_finite() { Ok(v) } else { Err(bad(format!("gives {v}, not a finite number"))) };
            }
            ObjectiveForm::Expression(t) => t,
        };
        let mut ctx = HashMapContext::<evalexpr::DefaultNumericTypes>::new();
        for (k, v) in expression_values(&first, gap, periodic) {
            ctx.set_value(k.into(), Value::Float(v)).expect("settable");
        }
        let spectrum = spectrum.to_vec();
        ctx.set_function(
            "gain".into(),
            Function::new(move |arg: &Value<evalexpr::DefaultNumericTypes>| {
                let inputs = spectrum.first().map_or(2, |a| a.gains.inputs());
                let (case, w, output) = gain_arguments(arg, inputs)?;
                let g = at_output(&spectrum, w, output)
                    .ok_or_else(|| evalexpr::EvalexprError::CustomMessage(not_a_reading(w, output, &spectrum)))?;
                let v = Case::from_label(&case).and_then(|c| g.get(c)).ok_or_else(|| {
                    let mut cases: Vec<Case> = g.iter().map(|(c, _)| c).collect();
                    cases.sort();
                    let cases: Vec<&str> = cases.iter().map(|c| c.label()).collect();
                    evalexpr::EvalexprError::CustomMessage(format!(
                        "{GAIN_CALL_ERROR} case {case:?}: the cases are {}",
                        cases.join(", ")
                    ))
                })?;
                Ok(Value::Float(v))
            }),
        )
        .expect("settable");
        let v = tree.eval_with_context(&ctx).map_err(|e| bad(e.to_string()))?;
        let v = v.as_number().map_err(|e| bad(format!("not a number: {e}")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(bad(format!("gives {v}, not a finite number")))
        }
    }
}

/// The words that begin an error of a `gain(case, omega)` call that names
/// no case or no frequency of the drive.
pub const GAIN_CALL_ERROR: &str = "gain: cannot read";

/// Why `omega` cannot be read: it is none of the drive's frequencies.
pub fn not_a_drive_frequency(omega: f64, spectrum: &[AtFrequency]) -> String {
    let mut list: Vec<String> = spectrum.iter().map(|a| crate::io::number(a.omega)).collect();
    list.dedup();
    format!(
        "{GAIN_CALL_ERROR} omega = {}: not a frequency of the drive (its frequencies: {})",
        crate::io::number(omega),
        list.join(", ")
    )
}

/// Why the gains at `omega` of `output` cannot be read: the frequency is
/// not the drive's, or the particle is not an output.
pub fn not_a_reading(omega: f64, output: Option<usize>, spectrum: &[AtFrequency]) -> String {
    match output {
        Some(o) if !spectrum.iter().any(|a| a.output.is_none_or(|p| p == o)) => {
            let mut list: Vec<String> = spectrum.iter().filter_map(|a| a.output).map(|p| p.to_string()).collect();
            list.dedup();
            format!("{GAIN_CALL_ERROR} output {o}: not an output particle (the outputs: {})", list.join(", "))
        }
        _ => not_a_drive_frequency(omega, spectrum),
    }
}

/// The arguments of `gain(case, omega[, output])`: the case as "11" (or a
/// number such as 11, 10 or 1, its leading zeros added up to the `inputs`
/// digits of the cases read), the frequency and the output particle, if
/// given.
pub fn gain_arguments(
    arg: &evalexpr::Value<evalexpr::DefaultNumericTypes>,
    inputs: usize,
) -> Result<(String, f64, Option<usize>), evalexpr::EvalexprError> {
    use evalexpr::Value;
    let t = match arg.as_fixed_len_tuple(3) {
        Ok(t) => t,
        Err(_) => arg.as_fixed_len_tuple(2)?,
    };
    let case = match &t[0] {
        Value::String(s) => s.clone(),
        Value::Int(i) => format!("{i:0width$}", width = inputs.max(1)),
        other => {
            return Err(evalexpr::EvalexprError::CustomMessage(format!(
                "{GAIN_CALL_ERROR} case {other}: the case must be \"11\", \"10\" or \"01\""
            )))
        }
    };
    let output = match t.get(2) {
        None => None,
        Some(Value::Int(i)) if *i >= 0 => Some(*i as usize),
        Some(other) => {
            return Err(evalexpr::EvalexprError::CustomMessage(format!(
                "{GAIN_CALL_ERROR} output {other}: the output must be a particle's index, as 27"
            )))
        }
    };
    Ok((case, t[1].as_number()?, output))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table of a gate by its bits over the paper's three cases.
    fn paper(bits: [bool; 3]) -> Vec<(Case, bool)> {
        Case::ALL.into_iter().zip(bits).collect()
    }

    #[test]
    fn the_and_and_xor_tables_are_the_papers_and_ness_and_xor_ness_bit_for_bit() {
        let mut rng = 0x2545f4914f6cdd1du64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..1000 {
            let (g11, g10, g01) = (next(), next(), next());
            let g: Gains = [(Case::C11, g11), (Case::C10, g10), (Case::C01, g01)].into_iter().collect();
            let and = gate_ness(&paper([true, false, false]), &g).unwrap();
            assert_eq!(and.to_bits(), and_ness(g11, g10, g01).to_bits());
            let xor = gate_ness(&paper([false, true, true]), &g).unwrap();
            assert_eq!(xor.to_bits(), xor_ness(g11, g10, g01).to_bits());
            // The named gates over the paper's cases are those tables.
            for (name, v) in [("and", and), ("xor", xor)] {
                let spectrum = [AtFrequency { omega: 7.0, output: None, gains: g }];
                let o = Objective::parse(&format!("{name}@7"), CaseSet::PAIR).unwrap();
                assert_eq!(o.value(&spectrum, None, None).unwrap().to_bits(), v.to_bits(), "{name}");
            }
        }
        // "010": G10 over the mean of G11 and G01.
        let g: Gains = [(Case::C11, 0.5), (Case::C10, 3.0), (Case::C01, 1.5)].into_iter().collect();
        assert_eq!(gate_ness(&paper([false, true, false]), &g).unwrap(), 3.0);
        // A gain it reads that was not measured is an error naming it.
        let partial: Gains = [(Case::C11, 1.0)].into_iter().collect();
        assert!(gate_ness(&paper([true, false, false]), &partial).unwrap_err().to_string().contains("G10"));
    }

    #[test]
    fn a_gate_objective_reads_the_gains_at_its_own_frequency() {
        let at = |omega, g11, g10, g01| AtFrequency {
            omega,
            output: None,
            gains: [(Case::C11, g11), (Case::C10, g10), (Case::C01, g01)].into_iter().collect(),
        };
        let spectrum = [at(7.0, 4.0, 1.0, 1.0), at(10.5, 1.0, 3.0, 5.0)];
        let value = |t: &str| Objective::parse(t, CaseSet::PAIR).unwrap().value(&spectrum, None, None);
        assert_eq!(value("and@7").unwrap(), 4.0);
        assert_eq!(value("xor@10.5").unwrap(), 4.0);
        assert_eq!(value("and-ness").unwrap(), 4.0, "the built-in names read the first frequency");
        assert_eq!(value("gain(\"01\", 10.5) - G11").unwrap(), 1.0);
        assert!(value("and@8").unwrap_err().to_string().contains("not a frequency of the drive"));
        assert!(value("gain(\"00\", 7)").unwrap_err().to_string().contains(GAIN_CALL_ERROR));
        assert_eq!(value("gain(1, 7)").unwrap(), 1.0, "the number 1 is case 01");
        assert!(Objective::parse("nand@7", CaseSet::PAIR).unwrap_err().contains("needs a bias port"));
        assert!(Objective::parse("bogus@7", CaseSet::PAIR).unwrap_err().contains("unknown gate"));
        assert!(Objective::parse("1000@7", CaseSet::PAIR).unwrap_err().contains("as 3 bits"));
        assert!(Objective::parse("and@-1", CaseSet::PAIR).unwrap_err().contains("not a positive number"));
    }

    #[test]
    fn with_a_bias_port_nand_wants_three_cases_loud_and_and_ness_stays_the_papers() {
        let biased = CaseSet { inputs: 2, bias: true };
        assert_eq!(biased.labels(), "11, 10, 01, 00");
        let g: Gains = [(Case::C11, 0.5), (Case::C10, 2.0), (Case::C01, 3.0), (Case::C00, 4.0)].into_iter().collect();
        let spectrum = [AtFrequency { omega: 7.0, output: None, gains: g }];
        let value = |t: &str| Objective::parse(t, biased).unwrap().value(&spectrum, None, None).unwrap();
        // NAND: the mean of G10, G01, G00 over G11.
        assert_eq!(value("nand@7"), 9.0 / (3.0 * 0.5));
        assert_eq!(value("0111@7"), value("nand@7"));
        // NOR: G00 over the mean of the rest; AND now counts G00 as quiet.
        assert_eq!(value("nor@7"), 3.0 * 4.0 / 5.5);
        assert_eq!(value("and@7"), 3.0 * 0.5 / 9.0);
        // The built-in AND-ness reads the paper's three cases only.
        assert_eq!(value("and-ness"), and_ness(0.5, 2.0, 3.0));
        assert_eq!(value("G00 / G11"), 8.0);
        assert!(Objective::parse("100@7", biased).unwrap_err().contains("as 4 bits"));
    }

    #[test]
    fn three_inputs_have_seven_cases_and_the_gates_count_the_driven_inputs() {
        let three = CaseSet { inputs: 3, bias: false };
        assert_eq!(three.labels(), "111, 110, 101, 100, 011, 010, 001");
        let g: Gains = three.all().into_iter().map(|c| (c, 1.0 + c.ones() as f64)).collect();
        let spectrum = [AtFrequency { omega: 7.0, output: None, gains: g }];
        let value = |t: &str| Objective::parse(t, three).unwrap().value(&spectrum, None, None).unwrap();
        // AND: G111 = 4 over the mean of the six others (3 of 3, 3 of 2).
        assert_eq!(value("and@7"), 6.0 * 4.0 / 15.0);
        assert_eq!(value("and-ness"), value("and@7"));
        // XOR (odd parity): 111, 100, 010, 001 loud (4, 2, 2, 2), the rest 3.
        assert_eq!(value("xor@7"), 3.0 * 10.0 / (4.0 * 9.0));
        assert_eq!(value("g11"), 4.0);
        assert_eq!(value("1000000@7"), value("and@7"));
        assert_eq!(value("gain(11, 7)"), 3.0, "the number 11 is case 011 of three inputs");
    }
}
