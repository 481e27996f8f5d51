//! One evaluation of a genome in a scene, computing only what the scene and
//! the caller ask for: the relaxation (shared where the genome cannot move
//! it), the modes, the runs of the cases the fitness reads, their gains
//! (`gains.rs`, read by the estimators of `measure.rs`), the fitness
//! (`fitness.rs`), and on request the perturbed twin and the adaptive run.
//! `batch.rs` evaluates several genomes together; `result.rs` is what an
//! evaluation gives.

mod batch;
pub mod fitness;
pub mod gains;
pub mod measure;
mod result;
pub mod steady;

pub use result::{
    Adaptive, Evaluation, Extremes, FitnessValue, Positions, RelaxInfo, Traces, Twin, Work, CHAOS_AMPLIFICATION,
};

use crate::error::Error;
use crate::evaluate::measure::EstimatorSettings;
use crate::physics::dynamics::{self, Amplitudes, Observer, RunConfig, RunResult};
use crate::physics::modes::{self, Modes};
use crate::physics::relax::{self, Relaxed};
use crate::physics::system::System;
use crate::scene::genome::Genome;
use crate::scene::{Case, Direction, Estimator, LoadedScene, Named, RelaxMethod, Scene, TimeStep, MAX_DRIVEN};
pub use gains::{AtFrequency, Gains};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Instant;

/// Lanes of the runs and relaxations that [`Evaluator::evaluate_many`]
/// shares between evaluations (the width of the AVX2 force loop).
const LANES: usize = 4;

/// What to compute besides what the scene's fitness reads.
#[derive(Default)]
pub struct Options<'a> {
    /// Compute the modes and band gap even if the fitness does not read them.
    pub modes: bool,
    /// Run a perturbed twin with this displacement.
    pub twin: Option<f64>,
    /// Keep the signals in [`Evaluation::traces`].
    pub keep_traces: bool,
    /// Receives every frame of every case.
    pub observer: Option<&'a mut dyn Observer>,
    /// Share the steady estimator's runs of lanes with the evaluations
    /// beside this one ([`crate::physics::share`]; the same result).
    pub share: Option<crate::physics::share::Share<'a>>,
    /// Add the steady estimator's time in each of its stages here
    /// ([`steady::StageSeconds`]; the same result).
    pub stages: Option<&'a std::sync::Mutex<steady::StageSeconds>>,
}

/// An evaluation up to its runs (see `Evaluator::setup`).
struct Setup {
    t0: Instant,
    sys: System,
    relaxed: Arc<Relaxed>,
    modes: Option<Modes>,
    cases: Vec<Case>,
    cfg: RunConfig,
    est: EstimatorSettings,
    work: Work,
}

/// What the runs of an evaluation gave.
struct Simulated {
    spectrum: Vec<AtFrequency>,
    steady: Option<BTreeMap<String, steady::SteadyCase>>,
    extremes: BTreeMap<String, Extremes>,
    twin: Option<Twin>,
    adaptive: Option<Adaptive>,
    traces: Option<Traces>,
}

/// Evaluates genomes in one scene, sharing what does not depend on the genome.
pub struct Evaluator {
    /// The scene and its origin.
    pub loaded: LoadedScene,
    shared: OnceLock<Arc<Relaxed>>,
    /// The drive table of the scene's fixed time step and length, with the
    /// time step it was made for.
    drive: OnceLock<(f64, Arc<[f64]>)>,
    /// The inputs' amplitudes at each drive frequency where they do not
    /// depend on the genome (see `Evaluator::input_amplitudes`).
    inputs: OnceLock<Vec<Amplitudes>>,
    /// The objectives the scene lists, parsed once.
    objectives: Vec<crate::scene::objective::Objective>,
    relaxations: AtomicUsize,
    eigensolves: AtomicUsize,
}

impl Evaluator {
    /// An evaluator for a loaded scene.
    pub fn new(loaded: LoadedScene) -> Evaluator {
        Evaluator {
            objectives: loaded.scene.fitness.listed_objectives(loaded.scene.ports.case_set()),
            loaded,
            shared: OnceLock::new(),
            drive: OnceLock::new(),
            inputs: OnceLock::new(),
            relaxations: AtomicUsize::new(0),
            eigensolves: AtomicUsize::new(0),
        }
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.loaded.scene
    }

    /// Relaxations run by this evaluator so far.
    pub fn relaxations(&self) -> usize {
        self.relaxations.load(Ordering::Relaxed)
    }

    /// Eigensolves run by this evaluator so far.
    pub fn eigensolves(&self) -> usize {
        self.eigensolves.load(Ordering::Relaxed)
    }

    /// Parse a genome for this scene, or a clear error.
    pub fn genome(&self, s: &str) -> Result<Genome, Error> {
        Genome::parse(s, self.scene())
    }

    fn relaxed(&self, sys: &System, work: &mut Work) -> Arc<Relaxed> {
        let scene = self.scene();
        let run = || {
            self.relaxations.fetch_add(1, Ordering::Relaxed);
            Arc::new(relax::relax(sys, &scene.relaxation, System::min_pair_k(scene), scene.integration.neighbor_list))
        };
        if scene.genome_moves_equilibrium() {
            work.relaxations += 1;
            return run();
        }
        let mut ran = false;
        let r = self.shared.get_or_init(|| {
            ran = true;
            run()
        });
        if ran {
            work.relaxations += 1;
        }
        r.clone()
    }

    fn modes(
        &self,
        sys: &System,
        x: &[f64],
        y: &[f64],
        which: crate::scene::EffectSet,
        keep: bool,
        work: &mut Work,
    ) -> Result<Modes, Error> {
        work.eigensolves += 1;
        self.eigensolves.fetch_add(1, Ordering::Relaxed);
        modes::modes(sys, x, y, which, keep)
    }

    /// Evaluate a genome.
    pub fn evaluate(&self, genome: &Genome, opts: Options<'_>) -> Result<Evaluation, Error> {
        if let Some(eps) = opts.twin.filter(|e| !(e.is_finite() && *e > 0.0)) {
            return Err(Error::Invalid(format!(
                "the twin's displacement (--twin) must be a positive length, got {eps}"
            )));
        }
        if let Some(other) = self.ports_scene(genome) {
            let r = other.evaluate(genome, opts);
            // The packing does not depend on the ports: kept for the next.
            if let Some(s) = other.shared.get() {
                let _ = self.shared.set(s.clone());
            }
            self.relaxations.fetch_add(other.relaxations(), Ordering::Relaxed);
            self.eigensolves.fetch_add(other.eigensolves(), Ordering::Relaxed);
            return r;
        }
        let setup = self.setup(genome, opts.modes, opts.keep_traces)?;
        self.complete(genome, setup, opts)
    }

    /// An evaluator of the scene with the ports `genome` places, where they
    /// are not the scene's own; it shares the relaxed packing and the drive
    /// table, which do not depend on the ports.
    pub fn ports_scene(&self, genome: &Genome) -> Option<Evaluator> {
        let std::borrow::Cow::Owned(scene) = self.scene().with_ports_of(genome) else { return None };
        let loaded = LoadedScene { scene, ..self.loaded.clone() };
        let ev = Evaluator::new(loaded);
        if let Some(s) = self.shared.get() {
            let _ = ev.shared.set(s.clone());
        }
        if let Some(d) = self.drive.get() {
            let _ = ev.drive.set(d.clone());
        }
        Some(ev)
    }

    /// An evaluation up to its dynamics: the system, its relaxation, the
    /// modes asked for, the run's configuration.
    fn setup(&self, genome: &Genome, modes_asked: bool, keep: bool) -> Result<Setup, Error> {
        let t0 = Instant::now();
        let sys = self.system(genome)?;
        let mut work = Work::default();
        let relaxed = self.relaxed(&sys, &mut work);
        self.setup_relaxed(t0, sys, relaxed, work, modes_asked, keep)
    }

    /// A genome's system, or why the genome does not fit the scene.
    fn system(&self, genome: &Genome) -> Result<System, Error> {
        let scene = self.scene();
        genome.check(scene)?;
        Ok(System::new(scene, genome))
    }

    /// [`Evaluator::setup`] from the system's relaxation.
    fn setup_relaxed(
        &self,
        t0: Instant,
        mut sys: System,
        relaxed: Arc<Relaxed>,
        mut work: Work,
        modes_asked: bool,
        keep: bool,
    ) -> Result<Setup, Error> {
        let scene = self.scene();
        if !relaxed.residual.is_finite() {
            let r = &scene.relaxation;
            let (key, value) = match r.method {
                RelaxMethod::SteepestDescent => ("sd_step", r.sd_step),
                RelaxMethod::Fire => ("fire_dt0", r.fire_dt0),
            };
            return Err(Error::Numerical {
                context: format!("relaxation ({})", relaxed.method.name()),
                message: format!(
                    "the residual force left the finite numbers at step {} ({}); the step \
                     (relaxation.{key} = {value}) is likely too large for the stiffest contact",
                    relaxed.steps, relaxed.residual
                ),
            });
        }
        sys.set_anchors(&relaxed.x, &relaxed.y);

        let want_modes =
            modes_asked || scene.fitness.kind.reads_modes() || self.objectives.iter().any(|o| o.reads_modes());
        let mode_effects = scene.mode_effects();
        let mut modes = None;
        if want_modes {
            modes = Some(self.modes(&sys, &relaxed.x, &relaxed.y, mode_effects, keep, &mut work)?);
        }
        let cases = scene.simulated_cases();
        let dt = if cases.is_empty() {
            0.0
        } else {
            match (scene.integration.dt, scene.integration.tolerance) {
                (TimeStep::Fraction(f), None) => f * sys.diameter,
                _ => {
                    let dyn_effects = sys.dynamic_effects();
                    let w_max = match &modes {
                        Some(m) if mode_effects == dyn_effects => m.frequencies.last().copied(),
                        _ => self
                            .modes(&sys, &relaxed.x, &relaxed.y, dyn_effects, false, &mut work)?
                            .frequencies
                            .last()
                            .copied(),
                    }
                    .unwrap_or(1.0);
                    scene.integration.auto_safety * 2.0 / w_max
                }
            }
        };
        let mut cfg = RunConfig {
            dt,
            steps: scene.integration.steps,
            scheme: scene.integration.scheme,
            neighbor_list: scene.integration.neighbor_list,
            waveform: scene.drive.waveform(),
            driven: scene.ports.driven(),
            output: scene.ports.output,
            more_outputs: scene.ports.more_outputs.clone(),
            direction: scene.ports.direction,
            initial_velocity: None,
            drive: None,
        };
        // A time step set by the scene (not from the modes) and a fixed length:
        // check that the step is stable, and use the scene's one drive table,
        // the same for every genome.
        let fixed = matches!(scene.integration.dt, TimeStep::Fraction(_)) && scene.integration.tolerance.is_none();
        if fixed && !cases.is_empty() {
            modes::check_stability(&sys, &relaxed.x, &relaxed.y, dt)?;
            let (made_for, table) =
                self.drive.get_or_init(|| (dt, crate::physics::dynamics::drive_table(&cfg.waveform, dt, cfg.steps)));
            cfg.drive = (made_for.to_bits() == dt.to_bits() && table.len() == cfg.steps).then(|| table.clone());
        }
        let est = self.estimator_settings(dt);
        Ok(Setup { t0, sys, relaxed, modes, cases, cfg, est, work })
    }

    /// An evaluation from its setup: the runs, the gains, the twin.
    fn complete(&self, genome: &Genome, setup: Setup, mut opts: Options<'_>) -> Result<Evaluation, Error> {
        let Setup { ref sys, ref relaxed, ref cases, mut cfg, mut est, mut work, .. } = setup;
        let scene = self.scene();
        let dt = cfg.dt;
        let mut spectrum = Vec::new();
        let mut extremes = BTreeMap::new();
        let mut traces = opts.keep_traces.then(Traces::default);
        let mut adaptive = None;
        let mut steady_cases = None;
        if !cases.is_empty() && est.estimator == Estimator::Steady {
            if opts.twin.is_some() {
                // A twin moves the free disks' rest positions; a steady
                // orbit is an attractor, the same wherever they start, so
                // a twin would only say which basin Newton landed in.
                return Err(Error::Invalid(
                    "--twin: the steady estimator runs no twin: a steady orbit does not depend on where the \
                     free disks start, and each case's status and spectral radius say whether it settles; for a \
                     twin use the scene's estimator \"lock-in\" with scheme \"second-order\""
                        .into(),
                ));
            }
            let observer = opts.observer.take();
            let st = steady::measure(scene, sys, &relaxed.x, &relaxed.y, dt, cases, observer, opts.share, opts.stages)?;
            work.cases += cases.len();
            work.steps += st.steps;
            cfg.dt = st.dt;
            cfg.steps = st.steps_per_period;
            spectrum = st.spectrum;
            steady_cases = Some(st.cases);
            if let Some(t) = traces.as_mut() {
                // The steady response over whole periods at the first
                // solve's step (`dt`).
                t.output.extend(st.outputs);
                t.more_outputs.extend(st.more_outputs);
                t.orbits.extend(st.orbits);
            }
        } else if !cases.is_empty() {
            let mut last = None;
            if let Some(tol) = scene.integration.tolerance {
                // Adaptive: double the run until the lock-in gains agree to `tol`.
                let mut previous: Option<Vec<AtFrequency>> = None;
                loop {
                    est = self.settings_for(dt, cfg.steps, Some(Estimator::LockIn));
                    let this = self.simulate(sys, relaxed, &cfg, cases, &est, None, &mut work)?;
                    let g = this.0.clone();
                    last = Some(this);
                    // The largest relative change of any gain at any frequency.
                    let change = previous.as_ref().map(|p| {
                        g.iter()
                            .zip(p)
                            .flat_map(|(a, b)| {
                                a.gains.iter().map(|(c, v)| ((v - b.gains.get(c).unwrap_or(f64::NAN)) / v).abs())
                            })
                            .fold(0.0, f64::max)
                    });
                    let done = change.is_some_and(|c| c < tol) || cfg.steps * 2 > scene.integration.max_steps;
                    previous = Some(g);
                    if done {
                        adaptive = Some(Adaptive {
                            tolerance: tol,
                            error_estimate: change.unwrap_or(f64::INFINITY),
                            converged: change.is_some_and(|c| c < tol),
                            steps: cfg.steps,
                        });
                        break;
                    }
                    cfg.steps *= 2;
                }
            }
            // The adaptive loop's last run is the result, unless an observer
            // has to see it happen.
            let (g, ex, run) = match (last, opts.observer.take()) {
                (Some(done), None) => done,
                (_, observer) => self.simulate(sys, relaxed, &cfg, cases, &est, observer, &mut work)?,
            };
            spectrum = g;
            extremes = ex;
            if let Some(t) = traces.as_mut() {
                for (c, lane) in cases.iter().zip(run.lanes) {
                    t.output.insert(*c, lane.output);
                    t.more_outputs.insert(*c, lane.more_outputs);
                }
            }
        }
        let twin = match opts.twin {
            Some(eps) if !cases.is_empty() && steady_cases.is_none() => {
                // The inputs are not moved, so their drive is the same.
                let (x, y) = perturbed(relaxed, eps, &scene.ports.driven());
                let moved = Relaxed { x, y, ..(**relaxed).clone() };
                let (g, _, _) = self.simulate(sys, &moved, &cfg, cases, &est, None, &mut work)?;
                let worst = g
                    .iter()
                    .zip(&spectrum)
                    .flat_map(|(a, b)| a.gains.iter().map(move |(c, v)| (v, b.gains.get(c).unwrap_or(f64::NAN))))
                    .map(|(v, g0)| if g0 != 0.0 { ((v - g0) / g0).abs() } else { (v - g0).abs() })
                    .fold(0.0, f64::max);
                let amplification = worst / (eps / sys.diameter);
                Some(Twin {
                    eps,
                    max_relative_change: worst,
                    amplification,
                    chaotic: amplification > CHAOS_AMPLIFICATION,
                })
            }
            _ => None,
        };
        let setup = Setup { cfg, est, work, ..setup };
        self.conclude(genome, setup, Simulated { spectrum, steady: steady_cases, extremes, twin, adaptive, traces })
    }

    /// The evaluation of a setup whose cases have been simulated.
    fn conclude(&self, genome: &Genome, setup: Setup, sim: Simulated) -> Result<Evaluation, Error> {
        let scene = self.scene();
        let Setup { t0, sys: _, relaxed, modes, cases, cfg, est, work } = setup;
        let Simulated { mut spectrum, steady, extremes, twin, adaptive, mut traces } = sim;
        if spectrum.is_empty() {
            // Nothing simulated: no gains, at the drive's frequencies.
            spectrum = gains::empty_spectrum(&scene.ports, &scene.drive);
        }
        let gains = spectrum[0].gains;
        let kind = scene.fitness.kind;
        let gap = modes.as_ref().and_then(|m| m.band_gap);
        let value = steady::fitness_value(kind, &spectrum, steady.as_ref(), gap)?;
        // The objectives a scene lists, read by the fitness's rule (in
        // steady state, the pessimistic end of an aperiodic case's bar).
        let (objectives, objective_error) = steady::objective_values(&self.objectives, &spectrum, steady.as_ref(), gap);
        if let (Some(t), Some(m)) = (traces.as_mut(), modes.as_ref()) {
            t.modes = Some(m.clone());
        }
        Ok(Evaluation {
            scene: scene.name.clone(),
            preset: self.loaded.preset.clone(),
            genome: genome.to_string(),
            omega: scene.drive.omega,
            estimator: est.estimator.name(),
            gains,
            frequencies: if spectrum.len() > 1 { spectrum } else { Vec::new() },
            fitness: FitnessValue { name: kind.name(), value },
            objectives,
            objective_error,
            band_gap: modes.as_ref().and_then(|m| m.band_gap),
            eigenfrequencies: modes.as_ref().map(|m| m.frequencies.clone()),
            relaxed: Positions { x: relaxed.x.clone(), y: relaxed.y.clone() },
            relaxation: RelaxInfo {
                method: relaxed.method.name(),
                steps: relaxed.steps,
                residual: relaxed.residual,
                converged: relaxed.converged,
            },
            dt: cfg.dt,
            steps: if cases.is_empty() { 0 } else { cfg.steps },
            extremes,
            twin,
            adaptive,
            steady,
            work,
            seconds: t0.elapsed().as_secs_f64(),
            traces,
        })
    }

    /// Simulate the cases and measure their gains.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    fn simulate(
        &self,
        sys: &System,
        relaxed: &Relaxed,
        cfg: &RunConfig,
        cases: &[Case],
        est: &EstimatorSettings,
        observer: Option<&mut dyn Observer>,
        work: &mut Work,
    ) -> Result<(Vec<AtFrequency>, BTreeMap<String, Extremes>, RunResult), Error> {
        let scene = self.scene();
        let run = run_cases(sys, &relaxed.x, &relaxed.y, cfg, scene, cases, observer)?;
        work.cases += cases.len();
        work.steps += cases.len() * cfg.steps;
        let (gains, extremes) = self.measure(relaxed, cfg, cases, est, &run.lanes)?;
        Ok((gains, extremes, run))
    }

    /// The gains and extremes of simulated cases (`lanes[k]` is `cases[k]`).
    #[allow(clippy::type_complexity)]
    fn measure(
        &self,
        relaxed: &Relaxed,
        cfg: &RunConfig,
        cases: &[Case],
        est: &EstimatorSettings,
        lanes: &[dynamics::LaneResult],
    ) -> Result<(Vec<AtFrequency>, BTreeMap<String, Extremes>), Error> {
        let inputs = self.input_amplitudes(relaxed, cfg, est)?;
        let at = est.per_component(&cfg.waveform);
        // Each output's readings, each at every component (as
        // `gains::empty_spectrum` orders them).
        let mut spectrum = gains::empty_spectrum(&self.scene().ports, &self.scene().drive);
        let mut extremes = BTreeMap::new();
        for (c, lane) in cases.iter().zip(lanes) {
            let on = self.scene().ports.amplitudes(*c, 1.0);
            let signals = std::iter::once(&lane.output).chain(&lane.more_outputs);
            let readings = signals.flat_map(|o| at.iter().zip(&inputs).map(move |(e, i)| (o, e, i)));
            for (a, (output, e, inputs)) in spectrum.iter_mut().zip(readings) {
                a.gains.insert(*c, case_gain(e, output, &on, inputs)?);
            }
            extremes.insert(
                c.label().to_string(),
                Extremes {
                    max_overlap: lane.max_overlap.0,
                    max_overlap_step: lane.max_overlap.1,
                    max_overlap_pair: lane.max_overlap.2,
                    min_wall_gap: lane.min_wall_gap.0,
                    min_wall_gap_step: lane.min_wall_gap.1,
                    min_wall_gap_disk: lane.min_wall_gap.2,
                },
            );
        }
        Ok((spectrum, extremes))
    }

    /// The inputs' amplitudes ([`input_amplitudes`]), computed once where
    /// they cannot depend on the genome: the scene's one packing driven by
    /// its one drive table for the whole run, read with the scene's
    /// estimator settings.
    fn input_amplitudes(
        &self,
        relaxed: &Relaxed,
        cfg: &RunConfig,
        est: &EstimatorSettings,
    ) -> Result<Vec<Amplitudes>, Error> {
        let a = self.scene().drive.amplitude;
        let shared_packing = self.shared.get().is_some_and(|s| std::ptr::eq(&**s, relaxed));
        let shared_drive = match (self.drive.get(), &cfg.drive) {
            (Some((dt, table)), Some(t)) => {
                Arc::ptr_eq(table, t) && table.len() == cfg.steps && *est == self.estimator_settings(*dt)
            }
            _ => false,
        };
        if !(shared_packing && shared_drive) {
            return input_amplitudes(relaxed, cfg, a, est);
        }
        if let Some(v) = self.inputs.get() {
            return Ok(v.clone());
        }
        let v = input_amplitudes(relaxed, cfg, a, est)?;
        Ok(self.inputs.get_or_init(|| v).clone())
    }

    /// The estimator settings of this scene at time step `dt`.
    pub fn estimator_settings(&self, dt: f64) -> EstimatorSettings {
        self.settings_for(dt, self.scene().integration.steps, None)
    }

    /// The estimator settings for a run of `steps` steps of `dt`, with the
    /// scene's estimator unless another is given.
    pub fn settings_for(&self, dt: f64, steps: usize, estimator: Option<Estimator>) -> EstimatorSettings {
        let s = self.scene();
        let total = steps as f64 * dt;
        EstimatorSettings {
            estimator: estimator.unwrap_or(s.measurement.estimator),
            dt,
            omega: s.drive.omega,
            base: s.drive.common_period().map_or(s.drive.omega, |p| p.0),
            window: s.measurement.window,
            settle: s.measurement.settle.unwrap_or(0.5 * total),
        }
    }
}

/// The drive signal of an input at `base` driven with amplitude `a`: its
/// coordinate at each step of the drive's table
/// ([`dynamics::drive_table`]), as the run sets it.
pub fn drive_signal(base: f64, a: f64, table: &[f64]) -> Vec<f64> {
    table.iter().map(|s| a * s + base).collect()
}

/// The estimated amplitude of each driven particle when driven, at each
/// of the drive's frequencies.
fn input_amplitudes(
    relaxed: &Relaxed,
    cfg: &RunConfig,
    a: f64,
    est: &EstimatorSettings,
) -> Result<Vec<Amplitudes>, Error> {
    let table = cfg.drive_table();
    let mut out = Vec::new();
    for e in est.per_component(&cfg.waveform) {
        let mut amps = [0.0; MAX_DRIVEN];
        for (k, &i) in cfg.driven.iter().enumerate() {
            let base = match cfg.direction {
                Direction::X => relaxed.x[i],
                Direction::Y => relaxed.y[i],
            };
            amps[k] = e.amplitude(&drive_signal(base, a, &table))?;
        }
        out.push(amps);
    }
    Ok(out)
}

/// The gain of one case ([`gains::gain`]) from its output signal, which
/// particles it drives (`on[k] > 0`, as [`Ports::amplitudes`] gives) and
/// the amplitudes of the driven particles when driven.
pub fn case_gain(est: &EstimatorSettings, output: &[f64], on: &Amplitudes, driven: &Amplitudes) -> Result<f64, Error> {
    let out = est.amplitude(output)?;
    Ok(gains::gain(out, on.iter().zip(driven).filter(|(o, _)| **o > 0.0).map(|(_, d)| *d)))
}

/// The relaxed packing with every non-input particle moved by `eps` in a
/// fixed pseudo-random direction (deterministic).
fn perturbed(r: &Relaxed, eps: f64, inputs: &[usize]) -> (Vec<f64>, Vec<f64>) {
    let (mut x, mut y) = (r.x.clone(), r.y.clone());
    for i in 0..x.len() {
        if inputs.contains(&i) {
            continue;
        }
        let angle = 2.399963229728653 * i as f64; // golden angle
        x[i] += eps * angle.cos();
        y[i] += eps * angle.sin();
    }
    (x, y)
}

/// Run the given cases as lanes of one run.
pub fn run_cases(
    sys: &System,
    x0: &[f64],
    y0: &[f64],
    cfg: &RunConfig,
    scene: &Scene,
    cases: &[Case],
    observer: Option<&mut dyn Observer>,
) -> Result<RunResult, Error> {
    if cases.len() > 4 {
        // Runs of four lanes, one after the other.
        let mut observer = observer;
        let mut all = RunResult { lanes: Vec::new(), list_builds: 0, final_states: Vec::new() };
        for group in cases.chunks(4) {
            let r =
                run_cases(sys, x0, y0, cfg, scene, group, observer.as_mut().map(|o| &mut **o as &mut dyn Observer))?;
            all.lanes.extend(r.lanes);
            all.list_builds += r.list_builds;
            all.final_states.extend(r.final_states);
        }
        return Ok(all);
    }
    let amp = |c: Case| scene.ports.amplitudes(c, scene.drive.amplitude);
    let label = |c: Case| c.label();
    let mut res = match cases {
        [a] => dynamics::run::<1>(sys, x0, y0, cfg, [amp(*a)], [label(*a)], observer)?,
        [a, b] => dynamics::run::<2>(sys, x0, y0, cfg, [amp(*a), amp(*b)], [label(*a), label(*b)], observer)?,
        [a, b, c] => {
            // Three cases run as four lanes, which vectorises better than
            // three; the fourth holds the packing at rest (no input
            // driven), which costs no neighbour-list rebuilds.
            let mut wrapped = observer.map(|o| SkipLane { inner: o, skip: 3 });
            let obs = wrapped.as_mut().map(|w| w as &mut dyn Observer);
            let spec = |c: Case| dynamics::LaneSpec { sys, x0, y0, amps: amp(c), label: label(c), v0: None };
            dynamics::run_lanes([spec(*a), spec(*b), spec(*c), spec(*a).at_rest()], cfg, obs)?
        }
        [a, b, c, d] => dynamics::run::<4>(
            sys,
            x0,
            y0,
            cfg,
            [amp(*a), amp(*b), amp(*c), amp(*d)],
            [label(*a), label(*b), label(*c), label(*d)],
            observer,
        )?,
        _ => return Err(Error::Invalid("no case to run".into())),
    };
    res.lanes.truncate(cases.len());
    res.final_states.truncate(cases.len());
    Ok(res)
}

struct SkipLane<'a> {
    inner: &'a mut dyn Observer,
    skip: usize,
}

impl Observer for SkipLane<'_> {
    fn start(&mut self, info: &crate::physics::dynamics::RunInfo) {
        let mut info = info.clone();
        info.labels.truncate(self.skip);
        info.amplitudes.truncate(self.skip);
        self.inner.start(&info);
    }

    fn frame(&mut self, lane: usize, step: usize, x: &[f64], y: &[f64]) {
        if lane != self.skip {
            self.inner.frame(lane, step, x, y);
        }
    }

    fn wants(&self, step: usize) -> bool {
        self.inner.wants(step)
    }
}
