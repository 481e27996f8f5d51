//! Objectives and fitness expressions: a built-in fitness by name, a gate
//! at one of the drive's frequencies as its truth table (`and@7`), or an
//! expression over the gains and the band gap (the language `rescore`
//! reads). Parsed and checked here, with the scene; their values are
//! computed by `evaluate::fitness`.

use crate::scene::{Case, CaseSet, FitnessKind, Named};

/// The names a fitness expression may read besides the gains (`G11`, and
/// with other ports `G00`, `G101` and so on: "G" and a case's label): the
/// band gap's width and edges, and, in steady state, the number of
/// simulated cases whose response is a periodic orbit (`periodic`; an
/// objective such as `"periodic"` favours designs whose every case settles).
pub const EXPRESSION_NAMES: [&str; 7] = ["G11", "G10", "G01", "band_gap", "gap_low", "gap_high", "periodic"];

/// Whether an expression may read `name`: one of [`EXPRESSION_NAMES`] or
/// the gain of some case (which the scene checks it has).
pub fn is_expression_name(name: &str) -> bool {
    EXPRESSION_NAMES.contains(&name) || Case::from_gain_key(name).is_some()
}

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
        if !is_expression_name(v) {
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
/// built-in ones: the gain of a case at one of the drive's frequencies
/// (and, with several outputs, at the output particle given third).
pub const GAIN_FUNCTION: (&str, &str) = ("gain", "gain(case, omega[, output])");

/// One objective of a multi-objective search (maximised): a built-in
/// fitness, a gate at one of the drive's frequencies (`and@7`, `xor@10.5`,
/// `010@7`; at an output other than the first, `xor@10.5:25`), or an
/// expression over [`EXPRESSION_NAMES`] and `gain(case, omega[, output])`
/// (the language of `rescore`).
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
    /// A gate at one frequency: the output wanted (`true` loud) in each
    /// of the ports' cases, at the output particle named (`None`: the
    /// first output).
    Gate { omega: f64, table: Vec<(Case, bool)>, output: Option<usize> },
}

/// A gate's output (true: loud) for `ones` driven inputs of `n`.
type GateRule = fn(usize, usize) -> bool;

/// The gates known by name, each as its output (true: loud) for the
/// number of driven inputs out of all the inputs.
const GATES: [(&str, GateRule); 6] = [
    ("and", |ones, n| ones == n),
    ("or", |ones, _| ones > 0),
    ("xor", |ones, _| ones % 2 == 1),
    ("nand", |ones, n| ones != n),
    ("nor", |ones, _| ones == 0),
    ("xnor", |ones, _| ones % 2 == 0),
];

/// A gate by name (`and`, `or`, `xor`, `nand`, `nor`, `xnor`) or truth
/// table over the cases of `set`: the output wanted in each case in their
/// canonical order, as one bit each ("100" for AND of two inputs: the
/// cases 11, 10, 01; four bits with a bias port: 11, 10, 01, 00); at
/// least one case wanted loud and one quiet.
fn gate_table(name: &str, set: CaseSet) -> Result<Vec<(Case, bool)>, String> {
    let cases = set.all();
    let table: Vec<(Case, bool)> = if let Some((_, f)) = GATES.iter().find(|g| g.0 == name) {
        if f(0, set.inputs) && !set.bias {
            return Err(format!(
                "the gate {name:?} wants the output loud with no input driven, which needs a bias port (`ports.bias`)"
            ));
        }
        cases.iter().map(|&c| (c, f(c.ones(), set.inputs))).collect()
    } else {
        let b = name.as_bytes();
        if b.len() != cases.len() || !b.iter().all(|c| matches!(c, b'0' | b'1')) {
            let names: Vec<&str> = GATES.iter().map(|g| g.0).collect();
            return Err(format!(
                "unknown gate {name:?}: a gate is one of {} or its outputs in the cases {} as {} bits",
                names.join(", "),
                set.labels(),
                cases.len()
            ));
        }
        cases.iter().zip(b).map(|(&c, &bit)| (c, bit == b'1')).collect()
    };
    if table.iter().all(|t| t.1) || table.iter().all(|t| !t.1) {
        return Err(format!("the gate {name:?} wants every case alike: it needs a case with output 1 and one with 0"));
    }
    Ok(table)
}

impl Objective {
    /// A built-in fitness by name (`and-ness`, `xor-ness`, `band-gap`,
    /// `g11`), a gate over the cases of `set`, else an expression; the
    /// error says what is wrong.
    pub fn parse(text: &str, set: CaseSet) -> Result<Objective, String> {
        let t = text.trim();
        let form =
            match (FitnessKind::from_name(t), t.split_once('@')) {
                (Some(k), _) => ObjectiveForm::Kind(k),
                (None, Some((gate, at))) if !gate.contains(['(', '"']) => {
                    let table = gate_table(gate.trim(), set)?;
                    // `GATE@OMEGA`, or `GATE@OMEGA:OUTPUT` at another output.
                    let (omega, output) = match at.split_once(':') {
                        Some((w, o)) => {
                            let o = o
                                .trim()
                                .parse::<usize>()
                                .map_err(|_| format!("the gate's output {:?} is not a particle's index", o.trim()))?;
                            (w, Some(o))
                        }
                        None => (at, None),
                    };
                    let omega: f64 =
                        omega.trim().parse().ok().filter(|w: &f64| w.is_finite() && *w > 0.0).ok_or_else(|| {
                            format!("the gate's frequency {:?} is not a positive number", omega.trim())
                        })?;
                    ObjectiveForm::Gate { omega, table, output }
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

    /// The output particle a gate objective names (`and@7:25`), if any.
    pub fn gate_output(&self) -> Option<usize> {
        match self.form {
            ObjectiveForm::Gate { output, .. } => output,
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

    /// The cases it reads, of those of `set` (an expression may name
    /// others, which the scene refuses).
    pub fn cases_read(&self, set: CaseSet) -> Vec<Case> {
        match &self.form {
            ObjectiveForm::Kind(k) => k.cases_read(set),
            ObjectiveForm::Expression(t) => {
                // `gain(case, omega)` may read any case.
                if t.iter_function_identifiers().any(|f| f == GAIN_FUNCTION.0) {
                    return set.all();
                }
                let names: Vec<&str> = t.iter_read_variable_identifiers().collect();
                set.all().into_iter().filter(|c| names.contains(&c.gain_key())).collect()
            }
            ObjectiveForm::Gate { table, .. } => table.iter().map(|t| t.0).collect(),
        }
    }

    /// The gains its expression names that are not cases of `set`.
    pub fn foreign_gains(&self, set: CaseSet) -> Vec<String> {
        match &self.form {
            ObjectiveForm::Expression(t) => t
                .iter_read_variable_identifiers()
                .filter(|v| Case::from_gain_key(v).is_some_and(|c| !set.contains(c)))
                .map(str::to_string)
                .collect(),
            _ => Vec::new(),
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
