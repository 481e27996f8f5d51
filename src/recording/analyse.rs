//! The offline analyser: gains, fitness and band gap recomputed from a
//! recording alone (no simulation), and re-scoring of recordings under new
//! fitness expressions.

use crate::error::Error;
use crate::evaluate::measure::EstimatorSettings;
use crate::evaluate::steady::SteadyCase;
use crate::evaluate::{gains, Evaluation, FitnessValue, Gains, Positions, RelaxInfo, Work};
use crate::physics::modes::BandGap;
use crate::recording::{proto, Recording};
use crate::scene::{Case, Estimator, FitnessKind, Named};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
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
    /// The output particles, the first (`output`'s) first.
    pub outputs: Vec<usize>,
    /// The further outputs' coordinates by case label, in the order of
    /// `outputs[1..]`.
    pub more_outputs: BTreeMap<String, Vec<Vec<f64>>>,
    /// Each input's coordinate and amplitude by case label.
    pub inputs: BTreeMap<String, Vec<(Vec<f64>, f64)>>,
    /// Sample spacing (dt times the recording's decimation).
    pub dt: f64,
    /// The drive frequency (its first component's).
    pub omega: f64,
    /// Every component's frequency, the first first.
    pub drive: Vec<f64>,
    /// The angular frequency of the components' common period (`omega`
    /// for one), whose whole periods a lock-in window holds.
    pub base: f64,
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
        check_packing(rec, p)?;
        let mut output = BTreeMap::new();
        // Every case holds the samples the evaluation says it recorded: a
        // run's steps, or a steady case's first solve's stretch.
        let every = e.record_every.max(1);
        let steady = e.estimator == Estimator::Steady.name();
        for (label, s) in &rec.outputs {
            let orbit = super::topics::orbit(label);
            let (steps, source) = match rec.orbits.get(label).and_then(|o| o.first()) {
                Some(o) if steady => (
                    o.steps_per_period.saturating_mul(u64::from(o.periods)),
                    format!("its first solve ({orbit}) is {} period(s) of {} steps", o.periods, o.steps_per_period),
                ),
                _ if steady => {
                    return Err(Error::Invalid(format!(
                        "{}: case {label} of a steady evaluation has no {orbit} messages: the recording is incomplete",
                        rec.path.display(),
                    )))
                }
                _ => (e.steps, format!("/evaluation records {} steps", e.steps)),
            };
            let recorded = [steps / every, steps.div_ceil(every)];
            if !recorded.contains(&(s.len() as u64)) {
                return Err(Error::Invalid(format!(
                    "{}: case {label} holds {} output samples, but {source}, recorded every {every} \
                     ({} samples): the recording is incomplete",
                    rec.path.display(),
                    s.len(),
                    recorded[1]
                )));
            }
            if s.iter().any(|v| v.is_nan()) {
                return Err(Error::Invalid(format!(
                    "{}: a frame of case {label} lacks the output particle {}",
                    rec.path.display(),
                    p.output
                )));
            }
            output.insert(label.clone(), s.clone());
        }
        // The further outputs: one series each, as long as the output's.
        let mut more_outputs = BTreeMap::new();
        for (label, out) in &output {
            let more = rec.more_outputs.get(label).cloned().unwrap_or_default();
            let bad = more.len() != p.more_outputs.len()
                || more.iter().any(|s| s.len() != out.len() || s.iter().any(|v| !v.is_finite()));
            if bad {
                return Err(Error::Invalid(format!(
                    "{}: case {label} carries {} further output series (of lengths {:?}, or not finite) where \
                     /packing names {} further outputs and the output has {} samples",
                    rec.path.display(),
                    more.len(),
                    more.iter().map(Vec::len).collect::<Vec<_>>(),
                    p.more_outputs.len(),
                    out.len()
                )));
            }
            more_outputs.insert(label.clone(), more);
        }
        let mut inputs = BTreeMap::new();
        for (label, series) in &rec.inputs {
            let frames = output.get(label).map_or(0, Vec::len);
            if let Some(s) = series.iter().find(|s| s.len() != frames || s.iter().any(|v| !v.is_finite())) {
                return Err(Error::Invalid(format!(
                    "{}: case {label} has {} drive samples (some not finite) for {frames} output samples",
                    rec.path.display(),
                    s.len()
                )));
            }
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
        // The recorded settings are checked as a scene's are: a value out
        // of range would make the gains meaningless, not an error.
        let bad = |field: &str, v: f64, must: &str| {
            Error::Invalid(format!("{}: /evaluation {field} = {v} must be {must}", rec.path.display()))
        };
        for (field, v) in [("dt", e.dt), ("omega", e.omega)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, v, "a positive number"));
            }
        }
        if !(e.window > 0.0 && e.window <= 1.0) {
            return Err(bad("window", e.window, "in (0, 1]"));
        }
        if !(e.settle.is_finite() && e.settle >= 0.0) {
            return Err(bad("settle", e.settle, "a non-negative number"));
        }
        // The drive's components, checked as a scene's are; their common
        // period's frequency is what a lock-in window holds whole periods of.
        let (mut drive, mut base) = (vec![e.omega], e.omega);
        if !e.drive_omegas.is_empty() {
            let components = crate::scene::Drive {
                omega: e.omega,
                amplitude: e.amplitude,
                more: e
                    .drive_omegas
                    .iter()
                    .zip(&e.drive_amplitudes)
                    .skip(1)
                    .map(|(&omega, &amplitude)| crate::scene::Component { omega, amplitude })
                    .collect(),
            };
            let first = (e.drive_omegas.first(), e.drive_amplitudes.first());
            let fits = e.drive_omegas.len() == e.drive_amplitudes.len()
                && e.drive_omegas.len() <= crate::scene::MAX_COMPONENTS
                && first == (Some(&e.omega), Some(&e.amplitude))
                && e.drive_omegas.iter().chain(&e.drive_amplitudes).all(|v| v.is_finite() && *v > 0.0);
            let Some((common, _)) = components.common_period().filter(|_| fits) else {
                return Err(Error::Invalid(format!(
                    "{}: /evaluation drive_omegas {:?} and drive_amplitudes {:?} are not a drive's components \
                     (as many of each, at most {}, positive, the first being omega and amplitude, with a common period)",
                    rec.path.display(),
                    e.drive_omegas,
                    e.drive_amplitudes,
                    crate::scene::MAX_COMPONENTS
                )));
            };
            (drive, base) = (e.drive_omegas.clone(), common);
        }
        for (label, a) in &rec.amplitudes {
            if a.iter().any(|v| !(v.is_finite() && *v >= 0.0)) || !a.iter().any(|&v| v > 0.0) {
                return Err(Error::Invalid(format!(
                    "{}: case {label}'s drive amplitudes {a:?} must be non-negative numbers, one at least positive",
                    rec.path.display()
                )));
            }
        }
        Ok(Signals {
            output,
            outputs: std::iter::once(p.output).chain(p.more_outputs.iter().copied()).map(|i| i as usize).collect(),
            more_outputs,
            inputs,
            dt: e.dt * e.record_every.max(1) as f64,
            omega: e.omega,
            drive,
            base,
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
            base: self.base,
            window: self.window,
            settle: self.settle,
        }
    }

    /// The gain of a case measured at `omega`: the output's amplitude there
    /// over the sum of the driven inputs' amplitudes at the drive frequency
    /// (at `omega` itself where it is one of the drive's components).
    pub fn gain(&self, case: &str, omega: f64, estimator: Option<Estimator>) -> Result<f64, Error> {
        self.gain_at(case, omega, estimator, None)
    }

    /// [`Signals::gain`] at output particle `output` (`None`: the first).
    pub fn gain_at(
        &self,
        case: &str,
        omega: f64,
        estimator: Option<Estimator>,
        output: Option<usize>,
    ) -> Result<f64, Error> {
        let k = match output {
            None => 0,
            Some(o) => self.outputs.iter().position(|&p| p == o).ok_or_else(|| {
                Error::Invalid(format!("output {o} is not an output particle of the recording ({:?})", self.outputs))
            })?,
        };
        let out = match k {
            0 => self.output.get(case),
            k => self.more_outputs.get(case).and_then(|m| m.get(k - 1)),
        }
        .ok_or_else(|| Error::Invalid(format!("no case {case} in the recording")))?;
        let inputs =
            self.inputs.get(case).ok_or_else(|| Error::Invalid(format!("no drive of case {case} in the recording")))?;
        let driven_at = self.drive.iter().copied().find(|w| (w - omega).abs() <= 1e-9 * w).unwrap_or(self.omega);
        let at_drive = self.settings(driven_at, estimator);
        let mut driven = Vec::with_capacity(inputs.len());
        for (s, amp) in inputs {
            if *amp > 0.0 {
                driven.push(at_drive.amplitude(s)?);
            }
        }
        Ok(gains::gain(self.settings(omega, estimator).amplitude(out)?, driven))
    }
}

fn band_gap(m: &proto::BandGap) -> BandGap {
    BandGap { width: m.width, low: m.low, high: m.high }
}

/// The `/packing` and `/scene` messages agree with themselves: one value of
/// each per disk, the ports among the disks, the genome one 0/1 per disk.
fn check_packing(rec: &Recording, p: &proto::Packing) -> Result<(), Error> {
    let n = p.x.len();
    let bad = |what: String| Error::Invalid(format!("{}: /packing {what}", rec.path.display()));
    for (name, len) in
        [("y", p.y.len()), ("radius", p.radius.len()), ("mass", p.mass.len()), ("stiffness", p.stiffness.len())]
    {
        if len != n {
            return Err(bad(format!("has {len} values of {name} for {n} disks")));
        }
    }
    if n == 0 {
        return Err(bad("has no disks".into()));
    }
    for &i in p.inputs.iter().chain(&p.bias).chain([&p.output]).chain(&p.more_outputs) {
        if i as usize >= n {
            return Err(bad(format!("names port {i}, not one of its {n} disks")));
        }
    }
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !(finite(&p.x) && finite(&p.y) && finite(&p.radius) && p.lx.is_finite() && p.ly.is_finite()) {
        return Err(bad("holds a value that is not a finite number".into()));
    }
    if let Some(s) = &rec.scene {
        // The bits, then the ports where the genome places them.
        let bits = s.genome.split(':').next().unwrap_or_default();
        if bits.len() != n || !bits.bytes().all(|b| b == b'0' || b == b'1') {
            return Err(Error::Invalid(format!(
                "{}: /scene genome {:?} is not one 0/1 per disk ({n})",
                rec.path.display(),
                s.genome
            )));
        }
    }
    Ok(())
}

/// The recorded scene's `fitness.objectives`, as it writes them and parsed
/// (none if it lists none, or if its scene no longer reads).
fn recorded_objectives(rec: &Recording) -> Vec<(String, crate::scene::objective::Objective)> {
    let Some(scene) = rec.scene.as_ref() else { return Vec::new() };
    let Ok(s) = crate::scene::Scene::from_toml(&scene.toml, &rec.path.display().to_string()) else {
        return Vec::new();
    };
    s.fitness.named_objectives(s.ports.case_set())
}

/// The names of the objectives [`analyse`] computes, in order.
pub fn objective_names(rec: &Recording) -> Vec<String> {
    recorded_objectives(rec).into_iter().map(|(t, _)| t).collect()
}

/// Recompute an evaluation from a recording: the same JSON keys as
/// `evaluate`, with `work` all zero (nothing was simulated).
pub fn analyse(rec: &Recording, opts: AnalyseOptions) -> Result<Evaluation, Error> {
    let t0 = Instant::now();
    let sig = Signals::of(rec)?;
    let e = rec.evaluation.as_ref().expect("checked by Signals::of");
    let scene = rec.scene.as_ref().expect("a recording has a scene");
    let omega = opts.omega.unwrap_or(sig.omega);
    if !(omega.is_finite() && omega > 0.0) {
        return Err(Error::Invalid(format!("the measurement frequency --omega {omega} must be a positive number")));
    }
    // At each of the drive's frequencies, unless one is asked for.
    let omegas = if opts.omega.is_some() { vec![omega] } else { sig.drive.clone() };
    // The recorded cases, all of one number of inputs.
    let mut cases = Vec::new();
    for label in sig.output.keys() {
        let case = Case::from_label(label).ok_or_else(|| {
            Error::Invalid(format!("{}: the recorded case {label:?} is not a case", rec.path.display()))
        })?;
        if cases.first().is_some_and(|c: &Case| c.inputs() != case.inputs()) {
            return Err(Error::Invalid(format!(
                "{}: the recorded cases {:?} and {label:?} are of different numbers of inputs",
                rec.path.display(),
                cases[0].label()
            )));
        }
        cases.push(case);
    }
    cases.sort();
    let live: Option<Evaluation> = serde_json::from_str(&e.result_json).ok();
    // A steady evaluation read as it was made, from its solves; otherwise
    // (or at another frequency, or by another estimator) from the signals.
    let as_made = opts.omega.is_none() && opts.estimator.is_none_or(|x| x == Estimator::Steady);
    let steady = match sig.estimator {
        Estimator::Steady if as_made => Some(steady_cases(rec, &sig, &cases, live.as_ref())?),
        _ => None,
    };
    // Each output's gains (the first first), each at every frequency.
    let mut spectrum = Vec::new();
    let several = sig.outputs.len() > 1;
    for (k, &o) in sig.outputs.iter().enumerate() {
        for (h, &w) in omegas.iter().enumerate() {
            let mut gains = Gains::new();
            for &case in &cases {
                let g = match &steady {
                    Some((read, _)) => read[case.label()][k * omegas.len() + h],
                    None => sig.gain_at(case.label(), w, opts.estimator, Some(o))?,
                };
                gains.insert(case, g);
            }
            spectrum.push(crate::evaluate::AtFrequency { omega: w, output: several.then_some(o), gains });
        }
    }
    let steady = steady.map(|(_, info)| info);
    let gains = spectrum[0].gains;
    let gap = rec.modes.as_ref().and_then(|m| m.band_gap.as_ref()).map(band_gap);
    let kind = FitnessKind::from_name(&e.fitness_name).ok_or_else(|| {
        Error::Invalid(format!("{}: unknown fitness {:?} in /evaluation", rec.path.display(), e.fitness_name))
    })?;
    let value = crate::evaluate::steady::fitness_value(kind, &spectrum, steady.as_ref(), gap)
        .map_err(|err| Error::Invalid(format!("{}: {} of the recording: {err}", rec.path.display(), kind.name())))?;
    // The recorded scene's objectives, from the recomputed gains (in
    // steady state, by the fitness's rule for aperiodic cases).
    let named = recorded_objectives(rec);
    let (objectives, objective_error) =
        crate::evaluate::steady::objective_values(named.iter().map(|(_, o)| o), &spectrum, steady.as_ref(), gap);
    let p = rec.packing.as_ref().expect("checked by Signals::of");
    Ok(Evaluation {
        scene: live.as_ref().map(|l| l.scene.clone()).unwrap_or_else(|| scene.preset.clone()),
        preset: (!scene.preset.is_empty()).then(|| scene.preset.clone()),
        genome: scene.genome.clone(),
        omega,
        estimator: opts.estimator.unwrap_or(sig.estimator).name().to_string(),
        gains,
        frequencies: if spectrum.len() > 1 { spectrum } else { Vec::new() },
        fitness: FitnessValue { name: e.fitness_name.clone(), value },
        objectives,
        objective_error,
        band_gap: gap,
        eigenfrequencies: rec.modes.as_ref().map(|m| m.frequencies.clone()),
        relaxed: Positions { x: p.x.clone(), y: p.y.clone() },
        relaxation: live.as_ref().map(|l| l.relaxation.clone()).unwrap_or(RelaxInfo {
            method: String::new(),
            steps: 0,
            residual: 0.0,
            converged: true,
        }),
        // A steady evaluation's are its first solve's step and steps a
        // period; a run's, its samples' spacing and number.
        dt: if steady.is_some() { e.dt } else { sig.dt },
        steps: match &steady {
            Some(_) => e.steps as usize,
            None => sig.output.values().map(Vec::len).max().unwrap_or(0),
        },
        extremes: live.as_ref().map(|l| l.extremes.clone()).unwrap_or_default(),
        twin: None,
        adaptive: live.as_ref().and_then(|l| l.adaptive.clone()),
        steady,
        work: Work::default(),
        seconds: t0.elapsed().as_secs_f64(),
        traces: None,
    })
}

/// A steady recording's cases read from their solves (`/case/<c>/orbit`)
/// as the evaluation read them: each case's gains (each output's at each
/// of the drive's frequencies), and its `steady` entry, whose error, status,
/// order and residual are recomputed and whose work counters and spectral
/// radius (which need the simulation) are the recorded evaluation's.
#[allow(clippy::type_complexity)]
fn steady_cases(
    rec: &Recording,
    sig: &Signals,
    cases: &[Case],
    live: Option<&Evaluation>,
) -> Result<(BTreeMap<String, Vec<f64>>, BTreeMap<String, SteadyCase>), Error> {
    let toml = rec.scene.as_ref().map(|s| s.toml.as_str()).unwrap_or_default();
    let scene = crate::scene::Scene::from_toml(toml, "/scene")?;
    // The solves are read by the scene's outputs and drive, the gains laid
    // out by the packing's and the evaluation's: they must agree.
    let (outputs, components) = (scene.ports.outputs().len(), scene.drive.components().len());
    if (outputs, components) != (sig.outputs.len(), sig.drive.len()) {
        return Err(Error::Invalid(format!(
            "{}: /scene has {outputs} output(s) and {components} drive component(s), but /packing names {} \
             output(s) and /evaluation {} component(s)",
            rec.path.display(),
            sig.outputs.len(),
            sig.drive.len()
        )));
    }
    let (mut gains, mut info) = (BTreeMap::new(), BTreeMap::new());
    let labels: Vec<&str> = cases.iter().map(|c| c.label()).collect();
    if let Some(extra) = rec.orbits.keys().find(|l| !labels.contains(&l.as_str())) {
        return Err(Error::Invalid(format!(
            "{}: {} has no frames and drive of its case",
            rec.path.display(),
            super::topics::orbit(extra)
        )));
    }
    for label in labels {
        let topic = super::topics::orbit(label);
        let bad = |why: String| Error::Invalid(format!("{}: {topic}: {why}", rec.path.display()));
        let messages = rec.orbits.get(label).map(Vec::as_slice).unwrap_or_default();
        let orbit = super::messages::orbit_of(messages, sig.outputs.len()).map_err(bad)?;
        let (g, errors) = crate::evaluate::steady::read_orbit(&scene, &orbit).map_err(|e| bad(e.to_string()))?;
        let (first, last) = (&orbit.levels[0], orbit.levels.last().expect("one level at least"));
        let recorded = live.and_then(|l| l.steady.as_ref()).and_then(|s| s.get(label));
        let case = SteadyCase {
            order: match orbit.status.as_str() {
                "aperiodic" => 0,
                _ => first.periods,
            },
            residual: last.residual,
            error: errors[0],
            steps_per_period: last.steps_per_period,
            errors: if errors.len() > 1 { errors } else { Vec::new() },
            status: orbit.status,
            periods: recorded.map_or(0, |r| r.periods),
            newton: recorded.map_or(0, |r| r.newton),
            spectral_radius: recorded.and_then(|r| r.spectral_radius),
            within_tolerance: recorded.and_then(|r| r.within_tolerance),
        };
        gains.insert(label.to_string(), g);
        info.insert(label.to_string(), case);
    }
    Ok((gains, info))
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

/// The recordings named, and those found in the folders named; an error
/// when there are none.
pub fn recordings_in(paths: &[PathBuf]) -> Result<Vec<PathBuf>, Error> {
    let files = recording_files(paths)?;
    if files.is_empty() {
        let named: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
        return Err(Error::Invalid(format!("no .mcap recordings found in {}", named.join(", "))));
    }
    Ok(files)
}
