//! `grainlogic paper`: the five experiments of the paper,
//! each a random search and three AFPO replicates, and `results.md` with our
//! figures beside the paper's.

use crate::error::Error;
use crate::evaluate::Evaluator;
use crate::io;
use crate::scene::Scene;
use crate::search::{self, EvolveConfig, EvolveSummary, Observer, RandomSummary};
use serde::{Deserialize, Serialize};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// One experiment and the paper's numbers for it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Experiment {
    /// Preset.
    pub preset: String,
    /// Row label.
    pub label: String,
    /// The paper's random-search mean.
    pub paper_random_mean: Option<f64>,
    /// The paper's random-search best.
    pub paper_random_best: Option<f64>,
    /// The paper's best evolved design of three replicates.
    pub paper_evolved_best: f64,
    /// The published code's random-search mean, run on this project's machines.
    pub published_code_mean: f64,
    /// Samples behind that mean.
    pub published_code_samples: usize,
}

/// The five experiments, with the numbers the paper reports.
pub fn experiments() -> Vec<Experiment> {
    let e = |preset: &str, label: &str, rm: Option<f64>, rb: Option<f64>, eb: f64, pm: f64, n: usize| Experiment {
        preset: preset.into(),
        label: label.into(),
        paper_random_mean: rm,
        paper_random_best: rb,
        paper_evolved_best: eb,
        published_code_mean: pm,
        published_code_samples: n,
    };
    vec![
        e("bandgap-mass", "band gap, 9 light / 21 heavy", Some(4.0), None, 7.94, 3.63, 2000),
        e("and-mass", "AND-ness, mass contrast", Some(0.715), Some(3.52), 8.21, 0.720, 2000),
        e("and-stiffness", "AND-ness, stiffness contrast", Some(0.760), Some(7.88), 10.61, 0.783, 1000),
        e("xor-mass", "XOR-ness, mass contrast", Some(1.775), Some(26.59), 91.08, 1.756, 2000),
        e("xor-stiffness", "XOR-ness, stiffness contrast", Some(1.622), Some(60.24), 94.08, 1.600, 1000),
    ]
}

/// Settings of a paper run.
#[derive(Debug, Clone)]
pub struct PaperConfig {
    /// Output folder.
    pub out: PathBuf,
    /// Scaled down for a smoke test.
    pub quick: bool,
    /// Base seed.
    pub seed: u64,
    /// Continue evolutions from their checkpoints.
    pub resume: bool,
}

/// One experiment's outcome.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ExperimentResult {
    /// What was run.
    pub experiment: Experiment,
    /// The random search.
    pub random: RandomSummary,
    /// The evolution.
    pub evolved: EvolveSummary,
    /// Wall time of the experiment (seconds): its random search and
    /// replicates, summed.
    pub seconds: f64,
    /// The evolved best re-scored in steady state, where the experiment
    /// has a `-steady` preset (absent in results written before it).
    #[serde(default)]
    pub steady: Option<SteadyRescore>,
}

/// An evolved best under the matching `-steady` preset: whether the
/// design the paper numerics found is a gate once the drive has been on
/// for a long time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SteadyRescore {
    /// The steady preset.
    pub preset: String,
    /// The design.
    pub genome: String,
    /// Its fitness in steady state.
    pub fitness: f64,
    /// Per case, its class (`periodic`, `subharmonic`, `aperiodic`).
    pub cases: std::collections::BTreeMap<String, String>,
}

/// The evolved best of experiment `exp` under its `-steady` preset, if it
/// has one.
fn steady_rescore(exp: &Experiment, genome: &str) -> Result<Option<SteadyRescore>, Error> {
    let preset = format!("{}-steady", exp.preset);
    if !crate::scene::PRESETS.iter().any(|(n, _)| *n == preset) {
        return Ok(None);
    }
    let loaded = Scene::load(&preset)?;
    let g = crate::Genome::parse(genome, &loaded.scene)?;
    let e = Evaluator::new(loaded).evaluate(&g, crate::Options::default())?;
    let cases = e.steady.unwrap_or_default().into_iter().map(|(k, c)| (k, c.status)).collect();
    Ok(Some(SteadyRescore { preset, genome: genome.into(), fitness: e.fitness.value, cases }))
}

/// The file in a paper run's folder that says how it was run (`--quick`,
/// `--seed`), written by each of its parts before it starts.
pub const TASKS_FILE: &str = "paper.json";

/// What a paper run's parts share (`paper.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperRun {
    /// Scaled down.
    pub quick: bool,
    /// Base seed.
    pub seed: u64,
    /// Its independent parts (see [`tasks`]).
    pub tasks: usize,
}

/// One independent part of a paper run: an experiment's random search, or
/// one replicate of its evolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Task {
    /// The experiment (index into [`experiments`]).
    pub experiment: usize,
    /// `None` for the random search, else the replicate.
    pub replicate: Option<usize>,
}

/// The parts of a paper run, in the order one process runs them: per
/// experiment its random search, then its replicates.
pub fn tasks() -> Result<Vec<Task>, Error> {
    let mut t = Vec::new();
    for (k, exp) in experiments().iter().enumerate() {
        t.push(Task { experiment: k, replicate: None });
        let s = Scene::load(&exp.preset)?.scene.search;
        t.extend((0..s.replicates).map(|r| Task { experiment: k, replicate: Some(r) }));
    }
    Ok(t)
}

/// Experiment `k`'s seeds in a paper run of seed `base`: its random
/// search's and its evolution's.
fn experiment_seeds(base: u64, k: usize) -> (u64, u64) {
    let seed = base + 1000 * k as u64;
    (seed, seed + 100)
}

/// An experiment's evaluator, random-search samples and seed, and its
/// evolution's settings.
fn experiment_setup(
    quick: bool,
    base_seed: u64,
    out: &Path,
    k: usize,
) -> Result<(Evaluator, usize, u64, EvolveConfig), Error> {
    let exp = &experiments()[k];
    let loaded = Scene::load(&exp.preset)?;
    let s = loaded.scene.search.clone();
    let (seed, evolve_seed) = experiment_seeds(base_seed, k);
    let samples = if quick { s.samples / 25 } else { s.samples };
    let ecfg = EvolveConfig {
        algorithm: search::AlgorithmKind::Afpo,
        population: if quick { 10 } else { s.population },
        generations: if quick { 10 } else { s.generations },
        replicates: s.replicates,
        seed: evolve_seed,
        out: out.join(&exp.preset).join("evolve"),
        resume: false,
        stop_after: None,
        record: search::RecordPolicy::None,
    };
    Ok((Evaluator::new(loaded), samples, seed, ecfg))
}

/// Run part `k` of a paper run (`paper --task K`): its random search into
/// `PRESET/random/` or its replicate into `PRESET/evolve/replicate-R/`.
pub fn run_task(cfg: &PaperConfig, k: usize, obs: &mut dyn Observer) -> Result<(), Error> {
    let all = tasks()?;
    let task = *all.get(k).ok_or_else(|| {
        Error::Invalid(format!("--task {k}: a paper run has {} parts (0 to {})", all.len(), all.len() - 1))
    })?;
    let run = PaperRun { quick: cfg.quick, seed: cfg.seed, tasks: all.len() };
    let file = cfg.out.join(TASKS_FILE);
    if file.exists() {
        let had: PaperRun = io::read_json(&file)?;
        if had != run {
            return Err(Error::Invalid(format!(
                "{}: a paper run with quick = {}, seed {} is in this folder; this part is of quick = {}, seed {}: \
                 use another --out",
                file.display(),
                had.quick,
                had.seed,
                run.quick,
                run.seed
            )));
        }
    } else {
        io::write_json(&file, &run)?;
    }
    let (ev, samples, seed, ecfg) = experiment_setup(cfg.quick, cfg.seed, &cfg.out, task.experiment)?;
    match task.replicate {
        None => {
            let (records, random) = search::random_search(&ev, samples, seed, obs);
            let dir = ecfg.out.with_file_name("random");
            super::figures::write_random_search(&dir, &records, &random)?;
        }
        Some(r) => {
            search::evolve_replicate(&ev, &EvolveConfig { resume: cfg.resume, ..ecfg }, r, obs)?;
        }
    }
    Ok(())
}

/// Whether part `k` of the paper run in `out` has finished.
pub fn task_done(out: &Path, k: usize) -> bool {
    let Ok(all) = tasks() else { return false };
    let Some(t) = all.get(k) else { return false };
    let dir = out.join(&experiments()[t.experiment].preset);
    match t.replicate {
        None => super::figures::read_random_search(&dir.join("random")).is_ok(),
        Some(r) => search::replicate_result(&dir.join("evolve"), r).exists(),
    }
}

/// Run all five experiments and write `results.md` and `results.json`.
pub fn run(cfg: &PaperConfig, obs: &mut dyn Observer) -> Result<Vec<ExperimentResult>, Error> {
    // results.json is written last: while this run goes on, the folder reads
    // as unfinished, not as an earlier run's.
    io::unpublish(&cfg.out.join("results.json"))?;
    let _ = std::fs::remove_file(cfg.out.join(TASKS_FILE));
    for k in 0..tasks()?.len() {
        run_task(cfg, k, obs)?;
    }
    publish(&cfg.out)
}

/// From the files of a paper run's finished parts alone: each experiment's
/// evolution summary, then `results.md` and, last, `results.json`. A part
/// missing or unfinished is named.
pub fn publish(out: &Path) -> Result<Vec<ExperimentResult>, Error> {
    let mark = out.join("results.json");
    io::unpublish(&mark)?;
    let run: PaperRun = io::read_json(&out.join(TASKS_FILE))?;
    let all = tasks()?;
    if run.tasks != all.len() {
        return Err(Error::Invalid(format!(
            "{}: tasks: {}, where a paper run has {} parts",
            out.join(TASKS_FILE).display(),
            run.tasks,
            all.len()
        )));
    }
    let mut results = Vec::new();
    for (k, exp) in experiments().into_iter().enumerate() {
        let dir = out.join(&exp.preset);
        let (random, _) = super::figures::read_random_search(&dir.join("random")).map_err(|e| {
            let first = all.iter().position(|t| t.experiment == k).unwrap_or(0);
            Error::Invalid(format!("part {first} (the random search of {}) has not finished: {e}", exp.preset))
        })?;
        let (seed, evolve_seed) = experiment_seeds(run.seed, k);
        if random.seed != seed {
            return Err(Error::Invalid(format!(
                "{}: seed {}, where this paper run's is {seed}",
                dir.join("random").join("summary.json").display(),
                random.seed
            )));
        }
        let edir = dir.join("evolve");
        let runs = search::read_replicates(&edir)?;
        if runs[0].seed != evolve_seed {
            return Err(Error::Invalid(format!(
                "{}: seed {}, where this paper run's is {evolve_seed}",
                search::replicate_result(&edir, 0).display(),
                runs[0].seed
            )));
        }
        let evolved = search::publish_evolution(&edir, &runs)?;
        let seconds = random.seconds + evolved.replicates.iter().map(|r| r.seconds).sum::<f64>();
        let steady = steady_rescore(&exp, &evolved.best.genome)?;
        results.push(ExperimentResult { experiment: exp, random, evolved, seconds, steady });
    }
    let md = results_markdown(&results, run.quick);
    io::write_atomic(&out.join("results.md"), md.as_bytes())?;
    io::write_json(&mark, &results)?;
    Ok(results)
}

/// One line per experiment: our random mean beside the published code's,
/// and the evolved best.
pub fn summary_lines(results: &[ExperimentResult]) -> String {
    let mut s = String::new();
    for r in results {
        let _ = writeln!(
            s,
            "{:<15} random mean {:.4} (published code {:.3}), evolved best {:.4}",
            r.experiment.preset, r.random.stats.mean, r.experiment.published_code_mean, r.evolved.best.fitness
        );
    }
    s
}

fn opt(v: Option<f64>) -> String {
    v.map(|v| format!("{v}")).unwrap_or_else(|| "-".into())
}

/// `results.md`: our figures beside the paper's table.
pub fn results_markdown(results: &[ExperimentResult], quick: bool) -> String {
    let seconds: f64 = results.iter().map(|r| r.seconds).sum();
    let mut s = String::new();
    let _ = writeln!(s, "# The paper's experiments, reproduced\n");
    let _ = writeln!(
        s,
        "grainlogic {}{}, {} threads, {:.1} minutes of runs in all. Paper numbers as the paper reports them; the published code's \
         random means were run on this project's machines.\n",
        crate::VERSION,
        if quick { " (--quick: scaled down, not comparable)" } else { "" },
        rayon::current_num_threads(),
        seconds / 60.0
    );
    let _ = writeln!(
        s,
        "| experiment | paper random mean | ours random mean (± s.e., n) | published code's mean here | ours vs it | paper random best | ours random best | paper evolved best of 3 | ours evolved best of 3 |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for r in results {
        let e = &r.experiment;
        let st = &r.random.stats;
        let rel = (st.mean - e.published_code_mean) / e.published_code_mean * 100.0;
        let _ = writeln!(
            s,
            "| {} | {} | {:.4} ± {:.4} ({}) | {} ({}) | {:+.1}% {} | {} | {:.3} | {} | {:.3} |",
            e.label,
            opt(e.paper_random_mean),
            st.mean,
            st.standard_error,
            st.count,
            e.published_code_mean,
            e.published_code_samples,
            rel,
            if rel.abs() <= 3.0 { "(within 3%)" } else { "(outside 3%)" },
            opt(e.paper_random_best),
            st.max,
            e.paper_evolved_best,
            r.evolved.best.fitness
        );
    }
    let rescored: Vec<(&ExperimentResult, &SteadyRescore)> =
        results.iter().filter_map(|r| r.steady.as_ref().map(|st| (r, st))).collect();
    if !rescored.is_empty() {
        let _ = writeln!(s, "\n## The evolved bests in steady state\n");
        let _ = writeln!(
            s,
            "The paper numerics read the output while the packing still rings up. Each evolved best above, \
             re-scored under its `-steady` preset (the periodic orbit the response settles on; `docs/model.md` §6):\n"
        );
        let _ = writeln!(s, "| experiment | evolved best (paper numerics) | in steady state | its cases | design |");
        let _ = writeln!(s, "|---|---|---|---|---|");
        for (r, st) in rescored {
            let cases: Vec<String> = st.cases.iter().map(|(k, v)| format!("{k} {v}")).collect();
            let _ = writeln!(
                s,
                "| {} | {:.3} | {:.3} (`{}`) | {} | `{}` |",
                r.experiment.label,
                r.evolved.best.fitness,
                st.fitness,
                st.preset,
                cases.join(", "),
                st.genome
            );
        }
    }
    let _ = writeln!(s, "\n## Details\n");
    for r in results {
        let e = &r.experiment;
        let _ = writeln!(s, "### {} (`{}`)\n", e.label, e.preset);
        let st = &r.random.stats;
        let _ = writeln!(
            s,
            "- random search: {} samples, seed {}, median {:.4}, quartiles {:.4} / {:.4}, best {:.4} (`{}`), {:.1} s",
            st.count, r.random.seed, st.median, st.q1, st.q3, st.max, r.random.best.genome, r.random.seconds
        );
        for rep in &r.evolved.replicates {
            let _ = writeln!(
                s,
                "- AFPO replicate {} (seed {}, P = {}, {} generations): best {:.4} (`{}`), {} evaluations, {} cache hits, {:.1} s",
                rep.replicate,
                rep.seed,
                r.evolved.population,
                rep.generations,
                rep.best.fitness,
                rep.best.genome,
                rep.evaluations,
                rep.cache_hits,
                rep.seconds
            );
        }
        let _ = writeln!(
            s,
            "- experiment time {:.1} s (its parts' wall times summed); figures: `grainlogic report` on this folder\n",
            r.seconds
        );
    }
    let _ = writeln!(
        s,
        "The paper estimator (`docs/model.md` §6) is used throughout, as in the paper; random-search bests depend on the \
         seed, the means are the stable figures to compare."
    );
    s
}

/// Where the results of a paper run are.
pub fn results_path(out: &Path) -> PathBuf {
    out.join("results.md")
}
