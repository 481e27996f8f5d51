//! Benchmarks: `grainlogic bench ...`. Speed is measured here, never in tests.

use crate::error::Error;
use crate::evaluate::steady::StageSeconds;
use crate::evaluate::{Evaluator, Options};
use crate::scene::genome::Genome;
use crate::scene::{LoadedScene, Scene, PRESETS};
use rand::SeedableRng;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// [`recording`] at the settings `bench recording` compares: at full rate
/// with the default and three other zstd levels (or none), and decimated
/// to every 10th and 100th step.
pub fn recordings(ev: &Evaluator, count: usize, seed: u64, repeats: usize) -> Result<Vec<RecordingBench>, Error> {
    let fast = Some(crate::recording::DEFAULT_ZSTD_LEVEL);
    [(1, fast), (1, Some(-1)), (1, Some(1)), (1, None), (10, fast), (100, fast)]
        .into_iter()
        .map(|(every, level)| recording(ev, count, every, level, seed, repeats))
        .collect()
}

/// [`viewer`] at the default frame rate and at every step.
pub fn viewers(ev: &Evaluator, count: usize, seed: u64, repeats: usize) -> Result<Vec<ViewerBench>, Error> {
    [None, Some(1)].into_iter().map(|every| viewer(ev, count, every, seed, repeats)).collect()
}

/// Throughput of one scene.
#[derive(Debug, Clone, Serialize)]
pub struct Throughput {
    /// Scene (preset) name.
    pub scene: String,
    /// Evaluations timed per measurement.
    pub evaluations: usize,
    /// Timed passes over those evaluations; each figure is the fastest
    /// pass (other load on the machine only ever slows a pass down).
    pub repeats: usize,
    /// Milliseconds per evaluation on one thread, one genome at a time
    /// ([`Evaluator::evaluate`], as `grainlogic evaluate` runs it).
    pub ms_per_eval_1_thread: f64,
    /// Evaluations per second on one thread, one genome at a time.
    pub evals_per_s_1_thread: f64,
    /// Evaluations per second on all threads, one genome at a time.
    pub evals_per_s_all_threads: f64,
    /// Milliseconds per evaluation on one thread, genomes evaluated
    /// [`crate::search::BATCH`] at a time ([`Evaluator::evaluate_many`],
    /// as searches run them).
    pub ms_per_eval_batched_1_thread: f64,
    /// Evaluations per second on one thread, batched.
    pub evals_per_s_batched_1_thread: f64,
    /// Evaluations per second on all threads, batched
    /// ([`crate::search::evaluate_all`]).
    pub evals_per_s_batched_all_threads: f64,
    /// Threads used for the parallel figure.
    pub threads: usize,
    /// Time steps per evaluation.
    pub steps_per_eval: usize,
}

/// Random genomes for a scene from a seed.
pub fn genomes(scene: &Scene, count: usize, seed: u64) -> Vec<Genome> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..count).map(|_| Genome::random(scene, &mut rng)).collect()
}

/// Time evaluations of `count` random genomes in a loaded scene, the
/// fastest of `repeats` passes (at least one).
pub fn throughput(ev: &Evaluator, count: usize, seed: u64, repeats: usize) -> Result<Throughput, Error> {
    let gs = genomes(ev.scene(), count, seed);
    // Warm up: the shared relaxation, FFT plans, page faults.
    ev.evaluate(first(&gs)?, Options::default())?;
    let mut steps = 0;
    let mut best = [f64::INFINITY; 4];
    let mut time = |k: usize, f: &mut dyn FnMut() -> Result<(), Error>| -> Result<(), Error> {
        let t = Instant::now();
        f()?;
        best[k] = best[k].min(t.elapsed().as_secs_f64());
        Ok(())
    };
    let batch = crate::search::BATCH;
    for _ in 0..repeats.max(1) {
        time(0, &mut || {
            for g in &gs {
                steps = ev.evaluate(g, Options::default())?.work.steps;
            }
            Ok(())
        })?;
        time(1, &mut || gs.par_iter().try_for_each(|g| ev.evaluate(g, Options::default()).map(|_| ())))?;
        time(2, &mut || {
            for c in gs.chunks(batch) {
                for r in ev.evaluate_many(c) {
                    r?;
                }
            }
            Ok(())
        })?;
        time(3, &mut || match crate::search::evaluate_all(ev, &gs).into_iter().find_map(|r| r.failed) {
            Some(e) => Err(Error::Invalid(format!("an evaluation failed: {e}"))),
            None => Ok(()),
        })?;
    }
    let [single, parallel, batched, batched_parallel] = best;
    Ok(Throughput {
        scene: ev.loaded.scene.name.clone(),
        evaluations: count,
        repeats: repeats.max(1),
        ms_per_eval_1_thread: single / count as f64 * 1e3,
        evals_per_s_1_thread: count as f64 / single,
        evals_per_s_all_threads: count as f64 / parallel,
        ms_per_eval_batched_1_thread: batched / count as f64 * 1e3,
        evals_per_s_batched_1_thread: count as f64 / batched,
        evals_per_s_batched_all_threads: count as f64 / batched_parallel,
        threads: rayon::current_num_threads(),
        steps_per_eval: steps,
    })
}

/// Throughput of every preset, then of the default preset with each
/// effect switched off in turn (what each effect costs); see [`throughput`].
pub fn throughput_presets(count: usize, seed: u64, repeats: usize) -> Result<Vec<Throughput>, Error> {
    let mut rows: Vec<Throughput> = PRESETS
        .iter()
        .map(|(name, _)| {
            let ev = Evaluator::new(Scene::load(name)?);
            let n = if ev.scene().needs_dynamics() { count } else { count * 20 };
            throughput(&ev, n, seed, repeats)
        })
        .collect::<Result<_, _>>()?;
    let base = Scene::load(crate::scene::DEFAULT_PRESET)?;
    type Change = fn(&mut Scene);
    let variants: [(&str, Change); 4] = [
        ("no tether", |s| s.effects.tether = None),
        ("no damping", |s| s.effects.damping = None),
        ("no walls", |s| s.effects.walls = false),
        ("contacts only", |s| {
            s.effects.tether = None;
            s.effects.damping = None;
            s.effects.walls = false;
        }),
    ];
    for (label, change) in variants {
        let mut l = base.clone();
        change(&mut l.scene);
        l.scene.effects.modes_from.retain(|e| *e == crate::scene::Effect::Contact);
        l.scene.name = format!("{} {label}", base.scene.name);
        rows.push(throughput(&Evaluator::new(l), count, seed, repeats)?);
    }
    Ok(rows)
}

/// Cost of recording and speed of the analyser.
#[derive(Debug, Clone, Serialize)]
pub struct RecordingBench {
    /// Scene.
    pub scene: String,
    /// Decimation (record every K steps).
    pub record_every: usize,
    /// zstd level (null: no compression; negative: zstd's fast levels).
    pub zstd_level: Option<i32>,
    /// Timed passes; each time is the fastest pass's.
    pub repeats: usize,
    /// Milliseconds per evaluation without recording.
    pub ms_plain: f64,
    /// Milliseconds per evaluation with recording (wall time: the writer
    /// thread runs beside the simulation).
    pub ms_recorded: f64,
    /// CPU milliseconds per evaluation without recording, all threads.
    pub cpu_ms_plain: Option<f64>,
    /// CPU milliseconds per evaluation with recording, all threads (the
    /// simulation and the writer thread).
    pub cpu_ms_recorded: Option<f64>,
    /// Recording overhead, percent of the plain evaluation.
    pub overhead_percent: f64,
    /// Bytes per recording.
    pub bytes: u64,
    /// Milliseconds to analyse one recording (read and recompute).
    pub ms_analyse: f64,
    /// Analysis speed relative to re-simulating.
    pub analyse_speedup: f64,
}

/// Time `count` evaluations with and without a recording, and their
/// analysis; each figure is the fastest of `repeats` passes (at least one).
pub fn recording(
    ev: &Evaluator,
    count: usize,
    every: usize,
    zstd_level: Option<i32>,
    seed: u64,
    repeats: usize,
) -> Result<RecordingBench, Error> {
    let gs = genomes(ev.scene(), count, seed);
    let dir = scratch_dir("recording")?;
    let (plain, cpu_plain) = fastest(repeats, || plain_cost(ev, &gs))?;
    let mut bytes = 0;
    let files: Vec<_> = (0..gs.len()).map(|k| dir.join(format!("{k}.mcap"))).collect();
    let (recorded, cpu_recorded) = fastest(repeats, || {
        bytes = 0;
        let (t, c) = (Instant::now(), cpu_seconds());
        for (g, path) in gs.iter().zip(&files) {
            let mut rec = crate::recording::Recorder::create_with_level(path, every, &ev.loaded, g, zstd_level)?;
            let mut e =
                ev.evaluate(g, Options { keep_traces: true, observer: Some(&mut rec), ..Options::default() })?;
            let traces = e.traces.take();
            rec.finish(ev, &e, traces.as_ref())?;
            bytes += std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        }
        Ok((t.elapsed().as_secs_f64() / count as f64, per_evaluation(c, cpu_seconds(), count)))
    })?;
    // The recordings are analysed as archived files: written back to disk
    // first (not timed), so that the kernel's writeback of the fresh files
    // does not compete with the reader (the files stay in the page cache).
    for f in &files {
        std::fs::File::open(f)
            .and_then(|f| f.sync_all())
            .map_err(|e| Error::Io { path: f.display().to_string(), source: e })?;
    }
    let (analyse, _) = fastest(repeats, || {
        let t = Instant::now();
        for f in &files {
            let r = crate::recording::Recording::read_signals(f)?;
            crate::recording::analyse::analyse(&r, crate::recording::analyse::AnalyseOptions::default())?;
        }
        Ok((t.elapsed().as_secs_f64() / count as f64, None))
    })?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(RecordingBench {
        scene: ev.scene().name.clone(),
        record_every: every,
        zstd_level,
        repeats: repeats.max(1),
        ms_plain: plain * 1e3,
        ms_recorded: recorded * 1e3,
        cpu_ms_plain: cpu_plain,
        cpu_ms_recorded: cpu_recorded,
        overhead_percent: (recorded - plain) / plain * 100.0,
        bytes: bytes / count as u64,
        ms_analyse: analyse * 1e3,
        analyse_speedup: plain / analyse,
    })
}

/// The fastest of `repeats` timed passes (at least one), each giving its
/// seconds and CPU milliseconds per evaluation; the machine's other load
/// only ever slows a pass down.
fn fastest(
    repeats: usize,
    mut pass: impl FnMut() -> Result<(f64, Option<f64>), Error>,
) -> Result<(f64, Option<f64>), Error> {
    let mut best = (f64::INFINITY, None);
    for _ in 0..repeats.max(1) {
        let p = pass()?;
        if p.0 < best.0 {
            best = p;
        }
    }
    Ok(best)
}

/// A fresh folder for a benchmark's files.
fn scratch_dir(name: &str) -> Result<std::path::PathBuf, Error> {
    let dir = std::env::temp_dir().join(format!("grainlogic-bench-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| Error::Io { path: dir.display().to_string(), source: e })?;
    Ok(dir)
}

/// The first genome of a benchmark's set, which must not be empty.
fn first(gs: &[Genome]) -> Result<&Genome, Error> {
    gs.first().ok_or_else(|| Error::Invalid("a benchmark needs at least one evaluation".into()))
}

/// Seconds and CPU milliseconds per plain evaluation of `gs` (after one to warm up).
fn plain_cost(ev: &Evaluator, gs: &[Genome]) -> Result<(f64, Option<f64>), Error> {
    ev.evaluate(first(gs)?, Options::default())?;
    let (t, c) = (Instant::now(), cpu_seconds());
    for g in gs {
        ev.evaluate(g, Options::default())?;
    }
    Ok((t.elapsed().as_secs_f64() / gs.len() as f64, per_evaluation(c, cpu_seconds(), gs.len())))
}

/// CPU time this process has used, all threads, in seconds.
#[cfg(unix)]
pub fn cpu_seconds() -> Option<f64> {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    (rc == 0).then_some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
}

/// CPU time this process has used (not available on this platform).
#[cfg(not(unix))]
pub fn cpu_seconds() -> Option<f64> {
    None
}

fn per_evaluation(start: Option<f64>, end: Option<f64>, count: usize) -> Option<f64> {
    Some((end? - start?) / count as f64 * 1e3)
}

/// Cost of showing an evaluation in the viewer (logging to a `.rrd` file).
#[derive(Debug, Clone, Serialize)]
pub struct ViewerBench {
    /// Scene.
    pub scene: String,
    /// Steps between logged samples (null: the default, about 30 per drive period).
    pub rerun_every: Option<u64>,
    /// Timed passes; each time is the fastest pass's.
    pub repeats: usize,
    /// Milliseconds per evaluation without the viewer.
    pub ms_plain: f64,
    /// Milliseconds per evaluation gathered and logged to a `.rrd` file.
    pub ms_logged: f64,
    /// Logging overhead, percent of the plain evaluation.
    pub overhead_percent: f64,
    /// CPU milliseconds per evaluation without the viewer, all threads.
    pub cpu_ms_plain: Option<f64>,
    /// CPU milliseconds per evaluation with logging, all threads.
    pub cpu_ms_logged: Option<f64>,
    /// Bytes per `.rrd` file.
    pub bytes: u64,
}

/// Time `count` evaluations with and without logging them to `.rrd` files,
/// drawn every `every` steps (`None`: the default); each figure is the
/// fastest of `repeats` passes (at least one).
pub fn viewer(
    ev: &Evaluator,
    count: usize,
    every: Option<u64>,
    seed: u64,
    repeats: usize,
) -> Result<ViewerBench, Error> {
    let gs = genomes(ev.scene(), count, seed);
    let dir = scratch_dir("viewer")?;
    let (plain, cpu_plain) = fastest(repeats, || plain_cost(ev, &gs))?;
    let mut bytes = 0;
    let (logged, cpu_logged) = fastest(repeats, || {
        bytes = 0;
        let (t, c) = (Instant::now(), cpu_seconds());
        for (k, g) in gs.iter().enumerate() {
            let path = dir.join(format!("{k}.rrd"));
            let options = crate::viewer::ViewOptions { every, ..Default::default() };
            crate::viewer::show_live(&crate::viewer::Target::Save(path.clone()), ev, g, false, options)?;
            bytes += std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        }
        Ok((t.elapsed().as_secs_f64() / count as f64, per_evaluation(c, cpu_seconds(), count)))
    })?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(ViewerBench {
        scene: ev.scene().name.clone(),
        rerun_every: every,
        repeats: repeats.max(1),
        ms_plain: plain * 1e3,
        ms_logged: logged * 1e3,
        overhead_percent: (logged - plain) / plain * 100.0,
        cpu_ms_plain: cpu_plain,
        cpu_ms_logged: cpu_logged,
        bytes: bytes / count as u64,
    })
}

/// How the steady-state estimator fares on random genomes of one preset
/// (`bench steady`): the cases' classes, the periods and Newton iterations
/// they took, and the cost beside the paper preset's in the same run.
#[derive(Debug, Clone, Serialize)]
pub struct SteadyBench {
    /// The steady preset.
    pub scene: String,
    /// The paper preset with the same physics, timed on the same genomes.
    pub paper_scene: String,
    /// Genomes evaluated.
    pub genomes: usize,
    /// Cases by class (`periodic`, `subharmonic`, `aperiodic`).
    pub cases: std::collections::BTreeMap<String, usize>,
    /// Genomes whose every case is periodic.
    pub all_periodic: usize,
    /// Periods simulated per case (the tangent's counted once per period).
    pub periods: crate::search::Stats,
    /// The same over periodic cases.
    pub periods_periodic: crate::search::Stats,
    /// Newton iterations per case.
    pub newton: crate::search::Stats,
    /// Spectral radius of the periodic cases' monodromies.
    pub spectral_radius: crate::search::Stats,
    /// Periodic cases whose refinement met the scene's tolerance
    /// ([`SteadyCase::within_tolerance`](crate::evaluate::steady::SteadyCase::within_tolerance)).
    pub within_tolerance: usize,
    /// Periodic cases whose refinement did not.
    pub beyond_tolerance: usize,
    /// The median of those cases' error estimates over their gains (the
    /// first output's at the first frequency).
    pub beyond_relative_error: Option<f64>,
    /// Seconds per evaluation, each timed on its own thread.
    pub seconds: crate::search::Stats,
    /// Seconds per evaluation of the genomes whose cases are all periodic.
    pub seconds_all_periodic: crate::search::Stats,
    /// Seconds per evaluation under the paper preset, same genomes (each
    /// run right after the genome's steady evaluation, on its thread).
    pub paper_seconds: crate::search::Stats,
    /// Mean milliseconds per evaluation in each stage of the steady
    /// estimator, over all genomes (the rest of an evaluation, its
    /// relaxation and set-up, is `seconds` less their sum).
    pub stages_ms: StageSeconds,
    /// The same over the genomes whose cases are all periodic.
    pub stages_ms_all_periodic: StageSeconds,
    /// Mean steady cost over mean paper cost, over all genomes.
    pub ratio: f64,
    /// The same over the all-periodic designs (and the paper preset's
    /// runs of those designs).
    pub ratio_all_periodic: f64,
    /// Evaluations that failed.
    pub failures: usize,
}

/// The spectral radius of monodromy-like matrices by
/// [`eigenvalues`](crate::physics::eigenvalues) beside nalgebra's
/// `complex_eigenvalues` (`bench eigenvalues`): per size, the median time
/// of each, the median of their ratio in pairs (nalgebra's over ours, each
/// pair run back to back), and each one's largest error in the radius.
#[derive(Debug, Clone, Serialize)]
pub struct EigenBench {
    /// The matrices' order (a steady case's monodromy is 4 per free disk).
    pub size: usize,
    /// Matrices timed.
    pub matrices: usize,
    /// Our median milliseconds per matrix.
    pub ms: f64,
    /// nalgebra's median milliseconds per matrix.
    pub nalgebra_ms: f64,
    /// Median over the pairs of nalgebra's time over ours.
    pub ratio: f64,
    /// Largest |radius - the radius built in| over the matrices, ours.
    pub error: f64,
    /// The same of nalgebra's radius.
    pub nalgebra_error: f64,
}

/// The largest matrix `bench eigenvalues` takes (256 free disks; the
/// time grows as the cube of the size).
pub const MAX_EIGEN_SIZE: usize = 1024;

/// [`EigenBench`] for each size over `count` matrices from `seed`.
pub fn eigenvalues(sizes: &[usize], count: usize, seed: u64) -> Result<Vec<EigenBench>, Error> {
    use crate::search::Stats;
    let mut rows = Vec::new();
    for &n in sizes {
        if !(2..=MAX_EIGEN_SIZE).contains(&n) {
            return Err(Error::Invalid(format!("--size {n}: between 2 and {MAX_EIGEN_SIZE}")));
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let (mut own, mut lib, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
        let (mut error, mut nalgebra_error): (f64, f64) = (0.0, 0.0);
        for _ in 0..count {
            let (m, eigenvalues) = crate::physics::eigenvalues::with_known_eigenvalues(n, 0.3..0.99, &mut rng);
            let radius = crate::physics::eigenvalues::largest_modulus(&eigenvalues);
            let t = Instant::now();
            let r = crate::physics::eigenvalues::spectral_radius(m.as_slice(), n);
            let t_own = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let rl = crate::physics::eigenvalues::nalgebra_spectral_radius(&m);
            let t_lib = t.elapsed().as_secs_f64();
            error = error.max(r.map_or(f64::INFINITY, |r| (r - radius).abs()));
            nalgebra_error = nalgebra_error.max((rl - radius).abs());
            own.push(t_own * 1e3);
            lib.push(t_lib * 1e3);
            ratio.push(t_lib / t_own.max(1e-12));
        }
        let median = |v: &[f64]| Stats::of(v).median;
        rows.push(EigenBench {
            size: n,
            matrices: count,
            ms: median(&own),
            nalgebra_ms: median(&lib),
            ratio: median(&ratio),
            error,
            nalgebra_error,
        });
    }
    Ok(rows)
}

/// The paper preset a steady scene is compared with: the one its name is
/// built on (`and-mass` for `and-mass-steady` and `and-mass-steady-pareto`),
/// else the AND preset of its material's contrast (`and-mass` for
/// `and-xor-mass-steady`).
fn paper_of(name: &str, scene: &Scene) -> String {
    let stem = name.split("-steady").next().unwrap_or(name);
    if PRESETS.iter().any(|(n, _)| *n == stem) {
        return stem.to_string();
    }
    format!("and-{}", crate::scene::Named::name(scene.material.contrast))
}

/// [`SteadyBench`] of every `-steady` preset (or those named), over
/// `count` random genomes from `seed`.
pub fn steady(names: &[String], count: usize, seed: u64) -> Result<Vec<SteadyBench>, Error> {
    let all: Vec<String> = PRESETS.iter().map(|(n, _)| n.to_string()).filter(|n| n.ends_with("-steady")).collect();
    let names = if names.is_empty() { all } else { names.to_vec() };
    names.iter().map(|n| steady_one(n, count, seed)).collect()
}

fn steady_one(name: &str, count: usize, seed: u64) -> Result<SteadyBench, Error> {
    use crate::search::Stats;
    let ev = Evaluator::new(Scene::load(name)?);
    if ev.scene().measurement.estimator != crate::scene::Estimator::Steady {
        return Err(Error::Invalid(format!("--scene {name}: its estimator is not \"steady\"")));
    }
    let paper_name = paper_of(name, ev.scene());
    let paper = Evaluator::new(Scene::load(&paper_name)?);
    let gs = genomes(ev.scene(), count, seed);
    ev.evaluate(first(&gs)?, Options::default())?;
    paper.evaluate(first(&gs)?, Options::default())?;
    let timed = |e: &Evaluator, g: &Genome, stages: Option<&std::sync::Mutex<StageSeconds>>| {
        let t = Instant::now();
        let r = e.evaluate(g, Options { stages, ..Options::default() });
        (r, t.elapsed().as_secs_f64())
    };
    // Each genome under both presets back to back, so that the machine's
    // drifts in speed fall on both sides of the ratio alike; the steady
    // evaluation's stages timed as it goes.
    let runs: Vec<_> = gs
        .par_iter()
        .map(|g| {
            let clock = std::sync::Mutex::new(StageSeconds::default());
            let steady = timed(&ev, g, Some(&clock));
            let stages = clock.into_inner().unwrap_or_default();
            (steady, timed(&paper, g, None).1, stages)
        })
        .collect();
    let paper_secs: Vec<f64> = runs.iter().map(|r| r.1).collect();
    let mut paper_periodic = Vec::new();
    let mut cases = std::collections::BTreeMap::new();
    let (mut periods, mut periods_periodic, mut newton, mut rho) = (vec![], vec![], vec![], vec![]);
    let (mut secs, mut secs_periodic, mut failures, mut all_periodic) = (vec![], vec![], 0, 0);
    let (mut within, mut beyond) = (0, Vec::new());
    let (mut stages, mut stages_periodic) = (StageSeconds::default(), StageSeconds::default());
    for ((r, s), paper_s, st_s) in runs {
        let Ok(e) = r else {
            failures += 1;
            continue;
        };
        secs.push(s);
        stages = stages.plus(&st_s);
        let st = e.steady.unwrap_or_default();
        let periodic = st.values().all(|c| c.status == "periodic");
        if periodic {
            all_periodic += 1;
            secs_periodic.push(s);
            paper_periodic.push(paper_s);
            stages_periodic = stages_periodic.plus(&st_s);
        }
        for (label, c) in &st {
            match c.within_tolerance {
                Some(true) => within += 1,
                Some(false) => {
                    let gain = crate::scene::Case::from_label(label).and_then(|k| e.gains.get(k));
                    if let (Some(g), Some(err)) = (gain, c.error) {
                        beyond.push(err / g.abs());
                    }
                }
                None => {}
            }
            *cases.entry(c.status.clone()).or_insert(0) += 1;
            periods.push(c.periods as f64);
            newton.push(c.newton as f64);
            if c.status == "periodic" {
                periods_periodic.push(c.periods as f64);
                rho.extend(c.spectral_radius);
            }
        }
    }
    let (sa, sp, pa) = (Stats::of(&secs), Stats::of(&secs_periodic), Stats::of(&paper_secs));
    Ok(SteadyBench {
        scene: name.to_string(),
        paper_scene: paper_name,
        genomes: gs.len(),
        cases,
        all_periodic,
        periods: Stats::of(&periods),
        periods_periodic: Stats::of(&periods_periodic),
        newton: Stats::of(&newton),
        spectral_radius: Stats::of(&rho),
        within_tolerance: within,
        beyond_tolerance: beyond.len(),
        beyond_relative_error: (!beyond.is_empty()).then(|| Stats::of(&beyond).median),
        stages_ms: stages.scaled(1e3 / secs.len().max(1) as f64),
        stages_ms_all_periodic: stages_periodic.scaled(1e3 / all_periodic.max(1) as f64),
        ratio: sa.mean / pa.mean,
        ratio_all_periodic: sp.mean / Stats::of(&paper_periodic).mean,
        seconds: sa,
        seconds_all_periodic: sp,
        paper_seconds: pa,
        failures,
    })
}

/// One lattice of `bench scaling`.
#[derive(Debug, Clone, Serialize)]
pub struct ScalingRow {
    /// Lattice rows.
    pub rows: usize,
    /// Lattice columns.
    pub columns: usize,
    /// Disks.
    pub disks: usize,
    /// Time steps per case.
    pub steps: usize,
    /// Cases per evaluation (run as lanes of one run).
    pub cases: usize,
    /// Milliseconds of the first evaluation, which also relaxes the packing
    /// when the scene shares it between genomes (a mass contrast).
    pub first_ms: f64,
    /// Steps of that relaxation.
    pub relaxation_steps: usize,
    /// Milliseconds per evaluation on one thread, the fastest of the
    /// genomes timed (after the first).
    pub ms_per_eval: f64,
    /// Microseconds per time step: an evaluation's time over its steps per
    /// case (every case advances in the same step).
    pub us_per_step: f64,
    /// Nanoseconds per step and disk.
    pub ns_per_step_per_disk: f64,
    /// Milliseconds of one solve of the modes' frequencies (the band
    /// solver, `physics::band`), when asked for.
    pub modes_ms: Option<f64>,
    /// Peak resident memory while the lattice was evaluated (MiB), where
    /// the platform reports it.
    pub peak_mib: Option<f64>,
}

/// `bench scaling`: time per step and per evaluation, and memory, over
/// lattices of growing size, with the fitted exponents of time in the
/// number of disks.
#[derive(Debug, Clone, Serialize)]
pub struct Scaling {
    /// The scene the lattices are made from.
    pub scene: String,
    /// Every lattice, smallest first.
    pub rows: Vec<ScalingRow>,
    /// `b` of the least-squares fit `time per step ~ disks^b` over all
    /// lattices.
    pub exponent_step: f64,
    /// `b` of the fit of time per evaluation.
    pub exponent_eval: f64,
    /// `b` of the fit of the modes' time, when timed.
    pub exponent_modes: Option<f64>,
}

/// `scene` on a lattice of `rows` x `columns`: each port keeps its place
/// (row and column as fractions of the lattice, so the inputs stay on the
/// bottom row and the output on the top one), a fixed count of zeros keeps
/// its share of the disks, and the example genome is dropped.
pub fn resized(scene: &Scene, rows: usize, columns: usize) -> Scene {
    let (r0, c0) = (scene.lattice.rows, scene.lattice.columns);
    let place = |p: usize| {
        let (r, c) = (p / c0, p % c0);
        let row = if r0 > 1 { (r * (rows - 1) + (r0 - 1) / 2) / (r0 - 1) } else { 0 };
        let col = (c * columns + c0 / 2) / c0;
        row.min(rows - 1) * columns + col.min(columns - 1)
    };
    let mut s = scene.clone();
    s.lattice.rows = rows;
    s.lattice.columns = columns;
    s.ports.inputs = scene.ports.inputs.iter().map(|&p| place(p)).collect();
    s.ports.bias = scene.ports.bias.iter().map(|&p| place(p)).collect();
    s.ports.output = place(scene.ports.output);
    s.ports.more_outputs = scene.ports.more_outputs.iter().map(|&p| place(p)).collect();
    s.genome.zeros = scene.genome.zeros.map(|z| (z * rows * columns + r0 * c0 / 2) / (r0 * c0));
    s.genome.example = None;
    s.name = format!("{}-{rows}x{columns}", scene.name);
    s
}

/// The lattices `bench scaling` runs by default: 30 to 1,600 disks.
pub const SCALING_SIZES: [(usize, usize); 5] = [(5, 6), (10, 12), (20, 20), (30, 30), (40, 40)];

/// [`Scaling`] of `scene` over `sizes`, timing `count` random genomes per
/// lattice (after a first one), with the modes if `modes`.
pub fn scaling(
    loaded: &LoadedScene,
    sizes: &[(usize, usize)],
    count: usize,
    seed: u64,
    modes: bool,
    progress: &mut dyn FnMut(&str),
) -> Result<Scaling, Error> {
    let scene = &loaded.scene;
    let mut rows = Vec::new();
    for &(r, c) in sizes {
        let s = resized(scene, r, c);
        let origin = format!("{} on a {r} x {c} lattice", loaded.origin);
        s.validate().map_err(|e| Error::Scene { origin: origin.clone(), key: Some(e.key), message: e.message })?;
        reset_peak_memory();
        let ev = Evaluator::new(LoadedScene { source: s.to_toml(), scene: s, preset: None, origin });
        let gs = genomes(ev.scene(), count + 1, seed);
        let t = Instant::now();
        let e = ev.evaluate(first(&gs)?, Options::default())?;
        let first_ms = t.elapsed().as_secs_f64() * 1e3;
        let mut best = f64::INFINITY;
        for g in &gs[1..] {
            let t = Instant::now();
            ev.evaluate(g, Options::default())?;
            best = best.min(t.elapsed().as_secs_f64() * 1e3);
        }
        let modes_ms = if modes {
            let mut sys = crate::physics::system::System::new(ev.scene(), first(&gs)?);
            sys.set_anchors(&e.relaxed.x, &e.relaxed.y);
            let t = Instant::now();
            crate::physics::modes::modes(&sys, &e.relaxed.x, &e.relaxed.y, ev.scene().mode_effects(), false)?;
            Some(t.elapsed().as_secs_f64() * 1e3)
        } else {
            None
        };
        let disks = r * c;
        let steps = e.steps.max(1);
        let row = ScalingRow {
            rows: r,
            columns: c,
            disks,
            steps: e.steps,
            cases: e.gains.len(),
            first_ms,
            relaxation_steps: e.relaxation.steps,
            ms_per_eval: best,
            us_per_step: best * 1e3 / steps as f64,
            ns_per_step_per_disk: best * 1e6 / (steps * disks) as f64,
            modes_ms,
            peak_mib: peak_memory_mib(),
        };
        progress(&format!("{r} x {c}: {:.1} ms per evaluation, {:.2} us per step", row.ms_per_eval, row.us_per_step));
        rows.push(row);
    }
    let fit = |f: &dyn Fn(&ScalingRow) -> Option<f64>| {
        let pts: Vec<(f64, f64)> = rows.iter().filter_map(|r| f(r).map(|v| ((r.disks as f64).ln(), v.ln()))).collect();
        log_log_slope(&pts)
    };
    Ok(Scaling {
        scene: scene.name.clone(),
        exponent_step: fit(&|r| Some(r.us_per_step)).unwrap_or(f64::NAN),
        exponent_eval: fit(&|r| Some(r.ms_per_eval)).unwrap_or(f64::NAN),
        exponent_modes: if modes { fit(&|r| r.modes_ms) } else { None },
        rows,
    })
}

/// The least-squares slope of `(ln x, ln y)` points, if there are two
/// distinct x.
pub fn log_log_slope(pts: &[(f64, f64)]) -> Option<f64> {
    let n = pts.len() as f64;
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (pts.len() >= 2 && sxx > 0.0).then(|| sxy / sxx)
}

/// Reset the process's peak resident memory (Linux: `/proc/self/clear_refs`),
/// so that the next [`peak_memory_mib`] tells the peak since.
fn reset_peak_memory() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// The process's peak resident memory in MiB (Linux: `VmHWM`).
fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}
