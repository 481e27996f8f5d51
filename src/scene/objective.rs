//! Objectives and fitness expressions: a built-in fitness by name, a gate
//! at one of the drive's frequencies as its truth table (`and@7`), or an
//! expression over the gains and the band gap (the language `rescore`
//! reads). Parsed and checked here, with the scene; their values are
//! computed by `evaluate::fitness`.

use crate::scene::{Case, FitnessKind, Named};

/// The names a fitness expression may read: the gains, the band gap's
/// width and edges, and, in steady state, the number of simulated cases
/// whose response is a periodic orbit (`periodic`; an objective such as
/// `"periodic"` favours designs whose every case settles).
pub const EXPRESSION_NAMES: [&str; 7] = ["G11", "G10", "G01", "band_gap", "gap_low", "gap_high", "periodic"];

/// Parse a fitness expression over [`EXPRESSION_NAMES`], the `math::`
/// functions, `min`, `max`, `floor`, `ceil`, `round`, `if`, and the
/// functions in `more` (name and signature, as `("gain", "gain(case,
/// omega)")`); the error says what is wrong (without naming where the
/// expression came from).
pub fn parse_expression(text: &str, more: &[(&str, &str)]) -> Result<evalexpr::Node, String> {
    let tree = evalexpr::build_operator_tree::<evalexpr::DefaultNumericTypes>(text)
        .map_err(|e| format!("syntax error: {e}"))?;
    let signatures: Vec<&str> = more.iter().map(|m| m.1).collect();
    let also = if more.is_empty() { String::new() } else { format!(" and the function {}", signatures.join(", ")) };
    for v in tree.iter_read_variable_identifiers() {
        if !EXPRESSION_NAMES.contains(&v) {
            return Err(format!("unknown name {v:?}; the names are {}{also}", EXPRESSION_NAMES.join(", ")));
        }
    }
    for f in tree.iter_function_identifiers() {
        let builtin = f.starts_with("math::") || ["min", "max", "floor", "ceil", "round", "if"].contains(&f);
        if !builtin && !more.iter().any(|m| m.0 == f) {
            let uses = if more.is_empty() { String::new() } else { format!("use {} or ", signatures.join(", ")) };
            return Err(format!("unknown function {f:?}; {uses}the math:: functions"));
        }
    }
    Ok(tree)
}

/// The function an objective's expression may call besides the
/// built-in ones: the gain of a case at one of the drive's frequencies.
pub const GAIN_FUNCTION: (&str, &str) = ("gain", "gain(case, omega)");

/// One objective of a multi-objective search (maximised): a built-in
/// fitness, a gate at one of the drive's frequencies (`and@7`, `xor@10.5`,
/// `010@7`), or an expression over [`EXPRESSION_NAMES`] and
/// `gain(case, omega)` (the language of `rescore`).
#[derive(Debug, Clone)]
pub struct Objective {
    text: String,
    pub(crate) form: ObjectiveForm,
}

/// What an objective is.
#[derive(Debug, Clone)]
pub(crate) enum ObjectiveForm {
    /// A built-in fitness.
    Kind(FitnessKind),
    /// An expression, checked.
    Expression(evalexpr::Node),
    /// A gate at one frequency: the output wanted (`true` loud) in the
    /// cases 11, 10 and 01.
    Gate { omega: f64, table: [bool; 3] },
}

/// A gate by name or truth table: `and` (100), `xor` (011), or the output
/// wanted in the cases 11, 10 and 01 as three bits, at least one of them
/// 1 and one 0.
fn gate_table(name: &str) -> Result<[bool; 3], String> {
    let bits = match name {
        "and" => "100",
        "xor" => "011",
        other => other,
    };
    let b = bits.as_bytes();
    if b.len() != 3 || !b.iter().all(|c| matches!(c, b'0' | b'1')) {
        return Err(format!(
            "unknown gate {name:?}: a gate is \"and\", \"xor\" or its outputs in the cases 11, 10, 01 as three bits, as \"010\""
        ));
    }
    let t = [b[0] == b'1', b[1] == b'1', b[2] == b'1'];
    if t.iter().all(|&v| v) || t.iter().all(|&v| !v) {
        return Err(format!("the gate {name:?} wants every case alike: it needs a case with output 1 and one with 0"));
    }
    Ok(t)
}

impl Objective {
    /// A built-in fitness by name (`and-ness`, `xor-ness`, `band-gap`,
    /// `g11`), else an expression; the error says what is wrong.
    pub fn parse(text: &str) -> Result<Objective, String> {
        let t = text.trim();
        let form =
            match (FitnessKind::from_name(t), t.split_once('@')) {
                (Some(k), _) => ObjectiveForm::Kind(k),
                (None, Some((gate, omega))) if !gate.contains(['(', '"']) => {
                    let table = gate_table(gate.trim())?;
                    let omega: f64 =
                        omega.trim().parse().ok().filter(|w: &f64| w.is_finite() && *w > 0.0).ok_or_else(|| {
                            format!("the gate's frequency {:?} is not a positive number", omega.trim())
                        })?;
                    ObjectiveForm::Gate { omega, table }
                }
                _ => ObjectiveForm::Expression(parse_expression(text, &[GAIN_FUNCTION])?),
            };
        Ok(Objective { text: text.to_string(), form })
    }

    /// The frequency a gate objective is read at.
    pub fn gate_omega(&self) -> Option<f64> {
        match self.form {
            ObjectiveForm::Gate { omega, .. } => Some(omega),
            _ => None,
        }
    }

    /// A built-in fitness as an objective.
    pub fn kind(kind: FitnessKind) -> Objective {
        Objective { text: kind.name(), form: ObjectiveForm::Kind(kind) }
    }

    /// The objective as written.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The cases it reads.
    pub fn cases_read(&self) -> Vec<Case> {
        match &self.form {
            ObjectiveForm::Kind(k) => k.cases_read(),
            ObjectiveForm::Expression(t) => {
                // `gain(case, omega)` may read any case.
                if t.iter_function_identifiers().any(|f| f == GAIN_FUNCTION.0) {
                    return Case::ALL.to_vec();
                }
                let names: Vec<&str> = t.iter_read_variable_identifiers().collect();
                Case::ALL.into_iter().filter(|c| names.contains(&c.gain_key())).collect()
            }
            ObjectiveForm::Gate { .. } => Case::ALL.to_vec(),
        }
    }

    /// Whether it reads `periodic`, which only the steady estimator measures.
    pub fn reads_periodic(&self) -> bool {
        match &self.form {
            ObjectiveForm::Kind(_) | ObjectiveForm::Gate { .. } => false,
            ObjectiveForm::Expression(t) => t.iter_read_variable_identifiers().any(|v| v == "periodic"),
        }
    }

    /// Whether it reads the modes (the band gap).
    pub fn reads_modes(&self) -> bool {
        match &self.form {
            ObjectiveForm::Kind(k) => k.reads_modes(),
            ObjectiveForm::Gate { .. } => false,
            ObjectiveForm::Expression(t) => {
                t.iter_read_variable_identifiers().any(|v| ["band_gap", "gap_low", "gap_high"].contains(&v))
            }
        }
    }
}
