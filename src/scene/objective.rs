//! Objectives and fitness expressions: a built-in fitness by name, or an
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

/// One objective of a multi-objective search (maximised): a built-in
/// fitness, or an expression over [`EXPRESSION_NAMES`] (the language of
/// `rescore`, without `gain(case, omega)`, which reads a recording).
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
}

impl Objective {
    /// A built-in fitness by name (`and-ness`, `xor-ness`, `band-gap`,
    /// `g11`), else an expression; the error says what is wrong.
    pub fn parse(text: &str) -> Result<Objective, String> {
        let form = match FitnessKind::from_name(text.trim()) {
            Some(k) => ObjectiveForm::Kind(k),
            None => ObjectiveForm::Expression(parse_expression(text, &[])?),
        };
        Ok(Objective { text: text.to_string(), form })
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
                let names: Vec<&str> = t.iter_read_variable_identifiers().collect();
                Case::ALL.into_iter().filter(|c| names.contains(&c.gain_key())).collect()
            }
        }
    }

    /// Whether it reads `periodic`, which only the steady estimator measures.
    pub fn reads_periodic(&self) -> bool {
        match &self.form {
            ObjectiveForm::Kind(_) => false,
            ObjectiveForm::Expression(t) => t.iter_read_variable_identifiers().any(|v| v == "periodic"),
        }
    }

    /// Whether it reads the modes (the band gap).
    pub fn reads_modes(&self) -> bool {
        match &self.form {
            ObjectiveForm::Kind(k) => k.reads_modes(),
            ObjectiveForm::Expression(t) => {
                t.iter_read_variable_identifiers().any(|v| ["band_gap", "gap_low", "gap_high"].contains(&v))
            }
        }
    }
}
