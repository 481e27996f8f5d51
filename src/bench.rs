//! Benchmarks: `grainlogic bench ...`. Speed is measured here, never in tests.

use crate::error::Error;
use crate::evaluate::{Evaluator, Options};
use crate::genome::Genome;
use crate::scene::{Scene, PRESETS};
use rand::SeedableRng;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// Throughput of one scene.
#[derive(Debug, Clone, Serialize)]
pub struct Throughput {
    /// Scene (preset) name.
    pub scene: String,
    /// Evaluations timed per measurement.
    pub evaluations: usize,
    /// Milliseconds per evaluation on one thread.
    pub ms_per_eval_1_thread: f64,
    /// Evaluations per second on one thread.
    pub evals_per_s_1_thread: f64,
    /// Evaluations per second on all threads.
    pub evals_per_s_all_threads: f64,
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

/// Time evaluations of `count` random genomes in a loaded scene.
pub fn throughput(ev: &Evaluator, count: usize, seed: u64) -> Result<Throughput, Error> {
    let gs = genomes(ev.scene(), count, seed);
    // Warm up: the shared relaxation, FFT plans, page faults.
    ev.evaluate(&gs[0], Options::default())?;
    let t = Instant::now();
    let mut steps = 0;
    for g in &gs {
        steps = ev.evaluate(g, Options::default())?.work.steps;
    }
    let single = t.elapsed().as_secs_f64();
    let t = Instant::now();
    gs.par_iter().map(|g| ev.evaluate(g, Options::default()).map(|_| ())).collect::<Result<Vec<()>, Error>>()?;
    let parallel = t.elapsed().as_secs_f64();
    Ok(Throughput {
        scene: ev.loaded.scene.name.clone(),
        evaluations: count,
        ms_per_eval_1_thread: single / count as f64 * 1e3,
        evals_per_s_1_thread: count as f64 / single,
        evals_per_s_all_threads: count as f64 / parallel,
        threads: rayon::current_num_threads(),
        steps_per_eval: steps,
    })
}

/// Throughput of every preset.
pub fn throughput_presets(count: usize, seed: u64) -> Result<Vec<Throughput>, Error> {
    PRESETS
        .iter()
        .map(|(name, _)| {
            let ev = Evaluator::new(Scene::load(name)?);
            let n = if ev.scene().needs_dynamics() { count } else { count * 20 };
            throughput(&ev, n, seed)
        })
        .collect()
}
