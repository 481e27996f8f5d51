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
use std::time::Instant;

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
    /// Wall time of the experiment (seconds).
    pub seconds: f64,
}

/// Run all five experiments and write `results.md` and `results.json`.
pub fn run(cfg: &PaperConfig, obs: &mut dyn Observer) -> Result<Vec<ExperimentResult>, Error> {
    let t0 = Instant::now();
    // results.json is written last: while this run goes on, the folder reads
    // as unfinished, not as an earlier run's.
    let mark = cfg.out.join("results.json");
    io::unpublish(&mark)?;
    let mut results = Vec::new();
    for (k, exp) in experiments().into_iter().enumerate() {
        let t = Instant::now();
        let loaded = Scene::load(&exp.preset)?;
        let s = loaded.scene.search.clone();
        let ev = Evaluator::new(loaded);
        let seed = cfg.seed + 1000 * k as u64;
        let samples = if cfg.quick { s.samples / 25 } else { s.samples };
        let dir = cfg.out.join(&exp.preset);
        let (records, random) = search::random_search(&ev, samples, seed, obs);
        let random = super::figures::write_random_search(&dir.join("random"), &records, &random)?;
        let ecfg = EvolveConfig {
            population: if cfg.quick { 10 } else { s.population },
            generations: if cfg.quick { 10 } else { s.generations },
            replicates: s.replicates,
            seed: seed + 100,
            out: dir.join("evolve"),
            resume: cfg.resume,
            stop_after: None,
            record: search::RecordPolicy::None,
        };
        let evolved = search::evolve(&ev, &ecfg, obs)?;
        results.push(ExperimentResult { experiment: exp, random, evolved, seconds: t.elapsed().as_secs_f64() });
    }
    let md = results_markdown(&results, cfg, t0.elapsed().as_secs_f64());
    io::write_atomic(&cfg.out.join("results.md"), md.as_bytes())?;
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
pub fn results_markdown(results: &[ExperimentResult], cfg: &PaperConfig, seconds: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# The paper's experiments, reproduced\n");
    let _ = writeln!(
        s,
        "grainlogic {}{}, {} threads, total {:.1} minutes. Paper numbers as the paper reports them; the published code's \
         random means were run on this project's machines.\n",
        crate::VERSION,
        if cfg.quick { " (--quick: scaled down, not comparable)" } else { "" },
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
            "- experiment wall time {:.1} s; figures: `grainlogic report {}`\n",
            r.seconds,
            cfg.out.display()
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
