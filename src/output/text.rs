//! Text renderings of results for people.

use crate::evaluate::Evaluation;
use crate::io::csv_field;
use crate::recording::rescore::Scored;
use crate::scene::Case;
use crate::search::{EvolveSummary, RandomSummary, BATCH};
use crate::studies::bench::{RecordingBench, Throughput, ViewerBench};
use std::fmt::Write;
use std::path::Path;

/// A human-readable summary of an evaluation.
pub fn evaluation(e: &Evaluation) -> String {
    evaluation_named(e, &[])
}

/// [`evaluation`], with the objectives named as the scene writes them
/// (`names`, the scene's `fitness.objectives`; unnamed when the counts
/// differ).
pub fn evaluation_named(e: &Evaluation, names: &[String]) -> String {
    let mut s = String::new();
    let _ =
        writeln!(s, "scene     {}{}", e.scene, e.preset.as_ref().map(|p| format!(" (preset {p})")).unwrap_or_default());
    let _ = writeln!(s, "genome    {}", e.genome);
    if !e.gains.is_empty() {
        let per = if e.steady.is_some() { "period (first solve)" } else { "case" };
        let omegas: Vec<String> = e.first_output_spectrum().iter().map(|a| crate::io::number(a.omega)).collect();
        let superposed = if omegas.len() > 1 { " (superposed)" } else { "" };
        let _ = writeln!(
            s,
            "drive     omega = {}{superposed}, dt = {:.6e}, {} steps per {per}, estimator {}",
            omegas.join(" + "),
            e.dt,
            e.steps,
            e.estimator
        );
        if e.frequencies.is_empty() {
            for (c, g) in e.gains.iter() {
                let _ = writeln!(s, "gain      {} = {g:.9}", c.gain_key());
            }
        } else {
            for (c, _) in e.gains.iter() {
                let at: Vec<String> = e
                    .frequencies
                    .iter()
                    .map(|a| {
                        let out = a.output.map(|o| format!(" of output {o}")).unwrap_or_default();
                        format!(
                            "{:.9} at omega {}{out}",
                            a.gains.get(c).unwrap_or(f64::NAN),
                            crate::io::number(a.omega)
                        )
                    })
                    .collect();
                let _ = writeln!(s, "gain      {} = {}", c.gain_key(), at.join(", "));
            }
        }
        for (label, c) in e.steady.iter().flatten() {
            let rho = c.spectral_radius.map(|r| format!(", spectral radius {r:.4}")).unwrap_or_default();
            let mut err = c.error.map(|v| format!(", error {v:.1e}")).unwrap_or_default();
            if c.within_tolerance == Some(false) {
                err.push_str(" beyond integration.tolerance");
            }
            let _ = writeln!(
                s,
                "steady    {label}: {}{} ({} Newton, {} periods simulated, {} steps a period at the finest, residual \
                 {:.1e}{rho}{err})",
                c.status,
                if c.order > 1 { format!(" of order {}", c.order) } else { String::new() },
                c.newton,
                c.periods,
                c.steps_per_period,
                c.residual
            );
        }
    }
    let _ = writeln!(s, "fitness   {} = {:.9}", e.fitness.name, e.fitness.value);
    if !e.objectives.is_empty() {
        if names.len() == e.objectives.len() {
            let v: Vec<String> = names.iter().zip(&e.objectives).map(|(n, v)| format!("{n} = {v:.9}")).collect();
            let _ = writeln!(s, "objective {}", v.join(", "));
        } else {
            let v: Vec<String> = e.objectives.iter().map(|v| format!("{v:.9}")).collect();
            let _ = writeln!(s, "objective {} (fitness.objectives, in order)", v.join(", "));
        }
    }
    if let Some(why) = &e.objective_error {
        let _ = writeln!(s, "objective cannot be computed: {why}");
    }
    if let Some(b) = &e.band_gap {
        let _ = writeln!(s, "band gap  {:.9} (from {:.6} to {:.6})", b.width, b.low, b.high);
    }
    if let Some(t) = &e.twin {
        let _ = writeln!(
            s,
            "twin      eps = {:.1e}: largest relative gain change {:.3e}, amplification {:.3e}{}",
            t.eps,
            t.max_relative_change,
            t.amplification,
            if t.chaotic { "  CHAOTIC: gains not trustworthy" } else { "  (regular)" }
        );
    }
    if let Some(a) = &e.adaptive {
        let _ = writeln!(
            s,
            "adaptive  {} steps per case: gains change by {:.2e} (relative) from the run half as long, tolerance {:.1e}{}",
            a.steps,
            a.error_estimate,
            a.tolerance,
            if a.converged { "" } else { "  NOT converged (max_steps reached)" }
        );
    }
    for (case, x) in &e.extremes {
        if x.min_wall_gap < 0.0 {
            let _ = writeln!(
                s,
                "warning   disk {} crossed a wall by step {} in case {case} (its centre {:.3} radii beyond it)",
                x.min_wall_gap_disk, x.min_wall_gap_step, -x.min_wall_gap
            );
        }
        if x.max_overlap >= 0.5 {
            let [i, j] = x.max_overlap_pair;
            let _ = writeln!(
                s,
                "warning   disks {i} and {j} overlap by {:.0}% of a diameter by step {} in case {case}",
                100.0 * x.max_overlap,
                x.max_overlap_step
            );
        }
    }
    let r = &e.relaxation;
    let _ = writeln!(
        s,
        "relaxed   {} in {} steps, residual {:.2e}{}",
        r.method,
        r.steps,
        r.residual,
        if r.converged { "" } else { " (NOT converged)" }
    );
    let w = &e.work;
    let _ = writeln!(
        s,
        "work      {} relaxation(s), {} case(s), {} eigensolve(s), {} steps in {:.2} ms",
        w.relaxations,
        w.cases,
        w.eigensolves,
        w.steps,
        e.seconds * 1e3
    );
    s
}

/// `rescore --format csv`: a header line, then one line per ranked
/// recording. The gain columns are the cases the recordings hold, in
/// canonical order (G11, G10, G01 for the paper's ports; G00 too with a
/// bias port; G111 .. G000 with three inputs); a recording without a case
/// leaves its field empty.
pub fn rescore_csv(rows: &[Scored]) -> String {
    let mut inputs: Vec<usize> = rows.iter().map(|r| r.gains.inputs()).filter(|&n| n > 0).collect();
    inputs.sort_unstable();
    inputs.dedup();
    let mut cases: Vec<Case> = inputs
        .iter()
        .flat_map(|&n| (0..1usize << n).rev().filter_map(move |b| Case::of(n, b)))
        .filter(|&c| rows.iter().any(|r| r.gains.get(c).is_some()))
        .collect();
    if cases.is_empty() {
        cases = Case::ALL.to_vec();
    }
    let keys: Vec<&str> = cases.iter().map(|c| c.gain_key()).collect();
    let mut s = format!("rank,value,recorded_fitness,{},genome,scene,file\n", keys.join(","));
    for r in rows {
        let gains: Vec<String> =
            cases.iter().map(|&c| r.gains.get(c).map(|v| v.to_string()).unwrap_or_default()).collect();
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{}",
            r.rank,
            r.value,
            r.recorded_fitness,
            gains.join(","),
            r.genome,
            csv_field(&r.scene),
            csv_field(&r.file)
        );
    }
    s
}

/// `rescore`'s table: the ranked recordings, then how many were ranked of
/// `ranked` by which expression.
pub fn rescore_table(rows: &[Scored], ranked: usize, expression: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>4}  {:>12}  {:>12}  {:<30}  {:<14}  file",
        "rank", "new fitness", "recorded", "genome", "scene"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:>4}  {:>12.6}  {:>12.6}  {:<30}  {:<14}  {}",
            r.rank, r.value, r.recorded_fitness, r.genome, r.scene, r.file
        );
    }
    let _ = writeln!(s, "{} shown of {} recordings ranked by {}", rows.len(), ranked, expression);
    s
}

/// A random search's summary, with the folder its files are in.
pub fn random_search(summary: &RandomSummary, out: &Path) -> String {
    let mut t = String::new();
    let s = &summary.stats;
    let _ = writeln!(t, "scene     {} ({} samples, seed {})", summary.scene, s.count, summary.seed);
    let _ = writeln!(
        t,
        "{:<9} mean {:.4} ± {:.4}, median {:.4}, quartiles {:.4} / {:.4}",
        summary.fitness, s.mean, s.standard_error, s.median, s.q1, s.q3
    );
    let _ = writeln!(t, "best      {:.4}  {}", summary.best.fitness, summary.best.genome);
    let _ = writeln!(t, "failures  {}", summary.failures);
    let _ = writeln!(
        t,
        "files     {}/samples.jsonl, summary.json, histogram.svg, histogram.png ({:.1} s)",
        out.display(),
        summary.seconds
    );
    t
}

/// An evolution's outcome: each replicate's best, the best design with its
/// objectives (in a multi-objective search) and gains, and where its files
/// are.
pub fn evolution(summary: &EvolveSummary, out: &Path) -> String {
    let mut t = String::new();
    for r in &summary.replicates {
        let _ = writeln!(
            t,
            "replicate {} (seed {}): best {} = {:.4}  {}  ({} evaluations, {} cache hits, {:.1} s)",
            r.replicate, r.seed, summary.fitness, r.best.fitness, r.best.genome, r.evaluations, r.cache_hits, r.seconds
        );
        if !r.front.is_empty() {
            let _ = writeln!(t, "  Pareto front ({}): {} designs", summary.objectives.join(", "), r.front.len());
            for p in &r.front {
                let v: Vec<String> = p
                    .objectives
                    .iter()
                    .map(|&v| if v == f64::MIN { "unscored".to_string() } else { format!("{v:.4}") })
                    .collect();
                let _ = writeln!(t, "    {}  {}", v.join("  "), p.genome);
            }
        }
    }
    let b = &summary.best;
    let _ = writeln!(t, "best design {}", b.genome);
    let _ = writeln!(t, "  {} = {:.6}", summary.fitness, b.fitness);
    if b.objectives.len() == summary.objectives.len() && !b.objectives.is_empty() {
        let v: Vec<String> =
            summary.objectives.iter().zip(&b.objectives).map(|(n, v)| format!("{n} = {v:.6}")).collect();
        let _ = writeln!(t, "  objectives: {}", v.join(", "));
    }
    for (c, g) in b.gains.iter() {
        let _ = writeln!(t, "  {} = {g:.6}", c.gain_key());
    }
    if let Some(gap) = &b.band_gap {
        let _ = writeln!(t, "  band gap {:.6} ({:.4} to {:.4})", gap.width, gap.low, gap.high);
    }
    if summary.replicates.iter().all(|r| r.generations >= summary.generations) {
        let _ = writeln!(t, "files: {}/summary.json, replicate-*/log.jsonl, population.json, best.json", out.display());
        let _ = writeln!(t, "figures: grainlogic report {}", out.display());
    } else {
        let _ = writeln!(t, "stopped early: continue with --resume --out {}", out.display());
    }
    t
}

/// CPU time added, percent of the plain CPU time ("-" where it was not measured).
fn cpu_overhead(plain: Option<f64>, with: Option<f64>) -> String {
    match (plain, with) {
        (Some(p), Some(c)) => format!("{:.0}%", (c - p) / p * 100.0),
        _ => "-".into(),
    }
}

/// `bench recording`'s table.
pub fn recording_bench(rows: &[RecordingBench]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<15} {:>6} {:>5} {:>9} {:>11} {:>9} {:>12} {:>11} {:>11} {:>9}",
        "scene",
        "every",
        "zstd",
        "ms plain",
        "ms recorded",
        "overhead",
        "cpu overhead",
        "bytes",
        "ms analyse",
        "speedup"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:<15} {:>6} {:>5} {:>9.2} {:>11.2} {:>8.0}% {:>12} {:>11} {:>11.2} {:>8.1}x",
            r.scene,
            r.record_every,
            r.zstd_level.map_or("none".to_string(), |l| l.to_string()),
            r.ms_plain,
            r.ms_recorded,
            r.overhead_percent,
            cpu_overhead(r.cpu_ms_plain, r.cpu_ms_recorded),
            r.bytes,
            r.ms_analyse,
            r.analyse_speedup
        );
    }
    s
}

/// `bench viewer`'s table.
pub fn viewer_bench(rows: &[ViewerBench]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<15} {:>8} {:>9} {:>10} {:>9} {:>12} {:>11}",
        "scene", "every", "ms plain", "ms logged", "overhead", "cpu overhead", "bytes"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:<15} {:>8} {:>9.2} {:>10.2} {:>8.0}% {:>12} {:>11}",
            r.scene,
            r.rerun_every.map_or("default".to_string(), |k| k.to_string()),
            r.ms_plain,
            r.ms_logged,
            r.overhead_percent,
            cpu_overhead(r.cpu_ms_plain, r.cpu_ms_logged),
            r.bytes
        );
    }
    s
}

/// `bench throughput`'s table: one genome at a time and batched.
pub fn throughput(rows: &[Throughput]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "one genome at a time (as evaluate) | {BATCH} genomes at a time, their cases sharing runs (as searches)"
    );
    let _ = writeln!(
        s,
        "{:<24} {:>8} {:>12} {:>12} {:>14} | {:>12} {:>12} {:>14}",
        "scene", "steps", "ms/eval (1)", "evals/s (1)", "evals/s (all)", "ms/eval (1)", "evals/s (1)", "evals/s (all)"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:<24} {:>8} {:>12.3} {:>12.1} {:>14.1} | {:>12.3} {:>12.1} {:>14.1}",
            r.scene,
            r.steps_per_eval,
            r.ms_per_eval_1_thread,
            r.evals_per_s_1_thread,
            r.evals_per_s_all_threads,
            r.ms_per_eval_batched_1_thread,
            r.evals_per_s_batched_1_thread,
            r.evals_per_s_batched_all_threads,
        );
    }
    if let Some(r) = rows.first() {
        let _ = writeln!(s, "all threads: {}", r.threads);
    }
    s
}

/// `bench scaling` as a table.
pub fn scaling(r: &crate::studies::bench::Scaling) -> String {
    let mut s = format!("{}: one thread, the fastest of the genomes timed\n", r.scene);
    let _ = writeln!(
        s,
        "{:>8} {:>6} {:>7} {:>6} {:>11} {:>10} {:>13} {:>12} {:>12} {:>10} {:>9}",
        "lattice",
        "disks",
        "steps",
        "cases",
        "ms/eval",
        "us/step",
        "ns/step/disk",
        "first ms",
        "relax steps",
        "modes ms",
        "peak MiB"
    );
    let opt = |v: Option<f64>, p: usize| v.map_or_else(|| "-".to_string(), |v| format!("{v:.p$}"));
    for x in &r.rows {
        let _ = writeln!(
            s,
            "{:>8} {:>6} {:>7} {:>6} {:>11.2} {:>10.3} {:>13.2} {:>12.1} {:>12} {:>10} {:>9}",
            format!("{}x{}", x.rows, x.columns),
            x.disks,
            x.steps,
            x.cases,
            x.ms_per_eval,
            x.us_per_step,
            x.ns_per_step_per_disk,
            x.first_ms,
            x.relaxation_steps,
            opt(x.modes_ms, 1),
            opt(x.peak_mib, 1)
        );
    }
    let _ = writeln!(
        s,
        "fitted exponent b (time ~ disks^b): per step {:.3}, per evaluation {:.3}{}",
        r.exponent_step,
        r.exponent_eval,
        r.exponent_modes.map_or_else(String::new, |b| format!(", modes {b:.3}"))
    );
    s
}

/// `bench eigenvalues` as lines.
pub fn eigen_bench(rows: &[crate::studies::bench::EigenBench]) -> String {
    let mut s = String::from(
        "spectral radius of monodromy-like matrices (known radius): ours against nalgebra's complex_eigenvalues\n",
    );
    let _ = writeln!(
        s,
        "{:>6} {:>9} {:>10} {:>13} {:>16} {:>11} {:>15}",
        "size", "matrices", "ms", "nalgebra ms", "nalgebra / ours", "error", "nalgebra error"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:>6} {:>9} {:>10.3} {:>13.3} {:>15.2}x {:>11.1e} {:>15.1e}",
            r.size, r.matrices, r.ms, r.nalgebra_ms, r.ratio, r.error, r.nalgebra_error
        );
    }
    s
}
/// `bench steady` as a table.
pub fn steady_bench(rows: &[crate::studies::bench::SteadyBench]) -> String {
    let mut s = String::from("distributions: lower quartile / median / upper quartile (largest)\n");
    let q = |st: &crate::search::Stats, f: &dyn Fn(f64) -> String| {
        format!("{} / {} / {} ({})", f(st.q1), f(st.median), f(st.q3), f(st.max))
    };
    let int = |v: f64| format!("{v:.0}");
    let ms = |v: f64| format!("{:.0}", v * 1e3);
    for r in rows {
        let classes: Vec<String> = r.cases.iter().map(|(k, v)| format!("{v} {k}")).collect();
        let _ = writeln!(
            s,
            "{} ({} random genomes; the paper preset {} on the same genomes)",
            r.scene, r.genomes, r.paper_scene
        );
        let _ = writeln!(
            s,
            "  cases              {}; {} designs all periodic; {} failed",
            classes.join(", "),
            r.all_periodic,
            r.failures
        );
        let _ = writeln!(
            s,
            "  periods per case   {}; periodic cases {}",
            q(&r.periods, &int),
            q(&r.periods_periodic, &int)
        );
        let _ = writeln!(s, "  Newton per case    {}", q(&r.newton, &int));
        let _ = writeln!(s, "  spectral radius    {}", q(&r.spectral_radius, &|v| format!("{v:.4}")));
        if r.within_tolerance + r.beyond_tolerance > 0 {
            let beyond = match r.beyond_relative_error {
                Some(e) => format!("; {} not (median relative error estimate {e:.1e})", r.beyond_tolerance),
                None => String::new(),
            };
            let _ = writeln!(s, "  refined to tol.    {} periodic cases{beyond}", r.within_tolerance);
        }
        let _ = writeln!(
            s,
            "  ms per evaluation  {}; all-periodic designs {}; paper {}",
            q(&r.seconds, &ms),
            q(&r.seconds_all_periodic, &ms),
            q(&r.paper_seconds, &|v| format!("{:.1}", v * 1e3))
        );
        let _ = writeln!(
            s,
            "  cost / paper       {:.1}x (mean over all designs), {:.1}x (all-periodic designs)",
            r.ratio, r.ratio_all_periodic
        );
        // Each stage's mean time, and in paper evaluations of the same
        // designs (so that a line's stages add up to its cost ratio; the
        // all-periodic designs' paper mean is their steady mean over
        // that ratio).
        let stages = |st: &crate::evaluate::steady::StageSeconds, total_ms: f64, paper_ms: f64| {
            let rest = ("rest", (total_ms - st.total()).max(0.0));
            let cell = |(name, v): (&str, f64)| format!("{name} {v:.1} ({:.2})", v / paper_ms.max(1e-12));
            st.stages().into_iter().chain([rest]).map(cell).collect::<Vec<_>>().join(", ")
        };
        let _ = writeln!(
            s,
            "  ms by stage        {} (mean; in paper evaluations)",
            stages(&r.stages_ms, r.seconds.mean * 1e3, r.paper_seconds.mean * 1e3)
        );
        if r.all_periodic > 0 {
            let total_ms = r.seconds_all_periodic.mean * 1e3;
            let _ = writeln!(
                s,
                "    all-periodic     {}",
                stages(&r.stages_ms_all_periodic, total_ms, total_ms / r.ratio_all_periodic)
            );
        }
    }
    s
}
