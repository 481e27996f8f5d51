//! The offline analyser: gains, fitness and band gap recomputed from a
//! recording alone (no simulation), and re-scoring of recordings under new
//! fitness expressions.

use crate::error::Error;
use crate::evaluate::{fitness_value, Evaluation, FitnessValue, Positions, RelaxInfo, Work};
use crate::measure::EstimatorSettings;
use crate::modes::BandGap;
use crate::record::{proto, Recording};
use crate::scene::{Case, Estimator, FitnessKind};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// What to change from the recording's own settings.
#[derive(Debug, Clone, Copy, Default)]
pub struct AnalyseOptions {
    /// Measure the output at this angular frequency instead of the drive's.
    pub omega: Option<f64>,
    /// Use this estimator instead of the recording's.
    pub estimator: Option<Estimator>,
}

/// A recording's signals, ready to measure.
#[derive(Debug, Clone)]
pub struct Signals {
    /// Output coordinate by case label.
    pub output: BTreeMap<String, Vec<f64>>,
    /// Each input's coordinate and amplitude by case label.
    pub inputs: BTreeMap<String, Vec<(Vec<f64>, f64)>>,
    /// Sample spacing (dt times the recording's decimation).
    pub dt: f64,
    /// The drive frequency.
    pub omega: f64,
    /// Estimator settings as recorded.
    pub estimator: Estimator,
    /// Paper estimator window.
    pub window: f64,
    /// Lock-in settling time.
    pub settle: f64,
}

fn missing(path: &Path, what: &str) -> Error {
    Error::Invalid(format!("{}: the recording has no {what}", path.display()))
}

impl Signals {
    /// Extract the signals of a recording.
    pub fn of(rec: &Recording) -> Result<Signals, Error> {
        let e = rec.evaluation.as_ref().ok_or_else(|| missing(&rec.path, "/evaluation message"))?;
        let p = rec.packing.as_ref().ok_or_else(|| missing(&rec.path, "/packing message"))?;
        let mut output = BTreeMap::new();
        for (label, s) in &rec.outputs {
            if s.iter().any(|v| v.is_nan()) {
                return Err(Error::Invalid(format!(
                    "{}: a frame of case {label} lacks the output particle {}",
                    rec.path.display(),
                    p.output
                )));
            }
            output.insert(label.clone(), s.clone());
        }
        let mut inputs = BTreeMap::new();
        for (label, series) in &rec.inputs {
            let amps = rec.amplitudes.get(label);
            let per: Vec<(Vec<f64>, f64)> = series
                .iter()
                .enumerate()
                .map(|(i, s)| (s.clone(), amps.and_then(|a| a.get(i)).copied().unwrap_or(0.0)))
                .collect();
            inputs.insert(label.clone(), per);
        }
        let estimator = Estimator::from_name(&e.estimator).ok_or_else(|| {
            Error::Invalid(format!("{}: unknown estimator {:?} in /evaluation", rec.path.display(), e.estimator))
        })?;
        Ok(Signals {
            output,
            inputs,
            dt: e.dt * e.record_every.max(1) as f64,
            omega: e.omega,
            estimator,
            window: e.window,
            settle: e.settle,
        })
    }

    fn settings(&self, omega: f64, estimator: Option<Estimator>) -> EstimatorSettings {
        EstimatorSettings {
            estimator: estimator.unwrap_or(self.estimator),
            dt: self.dt,
            omega,
            window: self.window,
            settle: self.settle,
        }
    }

    /// The gain of a case measured at `omega`: the output's amplitude there
    /// over the sum of the driven inputs' amplitudes at the drive frequency.
    pub fn gain(&self, case: &str, omega: f64, estimator: Option<Estimator>) -> Result<f64, Error> {
        let out = self.output.get(case).ok_or_else(|| Error::Invalid(format!("no case {case} in the recording")))?;
        let inputs =
            self.inputs.get(case).ok_or_else(|| Error::Invalid(format!("no drive of case {case} in the recording")))?;
        let at_drive = self.settings(self.omega, estimator);
        let mut denom = 0.0;
        for (s, amp) in inputs {
            if *amp > 0.0 {
                denom += at_drive.amplitude(s)?;
            }
        }
        let num = self.settings(omega, estimator).amplitude(out)?;
        Ok(crate::fitness::safe_ratio(num, denom))
    }
}

fn kind_of(name: &str) -> Option<FitnessKind> {
    [FitnessKind::AndNess, FitnessKind::XorNess, FitnessKind::BandGap, FitnessKind::G11]
        .into_iter()
        .find(|k| k.name() == name)
}

fn band_gap(m: &proto::BandGap) -> BandGap {
    BandGap { width: m.width, low: m.low, high: m.high }
}

/// Recompute an evaluation from a recording: the same JSON keys as
/// `evaluate`, with `work` all zero (nothing was simulated).
pub fn analyse(rec: &Recording, opts: AnalyseOptions) -> Result<Evaluation, Error> {
    let t0 = Instant::now();
    let sig = Signals::of(rec)?;
    let e = rec.evaluation.as_ref().expect("checked by Signals::of");
    let scene = rec.scene.as_ref().expect("a recording has a scene");
    let omega = opts.omega.unwrap_or(sig.omega);
    let mut gains = BTreeMap::new();
    for case in Case::ALL {
        if sig.output.contains_key(case.label()) {
            gains.insert(case.gain_key().to_string(), sig.gain(case.label(), omega, opts.estimator)?);
        }
    }
    let gap = rec.modes.as_ref().and_then(|m| m.band_gap.as_ref()).map(band_gap);
    let kind = kind_of(&e.fitness_name).ok_or_else(|| {
        Error::Invalid(format!("{}: unknown fitness {:?} in /evaluation", rec.path.display(), e.fitness_name))
    })?;
    let value = fitness_value(kind, &gains, gap);
    let live: Option<Evaluation> = serde_json::from_str(&e.result_json).ok();
    let p = rec.packing.as_ref().expect("checked by Signals::of");
    Ok(Evaluation {
        scene: live.as_ref().map(|l| l.scene.clone()).unwrap_or_else(|| scene.preset.clone()),
        preset: (!scene.preset.is_empty()).then(|| scene.preset.clone()),
        genome: scene.genome.clone(),
        omega,
        estimator: opts.estimator.unwrap_or(sig.estimator).name().to_string(),
        gains,
        fitness: FitnessValue { name: e.fitness_name.clone(), value },
        band_gap: gap,
        eigenfrequencies: rec.modes.as_ref().map(|m| m.frequencies.clone()),
        relaxed: Positions { x: p.x.clone(), y: p.y.clone() },
        relaxation: live.as_ref().map(|l| l.relaxation.clone()).unwrap_or(RelaxInfo {
            method: String::new(),
            steps: 0,
            residual: 0.0,
            converged: true,
        }),
        dt: sig.dt,
        steps: sig.output.values().map(Vec::len).max().unwrap_or(0),
        extremes: live.as_ref().map(|l| l.extremes.clone()).unwrap_or_default(),
        twin: None,
        adaptive: live.as_ref().and_then(|l| l.adaptive.clone()),
        work: Work::default(),
        seconds: t0.elapsed().as_secs_f64(),
        traces: None,
    })
}

/// Every `.mcap` file named, or found (recursively) in a named folder, sorted.
pub fn recording_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, Error> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), Error> {
        let rd = std::fs::read_dir(dir).map_err(|e| Error::Io { path: dir.display().to_string(), source: e })?;
        for entry in rd.flatten() {
            let p = entry.path();
            if p.is_dir() {
                walk(&p, out)?;
            } else if p.extension().is_some_and(|x| x == "mcap") {
                out.push(p);
            }
        }
        Ok(())
    }
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            walk(p, &mut files)?;
        } else if p.exists() {
            files.push(p.clone());
        } else {
            return Err(Error::Invalid(format!("{}: no such file or folder", p.display())));
        }
    }
    files.sort();
    files.dedup();
    Ok(files)
}

/// The names a fitness expression may read.
pub const EXPRESSION_NAMES: [&str; 6] = ["G11", "G10", "G01", "band_gap", "gap_low", "gap_high"];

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
        let tree = evalexpr::build_operator_tree::<evalexpr::DefaultNumericTypes>(text)
            .map_err(|e| Error::Invalid(format!("--fitness {text:?}: syntax error: {e}")))?;
        for v in tree.iter_read_variable_identifiers() {
            if !EXPRESSION_NAMES.contains(&v) {
                return Err(Error::Invalid(format!(
                    "--fitness {text:?}: unknown name {v:?}; the names are {} and the function gain(case, omega)",
                    EXPRESSION_NAMES.join(", ")
                )));
            }
        }
        for f in tree.iter_function_identifiers() {
            let builtin = f.starts_with("math::") || ["min", "max", "floor", "ceil", "round", "if"].contains(&f);
            if f != "gain" && !builtin {
                return Err(Error::Invalid(format!(
                    "--fitness {text:?}: unknown function {f:?}; use gain(case, omega) or the math:: functions"
                )));
            }
        }
        Ok(FitnessExpr { text: text.to_string(), tree })
    }

    /// Evaluate on one recording.
    pub fn eval(&self, rec: &Recording) -> Result<f64, Error> {
        use evalexpr::{ContextWithMutableFunctions, ContextWithMutableVariables, Function, HashMapContext, Value};
        let sig = Arc::new(Signals::of(rec)?);
        let mut ctx = HashMapContext::<evalexpr::DefaultNumericTypes>::new();
        let base = analyse(rec, AnalyseOptions::default())?;
        let g = |k: &str| base.gains.get(k).copied().unwrap_or(f64::NAN);
        let gap = base.band_gap;
        let values = [
            ("G11", g("G11")),
            ("G10", g("G10")),
            ("G01", g("G01")),
            ("band_gap", gap.map(|b| b.width).unwrap_or(f64::NAN)),
            ("gap_low", gap.map(|b| b.low).unwrap_or(f64::NAN)),
            ("gap_high", gap.map(|b| b.high).unwrap_or(f64::NAN)),
        ];
        for (k, v) in values {
            ctx.set_value(k.into(), Value::Float(v)).expect("settable");
        }
        let s = sig.clone();
        ctx.set_function(
            "gain".into(),
            Function::new(move |arg: &Value<evalexpr::DefaultNumericTypes>| {
                let t = arg.as_fixed_len_tuple(2)?;
                let case = match &t[0] {
                    Value::String(s) => s.clone(),
                    Value::Int(i) => format!("{i:02}"),
                    other => {
                        return Err(evalexpr::EvalexprError::CustomMessage(format!(
                            "gain: the case must be \"11\", \"10\" or \"01\", got {other}"
                        )))
                    }
                };
                let w = t[1].as_number()?;
                s.gain(&case, w, None)
                    .map(Value::Float)
                    .map_err(|e| evalexpr::EvalexprError::CustomMessage(format!("gain({case}, {w}): {e}")))
            }),
        )
        .expect("settable");
        let v = self
            .tree
            .eval_with_context(&ctx)
            .map_err(|e| Error::Invalid(format!("{}: --fitness {:?}: {e}", rec.path.display(), self.text)))?;
        v.as_number().map_err(|e| {
            Error::Invalid(format!("{}: --fitness {:?} is not a number: {e}", rec.path.display(), self.text))
        })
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
    pub gains: BTreeMap<String, f64>,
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
            let value = expr.eval(&rec)?;
            let base = analyse(&rec, AnalyseOptions::default())?;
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
