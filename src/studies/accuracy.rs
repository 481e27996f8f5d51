//! `grainlogic bench accuracy`: what accuracy costs in time.
//!
//! Random genomes are evaluated under a grid of numerical settings and
//! compared with a converged reference (second-order scheme, small step,
//! long lock-in), itself checked by halving its step and doubling its
//! length.

use crate::error::Error;
use crate::evaluate::measure::EstimatorSettings;
use crate::evaluate::{drive_signal, Evaluator, Options};
use crate::evaluate::{fitness, gains, Gains};
use crate::scene::genome::Genome;
use crate::scene::{Estimator, LoadedScene, Named, NeighborList, Scheme, TimeStep};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

/// How a setting measures the gains: one of the scene estimators on a run
/// of fixed length, or the adaptive mode (`integration.tolerance`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Measure {
    /// The paper's FFT interpolation.
    Paper,
    /// The lock-in.
    LockIn,
    /// The adaptive mode: the run doubled until the lock-in gains settle.
    Adaptive,
    /// The steady-state estimator: the periodic orbit by shooting, with
    /// Richardson extrapolation where the setting has a tolerance.
    Steady,
}

impl Named for Measure {}

impl Measure {
    /// The scene estimator the setting runs with.
    fn estimator(self) -> Estimator {
        match self {
            Measure::Paper => Estimator::Paper,
            Measure::LockIn | Measure::Adaptive => Estimator::LockIn,
            Measure::Steady => Estimator::Steady,
        }
    }
}

/// One numerical setting.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Setting {
    /// Short label.
    pub label: String,
    /// How the gains are measured.
    pub estimator: Measure,
    /// Integration scheme.
    pub scheme: Scheme,
    /// Time step as a fraction of D (0 for adaptive).
    pub dt_over_d: f64,
    /// Steps per case (initial steps for adaptive; 0 for steady, which
    /// integrates whole drive periods until it has the orbit).
    pub steps: usize,
    /// Neighbour list.
    pub neighbor_list: NeighborList,
    /// Recording decimation applied before measuring.
    pub record_every: usize,
    /// Adaptive tolerance.
    pub tolerance: Option<f64>,
}

/// Errors of one setting against the reference over a set of genomes.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Median relative error of the gains against the reference.
    pub median_gain_error: f64,
    /// Worst relative error of the gains.
    pub worst_gain_error: f64,
    /// Median relative error of the fitness.
    pub median_fitness_error: f64,
    /// Worst relative error of the fitness.
    pub worst_fitness_error: f64,
    /// Spearman rank correlation of the fitness with the reference's.
    pub spearman: f64,
}

impl ErrorStats {
    /// The median and worst gain errors, the median and worst fitness
    /// errors and the rank correlation, in the order the tables print them.
    fn values(&self) -> [f64; 5] {
        [
            self.median_gain_error,
            self.worst_gain_error,
            self.median_fitness_error,
            self.worst_fitness_error,
            self.spearman,
        ]
    }

    /// The errors of `gains`, `fits` against the reference over the genomes `over`.
    fn new(gains: &[Gains], fits: &[f64], ref_gains: &[Gains], ref_fit: &[f64], over: &[usize]) -> ErrorStats {
        let gerr: Vec<f64> =
            over.iter().flat_map(|&k| gains[k].iter().map(move |(n, v)| rel(v, ref_gains[k][n]))).collect();
        let ferr: Vec<f64> = over.iter().map(|&k| rel(fits[k], ref_fit[k])).collect();
        let pick = |v: &[f64]| -> Vec<f64> { over.iter().map(|&k| v[k]).collect() };
        ErrorStats {
            median_gain_error: median(gerr.clone()),
            worst_gain_error: gerr.iter().cloned().fold(0.0, f64::max),
            median_fitness_error: median(ferr.clone()),
            worst_fitness_error: ferr.iter().cloned().fold(0.0, f64::max),
            spearman: spearman(&pick(fits), &pick(ref_fit)),
        }
    }
}

/// One row of the report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    /// The setting.
    pub setting: Setting,
    /// Seconds per evaluation (one thread).
    pub seconds_per_eval: f64,
    /// Errors over the genomes whose reference converged (those with a
    /// periodic response): against an unconverged reference an error means
    /// nothing.
    #[serde(flatten)]
    pub errors: ErrorStats,
    /// Errors over every genome, the aperiodic ones included.
    #[serde(default)]
    pub all_genomes: Option<ErrorStats>,
    /// Evaluations flagged chaotic by a perturbed twin (eps = 1e-12),
    /// for settings of at most 10^5 steps.
    pub chaotic: Option<usize>,
}

/// The whole report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    /// Scene.
    pub scene: String,
    /// Genomes compared.
    pub genomes: Vec<String>,
    /// Seed.
    pub seed: u64,
    /// The reference setting.
    pub reference: Setting,
    /// Largest relative change of a gain when the reference's step is halved
    /// and its length doubled (it is converged when this is small).
    pub reference_convergence: f64,
    /// That change genome by genome (largest over its gains).
    pub reference_convergence_by_genome: Vec<f64>,
    /// Genomes whose reference changes by less than 1e-6.
    pub reference_converged: usize,
    /// Genomes (indices) whose response is aperiodic: at the reference's
    /// step, doubling the run changes a gain by 1e-6 or more.
    #[serde(default)]
    pub reference_aperiodic: Vec<usize>,
    /// That length-only change genome by genome.
    #[serde(default)]
    pub reference_length_change_by_genome: Vec<f64>,
    /// Rows.
    pub rows: Vec<Row>,
    /// Convergence orders measured from the step sweeps, by scheme.
    pub orders: BTreeMap<String, f64>,
    /// How many of the reference's top designs the paper's numerics also rank top.
    pub paper_top_overlap: (usize, usize),
    /// Plain statement about the paper's numerics.
    pub paper_statement: String,
}

fn scene_with(base: &LoadedScene, s: &Setting) -> LoadedScene {
    let mut l = base.clone();
    let i = &mut l.scene.integration;
    // The adaptive mode picks its own step; the steady estimator reads the
    // tolerance as the Richardson extrapolation's and `dt` as its largest step.
    i.dt = if s.estimator == Measure::Adaptive { TimeStep::Auto } else { TimeStep::Fraction(s.dt_over_d) };
    i.steps = s.steps;
    i.scheme = s.scheme;
    i.neighbor_list = s.neighbor_list;
    i.tolerance = s.tolerance;
    l.scene.measurement.estimator = s.estimator.estimator();
    l.scene.measurement.settle = None;
    l
}

fn setting(label: &str, est: Measure, scheme: Scheme, frac: f64, steps: usize, list: NeighborList) -> Setting {
    Setting {
        label: label.into(),
        estimator: est,
        scheme,
        dt_over_d: frac,
        steps,
        neighbor_list: list,
        record_every: 1,
        tolerance: None,
    }
}

/// Evaluate genomes under a setting: gains and fitness per genome, seconds per evaluation.
#[allow(clippy::type_complexity)]
fn run(
    base: &LoadedScene,
    s: &Setting,
    genomes: &[Genome],
    twin: bool,
) -> Result<(Vec<Gains>, Vec<f64>, f64, Option<usize>), Error> {
    let ev = Evaluator::new(scene_with(base, s));
    let t = Instant::now();
    let results: Vec<Result<(Gains, f64, bool), Error>> = genomes
        .par_iter()
        .map(|g| {
            let mut e = ev.evaluate(g, Options { keep_traces: s.record_every > 1, ..Options::default() })?;
            let mut gains = e.gains;
            if s.record_every > 1 {
                gains = decimated_gains(&ev, &mut e, s.record_every)?;
            }
            let fit = fitness::value(ev.scene().fitness.kind, &gains, e.band_gap)?;
            let chaotic = if twin {
                ev.evaluate(g, Options { twin: Some(1e-12), ..Options::default() })?.twin.is_some_and(|t| t.chaotic)
            } else {
                false
            };
            Ok((gains, fit, chaotic))
        })
        .collect();
    let wall = t.elapsed().as_secs_f64();
    let mut gains = Vec::new();
    let mut fits = Vec::new();
    let mut chaotic = 0;
    for r in results {
        let (g, f, c) = r?;
        gains.push(g);
        fits.push(f);
        chaotic += usize::from(c);
    }
    // Wall time on all threads, scaled to one thread; twin runs excluded.
    let per = wall * rayon::current_num_threads() as f64 / genomes.len() as f64 / if twin { 2.0 } else { 1.0 };
    Ok((gains, fits, per, twin.then_some(chaotic)))
}

/// Gains measured on every k-th sample only, as from a decimated recording.
fn decimated_gains(ev: &Evaluator, e: &mut crate::evaluate::Evaluation, k: usize) -> Result<Gains, Error> {
    let scene = ev.scene();
    let traces = e.traces.take().unwrap_or_default();
    let mut est: EstimatorSettings = ev.settings_for(e.dt, e.steps, None);
    est.dt *= k as f64;
    let mut out = Gains::new();
    for (case, signal) in &traces.output {
        let s: Vec<f64> = signal.iter().step_by(k).copied().collect();
        let mut driven = Vec::with_capacity(2);
        let on = scene.ports.amplitudes(*case, 1.0);
        for (b, &i) in on.iter().zip(&scene.ports.driven()) {
            if *b > 0.0 {
                let base = match scene.ports.direction {
                    crate::scene::Direction::X => e.relaxed.x[i],
                    crate::scene::Direction::Y => e.relaxed.y[i],
                };
                let d: Vec<f64> = drive_signal(
                    base,
                    scene.drive.amplitude,
                    &crate::physics::dynamics::drive_table(&scene.drive.waveform(), e.dt, e.steps),
                )
                .into_iter()
                .step_by(k)
                .collect();
                driven.push(est.amplitude(&d)?);
            }
        }
        out.insert(*case, gains::gain(est.amplitude(&s)?, driven));
    }
    Ok(out)
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation (Pearson on average ranks).
pub fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as f64;
    let (ma, mb) = (ra.iter().sum::<f64>() / n, rb.iter().sum::<f64>() / n);
    let cov: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = ra.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = rb.iter().map(|y| (y - mb).powi(2)).sum();
    if va == 0.0 || vb == 0.0 {
        return 0.0;
    }
    cov / (va * vb).sqrt()
}

fn rel(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        a.abs()
    } else {
        ((a - b) / b).abs()
    }
}

/// The runs of the accuracy study, each independent of the others: the
/// reference and its check (four runs), then the grid's settings.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The genomes compared.
    pub genomes: Vec<Genome>,
    /// The reference setting.
    pub reference: Setting,
    /// Every run: its setting and whether a perturbed twin runs beside it.
    pub runs: Vec<(Setting, bool)>,
}

/// One run of the study, as measured (a shard's `runs.json` holds these).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunOutcome {
    /// The setting's label.
    pub label: String,
    /// Gains per genome.
    pub gains: Vec<Gains>,
    /// Fitness per genome.
    pub fitness: Vec<f64>,
    /// Seconds per evaluation (one thread).
    pub seconds_per_eval: f64,
    /// Evaluations flagged chaotic by the twin, where one ran.
    pub chaotic: Option<usize>,
}

/// The four reference runs come first in a [`Plan`].
const REFERENCE_RUNS: usize = 4;

/// The heavy disks' settling time of the reference runs (decay time 2m/B).
fn reference_time(base: &LoadedScene) -> f64 {
    let mmax = base.scene.material.values.iter().cloned().fold(1.0, f64::max);
    let b = base.scene.effects.damping.as_ref().map(|d| d.b).unwrap_or(1.0).max(1e-3);
    let is_mass = base.scene.material.contrast == crate::scene::Contrast::Mass;
    40.0 * 2.0 * if is_mass { mmax } else { 1.0 } / b
}

/// The study's runs for `count` random genomes from `seed`.
pub fn plan(base: &LoadedScene, count: usize, seed: u64) -> Result<Plan, Error> {
    let genomes = crate::studies::bench::genomes(&base.scene, count, seed);
    if !base.scene.needs_dynamics() {
        return Err(Error::Invalid(format!(
            "scene {}: its fitness simulates nothing, so there is no numerical accuracy to measure",
            base.origin
        )));
    }
    let paper_list = base.scene.integration.neighbor_list;
    let t_ref = reference_time(base);
    let diameter = crate::physics::system::System::new(&base.scene, &genomes[0]).diameter;
    let steps_for = |frac: f64, t: f64| ((t / (frac * diameter)).ceil() as usize).max(1000);
    // The reference: the second-order scheme at D/160 and D/320 over twice
    // the settling time, Richardson-extrapolated (its dt^2 error cancels).
    // Its check: the same from D/320 and D/640 over twice that length.
    let second = |label: &str, frac: f64, t: f64| {
        setting(label, Measure::LockIn, Scheme::SecondOrder, frac, steps_for(frac, t), NeighborList::Exact)
    };
    let reference = second("reference", 1.0 / 320.0, 2.0 * t_ref);
    let mut runs = vec![
        (second("reference, coarse", 1.0 / 160.0, 2.0 * t_ref), false),
        (reference.clone(), false),
        (second("check, coarse", 1.0 / 320.0, 4.0 * t_ref), false),
        (second("check", 1.0 / 640.0, 4.0 * t_ref), false),
    ];
    let mut settings = vec![setting("paper numerics", Measure::Paper, Scheme::Paper, 1.0 / 40.0, 10_000, paper_list)];
    // The same with the other contact search: the exact one for scenes
    // that reproduce the published list, the published one otherwise.
    let (other_label, other_list) = if paper_list == NeighborList::Published {
        ("paper numerics, exact list", NeighborList::Exact)
    } else {
        ("paper numerics, published list", NeighborList::Published)
    };
    settings.push(setting(other_label, Measure::Paper, Scheme::Paper, 1.0 / 40.0, 10_000, other_list));
    settings.push(setting(
        "paper scheme, lock-in",
        Measure::LockIn,
        Scheme::Paper,
        1.0 / 40.0,
        10_000,
        NeighborList::Exact,
    ));
    for (est, len) in [
        (Measure::Paper, 1_000),
        (Measure::LockIn, 1_000),
        (Measure::Paper, 100_000),
        (Measure::LockIn, 100_000),
        (Measure::LockIn, 1_000_000),
    ] {
        settings.push(setting(&format!("{len} steps"), est, Scheme::SecondOrder, 1.0 / 40.0, len, NeighborList::Exact));
    }
    for frac in [10.0, 20.0, 40.0, 80.0, 160.0, 320.0, 640.0] {
        for scheme in [Scheme::Paper, Scheme::SecondOrder] {
            if scheme == Scheme::SecondOrder && frac > 160.0 {
                continue;
            }
            let f = 1.0 / frac;
            settings.push(setting(
                &format!("D/{frac}"),
                Measure::LockIn,
                scheme,
                f,
                steps_for(f, 2.0 * t_ref),
                NeighborList::Exact,
            ));
        }
    }
    for k in [10, 100] {
        let mut s =
            setting(&format!("recorded every {k}"), Measure::Paper, Scheme::Paper, 1.0 / 40.0, 10_000, paper_list);
        s.record_every = k;
        settings.push(s);
    }
    for tol in [1e-3, 1e-5] {
        let mut s = setting(
            &format!("adaptive {tol:.0e}"),
            Measure::Adaptive,
            Scheme::SecondOrder,
            0.0,
            4096,
            NeighborList::Exact,
        );
        s.tolerance = Some(tol);
        settings.push(s);
    }
    // The steady state at the steady presets' largest step (D/40): the
    // orbit at that step alone, and extrapolated to 1e-6 as the presets do.
    for tol in [None, Some(1e-6)] {
        let label = match tol {
            None => "steady, D/40".to_string(),
            Some(t) => format!("steady, Richardson {t:.0e}"),
        };
        let mut s = setting(&label, Measure::Steady, Scheme::SecondOrder, 1.0 / 40.0, 0, NeighborList::Exact);
        s.tolerance = tol;
        settings.push(s);
    }
    runs.extend(settings.into_iter().map(|s| {
        // A perturbed twin tells chaos in a run of fixed length; the
        // steady estimator classifies its cases itself.
        let twin = s.steps <= 100_000 && s.tolerance.is_none() && s.estimator != Measure::Steady;
        (s, twin)
    }));
    Ok(Plan { genomes, reference, runs })
}

/// Run `k` of a plan.
pub fn run_one(base: &LoadedScene, plan: &Plan, k: usize) -> Result<RunOutcome, Error> {
    let (s, twin) = &plan.runs[k];
    let (gains, fitness, seconds_per_eval, chaotic) = run(base, s, &plan.genomes, *twin)?;
    Ok(RunOutcome { label: s.label.clone(), gains, fitness, seconds_per_eval, chaotic })
}

/// The accuracy study of `count` random genomes from `seed` in one process.
pub fn accuracy(base: &LoadedScene, count: usize, seed: u64, progress: &mut dyn FnMut(&str)) -> Result<Report, Error> {
    let plan = plan(base, count, seed)?;
    let mut outcomes = Vec::with_capacity(plan.runs.len());
    for k in 0..plan.runs.len() {
        progress(&plan.runs[k].0.label);
        outcomes.push(run_one(base, &plan, k)?);
    }
    assemble(base, &plan, seed, outcomes)
}

/// The report from a plan's outcomes (in plan order).
pub fn assemble(base: &LoadedScene, plan: &Plan, seed: u64, outcomes: Vec<RunOutcome>) -> Result<Report, Error> {
    let genomes = &plan.genomes;
    let kind = base.scene.fitness.kind;
    let mut outcomes = outcomes.into_iter();
    let mut next = || outcomes.next().expect("one outcome per run");
    let extrapolated = |c: &[Gains], f: &[Gains]| -> Vec<Gains> {
        c.iter().zip(f).map(|(c, f)| f.iter().map(|(k, v)| (k, (4.0 * v - c[k]) / 3.0)).collect()).collect()
    };
    let (ref_coarse, ref_fine, chk_coarse, chk_fine) = (next().gains, next().gains, next().gains, next().gains);
    let ref_gains = extrapolated(&ref_coarse, &ref_fine);
    let ref_fit: Vec<f64> = ref_gains.iter().map(|g| fitness::value(kind, g, None)).collect::<Result<_, _>>()?;
    let chk_gains = extrapolated(&chk_coarse, &chk_fine);
    let largest_change = |a: &[Gains], b: &[Gains]| -> Vec<f64> {
        a.iter().zip(b).map(|(a, b)| a.iter().map(|(k, v)| rel(v, b[k])).fold(0.0, f64::max)).collect()
    };
    let by_genome = largest_change(&ref_gains, &chk_gains);
    // At one step (D/320), twice the length: a response that keeps changing
    // is aperiodic and has no converged gain at any step.
    let by_length = largest_change(&ref_fine, &chk_coarse);
    let reference_aperiodic: Vec<usize> = (0..genomes.len()).filter(|&k| by_length[k] >= 1e-6).collect();
    let reference_convergence = by_genome.iter().cloned().fold(0.0, f64::max);
    let reference_converged = by_genome.iter().filter(|&&c| c < 1e-6).count();
    let periodic: Vec<usize> = (0..genomes.len()).filter(|k| !reference_aperiodic.contains(k)).collect();
    let reference = plan.reference.clone();
    let mut rows = Vec::new();
    let mut paper_fit = Vec::new();
    for (s, _) in plan.runs.iter().skip(REFERENCE_RUNS) {
        let RunOutcome { gains, fitness: fits, seconds_per_eval, chaotic, .. } = next();
        let all: Vec<usize> = (0..genomes.len()).collect();
        if rows.is_empty() {
            paper_fit = fits.clone();
        }
        rows.push(Row {
            seconds_per_eval,
            errors: ErrorStats::new(&gains, &fits, &ref_gains, &ref_fit, &periodic),
            all_genomes: Some(ErrorStats::new(&gains, &fits, &ref_gains, &ref_fit, &all)),
            chaotic,
            setting: s.clone(),
        });
    }
    let mut orders = BTreeMap::new();
    for scheme in [Scheme::Paper, Scheme::SecondOrder] {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| {
                r.setting.scheme == scheme && r.setting.label.starts_with("D/") && r.errors.median_gain_error > 0.0
            })
            .map(|r| (r.setting.dt_over_d.ln(), r.errors.median_gain_error.ln()))
            .collect();
        // Slope over the steps whose error is still well above the reference's own.
        let floor = 30.0 * median(periodic.iter().map(|&k| by_genome[k]).collect()).max(1e-9);
        let usable: Vec<(f64, f64)> = pts.iter().copied().filter(|(_, e)| e.exp() > floor).collect();
        if usable.len() >= 2 {
            let n = usable.len() as f64;
            let (mx, my) = (usable.iter().map(|p| p.0).sum::<f64>() / n, usable.iter().map(|p| p.1).sum::<f64>() / n);
            let sxy: f64 = usable.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
            let sxx: f64 = usable.iter().map(|p| (p.0 - mx).powi(2)).sum();
            orders.insert(scheme.name(), sxy / sxx);
        }
    }
    // Would evolution under the paper's numerics pick the same designs? The
    // top quarter of the periodic genomes under each.
    let top = (periodic.len() / 4).max(1);
    let best = |f: &[f64]| {
        let mut i = periodic.clone();
        i.sort_by(|&a, &b| f[b].total_cmp(&f[a]));
        i.truncate(top);
        i
    };
    let (bp, br) = (best(&paper_fit), best(&ref_fit));
    let overlap = bp.iter().filter(|i| br.contains(i)).count();
    let (p, pa) = (&rows[0].errors, rows[0].all_genomes.clone().unwrap_or_default());
    let paper_statement = format!(
        "With the paper's numerics (D/40, 10^4 steps, FFT interpolation) the fitness of the {} of {} random {} genomes with a converged reference is off from the converged value by a median {:.1}% and at worst {:.1}% (gains: median {:.1}%, worst {:.1}%); its ranking correlates with the converged one at Spearman {:.3}, and {} of the converged top {} are also its top {}. Over all {} genomes, the aperiodic ones included: fitness median {:.1}%, worst {:.1}%, Spearman {:.3}.",
        periodic.len(),
        genomes.len(),
        base.scene.name,
        100.0 * p.median_fitness_error,
        100.0 * p.worst_fitness_error,
        100.0 * p.median_gain_error,
        100.0 * p.worst_gain_error,
        p.spearman,
        overlap,
        top,
        top,
        genomes.len(),
        100.0 * pa.median_fitness_error,
        100.0 * pa.worst_fitness_error,
        pa.spearman,
    );
    Ok(Report {
        scene: base.scene.name.clone(),
        genomes: genomes.iter().map(|g| g.to_string()).collect(),
        seed,
        reference,
        reference_convergence,
        reference_convergence_by_genome: by_genome,
        reference_converged,
        reference_aperiodic,
        reference_length_change_by_genome: by_length,
        rows,
        orders,
        paper_top_overlap: (overlap, top),
        paper_statement,
    })
}

/// The report as a table for people.
pub fn table(r: &Report) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let n = r.genomes.len();
    let converged: Vec<f64> =
        (0..n).filter(|k| !r.reference_aperiodic.contains(k)).map(|k| r.reference_convergence_by_genome[k]).collect();
    let _ = writeln!(
        s,
        "scene {} ({n} genomes, seed {}); reference: second-order, lock-in, {} steps at D/320 and half as many at D/160, Richardson-extrapolated",
        r.scene, r.seed, r.reference.steps
    );
    let _ = writeln!(
        s,
        "halving its steps and doubling its length changes a gain by less than 1e-6 for {} of {n} genomes; of the {} with a periodic response the largest change is {:.1e}",
        r.reference_converged,
        converged.len(),
        converged.iter().cloned().fold(0.0, f64::max)
    );
    if !r.reference_aperiodic.is_empty() {
        let changes: Vec<String> = r
            .reference_aperiodic
            .iter()
            .map(|&k| format!("{} ({:.1e})", r.genomes[k], r.reference_length_change_by_genome[k]))
            .collect();
        let _ = writeln!(
            s,
            "aperiodic (doubling the run at D/320 changes a gain by at least 1e-6; no step converges them): {}",
            changes.join(", ")
        );
        let _ = writeln!(
            s,
            "errors and rank correlations below are over the {} genomes with a converged reference (over all genomes: JSON field all_genomes)",
            converged.len()
        );
    }
    let _ = writeln!(
        s,
        "{:<30} {:<9} {:<13} {:>8} {:>9} {:>10} {:>10} {:>10} {:>10} {:>8} {:>7}",
        "setting",
        "estimator",
        "scheme",
        "steps",
        "ms/eval",
        "gain med",
        "gain max",
        "fit med",
        "fit max",
        "spearman",
        "chaotic"
    );
    for row in &r.rows {
        let st = &row.setting;
        let [gain_med, gain_max, fit_med, fit_max, spearman] = row.errors.values();
        let _ = writeln!(
            s,
            "{:<30} {:<9} {:<13} {:>8} {:>9.2} {gain_med:>10.2e} {gain_max:>10.2e} {fit_med:>10.2e} {fit_max:>10.2e} {spearman:>8.3} {:>7}",
            st.label,
            st.estimator.name(),
            st.scheme.name(),
            if st.steps == 0 { "-".to_string() } else { st.steps.to_string() },
            row.seconds_per_eval * 1e3,
            row.chaotic.map(|c| c.to_string()).unwrap_or_else(|| "-".into())
        );
    }
    for (k, v) in &r.orders {
        let _ = writeln!(s, "convergence order of the {k} scheme (from the step sweep): {v:.2}");
    }
    let _ = writeln!(s, "{}", r.paper_statement);
    s
}

/// Write the report into `dir`: `accuracy.json`, `accuracy.csv`,
/// `accuracy.txt` (the table) and the plot (`accuracy.svg`, `accuracy.png`).
pub fn write(dir: &std::path::Path, r: &Report) -> Result<(), Error> {
    crate::io::write_json(&dir.join("accuracy.json"), r)?;
    crate::io::write_atomic(&dir.join("accuracy.csv"), csv(r).as_bytes())?;
    crate::io::write_atomic(&dir.join("accuracy.txt"), table(r).as_bytes())?;
    crate::output::plot::save(dir, "accuracy", &plot(r)?)
}

/// The report as CSV.
pub fn csv(r: &Report) -> String {
    let mut s = String::from("setting,estimator,scheme,dt_over_d,steps,neighbor_list,record_every,tolerance,ms_per_eval,median_gain_error,worst_gain_error,median_fitness_error,worst_fitness_error,spearman,chaotic\n");
    for row in &r.rows {
        let st = &row.setting;
        let [gain_med, gain_max, fit_med, fit_max, spearman] = row.errors.values();
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{gain_med},{gain_max},{fit_med},{fit_max},{spearman},{}\n",
            crate::io::csv_field(&st.label),
            st.estimator.name(),
            st.scheme.name(),
            st.dt_over_d,
            st.steps,
            st.neighbor_list.name(),
            st.record_every,
            st.tolerance.map(|t| t.to_string()).unwrap_or_default(),
            row.seconds_per_eval * 1e3,
            row.chaotic.map(|c| c.to_string()).unwrap_or_default()
        ));
    }
    s
}

/// Error against time, log-log, one curve per estimator.
pub fn plot(r: &Report) -> Result<String, Error> {
    use plotters::prelude::*;
    let err = |e: &dyn std::fmt::Debug| Error::Invalid(format!("drawing the accuracy plot: {e:?}"));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        // Rows identical to the reference (error 0) have no place on a log scale.
        let shown = |x: &&Row| x.errors.median_fitness_error > 0.0;
        let pts: Vec<(f64, f64)> =
            r.rows.iter().filter(shown).map(|x| (x.seconds_per_eval * 1e3, x.errors.median_fitness_error)).collect();
        let (tlo, thi) = pts.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.0), b.max(p.0)));
        let (elo, ehi) = pts.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("{}: fitness error against cost", r.scene), ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d((tlo * 0.7..thi * 1.5).log_scale(), (elo * 0.5..ehi * 2.0).log_scale())
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc("milliseconds per evaluation (one thread)")
            .y_desc("median relative fitness error")
            .x_label_formatter(&|v| format!("{v:.3}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(|e| err(&e))?;
        let palette = [RGBColor(31, 119, 180), RGBColor(255, 127, 14), RGBColor(44, 160, 44), RGBColor(214, 39, 40)];
        for (k, est) in [Measure::Paper, Measure::LockIn, Measure::Adaptive, Measure::Steady].iter().enumerate() {
            let c = palette[k];
            let mut p: Vec<(f64, f64)> = r
                .rows
                .iter()
                .filter(shown)
                .filter(|x| x.setting.estimator == *est)
                .map(|x| (x.seconds_per_eval * 1e3, x.errors.median_fitness_error))
                .collect();
            p.sort_by(|a, b| a.0.total_cmp(&b.0));
            if p.is_empty() {
                continue;
            }
            chart
                .draw_series(p.iter().map(|&q| Circle::new(q, 4, c.filled())))
                .map_err(|e| err(&e))?
                .label(format!("{} (line: the least error at that cost)", est.name()))
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
            // The curve: the best accuracy each cost buys (the lower envelope).
            let mut best = f64::INFINITY;
            let front: Vec<(f64, f64)> = p
                .iter()
                .filter(|q| {
                    let keep = q.1 < best;
                    best = best.min(q.1);
                    keep
                })
                .copied()
                .collect();
            chart.draw_series(LineSeries::new(front, c.stroke_width(2))).map_err(|e| err(&e))?;
        }
        crate::output::plot::legend(&mut chart, SeriesLabelPosition::UpperRight, "accuracy")?;
        root.present().map_err(|e| err(&e))?;
    }
    Ok(svg)
}
