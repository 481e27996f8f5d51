//! Re-scoring: recordings ranked under a fitness expression over their
//! gains, band gap and `gain(case, omega)`, with no simulation.

use super::analyse::{analyse, AnalyseOptions, Signals};
use super::Recording;
use crate::error::Error;
use crate::evaluate::{AtFrequency, Evaluation, Gains};
use crate::physics::modes::BandGap;
use crate::scene::Case;
use rayon::prelude::*;
use serde::Serialize;
use std::path::PathBuf;
use std::sync::Arc;

/// The names a fitness expression may read.
pub use crate::scene::objective::EXPRESSION_NAMES;

/// A fitness expression, checked once and evaluated per recording.
pub struct FitnessExpr {
    text: String,
    tree: evalexpr::Node,
}

impl FitnessExpr {
    /// Parse an expression over [`EXPRESSION_NAMES`] and `gain(case, omega)`
    /// (e.g. `gain("11", 14)`: the gain of case 11 at omega = 14). An
    /// unknown name or a syntax error is a clear error.
    pub fn parse(text: &str) -> Result<FitnessExpr, Error> {
        let tree = crate::scene::objective::parse_expression(text, &[crate::scene::objective::GAIN_FUNCTION])
            .map_err(|e| Error::Invalid(format!("--fitness {text:?}: {e}")))?;
        Ok(FitnessExpr { text: text.to_string(), tree })
    }

    /// Evaluate on one recording.
    pub fn eval(&self, rec: &Recording) -> Result<f64, Error> {
        self.eval_on(rec, &analyse(rec, AnalyseOptions::default())?)
    }

    /// Evaluate on one recording whose analysis (with its own settings) is
    /// `base`. A steady recording is scored as its evaluation scored its
    /// objectives: where a case is aperiodic, the lowest value its gains'
    /// error bars allow ([`crate::evaluate::steady::pessimistic`]).
    fn eval_on(&self, rec: &Recording, base: &Evaluation) -> Result<f64, Error> {
        let sig = Arc::new(Signals::of(rec)?);
        match &base.steady {
            Some(cases) => {
                let periodic = Some(crate::evaluate::steady::periodic_cases(cases));
                crate::evaluate::steady::pessimistic(
                    |s| self.eval_at(rec, &sig, Some(s), &s[0].gains, base.band_gap, periodic),
                    &base.spectrum(),
                    cases,
                )
            }
            None => self.eval_at(rec, &sig, None, &base.gains, base.band_gap, None),
        }
    }

    /// The expression's value at these gains; `gain(case, omega)` reads
    /// `spectrum` at the frequencies it holds (a steady recording's gains,
    /// as read from its solves), and the recorded signals elsewhere.
    fn eval_at(
        &self,
        rec: &Recording,
        sig: &Arc<Signals>,
        spectrum: Option<&[AtFrequency]>,
        gains: &Gains,
        gap: Option<BandGap>,
        periodic: Option<usize>,
    ) -> Result<f64, Error> {
        use evalexpr::{ContextWithMutableFunctions, ContextWithMutableVariables, Function, HashMapContext, Value};
        let mut ctx = HashMapContext::<evalexpr::DefaultNumericTypes>::new();
        for (k, v) in crate::evaluate::fitness::expression_values(gains, gap, periodic) {
            ctx.set_value(k.into(), Value::Float(v)).expect("settable");
        }
        let s = sig.clone();
        let inputs = sig.output.keys().next().map_or(2, String::len);
        let first = sig.outputs.first().copied();
        let held = spectrum.map(<[AtFrequency]>::to_vec).unwrap_or_default();
        ctx.set_function(
            "gain".into(),
            Function::new(move |arg: &Value<evalexpr::DefaultNumericTypes>| {
                let (case, w, output) = crate::evaluate::fitness::gain_arguments(arg, inputs)?;
                let at = held
                    .iter()
                    .find(|a| (a.omega - w).abs() <= 1e-9 * w && (output.is_none() || a.output.or(first) == output));
                if let Some(g) = at.and_then(|a| Case::from_label(&case).and_then(|c| a.gains.get(c))) {
                    return Ok(Value::Float(g));
                }
                s.gain_at(&case, w, None, output)
                    .map(Value::Float)
                    .map_err(|e| evalexpr::EvalexprError::CustomMessage(format!("gain({case}, {w}): {e}")))
            }),
        )
        .expect("settable");
        let v = self
            .tree
            .eval_with_context(&ctx)
            .map_err(|e| Error::Invalid(format!("{}: --fitness {:?}: {e}", rec.path.display(), self.text)))?;
        let v = v.as_number().map_err(|e| {
            Error::Invalid(format!("{}: --fitness {:?} is not a number: {e}", rec.path.display(), self.text))
        })?;
        // A NaN or an infinity is never ranked (a name the recording lacks,
        // such as band_gap without modes, reads as NaN).
        if !v.is_finite() {
            return Err(Error::Invalid(format!(
                "{}: --fitness {:?} gives {v}, not a finite number (band_gap, gap_low and gap_high are NaN in a recording without modes, periodic in every recording)",
                rec.path.display(),
                self.text
            )));
        }
        Ok(v)
    }
}

/// One recording's new score.
#[derive(Debug, Clone, Serialize)]
pub struct Scored {
    /// Rank (1 is best).
    pub rank: usize,
    /// The new fitness.
    pub value: f64,
    /// The genome.
    pub genome: String,
    /// The scene.
    pub scene: String,
    /// The recorded fitness.
    pub recorded_fitness: f64,
    /// Gains as recorded (recomputed).
    pub gains: Gains,
    /// The file.
    pub file: String,
}

/// Score every recording (read in parallel) and rank them, best first; the
/// second list holds files that could not be scored and why.
pub fn rescore(files: &[PathBuf], expr: &FitnessExpr) -> (Vec<Scored>, Vec<String>) {
    let results: Vec<Result<Scored, Error>> = files
        .par_iter()
        .map(|f| {
            let rec = Recording::read_signals(f)?;
            let base = analyse(&rec, AnalyseOptions::default())?;
            let value = expr.eval_on(&rec, &base)?;
            Ok(Scored {
                rank: 0,
                value,
                genome: base.genome,
                scene: base.scene,
                recorded_fitness: base.fitness.value,
                gains: base.gains,
                file: f.display().to_string(),
            })
        })
        .collect();
    let mut ok = Vec::new();
    let mut bad = Vec::new();
    for r in results {
        match r {
            Ok(s) => ok.push(s),
            Err(e) => bad.push(e.to_string()),
        }
    }
    ok.sort_by(|a, b| b.value.total_cmp(&a.value).then(a.file.cmp(&b.file)));
    for (i, s) in ok.iter_mut().enumerate() {
        s.rank = i + 1;
    }
    (ok, bad)
}
