//! The steady-state estimator (`[measurement] estimator = "steady"`): each
//! case's periodic orbit by shooting (`physics::shooting`), classified,
//! its gain read by the exact Fourier coefficient at the drive frequency,
//! and, where the scene sets `integration.tolerance`, the step's error
//! removed by Richardson extrapolation (the cases' refinements a level at a
//! time, their periods run as lanes).
//!
//! A case is `periodic` when Newton's residual fell below
//! [`shooting::RESIDUAL_TOLERANCE`] and the orbit is stable (its monodromy's
//! spectral radius below 1: the orbit a long run from rest settles on).
//! Otherwise the case is run long from rest ([`WARM_UP`] periods): if its
//! state then repeats after `k` periods (k = 1 to [`MAX_ORDER`]) it is
//! `periodic` (k = 1: Newton from the run's end then reaches the orbit,
//! which is refined like one Newton found first) or `subharmonic` (k > 1),
//! read over those k periods;
//! if not, it is `aperiodic`, read as the mean of [`SPREAD_PERIODS`]
//! per-period amplitudes with half their range as its error.

use crate::error::Error;
use crate::evaluate::gains::AtFrequency;
use crate::evaluate::{fitness, gains};
use crate::physics::dynamics::Observer;
use crate::physics::modes::BandGap;
use crate::physics::share::Share;
use crate::physics::shooting::{self, Problem};
use crate::physics::system::System;
use crate::scene::{Case, FitnessKind, Scene};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Periods run from rest in stages (each continuing the last, Newton
/// tried after each) before a case that shooting did not settle is
/// examined.
pub const WARM_STAGES: [usize; 2] = [100, 200];
/// The first warm-up stage looks at whether every case has settled from
/// this period on, every so many periods ([`shooting::warm_up_settling`]).
pub const SETTLE_CHECKS: (usize, usize) = (50, 10);
/// Periods run from rest before a case that shooting did not settle at
/// all is examined for a subharmonic or aperiodic response.
pub const WARM_UP: usize = 300;
/// The longest subharmonic period looked for (in drive periods).
pub const MAX_ORDER: usize = 4;
/// Periods over which an aperiodic case's amplitude and spread are read.
pub const SPREAD_PERIODS: usize = 40;
/// Scaled distance under which a long run's state repeats.
const REPEAT: f64 = 1e-7;
/// The most halvings of the step that Richardson extrapolation makes.
const MAX_REFINE: usize = 5;

/// How one case's steady state was found (`steady` in the evaluation JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SteadyCase {
    /// `periodic`, `subharmonic` or `aperiodic`.
    pub status: String,
    /// The period of the response in drive periods (1 unless subharmonic).
    pub order: usize,
    /// The scaled residual `|P(s) - s|` of the orbit found (positions over
    /// the amplitude, velocities over amplitude times omega); for a long
    /// run, its state's change over `order` periods.
    pub residual: f64,
    /// Periods simulated for this case, the tangent's included.
    pub periods: usize,
    /// Newton iterations.
    pub newton: usize,
    /// The spectral radius of the orbit's monodromy: of the periodic orbit
    /// found (by Newton or by a long run); for an aperiodic case, of the
    /// unstable orbit Newton found instead, if any; null otherwise (and for
    /// a subharmonic response).
    pub spectral_radius: Option<f64>,
    /// The gain's error estimate: the Richardson estimate of the step's
    /// error for a periodic case (with `integration.tolerance`; null
    /// without), half the range of the per-period amplitudes for an
    /// aperiodic one.
    pub error: Option<f64>,
    /// Steps per drive period of the finest solve.
    pub steps_per_period: usize,
    /// With a drive of several components or several outputs: the error
    /// estimate of each gain, in the order of the evaluation's
    /// `frequencies` (each output's, each at every frequency; `error` is
    /// the first's); empty for one.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<Option<f64>>,
    /// For a periodic case refined to `integration.tolerance`: whether the
    /// refinement ended with every gain's error estimate within it (false
    /// when it stopped at its cap of halvings, or when the finest orbit did
    /// not converge; `error` then says how far off it is). Absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub within_tolerance: Option<bool>,
}

/// What the estimator gives for the cases of one evaluation.
pub struct Steady {
    /// The gains at each of the drive's frequencies, the first component's
    /// first, of each output ([`crate::evaluate::gains::empty_spectrum`]).
    pub spectrum: Vec<AtFrequency>,
    /// Per case label.
    pub cases: BTreeMap<String, SteadyCase>,
    /// Steps simulated in all.
    pub steps: usize,
    /// Steps per period of the first solve.
    pub steps_per_period: usize,
    /// Its time step.
    pub dt: f64,
    /// Per case, the output over whole periods of the response at that
    /// step (samples 1, 2, ... of a period): a periodic orbit repeated
    /// over [`TRACE_PERIODS`] periods, a subharmonic one over as many of
    /// its own, an aperiodic case's last [`SPREAD_PERIODS`].
    pub outputs: Vec<(Case, Vec<f64>)>,
    /// The same for the further outputs, in the order of
    /// `ports.more_outputs` (empty with one output).
    pub more_outputs: Vec<(Case, Vec<Vec<f64>>)>,
    /// Per case, the signals its gains were read from (only when the
    /// evaluation is recorded: [`measure`] given an observer).
    pub orbits: Vec<(Case, CaseOrbit)>,
}

/// One solve of a case's steady response: the signal its gains are read
/// from, as a recording keeps it (`/case/<c>/orbit`).
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    /// Steps per drive period.
    pub steps_per_period: usize,
    /// Whole periods the signal holds: 1 for a periodic orbit, its order
    /// for a subharmonic one, [`SPREAD_PERIODS`] for an aperiodic case.
    pub periods: usize,
    /// Whether the solve reached the residual tolerance (a long run's
    /// repeat; false for an aperiodic case).
    pub converged: bool,
    /// Its residual (as [`SteadyCase::residual`]).
    pub residual: f64,
    /// The outputs at steps 1, 2, ... of those periods, interleaved (as
    /// [`shooting::Orbit::output`]).
    pub signal: Vec<f64>,
}

/// A case's steady response as a recording keeps it: its status, the
/// driven particles' amplitudes, and the solves its gains were read from
/// (a periodic orbit's at each refinement level, the first solve's first;
/// one for the others).
#[derive(Debug, Clone, PartialEq)]
pub struct CaseOrbit {
    /// As [`SteadyCase::status`].
    pub status: String,
    /// The driven particles' amplitudes in this case (`ports.driven()` order).
    pub amplitudes: Vec<f64>,
    /// The solves.
    pub levels: Vec<Level>,
    /// The state at the start of the first level's signal, from which
    /// [`measure`] replays it to its observer.
    start: Vec<f64>,
}

/// Drive periods of a periodic response kept as its trace.
pub const TRACE_PERIODS: usize = 8;

/// Seconds a steady evaluation spent in each of its stages (`bench
/// steady`), added up over the evaluations timed with one
/// ([`crate::evaluate::Options::stages`]): wall time on the evaluation's
/// thread, so that with shared runs a stage's waits for the others count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StageSeconds {
    /// The linear-response probe: the design's Hessian factored once and
    /// a period from each case's linear response.
    pub probe: f64,
    /// The warm-ups from rest, the cases of the design as lanes.
    pub warm_up: f64,
    /// Newton after each warm-up stage (its tangent periods included).
    pub newton: f64,
    /// The stability checks: a tangent period at the orbit where the
    /// solve did not carry one, and the monodromy's spectral radius.
    pub stability: f64,
    /// The long runs of the cases without a stable orbit, as lanes.
    pub long_runs: f64,
    /// Each case's outcome: a stable orbit's chord for the refinement
    /// (`M - I` factored), or a long run examined (and a periodic one's
    /// orbit polished by Newton).
    pub outcomes: f64,
    /// Richardson extrapolation's refinements.
    pub refinement: f64,
}

impl StageSeconds {
    /// Each stage's name (as `bench steady` prints it) and seconds, in
    /// the order an evaluation goes through them.
    pub fn stages(&self) -> [(&'static str, f64); 7] {
        [
            ("probe", self.probe),
            ("warm-up", self.warm_up),
            ("Newton", self.newton),
            ("stability", self.stability),
            ("long runs", self.long_runs),
            ("outcomes", self.outcomes),
            ("refinement", self.refinement),
        ]
    }

    /// A record from each stage's seconds, in the order of [`Self::stages`].
    fn from_seconds([probe, warm_up, newton, stability, long_runs, outcomes, refinement]: [f64; 7]) -> StageSeconds {
        StageSeconds { probe, warm_up, newton, stability, long_runs, outcomes, refinement }
    }

    /// The stages' sum.
    pub fn total(&self) -> f64 {
        self.stages().iter().map(|(_, s)| s).sum()
    }

    /// Each stage's seconds scaled by `f`.
    pub fn scaled(&self, f: f64) -> StageSeconds {
        StageSeconds::from_seconds(self.stages().map(|(_, s)| s * f))
    }

    /// The sum of two records, stage by stage.
    pub fn plus(&self, o: &StageSeconds) -> StageSeconds {
        let (a, b) = (self.stages(), o.stages());
        StageSeconds::from_seconds(std::array::from_fn(|k| a[k].1 + b[k].1))
    }
}

/// The clock a steady evaluation's stages are timed by, where one is
/// given: `f` run, its seconds added to the stage `at` picks.
fn timed<T>(
    clock: Option<&std::sync::Mutex<StageSeconds>>,
    at: fn(&mut StageSeconds) -> &mut f64,
    f: impl FnOnce() -> T,
) -> T {
    let Some(clock) = clock else { return f() };
    let t = std::time::Instant::now();
    let out = f();
    let secs = t.elapsed().as_secs_f64();
    // A poisoned clock (a panic elsewhere) only loses the timing.
    if let Ok(mut c) = clock.lock() {
        *at(&mut c) += secs;
    }
    out
}

/// Steps per period for a time step of at most `dt`: the fewest, rounded
/// up to a step of a ladder of 16 a doubling (a multiple of 8 from 128 to
/// 255, of 16 from 256 to 511, ...; every count below 16), at most 1/16
/// more steps. A scene's designs differ in their automatic step (in the
/// presets 133 to 136 steps a period for the mass-contrast designs, 307 to
/// 334 for the stiffness ones), and the lanes of a run share one step: on
/// the ladder most of a scene's designs take the same steps, so that the
/// evaluations of a search can share their runs
/// ([`crate::physics::share`]).
pub fn steps_per_period(omega: f64, dt: f64) -> usize {
    let t = 2.0 * std::f64::consts::PI / omega;
    let n = ((t / dt).ceil() as usize).max(8);
    let rung = (1usize << (n.ilog2().saturating_sub(4))).max(1);
    n.div_ceil(rung) * rung
}

/// The steady state of every case. With a drive of several components
/// the orbit's period is their common period `T` (the scene requires one),
/// and each component's gain is read at its own harmonic of `T`.
///
/// With an `observer`, the signals the gains are read from are kept
/// ([`Steady::orbits`]) and the first solve's stretch of each case is run
/// once more for the observer to see (a period of a periodic orbit, the
/// periods of a subharmonic one, an aperiodic case's last
/// [`SPREAD_PERIODS`]), as lanes of the driven dynamics.
///
/// With a `share`, the runs of lanes are made with those of the
/// evaluations beside this one ([`crate::physics::share`]): the same
/// result, bit for bit. With a `clock`, each stage's seconds are added to
/// it ([`StageSeconds`]).
#[allow(clippy::too_many_arguments)]
pub fn measure(
    scene: &Scene,
    sys: &System,
    x0: &[f64],
    y0: &[f64],
    dt: f64,
    cases: &[Case],
    observer: Option<&mut dyn Observer>,
    share: Option<Share<'_>>,
    clock: Option<&std::sync::Mutex<StageSeconds>>,
) -> Result<Steady, Error> {
    let keep = observer.is_some();
    let (base, harmonics) = scene.drive.common_period().ok_or_else(|| {
        Error::Invalid("the drive's frequencies have no common period (see `drive.components`)".into())
    })?;
    let waveform = scene.drive.waveform();
    let n = steps_per_period(base, dt);
    let mut out = Steady {
        spectrum: crate::evaluate::gains::empty_spectrum(&scene.ports, &scene.drive),
        cases: BTreeMap::new(),
        steps: 0,
        steps_per_period: n,
        dt: 2.0 * std::f64::consts::PI / base / n as f64,
        outputs: Vec::new(),
        more_outputs: Vec::new(),
        orbits: Vec::new(),
    };
    let tolerance = scene.integration.tolerance;
    let amps: Vec<crate::physics::dynamics::Amplitudes> =
        cases.iter().map(|&c| scene.ports.amplitudes(c, scene.drive.amplitude)).collect();
    let driven = scene.ports.driven();
    let problem = |amps: crate::physics::dynamics::Amplitudes, steps: usize| Problem {
        sys,
        x0,
        y0,
        driven: driven.clone(),
        outputs: scene.ports.outputs(),
        direction: scene.ports.direction,
        omega: base,
        waveform: waveform.clone(),
        amps,
        steps,
        share,
    };
    let problems: Vec<Problem<'_>> = amps.iter().map(|&a| problem(a, n)).collect();
    // A weakly nonlinear case (a small drive) from the linear response;
    // the others by the dynamics itself: they run from rest for a while
    // (together, as lanes of one run) and Newton starts from there, in the
    // basin of the orbit a long run settles on; where it finds no orbit,
    // the run goes on and Newton tries again.
    let mut work = Vec::with_capacity(cases.len());
    let near_linear = timed(clock, |c| &mut c.probe, || shooting::solve_near_linear_all(&problems))?;
    for (p, solved) in problems.iter().zip(near_linear) {
        let (periods, newton) = (solved.orbit.periods, solved.orbit.newton);
        work.push(Work { solved, periods, newton, warm: (shooting::rest_state(p), 0), checked: None });
    }
    let mut from_rest = 0;
    for stage in WARM_STAGES {
        timed(clock, |c| &mut c.stability, || work.iter_mut().zip(&problems).try_for_each(|(w, p)| w.check(p)))?;
        // The cases without a stable orbit run on: Newton tries again
        // where it has found none (an unstable orbit is not the response,
        // and the run goes on to be examined).
        let open: Vec<usize> = (0..work.len()).filter(|&c| !work[c].stable()).collect();
        if open.is_empty() {
            break;
        }
        let some: Vec<Problem<'_>> = open.iter().map(|&c| problems[c].clone()).collect();
        // The first stage from rest (ended where every case has settled),
        // a later one from where the last left off.
        let (states, ran) = timed(
            clock,
            |c| &mut c.warm_up,
            || {
                if from_rest == 0 {
                    shooting::warm_up_settling(&some, stage, SETTLE_CHECKS.0, SETTLE_CHECKS.1)
                } else {
                    let starts: Vec<&[f64]> = open.iter().map(|&c| work[c].warm.0.as_slice()).collect();
                    Ok((shooting::warm_up_from(&some, &starts, stage)?, stage))
                }
            },
        )?;
        from_rest += ran;
        for (&c, state) in open.iter().zip(states) {
            let w = &mut work[c];
            w.periods += ran;
            w.warm = (state.clone(), from_rest);
            if !w.solved.orbit.converged {
                let o = timed(clock, |c| &mut c.newton, || shooting::solve_for_stability(&problems[c], state))?;
                w.periods += o.orbit.periods;
                w.newton += o.orbit.newton;
                w.solved = o;
            }
        }
    }
    timed(clock, |c| &mut c.stability, || work.iter_mut().zip(&problems).try_for_each(|(w, p)| w.check(p)))?;
    // The cases still without a stable orbit run long, together as lanes.
    let mut long = timed(clock, |c| &mut c.long_runs, || long_runs(&problems, &work))?;
    let reads: Vec<Reading> = problems.iter().map(|p| Reading::new(scene, &harmonics, &p.amps)).collect();
    let mut pending = Vec::with_capacity(cases.len());
    for (((w, p), read), run) in work.into_iter().zip(&problems).zip(&reads).zip(long.iter_mut()) {
        pending.push(timed(clock, |c| &mut c.outcomes, || one_case(p, n, read, tolerance, w, run.take(), keep))?);
    }
    // The stable orbits refine together, each with its case's drive and
    // reading.
    let mut refining = Vec::new();
    let (mut amps_of, mut reads_of) = (Vec::new(), Vec::new());
    for ((c, p), read) in pending.iter_mut().zip(&problems).zip(&reads) {
        if let Pending::Refining(r) = c {
            refining.push(r);
            amps_of.push(p.amps);
            reads_of.push(read);
        }
    }
    timed(clock, |c| &mut c.refinement, || refine(&mut refining, &|k, steps| problem(amps_of[k], steps), &reads_of))?;
    for (((&case, c), read), p) in cases.iter().zip(pending).zip(&reads).zip(&problems) {
        let Outcome { gains: g, mut info, steps, signal, levels, start } = match c {
            Pending::Done(o) => o,
            Pending::Refining(r) => r.finish(),
        };
        if keep {
            let amplitudes = p.amps[..p.driven.len()].to_vec();
            out.orbits.push((case, CaseOrbit { status: info.status.clone(), amplitudes, levels, start }));
        }
        let repeats = if info.status == "aperiodic" { 1 } else { TRACE_PERIODS.div_ceil(info.order.max(1)) };
        // Each output's, for the traces.
        let output = |j: usize| output_of(&signal, read.outputs, j).repeat(repeats);
        out.outputs.push((case, output(0)));
        if read.outputs > 1 {
            out.more_outputs.push((case, (1..read.outputs).map(output).collect()));
        }
        out.steps += steps;
        for (a, v) in out.spectrum.iter_mut().zip(&g) {
            a.gains.insert(case, *v);
        }
        if g.len() < 2 {
            info.errors.clear();
        }
        out.cases.insert(case.label().to_string(), info);
    }
    if let Some(obs) = observer {
        replay(&problems, cases, &out.orbits, obs)?;
    }
    Ok(out)
}

impl CaseOrbit {
    /// A case's solves as read back from a recording (nothing to replay).
    pub fn recorded(status: String, amplitudes: Vec<f64>, levels: Vec<Level>) -> CaseOrbit {
        CaseOrbit { status, amplitudes, levels, start: Vec::new() }
    }
}

/// A case's gains (each output's at each of the drive's frequencies, as
/// [`Steady::spectrum`] orders them) and their error estimates, read from
/// its solves as [`measure`] reads them: a periodic orbit's first solve
/// extrapolated level by level, a subharmonic orbit over its periods, an
/// aperiodic case's periods averaged. Solves that are not such a reading
/// (of another length, another status, amplitudes not the drive's) are an
/// error saying which.
pub fn read_orbit(scene: &Scene, orbit: &CaseOrbit) -> Result<(Vec<f64>, Vec<Option<f64>>), Error> {
    let (_, harmonics) = scene.drive.common_period().ok_or_else(|| {
        Error::Invalid("the drive's frequencies have no common period (see `drive.components`)".into())
    })?;
    let driven = scene.ports.driven().len();
    let a = &orbit.amplitudes;
    if a.len() != driven || a.iter().any(|v| !(v.is_finite() && *v >= 0.0)) || !a.iter().any(|v| *v > 0.0) {
        return Err(Error::Invalid(format!(
            "the drive amplitudes {a:?} are not {driven} non-negative numbers, one at least positive"
        )));
    }
    let read = Reading::new(scene, &harmonics, a);
    let Some(first) = orbit.levels.first() else {
        return Err(Error::Invalid("no solve is recorded".into()));
    };
    let single = |want: &str| -> Result<(), Error> {
        match orbit.levels.len() {
            1 => Ok(()),
            k => Err(Error::Invalid(format!("{k} solves are recorded for a {want} response, which has one"))),
        }
    };
    for (k, l) in orbit.levels.iter().enumerate() {
        let want = l.steps_per_period.checked_mul(l.periods).and_then(|m| m.checked_mul(read.outputs));
        if l.steps_per_period < 8 || l.periods == 0 || want != Some(l.signal.len()) {
            return Err(Error::Invalid(format!(
                "solve {k} holds {} samples, not {} period(s) of {} steps of {} output(s)",
                l.signal.len(),
                l.periods,
                l.steps_per_period,
                read.outputs
            )));
        }
        if l.signal.iter().any(|v| !v.is_finite()) {
            return Err(Error::Invalid(format!("solve {k} holds a sample that is not a finite number")));
        }
        let next = k.checked_sub(1).map(|j| orbit.levels[j].steps_per_period * 2);
        if next.is_some_and(|n| n != l.steps_per_period) || (orbit.status == "periodic" && l.periods != 1) {
            return Err(Error::Invalid(format!(
                "solve {k} of a periodic orbit has {} step(s) over {} period(s): each solve is one period at \
                 twice the steps of the one before",
                l.steps_per_period, l.periods
            )));
        }
    }
    match orbit.status.as_str() {
        "periodic" => {
            let mut g = read.gains(&first.signal, 1);
            let mut errors = vec![None; g.len()];
            let (mut coarse, mut previous): (Vec<f64>, Option<Vec<f64>>) = (g.clone(), None);
            for l in &orbit.levels[1..] {
                let fine = read.gains(&l.signal, 1);
                for j in 0..g.len() {
                    let (v, e) = extrapolate(fine[j], coarse[j], previous.as_ref().map(|p| p[j]));
                    (g[j], errors[j]) = (v, Some(e));
                }
                previous = Some(g.clone());
                coarse = fine;
            }
            Ok((g, errors))
        }
        "subharmonic" if (2..=MAX_ORDER).contains(&first.periods) => {
            single("subharmonic")?;
            let g = read.gains(&first.signal, first.periods);
            let errors = vec![None; g.len()];
            Ok((g, errors))
        }
        "aperiodic" => {
            single("aperiodic")?;
            Ok(read.spread(&first.signal, first.steps_per_period))
        }
        s => Err(Error::Invalid(format!(
            "status {s:?} over {} period(s) is not one of periodic (1), subharmonic (2 to {MAX_ORDER}) or aperiodic",
            first.periods
        ))),
    }
}

/// Run each case's first solve's stretch ([`CaseOrbit`]) once more, for
/// `observer`: the cases of equal length together, as lanes.
fn replay(
    problems: &[Problem<'_>],
    cases: &[Case],
    orbits: &[(Case, CaseOrbit)],
    observer: &mut dyn Observer,
) -> Result<(), Error> {
    let mut lengths: Vec<usize> = orbits.iter().map(|(_, o)| o.levels[0].periods).collect();
    lengths.sort_unstable();
    lengths.dedup();
    for periods in lengths {
        let (mut ps, mut states, mut labels) = (Vec::new(), Vec::new(), Vec::new());
        for (case, o) in orbits.iter().filter(|(_, o)| o.levels[0].periods == periods) {
            let k = cases.iter().position(|c| c == case).expect("a measured case");
            ps.push(&problems[k]);
            states.push(o.start.as_slice());
            labels.push(case.label());
        }
        shooting::replay(&ps, &states, &labels, periods, observer)?;
    }
    Ok(())
}

/// A case's shooting so far.
struct Work {
    /// Newton's last outcome.
    solved: shooting::Solved,
    /// Periods simulated and Newton iterations.
    periods: usize,
    newton: usize,
    /// Where a run from rest has got to: its state and periods.
    warm: (Vec<f64>, usize),
    /// The converged orbit's monodromy and spectral radius, once checked.
    checked: Option<(nalgebra::DMatrix<f64>, f64)>,
}

impl Work {
    /// Check a converged orbit's stability, if not yet done.
    fn check(&mut self, p: &Problem<'_>) -> Result<(), Error> {
        if self.solved.orbit.converged && self.checked.is_none() {
            self.checked = Some(stability(p, &self.solved, &mut self.periods)?);
        }
        Ok(())
    }

    /// Whether the case has a stable orbit (checked).
    fn stable(&self) -> bool {
        self.checked.as_ref().is_some_and(|(_, rho)| *rho < 1.0)
    }
}

/// The periods of a long run from where a run from rest has got to after
/// `from` periods: on to [`WARM_UP`], and [`SPREAD_PERIODS`] more.
fn long_run_periods(from: usize) -> usize {
    WARM_UP.saturating_sub(from) + SPREAD_PERIODS
}

/// The long runs of the cases without a stable orbit ([`Work::stable`]):
/// each on from where its run from rest has got to, to [`WARM_UP`]
/// periods and [`SPREAD_PERIODS`] more, the cases of equal length together
/// as lanes; none for the others.
fn long_runs(problems: &[Problem<'_>], work: &[Work]) -> Result<Vec<Option<shooting::LongRun>>, Error> {
    let total = |w: &Work| long_run_periods(w.warm.1);
    let mut runs: Vec<Option<shooting::LongRun>> = work.iter().map(|_| None).collect();
    let mut lengths: Vec<usize> = work.iter().filter(|w| !w.stable()).map(total).collect();
    lengths.sort_unstable();
    lengths.dedup();
    for periods in lengths {
        let these: Vec<usize> = (0..work.len()).filter(|&c| !work[c].stable() && total(&work[c]) == periods).collect();
        let ps: Vec<&Problem<'_>> = these.iter().map(|&c| &problems[c]).collect();
        let states: Vec<&[f64]> = these.iter().map(|&c| work[c].warm.0.as_slice()).collect();
        let done = shooting::long_runs_in_lanes(&ps, &states, periods, SPREAD_PERIODS, MAX_ORDER + 1)?;
        for (&c, run) in these.iter().zip(done) {
            runs[c] = Some(run);
        }
    }
    Ok(runs)
}

/// What one case's steady state gave: its gain at each of the drive's
/// frequencies, how it was found, the steps simulated, and its output over
/// whole periods at the first solve's step.
struct Outcome {
    gains: Vec<f64>,
    info: SteadyCase,
    steps: usize,
    signal: Vec<f64>,
    /// The signals the gains were read from, and the state the first
    /// starts at (both empty unless kept for a recording).
    levels: Vec<Level>,
    start: Vec<f64>,
}

/// How a case's gains are read from its output: the driven inputs'
/// amplitudes, and each drive component's harmonic of the period and
/// weight (its amplitude over the first's).
struct Reading {
    driven: Vec<f64>,
    harmonics: Vec<usize>,
    weights: Vec<f64>,
    /// The number of outputs, whose samples the signals interleave.
    outputs: usize,
}

impl Reading {
    /// The reading of a case of `scene` whose driven particles have the
    /// amplitudes `amps` (padded with zeros), at the drive components'
    /// `harmonics` of the common period.
    fn new(scene: &Scene, harmonics: &[usize], amps: &[f64]) -> Reading {
        Reading {
            driven: amps.iter().copied().filter(|a| *a > 0.0).collect(),
            harmonics: harmonics.to_vec(),
            weights: scene.drive.waveform().components().iter().map(|c| c.1).collect(),
            outputs: scene.ports.outputs().len(),
        }
    }

    /// The gain of each output at each component's frequency, output by
    /// output, of a signal holding `periods` whole periods (the outputs'
    /// samples interleaved, as [`shooting::Orbit::output`]): its Fourier
    /// coefficient at that harmonic over the driven inputs' amplitudes in
    /// that component.
    fn gains(&self, signal: &[f64], periods: usize) -> Vec<f64> {
        let mut g = Vec::with_capacity(self.outputs * self.harmonics.len());
        for j in 0..self.outputs {
            let one = output_of(signal, self.outputs, j);
            g.extend(self.harmonics.iter().zip(&self.weights).map(|(&m, &w)| {
                gains::gain(shooting::amplitude_at_drive(&one, m * periods), self.driven.iter().map(|a| a * w))
            }));
        }
        g
    }

    /// An aperiodic response's reading from a signal of whole periods of
    /// `n` steps: the mean of each period's gains, with half their range
    /// as the error, per output and component.
    fn spread(&self, signal: &[f64], n: usize) -> (Vec<f64>, Vec<Option<f64>>) {
        let per: Vec<Vec<f64>> = signal.chunks(n * self.outputs).map(|c| self.gains(c, 1)).collect();
        let (mut mean, mut errors) = (Vec::new(), Vec::new());
        for j in 0..self.harmonics.len() * self.outputs {
            let m = per.iter().map(|v| v[j]).sum::<f64>() / per.len() as f64;
            let (lo, hi) =
                per.iter().map(|v| v[j]).fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
            mean.push(m);
            errors.push(Some(0.5 * (hi - lo)));
        }
        (mean, errors)
    }
}

/// Output `j`'s samples of a signal interleaving `outputs` outputs (as
/// [`shooting::Orbit::output`]).
fn output_of(signal: &[f64], outputs: usize, j: usize) -> Vec<f64> {
    signal.iter().skip(j).step_by(outputs).copied().collect()
}

/// A case after Newton and the warm-ups: its orbit checked for stability
/// (and then refined with the other cases, [`Refining`]), or its long run
/// examined. The gains are per component.
fn one_case(
    p: &Problem<'_>,
    n: usize,
    read: &Reading,
    tolerance: Option<f64>,
    work: Work,
    run: Option<shooting::LongRun>,
    keep: bool,
) -> Result<Pending, Error> {
    let mut unstable = None;
    if let Some((mono, rho)) = &work.checked {
        if *rho < 1.0 {
            let Work { solved, periods, newton, .. } = work;
            return Ok(Pending::Refining(
                Refining::new(n, solved.orbit, mono, *rho, (periods, newton), tolerance, read).keeping(keep),
            ));
        }
        // An unstable orbit is not the response: the run from rest goes on.
        unstable = Some(*rho);
    }
    // The long run [`measure`] ran with the design's other cases, or
    // else this case's alone.
    let run = match run {
        Some(r) => r,
        None => long_runs(std::slice::from_ref(p), std::slice::from_ref(&work))?.pop().flatten().expect("not stable"),
    };
    let Work { periods, newton, warm, .. } = work;
    let (Outcome { gains: g, mut info, steps, signal, levels, start }, last) = examine(read, p, n, warm.1, run, keep);
    info.periods += periods;
    info.newton = newton;
    if info.status == "periodic" {
        // The long run settled on a period-1 orbit: Newton from its end
        // reaches it to the residual tolerance, and it is refined like any
        // periodic case.
        let o = shooting::solve_for_stability(p, last)?;
        info.periods += o.orbit.periods;
        info.newton += o.orbit.newton;
        if o.orbit.converged {
            let mut periods = info.periods;
            let (mono, rho) = stability(p, &o, &mut periods)?;
            if rho < 1.0 {
                return Ok(Pending::Refining(
                    Refining::new(n, o.orbit, &mono, rho, (periods, info.newton), tolerance, read).keeping(keep),
                ));
            }
        }
    }
    if info.status == "aperiodic" {
        // Why it did not settle there: that orbit's radius.
        info.spectral_radius = unstable;
    }
    Ok(Pending::Done(Outcome { gains: g, info, steps: steps + periods * n, signal, levels, start }))
}

/// A case's outcome, or its stable orbit still to be refined.
enum Pending {
    Done(Outcome),
    Refining(Refining),
}

/// The monodromy at a converged orbit and its spectral radius: the last
/// Newton monodromy if it was taken that close to the orbit (as it is where
/// the step that reached the orbit carried the tangent,
/// [`shooting::solve_for_stability`]), else one more tangent period at the
/// orbit. (A monodromy taken even 1e-4 away, scaled,
/// can have a radius 6e-3 off in a stiffness scene.)
fn stability(
    p: &Problem<'_>,
    solved: &shooting::Solved,
    periods: &mut usize,
) -> Result<(nalgebra::DMatrix<f64>, f64), Error> {
    let m = match &solved.monodromy {
        Some((m, s)) if shooting::distance(p, s, &solved.orbit.state) < shooting::MONODROMY_REACH => m.clone(),
        _ => {
            *periods += 1;
            shooting::monodromy(p, &solved.orbit.state)?
        }
    };
    let rho = shooting::spectral_radius(&m);
    Ok((m, rho))
}

/// A stable periodic orbit at `n` steps a period, its gains refined by
/// Richardson extrapolation to the scene's tolerance where one is set: the
/// scheme is second order, so a gain at step h is g + c h^2 + ...; h is
/// halved (up to [`MAX_REFINE`] times) until the estimate of the error of
/// each extrapolated value is below the tolerance. The cases refine
/// together, a level at a time ([`refine`]).
struct Refining {
    /// The first solve's steps per period, and the finest's so far.
    n: usize,
    finest: usize,
    /// The gains: the orbit's, then the latest extrapolated ones, with
    /// their error estimates.
    g: Vec<f64>,
    errors: Vec<Option<f64>>,
    /// The finest level's own gains, orbit state and chord, and the orbit
    /// state of the level before it.
    coarse: Vec<f64>,
    state: Vec<f64>,
    before: Option<Vec<f64>>,
    chord: Option<shooting::Chord>,
    extrapolated: Option<Vec<f64>>,
    rho: f64,
    periods: usize,
    newton: usize,
    steps: usize,
    residual: f64,
    /// The finest orbit's output at the first solve's steps.
    signal: Vec<f64>,
    within_tolerance: Option<bool>,
    /// The tolerance, while the refinement goes on.
    open: Option<f64>,
    /// Each level's signal and the first orbit's state, when kept for a
    /// recording.
    levels: Option<Vec<Level>>,
    start: Vec<f64>,
}

impl Refining {
    /// `work` is the (periods, Newton iterations) spent so far.
    fn new(
        n: usize,
        orbit: shooting::Orbit,
        mono: &nalgebra::DMatrix<f64>,
        rho: f64,
        work: (usize, usize),
        tolerance: Option<f64>,
        read: &Reading,
    ) -> Refining {
        let (periods, newton) = work;
        let g = read.gains(&orbit.output, 1);
        Refining {
            n,
            finest: n,
            errors: vec![None; g.len()],
            coarse: g.clone(),
            g,
            state: orbit.state,
            before: None,
            // The coarse monodromy (with Broyden's updates from each
            // level's steps) serves as the fine solves' chord.
            chord: tolerance.map(|_| shooting::Chord::from_monodromy(mono)),
            extrapolated: None,
            rho,
            periods,
            newton,
            steps: periods * n,
            residual: orbit.residual,
            signal: orbit.output,
            within_tolerance: None,
            open: tolerance,
            levels: None,
            start: Vec::new(),
        }
    }

    /// With `keep`, keep each level's signal for a recording, the first
    /// orbit's (a converged one, as every refinement starts from) first.
    fn keeping(mut self, keep: bool) -> Refining {
        if keep {
            let (n, residual, signal) = (self.n, self.residual, self.signal.clone());
            self.levels = Some(vec![Level { steps_per_period: n, periods: 1, converged: true, residual, signal }]);
            self.start = self.state.clone();
        }
        self
    }

    /// Take the next level's orbit (at `2 finest` steps a period).
    fn take(&mut self, solved: shooting::Solved, read: &Reading) {
        let Some(tol) = self.open else { return };
        self.finest *= 2;
        let fine = solved.orbit;
        self.chord = solved.chord;
        self.periods += fine.periods;
        self.newton += fine.newton;
        self.steps += fine.periods * self.finest;
        self.residual = fine.residual;
        let gf = read.gains(&fine.output, 1);
        let mut within = true;
        for j in 0..gf.len() {
            let (g, e) = extrapolate(gf[j], self.coarse[j], self.extrapolated.as_ref().map(|prev| prev[j]));
            (self.g[j], self.errors[j]) = (g, Some(e));
            within &= e <= tol * self.g[j].abs();
        }
        self.extrapolated = Some(self.g.clone());
        // The finest orbit's output at the first solve's steps (sample k
        // of n is step (k + 1) finest/n of the fine one).
        let r = self.finest / self.n;
        self.signal = fine.output.chunks(read.outputs).skip(r - 1).step_by(r).flatten().copied().collect();
        if let Some(levels) = self.levels.as_mut() {
            levels.push(Level {
                steps_per_period: self.finest,
                periods: 1,
                converged: fine.converged,
                residual: fine.residual,
                signal: fine.output,
            });
        }
        self.before = Some(std::mem::replace(&mut self.state, fine.state));
        self.coarse = gf;
        self.within_tolerance = Some(within && fine.converged);
        if !fine.converged || within || self.finest >= self.n << MAX_REFINE {
            self.open = None;
        }
    }

    /// Where the next level's solve starts: the orbit's state moves with
    /// the step as its error does, `s(h) = s* + a h^2 + ...`, so from the
    /// last two levels' states at h and 2h the state at h/2 is predicted
    /// as `s(h) + (s(h) - s(2h)) / 4`; after the first level, at its state.
    fn next_start(&self) -> Vec<f64> {
        let mut s = self.state.clone();
        if let Some(before) = &self.before {
            for (v, b) in s.iter_mut().zip(before) {
                *v += (*v - b) / 4.0;
            }
        }
        s
    }

    fn finish(self) -> Outcome {
        let info = SteadyCase {
            status: "periodic".into(),
            order: 1,
            residual: self.residual,
            periods: self.periods,
            newton: self.newton,
            spectral_radius: Some(self.rho),
            error: self.errors[0],
            steps_per_period: self.finest,
            errors: self.errors,
            within_tolerance: self.within_tolerance,
        };
        let (levels, start) = (self.levels.unwrap_or_default(), self.start);
        Outcome { gains: self.g, info, steps: self.steps, signal: self.signal, levels, start }
    }
}

/// Richardson's step for a second-order scheme: the gain extrapolated from
/// its values at steps h (`coarse`) and h/2 (`fine`), and that value's
/// error estimate: its change from the `previous` extrapolation (the first
/// time, the fine value's own error, which bounds it).
fn extrapolate(fine: f64, coarse: f64, previous: Option<f64>) -> (f64, f64) {
    let g = fine + (fine - coarse) / 3.0;
    let e = match previous {
        Some(prev) => (g - prev).abs(),
        None => (fine - coarse).abs() / 3.0,
    };
    (g, e)
}

/// Refine the stable orbits, a level at a time: the cases still short of
/// the tolerance solve their orbits at the next step together, their
/// chord steps' periods run as lanes of the dynamics
/// ([`shooting::solve_chords_in_lanes`]); a case without a chord solves
/// alone. `at(k, steps)` is case k's problem at that many steps a period.
fn refine<'p>(
    cases: &mut [&mut Refining],
    at: &dyn Fn(usize, usize) -> Problem<'p>,
    read: &[&Reading],
) -> Result<(), Error> {
    loop {
        let open: Vec<usize> = (0..cases.len()).filter(|&k| cases[k].open.is_some()).collect();
        if open.is_empty() {
            return Ok(());
        }
        let (chorded, alone): (Vec<usize>, Vec<usize>) = open.into_iter().partition(|&k| cases[k].chord.is_some());
        let qs: Vec<Problem<'p>> = chorded.iter().map(|&k| at(k, 2 * cases[k].finest)).collect();
        let starts = chorded.iter().map(|&k| cases[k].next_start()).collect();
        let chords = chorded.iter().map(|&k| cases[k].chord.take().expect("chorded")).collect();
        let solved = shooting::solve_chords_in_lanes(&qs, starts, chords)?;
        for (&k, s) in chorded.iter().zip(solved) {
            cases[k].take(s, read[k]);
        }
        for k in alone {
            let q = at(k, 2 * cases[k].finest);
            let s = shooting::solve(&q, cases[k].next_start(), None)?;
            cases[k].take(s, read[k]);
        }
    }
}

/// A case that shooting did not settle, examined by its long run from rest
/// (`run`, [`long_runs`]; `from` the periods its run from rest had
/// before): periodic or subharmonic where its state repeats after one to
/// [`MAX_ORDER`] periods, else aperiodic with its last [`SPREAD_PERIODS`]
/// spread. Returns what it gives and the run's last state.
fn examine(
    read: &Reading,
    p: &Problem<'_>,
    n: usize,
    from: usize,
    run: shooting::LongRun,
    keep: bool,
) -> (Outcome, Vec<f64>) {
    let total = long_run_periods(from);
    let shooting::LongRun { mut ends, start: spread_start, signal } = run;
    let last = ends.len() - 1;
    // What a recording keeps: the signal read, and the state it starts at
    // (the run's `periods` last periods).
    let kept = |periods: usize, signal: &[f64], converged: bool, residual: f64| {
        if !keep {
            return (Vec::new(), Vec::new());
        }
        let level = Level { steps_per_period: n, periods, converged, residual, signal: signal.to_vec() };
        let start = if periods <= last { ends[last - periods].clone() } else { spread_start.clone() };
        (vec![level], start)
    };
    for k in 1..=MAX_ORDER.min(last) {
        let d = shooting::distance(p, &ends[last], &ends[last - k]);
        if d < REPEAT {
            let tail = &signal[signal.len() - k * n * read.outputs..];
            let g = read.gains(tail, k);
            let info = SteadyCase {
                status: if k == 1 { "periodic" } else { "subharmonic" }.into(),
                order: k,
                residual: d,
                periods: total,
                newton: 0,
                spectral_radius: None,
                error: None,
                steps_per_period: n,
                errors: vec![None; g.len()],
                within_tolerance: None,
            };
            let (levels, start) = kept(k, tail, true, d);
            let outcome = Outcome { gains: g, info, steps: total * n, signal: tail.to_vec(), levels, start };
            return (outcome, ends.swap_remove(last));
        }
    }
    let (mean, errors) = read.spread(&signal, n);
    let residual = shooting::distance(p, &ends[last], &ends[last - 1]);
    let (levels, start) = kept(SPREAD_PERIODS, &signal, false, residual);
    let info = SteadyCase {
        status: "aperiodic".into(),
        order: 0,
        residual,
        periods: total,
        newton: 0,
        spectral_radius: None,
        error: errors[0],
        steps_per_period: n,
        errors,
        within_tolerance: None,
    };
    (Outcome { gains: mean, info, steps: total * n, signal, levels, start }, ends.swap_remove(last))
}

/// The fitness of an evaluation's gains, `steady` its cases' entries when
/// read in steady state. Where a case is aperiodic its gain is only known
/// within its error bar, and the fitness is the lowest the bar allows
/// (each such gain moved to either end of its bar): noise cannot win a
/// search.
pub fn fitness_value(
    kind: FitnessKind,
    spectrum: &[AtFrequency],
    steady: Option<&BTreeMap<String, SteadyCase>>,
    gap: Option<BandGap>,
) -> Result<f64, Error> {
    match steady {
        Some(cases) => pessimistic(|s| fitness::value(kind, &s[0].gains, gap), spectrum, cases),
        None => fitness::value(kind, &spectrum[0].gains, gap),
    }
}

/// The number of periodic cases (what an objective's `periodic` reads).
pub fn periodic_cases(cases: &BTreeMap<String, SteadyCase>) -> usize {
    cases.values().filter(|c| c.status == "periodic").count()
}

/// The values of `objectives` at an evaluation's gains, by the fitness's
/// rule ([`fitness_value`]); on the first that cannot be read, none, and
/// why.
pub fn objective_values<'o>(
    objectives: impl IntoIterator<Item = &'o crate::scene::objective::Objective>,
    spectrum: &[AtFrequency],
    steady: Option<&BTreeMap<String, SteadyCase>>,
    gap: Option<BandGap>,
) -> (Vec<f64>, Option<String>) {
    let periodic = steady.map(periodic_cases);
    let mut values = Vec::new();
    for o in objectives {
        let v = match steady {
            Some(cases) => pessimistic(|s| o.value(s, gap, periodic), spectrum, cases),
            None => o.value(spectrum, gap, None),
        };
        match v {
            Ok(v) => values.push(v),
            Err(e) => return (Vec::new(), Some(e.to_string())),
        }
    }
    (values, None)
}

/// The most uncertain gains whose every corner [`pessimistic`] tries
/// (2^12 evaluations of the objective).
const MAX_CORNER_GAINS: usize = 12;

/// The lowest value of `f` over the error bars of the aperiodic cases'
/// gains at each frequency and output (every corner of them: each such
/// gain moved to either end), or `f` of the gains themselves when every
/// case is periodic: the rule by which a steady evaluation's fitness and
/// objectives are read. With more than [`MAX_CORNER_GAINS`] uncertain
/// gains (many cases, frequencies or outputs), only those that move `f`
/// on their own are varied; if they are still too many, each is put at
/// the end of its bar that lowers `f` on its own (the exact lowest corner
/// for a gate, which rises with each gain it wants loud and falls with
/// each it wants quiet).
pub fn pessimistic(
    f: impl Fn(&[AtFrequency]) -> Result<f64, Error>,
    spectrum: &[AtFrequency],
    cases: &BTreeMap<String, SteadyCase>,
) -> Result<f64, Error> {
    // (frequency, case, error bar) of each uncertain gain.
    let mut uncertain: Vec<(usize, Case, f64)> = Vec::new();
    for (j, a) in spectrum.iter().enumerate() {
        for (c, _) in a.gains.iter() {
            let Some(info) = cases.get(c.label()).filter(|i| i.status == "aperiodic") else { continue };
            let e = if j == 0 { info.error } else { info.errors.get(j).copied().flatten() };
            uncertain.push((j, c, e.unwrap_or(0.0)));
        }
    }
    let base = f(spectrum)?;
    let mut worst = base;
    // A gain at either end of its bar.
    let end = |(j, c, e): (usize, Case, f64), up: bool| {
        let v = spectrum[j].gains.get(c).unwrap_or(0.0);
        if up {
            v + e
        } else {
            (v - e).max(0.0)
        }
    };
    let mut lower_alone = Vec::new();
    if uncertain.len() > MAX_CORNER_GAINS {
        // Each gain alone at each end: which end lowers `f`, if either moves it.
        let mut moved = spectrum.to_vec();
        let mut relevant = Vec::new();
        for &u in &uncertain {
            let (j, c, _) = u;
            let at = |up: bool, moved: &mut Vec<AtFrequency>| {
                moved[j].gains.insert(c, end(u, up));
                let v = f(moved).ok();
                moved[j].gains.insert(c, spectrum[j].gains.get(c).unwrap_or(0.0));
                v
            };
            let (hi, lo) = (at(true, &mut moved), at(false, &mut moved));
            for v in [hi, lo].into_iter().flatten() {
                worst = worst.min(v);
            }
            if hi != Some(base) || lo != Some(base) {
                relevant.push(u);
                lower_alone.push(match (hi, lo) {
                    (Some(h), Some(l)) => h < l,
                    (Some(_), None) => true,
                    _ => false,
                });
            }
        }
        uncertain = relevant;
    }
    if uncertain.len() > MAX_CORNER_GAINS {
        // The corner of each gain's own lower end.
        let mut moved = spectrum.to_vec();
        for (&u, &up) in uncertain.iter().zip(&lower_alone) {
            moved[u.0].gains.insert(u.1, end(u, up));
        }
        if let Ok(v) = f(&moved) {
            worst = worst.min(v);
        }
    } else if !uncertain.is_empty() {
        // Every corner of the error bars: bit k set moves gain k up.
        let mut moved = spectrum.to_vec();
        for mask in 0u64..(1 << uncertain.len()) {
            for (k, &u) in uncertain.iter().enumerate() {
                moved[u.0].gains.insert(u.1, end(u, mask & (1 << k) != 0));
            }
            if let Ok(v) = f(&moved) {
                worst = worst.min(v);
            }
        }
    }
    Ok(worst)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::gains::Gains;
    use crate::scene::objective::Objective;
    use crate::scene::CaseSet;

    /// The step never exceeds the one asked for, costs at most a sixteenth
    /// more steps than the fewest, and the step counts the presets' designs
    /// ask for fall on the same few rungs.
    #[test]
    fn steps_per_period_are_the_fewest_for_the_step_rounded_up_onto_the_ladder() {
        let omega = 7.0;
        let t = 2.0 * std::f64::consts::PI / omega;
        // A step for which `fewest` steps a period are just enough.
        let step = |fewest: usize| t / (fewest as f64 - 0.5);
        for fewest in 8..5000 {
            let n = steps_per_period(omega, step(fewest));
            assert!(n >= fewest && t / n as f64 <= step(fewest), "{fewest}: {n}");
            assert!(16 * n <= 17 * fewest, "{fewest}: {n}, more than a sixteenth over");
            // Counts below 16 as they are; above, 16 rungs a doubling.
            let power = 1 << fewest.ilog2();
            let rung = if fewest < 16 { 1 } else { power / 16 };
            assert_eq!(n % rung, 0, "{fewest}: {n} is not a multiple of {rung}");
            assert!(n - fewest < rung, "{fewest}: {n} skips a rung");
        }
        for (fewest, rung) in [(133..=136, 136), (307..=320, 320), (321..=334, 336)] {
            for f in fewest {
                assert_eq!(steps_per_period(omega, step(f)), rung, "{f}");
            }
        }
    }

    /// A case that shooting has not settled goes to the long run from rest;
    /// where that settles after one period, Newton from the run's end
    /// polishes it: the orbit the usual route (Newton from 100 periods of
    /// warm-up) reaches, to the residual's tolerance. (With the warm-up
    /// first, no case of 1,400 random and-mass-steady and
    /// and-stiffness-steady designs took this path, so it is taken here by
    /// hand.)
    #[test]
    fn a_case_whose_long_run_settles_is_polished_by_newton_to_its_orbit() {
        let scene = Scene::load("and-mass-steady").unwrap().scene;
        let g = crate::Genome::parse("111001001100011000000001110011", &scene).unwrap();
        let mut sys = System::new(&scene, &g);
        let r = crate::physics::relax::relax(
            &sys,
            &scene.relaxation,
            System::min_pair_k(&scene),
            scene.integration.neighbor_list,
        );
        sys.set_anchors(&r.x, &r.y);
        let (base, harmonics) = scene.drive.common_period().unwrap();
        let n = 136;
        let p = Problem {
            sys: &sys,
            x0: &r.x,
            y0: &r.y,
            driven: scene.ports.driven(),
            outputs: scene.ports.outputs(),
            direction: scene.ports.direction,
            omega: base,
            waveform: scene.drive.waveform(),
            amps: scene.ports.amplitudes(Case::C01, scene.drive.amplitude),
            steps: n,
            share: None,
        };
        let read = Reading::new(&scene, &harmonics, &p.amps);
        let rest = shooting::rest_state(&p);
        let untried = shooting::Orbit {
            state: rest.clone(),
            output: Vec::new(),
            residual: f64::INFINITY,
            newton: 0,
            periods: 0,
            converged: false,
        };
        let work = Work {
            solved: shooting::Solved { orbit: untried, monodromy: None, chord: None },
            periods: 0,
            newton: 0,
            warm: (rest, 0),
            checked: None,
        };
        let Pending::Refining(r) = one_case(&p, n, &read, None, work, None, false).unwrap() else {
            panic!("the long run from rest settles on a stable orbit")
        };
        let o = r.finish();
        assert!(o.info.periods > WARM_UP + SPREAD_PERIODS, "{:?}", o.info);
        assert!(o.info.residual < shooting::RESIDUAL_TOLERANCE, "{:?}", o.info);
        let warm = shooting::warm_up(std::slice::from_ref(&p), WARM_STAGES[0]).unwrap().pop().unwrap();
        let usual = shooting::solve(&p, warm, None).unwrap();
        assert!(usual.orbit.converged);
        let want = read.gains(&usual.orbit.output, 1)[0];
        let rel = ((o.gains[0] - want) / want).abs();
        assert!(rel < 1e-8, "polished {} against {want} ({rel:e})", o.gains[0]);
    }

    /// Three inputs, four readings (two frequencies at two outputs), every
    /// case aperiodic: 28 uncertain gains, too many for every corner.
    #[test]
    fn the_pessimistic_value_of_many_uncertain_gains_is_the_gates_lowest_corner() {
        let set = CaseSet { inputs: 3, bias: false };
        let cases = set.all();
        let gain = |k: usize, r: usize| 0.01 * (1.0 + k as f64) * (1.0 + 0.5 * r as f64);
        let error = |k: usize, r: usize| 0.1 * gain(k, r) * (1.0 + 0.1 * k as f64);
        let spectrum: Vec<AtFrequency> = [(7.0, 27), (10.5, 27), (7.0, 25), (10.5, 25)]
            .iter()
            .enumerate()
            .map(|(r, &(omega, o))| AtFrequency {
                omega,
                output: Some(o),
                gains: cases.iter().enumerate().map(|(k, &c)| (c, gain(k, r))).collect(),
            })
            .collect();
        let info: BTreeMap<String, SteadyCase> = cases
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let errors: Vec<Option<f64>> = (0..4).map(|r| Some(error(k, r))).collect();
                let case = SteadyCase {
                    status: "aperiodic".into(),
                    order: 0,
                    residual: 1.0,
                    periods: 1,
                    newton: 0,
                    spectral_radius: None,
                    error: errors[0],
                    steps_per_period: 8,
                    errors,
                    within_tolerance: None,
                };
                (c.label().to_string(), case)
            })
            .collect();
        // AND of three at omega 10.5 at output 25 (reading 3): the case 111
        // loud, the other six quiet; the lowest corner puts the loud gain
        // at the bottom of its bar and the quiet ones at the top.
        let and = Objective::parse("and@10.5:25", set).unwrap();
        let got = pessimistic(|s| and.value(s, None, None), &spectrum, &info).unwrap();
        let loud = gain(0, 3) - error(0, 3);
        let quiet: f64 = (1..7).map(|k| gain(k, 3) + error(k, 3)).sum();
        let want = 6.0 * loud / quiet;
        assert!((got - want).abs() <= 1e-12 * want, "{got} vs {want}");
        // Without error bars it is the gate's value itself.
        let sure: BTreeMap<String, SteadyCase> =
            info.iter().map(|(k, v)| (k.clone(), SteadyCase { status: "periodic".into(), ..v.clone() })).collect();
        let plain = pessimistic(|s| and.value(s, None, None), &spectrum, &sure).unwrap();
        let g3: &Gains = &spectrum[3].gains;
        let want = 6.0 * g3[cases[0]] / (1..7).map(|k| g3[cases[k]]).sum::<f64>();
        assert!((plain - want).abs() <= 1e-12 * want);
    }
}
