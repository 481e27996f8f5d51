//! Search: random search, AFPO (age-fitness Pareto optimisation) and
//! NSGA-II over the scene's objectives ([`nsga2`]).
//!
//! The search loop ([`Evolution`]) owns termination, caching, parallel
//! evaluation, logging, checkpoints and observers; an [`Algorithm`] only says
//! how to make the next generation's candidates and how to cut them back.
//! All random numbers are drawn on the calling thread in a fixed order and
//! evaluations are deterministic, so results do not depend on the number of
//! threads.

pub mod nsga2;

use crate::error::Error;
use crate::evaluate::{Evaluation, Evaluator, Gains, Options};
use crate::io;
use crate::physics::modes::BandGap;
use crate::scene::genome::Genome;
use crate::scene::objective::Objective;
use crate::scene::{Named, Scene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a search keeps of one evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// The genome.
    pub genome: String,
    /// Fitness (0 when the evaluation failed).
    pub fitness: f64,
    /// Gains of the simulated cases.
    pub gains: Gains,
    /// Band gap, when computed.
    pub band_gap: Option<BandGap>,
    /// The scene's objectives, when it lists them ([`Evaluation::objectives`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub objectives: Vec<f64>,
    /// Why an objective could not be computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective_error: Option<String>,
    /// Why the evaluation failed, if it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failed: Option<String>,
}

impl Record {
    fn from_result(genome: &Genome, r: Result<Evaluation, Error>) -> Record {
        match r {
            Ok(e) => Record {
                genome: e.genome,
                fitness: e.fitness.value,
                gains: e.gains,
                band_gap: e.band_gap,
                objectives: e.objectives,
                objective_error: e.objective_error,
                failed: None,
            },
            Err(err) => Record {
                genome: genome.to_string(),
                fitness: 0.0,
                gains: Gains::new(),
                band_gap: None,
                objectives: Vec::new(),
                objective_error: None,
                failed: Some(err.to_string()),
            },
        }
    }
}

/// Genomes evaluated together ([`Evaluator::evaluate_many`]) by one thread:
/// four evaluations of three cases fill three four-lane runs.
pub const BATCH: usize = 4;

/// Evaluate genomes in parallel, [`BATCH`] at a time, keeping their order.
/// A failed evaluation gets fitness 0 and its error in [`Record::failed`].
/// The results do not depend on the batching or the number of threads.
pub fn evaluate_all(ev: &Evaluator, genomes: &[Genome]) -> Vec<Record> {
    genomes
        .par_chunks(BATCH)
        .flat_map_iter(|batch| batch.iter().zip(ev.evaluate_many(batch)).map(|(g, r)| Record::from_result(g, r)))
        .collect()
}

/// Receives progress; every method has an empty default.
pub trait Observer {
    /// `done` of `total` random samples evaluated.
    fn samples(&mut self, _done: usize, _total: usize) {}
    /// A generation of a replicate finished.
    fn generation(&mut self, _replicate: usize, _log: &GenerationLog, _total: usize) {}
}

/// An observer that does nothing.
pub struct Quiet;
impl Observer for Quiet {}

/// Summary statistics of a set of fitness values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Number of values.
    pub count: usize,
    /// Mean.
    pub mean: f64,
    /// Standard error of the mean.
    pub standard_error: f64,
    /// Median.
    pub median: f64,
    /// First quartile.
    pub q1: f64,
    /// Third quartile.
    pub q3: f64,
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
}

impl Stats {
    /// Statistics of `values` (linear interpolation between order statistics).
    pub fn of(values: &[f64]) -> Stats {
        let mut v: Vec<f64> = values.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let q = |p: f64| {
            if n == 0 {
                return 0.0;
            }
            let h = p * (n - 1) as f64;
            let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
            v[lo] + (h - lo as f64) * (v[hi] - v[lo])
        };
        let mean = if n > 0 { v.iter().sum::<f64>() / n as f64 } else { 0.0 };
        let var = if n > 1 { v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64 } else { 0.0 };
        Stats {
            count: n,
            mean,
            standard_error: (var / n.max(1) as f64).sqrt(),
            median: q(0.5),
            q1: q(0.25),
            q3: q(0.75),
            min: v.first().copied().unwrap_or(0.0),
            max: v.last().copied().unwrap_or(0.0),
        }
    }
}

/// The summary of a random search (`summary.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RandomSummary {
    /// Scene name.
    pub scene: String,
    /// Seed of the genomes.
    pub seed: u64,
    /// Fitness name.
    pub fitness: String,
    /// Fitness statistics.
    pub stats: Stats,
    /// The best sample.
    pub best: Record,
    /// Failed evaluations.
    pub failures: usize,
    /// Wall time (seconds).
    pub seconds: f64,
    /// The digest of the `samples.jsonl` written with this summary: the
    /// summary is written last, so a folder whose two files disagree was
    /// left by an interrupted write. Absent in files written before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples_digest: Option<String>,
}

/// Sample `k` of a random search from `seed`: it depends on the two alone
/// (its own ChaCha stream), so a search split into shards draws exactly the
/// genomes of the whole search, on any number of threads or machines.
pub fn sample_genome(scene: &Scene, seed: u64, k: usize) -> Genome {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(k as u64);
    Genome::random(scene, &mut rng)
}

/// Samples `range` of a random search from `seed`, evaluated in parallel, in order.
pub fn random_samples(ev: &Evaluator, seed: u64, range: std::ops::Range<usize>, obs: &mut dyn Observer) -> Vec<Record> {
    let total = range.len();
    let mut records = Vec::with_capacity(total);
    let ks: Vec<usize> = range.collect();
    for chunk in ks.chunks(256) {
        let genomes: Vec<Genome> = chunk.iter().map(|&k| sample_genome(ev.scene(), seed, k)).collect();
        records.extend(evaluate_all(ev, &genomes));
        obs.samples(records.len(), total);
    }
    records
}

/// Random search: `samples` genomes drawn from `seed`, evaluated in parallel.
pub fn random_search(
    ev: &Evaluator,
    samples: usize,
    seed: u64,
    obs: &mut dyn Observer,
) -> (Vec<Record>, RandomSummary) {
    let t0 = Instant::now();
    let records = random_samples(ev, seed, 0..samples, obs);
    let scene = ev.scene();
    let summary = summarize(&scene.name, &scene.fitness.kind.name(), seed, &records, t0.elapsed().as_secs_f64());
    (records, summary)
}

/// Summarise random-search records.
pub fn summarize(scene: &str, fitness: &str, seed: u64, records: &[Record], seconds: f64) -> RandomSummary {
    let fit: Vec<f64> = records.iter().map(|r| r.fitness).collect();
    let best = records.iter().max_by(|a, b| a.fitness.total_cmp(&b.fitness)).cloned().unwrap_or(Record {
        genome: String::new(),
        fitness: 0.0,
        gains: Gains::new(),
        band_gap: None,
        objectives: Vec::new(),
        objective_error: None,
        failed: None,
    });
    RandomSummary {
        scene: scene.to_string(),
        seed,
        fitness: fitness.to_string(),
        stats: Stats::of(&fit),
        best,
        failures: records.iter().filter(|r| r.failed.is_some()).count(),
        seconds,
        samples_digest: None,
    }
}

/// A member of an AFPO population.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Member {
    /// The genome.
    pub genome: String,
    /// Age in generations (inherited by offspring).
    pub age: u32,
    /// Birth order, unique within a replicate.
    pub id: u64,
    /// Fitness, once evaluated.
    pub fitness: f64,
    /// The scene's objectives, once evaluated, in a multi-objective search
    /// (empty otherwise); an evaluation that failed, or an objective that
    /// cannot be computed, has the lowest number in each, so it ranks last.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub objectives: Vec<f64>,
}

impl Member {
    /// A new, unevaluated member with the next birth id.
    pub fn fresh(genome: String, age: u32, next_id: &mut u64) -> Member {
        let m = Member { genome, age, id: *next_id, fitness: f64::NAN, objectives: Vec::new() };
        *next_id += 1;
        m
    }
}

/// The search algorithms `evolve --algorithm` offers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum AlgorithmKind {
    /// Age-fitness Pareto optimisation on the scene's fitness, as the paper.
    #[default]
    Afpo,
    /// NSGA-II on the scene's objectives (`fitness.objectives`).
    Nsga2,
}

impl crate::scene::Named for AlgorithmKind {}

impl AlgorithmKind {
    /// Whether this is AFPO (the default, which files leave unwritten).
    pub fn is_afpo(&self) -> bool {
        *self == AlgorithmKind::Afpo
    }
}

/// A member of a Pareto front.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrontPoint {
    /// The genome.
    pub genome: String,
    /// Its objectives, in the scene's order.
    pub objectives: Vec<f64>,
    /// Its fitness (the scene's `fitness.kind`).
    pub fitness: f64,
}

/// The non-dominated members of a population, in the order of their
/// objectives, each genome once.
pub fn pareto_front(pop: &[Member]) -> Vec<FrontPoint> {
    let points: Vec<Vec<f64>> = pop.iter().map(|m| m.objectives.clone()).collect();
    let mut front: Vec<FrontPoint> = nsga2::fronts(&points)
        .first()
        .into_iter()
        .flatten()
        .map(|&i| FrontPoint {
            genome: pop[i].genome.clone(),
            objectives: pop[i].objectives.clone(),
            fitness: pop[i].fitness,
        })
        .collect();
    front.sort_by(|a, b| {
        a.objectives
            .iter()
            .zip(&b.objectives)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.genome.cmp(&b.genome))
    });
    front.dedup_by(|a, b| a.genome == b.genome);
    front
}

/// Whether `a` dominates `b` on (fitness higher, age lower). Members equal
/// on both count the newer one (larger id) as dominating, so that a
/// contraction always makes progress.
pub fn dominates(a: &Member, b: &Member) -> bool {
    let no_worse = a.fitness >= b.fitness && a.age <= b.age;
    let better = a.fitness > b.fitness || a.age < b.age;
    (no_worse && better) || (a.fitness == b.fitness && a.age == b.age && a.id > b.id)
}

/// How a search makes its next generation.
pub trait Algorithm {
    /// The first population.
    fn initial(&self, scene: &Scene, rng: &mut ChaCha8Rng, next_id: &mut u64) -> Vec<Member>;
    /// The candidates of the next generation (unevaluated where new).
    fn expand(&self, scene: &Scene, pop: &[Member], rng: &mut ChaCha8Rng, next_id: &mut u64) -> Vec<Member>;
    /// Cut the evaluated candidates back to the next population.
    fn contract(&self, candidates: Vec<Member>, rng: &mut ChaCha8Rng) -> Vec<Member>;
    /// Which algorithm this is (written in checkpoints and results).
    fn kind(&self) -> AlgorithmKind;
    /// Whether it ranks by the scene's objectives (then the loop gives each
    /// member its [`Member::objectives`] and logs the Pareto front).
    fn multi_objective(&self) -> bool {
        false
    }
}

/// AFPO as the published code runs it (`docs/model.md` §9): P-1 mutated copies
/// of uniformly chosen members (keeping their parent's age), every member one
/// generation older, one fresh random genome of age 0 in the last offspring
/// slot, then random pairwise tournaments remove dominated members until P
/// remain. No crossover.
#[derive(Debug, Clone)]
pub struct Afpo {
    /// Population size P.
    pub population: usize,
    /// Per-bit mutation probability.
    pub mutation_rate: f64,
}

impl Afpo {
    /// Mutate a genome with this AFPO's mutation probability (see [`mutate`]).
    pub fn mutate(&self, scene: &Scene, g: &Genome, rng: &mut ChaCha8Rng) -> Genome {
        mutate(scene, g, self.mutation_rate, rng)
    }
}

/// Mutate a genome: flip each bit with probability `rate` or, when the
/// scene fixes the number of zeros, swap each 0 with a random 1 with that
/// probability (the count never changes); flip each size bit it carries
/// with that probability; then move each port it places, with that
/// probability, to a free site the scene allows.
pub fn mutate(scene: &Scene, g: &Genome, rate: f64, rng: &mut ChaCha8Rng) -> Genome {
    let mut bits = g.bits.clone();
    if scene.genome.zeros.is_some() {
        for i in 0..bits.len() {
            if bits[i] == 0 && rng.random::<f64>() < rate {
                let ones: Vec<usize> = (0..bits.len()).filter(|&j| bits[j] == 1).collect();
                if let Some(&j) = ones.get(rng.random_range(0..ones.len().max(1))) {
                    bits.swap(i, j);
                }
            }
        }
    } else {
        for b in bits.iter_mut() {
            if rng.random::<f64>() < rate {
                *b = 1 - *b;
            }
        }
    }
    let mut sizes = g.sizes.clone();
    for b in sizes.iter_mut().flatten() {
        if rng.random::<f64>() < rate {
            *b = 1 - *b;
        }
    }
    let mut ports = g.ports.clone();
    if let Some(p) = ports.as_mut() {
        p.mutate(scene, rate, rng);
    }
    Genome { bits, sizes, ports }
}

/// Draws before a contraction gives up on tournaments (see [`Afpo::contract`]).
const MAX_TOURNAMENT_DRAWS: usize = 100_000;

impl Algorithm for Afpo {
    fn kind(&self) -> AlgorithmKind {
        AlgorithmKind::Afpo
    }

    fn initial(&self, scene: &Scene, rng: &mut ChaCha8Rng, next_id: &mut u64) -> Vec<Member> {
        (0..self.population).map(|_| Member::fresh(Genome::random(scene, rng).to_string(), 0, next_id)).collect()
    }

    fn expand(&self, scene: &Scene, pop: &[Member], rng: &mut ChaCha8Rng, next_id: &mut u64) -> Vec<Member> {
        let mut all = pop.to_vec();
        for _ in 0..self.population - 1 {
            let parent = &pop[rng.random_range(0..pop.len())];
            let g = Genome::parse(&parent.genome, scene).expect("population genomes are valid");
            let child = self.mutate(scene, &g, rng).to_string();
            all.push(Member::fresh(child, parent.age, next_id));
        }
        for m in all.iter_mut() {
            m.age += 1;
        }
        let last = all.len() - 1;
        all[last] = Member::fresh(Genome::random(scene, rng).to_string(), 0, next_id);
        all
    }

    /// Random pairwise tournaments: two distinct members drawn uniformly,
    /// the dominated one removed. Should the survivors be mutually
    /// non-dominated (a front larger than P) for many draws, the least fit
    /// (then the oldest) is removed instead, so contraction always ends.
    fn contract(&self, mut c: Vec<Member>, rng: &mut ChaCha8Rng) -> Vec<Member> {
        let mut draws = 0;
        while c.len() > self.population {
            let a = rng.random_range(0..c.len());
            let mut b = rng.random_range(0..c.len() - 1);
            if b >= a {
                b += 1;
            }
            draws += 1;
            if dominates(&c[a], &c[b]) {
                c.remove(b);
            } else if draws > MAX_TOURNAMENT_DRAWS {
                let worst = (0..c.len())
                    .min_by(|&i, &j| c[i].fitness.total_cmp(&c[j].fitness).then(c[j].age.cmp(&c[i].age)))
                    .unwrap();
                c.remove(worst);
            }
        }
        c
    }
}

/// One line of a replicate's `log.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenerationLog {
    /// Generation (0 is the initial population).
    pub generation: usize,
    /// Best fitness in the population.
    pub best_fitness: f64,
    /// Mean fitness of the population.
    pub mean_fitness: f64,
    /// The best member's genome.
    pub best_genome: String,
    /// The best member's age.
    pub best_age: u32,
    /// Every member's age.
    pub ages: Vec<u32>,
    /// Every member's fitness (same order as `ages`).
    pub fitnesses: Vec<f64>,
    /// New evaluations this generation.
    pub evaluations: usize,
    /// Candidates whose genome was already evaluated.
    pub cache_hits: usize,
    /// Failed evaluations this generation.
    pub failures: usize,
    /// In a multi-objective search, the population's Pareto front.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub front: Vec<FrontPoint>,
    /// In a multi-objective search, the new evaluations whose objectives
    /// could not be computed (they rank last), and the first one's genome
    /// and reason.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub unscored: usize,
    /// See `unscored`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unscored_example: Option<String>,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

/// Everything needed to continue a replicate exactly (`checkpoint.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Format version.
    pub version: u32,
    /// Scene name.
    pub scene: String,
    /// The replicate's seed.
    pub seed: u64,
    /// The algorithm (absent for AFPO).
    #[serde(default, skip_serializing_if = "AlgorithmKind::is_afpo")]
    pub algorithm: AlgorithmKind,
    /// Generations asked for.
    pub generations: usize,
    /// The last completed generation.
    pub generation: usize,
    /// The population after it.
    pub population: Vec<Member>,
    /// Next birth id.
    pub next_id: u64,
    /// Generator seed (hex).
    pub rng_seed: String,
    /// Generator position (decimal, a u128).
    pub rng_word_pos: String,
    /// Every generation's log so far.
    pub log: Vec<GenerationLog>,
    /// How many lines of `evaluations.jsonl` (every evaluation so far, in
    /// order: the cache) belong to this checkpoint; later lines are from an
    /// interrupted generation and are dropped on resume.
    pub evaluated: usize,
    /// Wall time spent so far (seconds).
    pub seconds: f64,
    /// A digest of everything above and of the run's identity (the scene
    /// and the seed), written last; a checkpoint whose digest does not
    /// match was edited or belongs to another run. Absent in version 1.
    #[serde(default)]
    pub digest: String,
}

/// The checkpoint format this build writes; version 1 (no digest) is still
/// read.
const CHECKPOINT_VERSION: u32 = 2;

impl Checkpoint {
    /// The digest of this checkpoint (its `digest` field aside) in a run of
    /// `scene` (as TOML).
    fn digest_in(&self, scene: &str) -> String {
        let text = serde_json::to_string(&Checkpoint { digest: String::new(), ..self.clone() }).expect("serializable");
        let mut h = crc32fast::Hasher::new();
        h.update(scene.as_bytes());
        h.update(&[0]);
        h.update(text.as_bytes());
        format!("crc32:{:08x}", h.finalize())
    }

    /// A checkpoint read from `path` that fits this run of `scene` (seed
    /// `seed`, `population` members), or an error naming the file and what
    /// does not fit.
    fn check(
        self,
        path: &Path,
        scene: &Scene,
        seed: u64,
        population: usize,
        algorithm: AlgorithmKind,
    ) -> Result<Checkpoint, Error> {
        let bad =
            |what: String| Error::Invalid(format!("{}: {what}; use another --out or drop --resume", path.display()));
        if self.seed != seed
            || self.scene != scene.name
            || self.population.len() != population
            || self.algorithm != algorithm
        {
            return Err(bad(format!(
                "this checkpoint is of another run (scene {}, seed {}, population {}, algorithm {})",
                self.scene,
                self.seed,
                self.population.len(),
                crate::scene::Named::name(self.algorithm)
            )));
        }
        match self.version {
            1 => {}
            CHECKPOINT_VERSION => {
                if self.digest != self.digest_in(&scene.to_toml()) {
                    return Err(bad(format!(
                        "the checkpoint's digest {:?} does not match its content and this scene: it was edited, \
                         damaged, or written for another version of the scene",
                        self.digest
                    )));
                }
            }
            v => return Err(bad(format!("checkpoint version {v}; this build reads 1 and {CHECKPOINT_VERSION}"))),
        }
        if self.log.len() != self.generation + 1 || self.generation >= self.generations.max(1) {
            return Err(bad(format!(
                "generation {} with {} log lines of {} generations does not add up",
                self.generation,
                self.log.len(),
                self.generations
            )));
        }
        let objectives = if algorithm.is_afpo() { 0 } else { scene.fitness.objectives(scene.ports.case_set()).len() };
        for (k, m) in self.population.iter().enumerate() {
            Genome::parse(&m.genome, scene).map_err(|e| bad(format!("member {k}: {e}")))?;
            if m.objectives.len() != objectives || m.objectives.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!("member {k} has objectives {:?}; this run has {objectives}", m.objectives)));
            }
            if !m.fitness.is_finite() || m.id >= self.next_id {
                return Err(bad(format!(
                    "member {k} has fitness {} and id {} (next id {})",
                    m.fitness, m.id, self.next_id
                )));
            }
        }
        Ok(self)
    }
}

fn rng_state(rng: &ChaCha8Rng) -> (String, String) {
    let seed: String = rng.get_seed().iter().map(|b| format!("{b:02x}")).collect();
    (seed, rng.get_word_pos().to_string())
}

fn rng_restore(seed: &str, pos: &str) -> Result<ChaCha8Rng, Error> {
    let bad = || Error::Invalid(format!("checkpoint: bad generator state {seed:?} / {pos:?}"));
    if seed.len() != 64 {
        return Err(bad());
    }
    let mut s = [0u8; 32];
    for (i, b) in s.iter_mut().enumerate() {
        *b = u8::from_str_radix(&seed[2 * i..2 * i + 2], 16).map_err(|_| bad())?;
    }
    let mut rng = ChaCha8Rng::from_seed(s);
    rng.set_word_pos(pos.parse::<u128>().map_err(|_| bad())?);
    Ok(rng)
}

/// The outcome of a replicate.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReplicateResult {
    /// Replicate index.
    pub replicate: usize,
    /// Its seed.
    pub seed: u64,
    /// The best member of the final population.
    pub best: Record,
    /// In a multi-objective search, the final population's Pareto front.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub front: Vec<FrontPoint>,
    /// Generations run.
    pub generations: usize,
    /// New evaluations over the run.
    pub evaluations: usize,
    /// Cache hits over the run.
    pub cache_hits: usize,
    /// Wall time (seconds, resumed runs included).
    pub seconds: f64,
    /// Its folder, relative to the run's folder (`replicate-R`; summaries
    /// written by earlier builds hold the path as the run was given it).
    pub dir: PathBuf,
}

/// A finished replicate's `result.json`: its outcome and the run it belongs
/// to. Written last in the replicate's folder, it marks the replicate done;
/// the run's `summary.json` is built from these files alone, whether the
/// replicates ran in one process or as separate tasks (`evolve --replicate`,
/// then `merge`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReplicateFile {
    /// Scene name.
    pub scene: String,
    /// Fitness name.
    pub fitness: String,
    /// Population size.
    pub population: usize,
    /// Generations.
    pub generations: usize,
    /// Replicates of the run.
    pub replicates: usize,
    /// The run's base seed.
    pub seed: u64,
    /// The algorithm (absent for AFPO).
    #[serde(default, skip_serializing_if = "AlgorithmKind::is_afpo")]
    pub algorithm: AlgorithmKind,
    /// The objectives of a multi-objective search, as the scene writes them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub objectives: Vec<String>,
    /// This replicate's outcome.
    pub result: ReplicateResult,
}

/// Settings of an evolution run.
#[derive(Debug, Clone)]
pub struct EvolveConfig {
    /// Population size.
    pub population: usize,
    /// Generations (the initial population counts as generation 0).
    pub generations: usize,
    /// Replicates.
    pub replicates: usize,
    /// Seed; replicate r uses `seed + r`.
    pub seed: u64,
    /// Output folder.
    pub out: PathBuf,
    /// Continue from checkpoints where they exist.
    pub resume: bool,
    /// Stop after this many generations in this process (for tests of
    /// resumption); `None` runs to the end.
    pub stop_after: Option<usize>,
    /// Which designs to archive as MCAP recordings at the end.
    pub record: RecordPolicy,
    /// The search algorithm.
    pub algorithm: AlgorithmKind,
}

impl EvolveConfig {
    /// The folder of replicate `r`.
    pub fn replicate_dir(&self, r: usize) -> PathBuf {
        self.out.join(replicate_folder(r))
    }
}

/// Replicate `r`'s folder, relative to the run's folder.
pub fn replicate_folder(r: usize) -> PathBuf {
    PathBuf::from(format!("replicate-{r}"))
}

/// Replicate `r`'s completion mark in the run folder `out`.
pub fn replicate_result(out: &Path, r: usize) -> PathBuf {
    out.join(replicate_folder(r)).join("result.json")
}

/// Which designs an evolution archives as recordings.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum RecordPolicy {
    /// None.
    #[default]
    None,
    /// Each replicate's best design (`replicate-r/best.mcap`).
    Best,
    /// Every member of each replicate's final population
    /// (`replicate-r/population/RANK-GENOME.mcap`).
    All,
}

/// The search loop for one replicate.
pub struct Evolution<'a, A: Algorithm> {
    ev: &'a Evaluator,
    algo: A,
    /// The scene's objectives, when the algorithm ranks by them.
    objectives: Vec<Objective>,
    /// The last generation's new evaluations whose objectives could not be
    /// computed, and the first one's reason.
    unscored: (usize, Option<String>),
    cache: HashMap<String, Record>,
    /// Genomes in the order they were first evaluated.
    order: Vec<String>,
}

impl<'a, A: Algorithm> Evolution<'a, A> {
    /// A search loop over an evaluator with an algorithm.
    pub fn new(ev: &'a Evaluator, algo: A) -> Self {
        let objectives = if algo.multi_objective() {
            ev.scene().fitness.objectives(ev.scene().ports.case_set())
        } else {
            Vec::new()
        };
        Evolution { ev, algo, objectives, unscored: (0, None), cache: HashMap::new(), order: Vec::new() }
    }

    /// Evaluate the members without a fitness, through the cache. Returns
    /// (new evaluations, cache hits, failures).
    fn evaluate(&mut self, members: &mut [Member]) -> (usize, usize, usize) {
        let mut todo: Vec<String> = Vec::new();
        let mut hits = 0;
        for m in members.iter() {
            if self.cache.contains_key(&m.genome) || todo.contains(&m.genome) {
                hits += 1;
            } else {
                todo.push(m.genome.clone());
            }
        }
        let scene = self.ev.scene();
        let genomes: Vec<Genome> = todo.iter().map(|s| Genome::parse(s, scene).expect("valid")).collect();
        let records = evaluate_all(self.ev, &genomes);
        let failures = records.iter().filter(|r| r.failed.is_some()).count();
        for r in records {
            self.order.push(r.genome.clone());
            self.cache.insert(r.genome.clone(), r);
        }
        self.unscored = (0, None);
        for m in members.iter_mut() {
            let rec = &self.cache[&m.genome];
            m.fitness = rec.fitness;
            let (values, why) = self.objective_values(rec);
            m.objectives = values;
            if let Some(why) = why.filter(|_| todo.contains(&m.genome)) {
                self.unscored.0 += 1;
                self.unscored.1.get_or_insert(why);
            }
        }
        (todo.len(), hits, failures)
    }

    /// A record's objectives, as its evaluation computed them (or its
    /// fitness, when the scene lists none): the lowest number for each when
    /// the evaluation failed or an objective cannot be computed (then with
    /// why, for the latter).
    fn objective_values(&self, rec: &Record) -> (Vec<f64>, Option<String>) {
        let n = self.objectives.len();
        if !self.algo.multi_objective() {
            (Vec::new(), None)
        } else if rec.failed.is_some() {
            (vec![f64::MIN; n], None)
        } else if rec.objectives.len() == n {
            (rec.objectives.clone(), None)
        } else if self.ev.scene().fitness.objectives.is_empty() {
            (vec![rec.fitness], None)
        } else {
            let why = rec.objective_error.clone().unwrap_or_else(|| "no objectives recorded".into());
            (vec![f64::MIN; n], Some(format!("{}: {why}", rec.genome)))
        }
    }

    fn log(&self, generation: usize, pop: &[Member], counts: (usize, usize, usize)) -> GenerationLog {
        let best = pop.iter().max_by(|a, b| a.fitness.total_cmp(&b.fitness).then(b.id.cmp(&a.id))).unwrap();
        GenerationLog {
            generation,
            best_fitness: best.fitness,
            mean_fitness: pop.iter().map(|m| m.fitness).sum::<f64>() / pop.len() as f64,
            best_genome: best.genome.clone(),
            best_age: best.age,
            ages: pop.iter().map(|m| m.age).collect(),
            fitnesses: pop.iter().map(|m| m.fitness).collect(),
            evaluations: counts.0,
            cache_hits: counts.1,
            failures: counts.2,
            front: if self.algo.multi_objective() { pareto_front(pop) } else { Vec::new() },
            unscored: self.unscored.0,
            unscored_example: self.unscored.1.clone(),
        }
    }

    /// Run (or resume) replicate `r` of `cfg` in `cfg.out/replicate-r`,
    /// checkpointing after every generation.
    pub fn run(&mut self, cfg: &EvolveConfig, r: usize, obs: &mut dyn Observer) -> Result<ReplicateResult, Error> {
        let dir = cfg.replicate_dir(r);
        let ckpt_path = dir.join("checkpoint.json");
        let seed = cfg.seed.wrapping_add(r as u64);
        let scene = self.ev.scene().clone();
        let t0 = Instant::now();
        let mut prior = 0.0;
        let results = ["evaluations.jsonl", "log.jsonl", "population.json"].map(|f| dir.join(f));
        if cfg.resume && !ckpt_path.exists() && results.iter().any(|f| f.exists()) {
            return Err(Error::Invalid(format!(
                "{}: missing, beside the results of an earlier run in {}; drop --resume to start over \
                 (which replaces them)",
                ckpt_path.display(),
                dir.display()
            )));
        }
        let mut state = if cfg.resume && ckpt_path.exists() {
            let c: Checkpoint = io::read_json(&ckpt_path)?;
            let c = c.check(&ckpt_path, &scene, seed, cfg.population, self.algo.kind())?;
            let path = dir.join("evaluations.jsonl");
            let mut done: Vec<Record> = io::read_jsonl(&path)?;
            if done.len() < c.evaluated {
                return Err(Error::Invalid(format!(
                    "{}: holds {} evaluations, the checkpoint expects {}",
                    path.display(),
                    done.len(),
                    c.evaluated
                )));
            }
            done.truncate(c.evaluated);
            for (k, rec) in done.iter().enumerate() {
                Genome::parse(&rec.genome, &scene).map_err(|e| {
                    Error::Invalid(format!("{}: line {}: {e}; drop --resume to start over", path.display(), k + 1))
                })?;
            }
            for rec in done.iter().cloned() {
                self.order.push(rec.genome.clone());
                self.cache.insert(rec.genome.clone(), rec);
            }
            if let Some(m) = c.population.iter().find(|m| !self.cache.contains_key(&m.genome)) {
                return Err(Error::Invalid(format!(
                    "{}: holds no evaluation of the checkpoint's member {}; drop --resume to start over",
                    path.display(),
                    m.genome
                )));
            }
            io::write_jsonl(&path, &done)?;
            prior = c.seconds;
            c
        } else {
            // A fresh run replaces an earlier one in this folder, and says so.
            if results.iter().any(|f| f.exists()) {
                eprintln!("replicate {r}: starting over in {}, replacing the earlier run's files", dir.display());
            }
            let _ = std::fs::remove_file(dir.join("evaluations.jsonl"));
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut next_id = 0;
            let mut pop = self.algo.initial(&scene, &mut rng, &mut next_id);
            let counts = self.evaluate(&mut pop);
            let log = self.log(0, &pop, counts);
            obs.generation(r, &log, cfg.generations);
            let (rs, rp) = rng_state(&rng);
            let c = Checkpoint {
                version: CHECKPOINT_VERSION,
                scene: scene.name.clone(),
                seed,
                algorithm: self.algo.kind(),
                generations: cfg.generations,
                generation: 0,
                population: pop,
                next_id,
                rng_seed: rs,
                rng_word_pos: rp,
                log: vec![log],
                evaluated: 0,
                seconds: 0.0,
                digest: String::new(),
            };
            self.save(&dir, c, prior, t0)?
        };
        let mut rng = rng_restore(&state.rng_seed, &state.rng_word_pos)?;
        let mut ran = 0;
        while state.generation + 1 < cfg.generations {
            if cfg.stop_after.is_some_and(|s| ran >= s) {
                break;
            }
            let mut next_id = state.next_id;
            let mut cand = self.algo.expand(&scene, &state.population, &mut rng, &mut next_id);
            let counts = self.evaluate(&mut cand);
            let pop = self.algo.contract(cand, &mut rng);
            let generation = state.generation + 1;
            let log = self.log(generation, &pop, counts);
            obs.generation(r, &log, cfg.generations);
            let (rs, rp) = rng_state(&rng);
            state.log.push(log);
            state = Checkpoint { generation, population: pop, next_id, rng_seed: rs, rng_word_pos: rp, ..state };
            state = self.save(&dir, state, prior, t0)?;
            ran += 1;
        }
        let best_member =
            state.population.iter().max_by(|a, b| a.fitness.total_cmp(&b.fitness).then(b.id.cmp(&a.id))).unwrap();
        let best = self.cache[&best_member.genome].clone();
        let mut sorted = state.population.clone();
        sorted.sort_by(|a, b| b.fitness.total_cmp(&a.fitness).then(a.id.cmp(&b.id)));
        io::write_json(&dir.join("population.json"), &sorted)?;
        Ok(ReplicateResult {
            replicate: r,
            seed,
            best,
            front: if self.algo.multi_objective() { pareto_front(&state.population) } else { Vec::new() },
            generations: state.generation + 1,
            evaluations: state.log.iter().map(|l| l.evaluations).sum(),
            cache_hits: state.log.iter().map(|l| l.cache_hits).sum(),
            seconds: state.seconds,
            dir: replicate_folder(r),
        })
    }

    fn save(&self, dir: &Path, mut c: Checkpoint, prior: f64, t0: Instant) -> Result<Checkpoint, Error> {
        c.seconds = prior + t0.elapsed().as_secs_f64();
        // Append the new evaluations (flushed) before the checkpoint that counts them.
        let fresh: Vec<&Record> =
            self.order[c.evaluated.min(self.order.len())..].iter().map(|g| &self.cache[g]).collect();
        io::append_jsonl(&dir.join("evaluations.jsonl"), &fresh)?;
        c.evaluated = self.order.len();
        io::write_jsonl(&dir.join("log.jsonl"), &c.log)?;
        c.version = CHECKPOINT_VERSION;
        c.digest = c.digest_in(&self.ev.scene().to_toml());
        io::write_json(&dir.join("checkpoint.json"), &c)?;
        Ok(c)
    }
}

/// The summary of an evolution run (`summary.json` in its folder).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvolveSummary {
    /// Scene name.
    pub scene: String,
    /// Fitness name.
    pub fitness: String,
    /// The algorithm (absent for AFPO).
    #[serde(default, skip_serializing_if = "AlgorithmKind::is_afpo")]
    pub algorithm: AlgorithmKind,
    /// The objectives of a multi-objective search, as the scene writes them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub objectives: Vec<String>,
    /// Population size.
    pub population: usize,
    /// Generations.
    pub generations: usize,
    /// Base seed.
    pub seed: u64,
    /// Every replicate.
    pub replicates: Vec<ReplicateResult>,
    /// The best over all replicates.
    pub best: Record,
    /// The digest of each data file of the replicates' folders (figures
    /// aside), by path relative to the run's folder. `summary.json` is
    /// written last: `report` refuses a folder whose files disagree with it.
    /// Empty in summaries written before it was recorded.
    #[serde(default)]
    pub files: BTreeMap<String, String>,
}

/// Run (or resume) replicate `r` of an evolution alone: its search, then,
/// unless stopped early, its best design in full (`best.json`), the
/// recordings `cfg.record` asks for and, last, `result.json`. Returns the
/// replicate's outcome, finished or not.
pub fn evolve_replicate(
    ev: &Evaluator,
    cfg: &EvolveConfig,
    r: usize,
    obs: &mut dyn Observer,
) -> Result<ReplicateFile, Error> {
    if r >= cfg.replicates {
        return Err(Error::Invalid(format!(
            "--replicate {r}: the run has {} replicates (0 to {})",
            cfg.replicates,
            cfg.replicates - 1
        )));
    }
    let dir = cfg.replicate_dir(r);
    let mark = replicate_result(&cfg.out, r);
    io::unpublish(&mark)?;
    let rate = ev.scene().search.mutation_rate;
    let res = match cfg.algorithm {
        AlgorithmKind::Afpo => {
            Evolution::new(ev, Afpo { population: cfg.population, mutation_rate: rate }).run(cfg, r, obs)?
        }
        AlgorithmKind::Nsga2 => Evolution::new(ev, nsga2::Nsga2::new(cfg.population, rate)).run(cfg, r, obs)?,
    };
    let scene = ev.scene();
    let objectives = match cfg.algorithm {
        AlgorithmKind::Afpo => Vec::new(),
        AlgorithmKind::Nsga2 => {
            scene.fitness.objectives(scene.ports.case_set()).iter().map(|o| o.text().to_string()).collect()
        }
    };
    let file = ReplicateFile {
        algorithm: cfg.algorithm,
        objectives,
        scene: scene.name.clone(),
        fitness: scene.fitness.kind.name(),
        population: cfg.population,
        generations: cfg.generations,
        replicates: cfg.replicates,
        seed: cfg.seed,
        result: res,
    };
    if file.result.generations < cfg.generations {
        return Ok(file);
    }
    write_best_design(ev, &file.result.best.genome, &dir.join("best.json"))?;
    match cfg.record {
        RecordPolicy::None => {}
        RecordPolicy::Best => {
            let g = Genome::parse(&file.result.best.genome, scene)?;
            crate::recording::record_design(ev, &g, &dir.join("best.mcap"), 1)?;
        }
        RecordPolicy::All => {
            let pop: Vec<Member> = io::read_json(&dir.join("population.json"))?;
            let mut seen = std::collections::BTreeSet::new();
            for (rank, m) in pop.iter().enumerate() {
                if seen.insert(m.genome.clone()) {
                    let g = Genome::parse(&m.genome, scene)?;
                    let path = dir.join("population").join(format!("{:02}-{}.mcap", rank + 1, m.genome));
                    crate::recording::record_design(ev, &g, &path, 1)?;
                }
            }
        }
    }
    io::write_json(&mark, &file)?;
    Ok(file)
}

/// Run every replicate of an evolution, then write `summary.json` (see
/// [`publish_evolution`]); a run stopped early (`stop_after`) writes none
/// and returns its unfinished summary.
pub fn evolve(ev: &Evaluator, cfg: &EvolveConfig, obs: &mut dyn Observer) -> Result<EvolveSummary, Error> {
    io::unpublish(&cfg.out.join("summary.json"))?;
    let mut runs = Vec::new();
    for r in 0..cfg.replicates {
        runs.push(evolve_replicate(ev, cfg, r, obs)?);
    }
    if runs.iter().any(|f| f.result.generations < cfg.generations) {
        return evolution_summary(&cfg.out, &runs);
    }
    publish_evolution(&cfg.out, &runs)
}

/// The summary of a run from its replicates' files, in replicate order,
/// with the manifest of the replicates' data files.
fn evolution_summary(out: &Path, runs: &[ReplicateFile]) -> Result<EvolveSummary, Error> {
    let first = runs.first().ok_or_else(|| Error::Invalid(format!("{}: no replicates", out.display())))?;
    let best = runs
        .iter()
        .map(|f| &f.result.best)
        .max_by(|a, b| a.fitness.total_cmp(&b.fitness))
        .cloned()
        .expect("at least one replicate");
    let ours: Vec<String> = (0..runs.len()).map(|r| format!("replicate-{r}/")).collect();
    let data = |rel: &str| ours.iter().any(|p| rel.starts_with(p)) && !rel.ends_with(".svg") && !rel.ends_with(".png");
    Ok(EvolveSummary {
        scene: first.scene.clone(),
        fitness: first.fitness.clone(),
        algorithm: first.algorithm,
        objectives: first.objectives.clone(),
        population: first.population,
        generations: first.generations,
        seed: first.seed,
        replicates: runs.iter().map(|f| f.result.clone()).collect(),
        best,
        files: io::manifest(out, data)?,
    })
}

/// Write a finished run's `summary.json` (last, the run's completion mark)
/// from its replicates' `result.json` files.
pub fn publish_evolution(out: &Path, runs: &[ReplicateFile]) -> Result<EvolveSummary, Error> {
    let summary = evolution_summary(out, runs)?;
    io::write_json(&out.join("summary.json"), &summary)?;
    Ok(summary)
}

/// Every replicate's `result.json` in a run folder, checked to be of one
/// run and complete: a replicate missing, unfinished or of another run is
/// named.
pub fn read_replicates(out: &Path) -> Result<Vec<ReplicateFile>, Error> {
    let path0 = replicate_result(out, 0);
    let first: ReplicateFile = read_replicate(&path0, out, 0, None)?;
    let n = first.replicates;
    crate::scene::limits::at_most(&format!("{}: replicates", path0.display()), n, crate::scene::limits::REPLICATES)
        .map_err(Error::Invalid)?;
    let mut runs = vec![first];
    for r in 1..n {
        let path = replicate_result(out, r);
        let f = read_replicate(&path, out, r, Some(&runs[0]))?;
        runs.push(f);
    }
    Ok(runs)
}

fn read_replicate(path: &Path, out: &Path, r: usize, like: Option<&ReplicateFile>) -> Result<ReplicateFile, Error> {
    if !path.exists() {
        let how = if path.with_file_name("checkpoint.json").exists() {
            "it has a checkpoint but has not finished: run it again with --resume"
        } else {
            "it has not run"
        };
        let of = like.map(|f| format!(" of {}", f.replicates)).unwrap_or_default();
        return Err(Error::Invalid(format!(
            "{}: missing: replicate {r}{of} of {}: {how}",
            path.display(),
            out.display()
        )));
    }
    let f: ReplicateFile = io::read_json(path)?;
    let bad = |what: String| Error::Invalid(format!("{}: {what}", path.display()));
    if f.result.replicate != r || f.result.dir != replicate_folder(r) {
        return Err(bad(format!("holds replicate {} ({}), not {r}", f.result.replicate, f.result.dir.display())));
    }
    if f.result.generations != f.generations {
        return Err(bad(format!("ran {} of {} generations", f.result.generations, f.generations)));
    }
    if f.replicates == 0 || r >= f.replicates {
        return Err(bad(format!("replicates: {} (replicate {r} is not one of them)", f.replicates)));
    }
    if let Some(a) = like {
        let key = |f: &ReplicateFile| {
            (f.scene.clone(), f.fitness.clone(), f.population, f.generations, f.replicates, f.seed, f.algorithm)
        };
        if key(a) != key(&f) {
            return Err(bad(format!(
                "of another run (scene {}, {}, P = {}, {} generations, {} replicates, seed {}) than replicate-0 \
                 (scene {}, {}, P = {}, {} generations, {} replicates, seed {})",
                f.scene,
                crate::scene::Named::name(f.algorithm),
                f.population,
                f.generations,
                f.replicates,
                f.seed,
                a.scene,
                crate::scene::Named::name(a.algorithm),
                a.population,
                a.generations,
                a.replicates,
                a.seed
            )));
        }
    }
    if f.result.seed != f.seed.wrapping_add(r as u64) {
        return Err(bad(format!("seed {} is not the run's seed {} + {r}", f.result.seed, f.seed)));
    }
    Ok(f)
}

/// A design in full for figures: its evaluation with modes and the output
/// signal of every case.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DesignFile {
    /// The evaluation (with modes).
    pub evaluation: Evaluation,
    /// Masses by particle.
    pub mass: Vec<f64>,
    /// Stiffnesses by particle.
    pub stiffness: Vec<f64>,
    /// Radii by particle.
    pub radius: Vec<f64>,
    /// Box width and height.
    pub lx: f64,
    /// Box height.
    pub ly: f64,
    /// Input particles.
    pub inputs: Vec<usize>,
    /// Bias particles (driven in every case).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bias: Vec<usize>,
    /// Output particle.
    pub output: usize,
    /// Further output particles.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub more_outputs: Vec<usize>,
    /// Output coordinate per step, by case label.
    pub output_signal: BTreeMap<String, Vec<f64>>,
    /// The further outputs' coordinates per step, by case label, in the
    /// order of `more_outputs` (absent with one output, and in files
    /// written before several outputs were drawn).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub more_output_signals: BTreeMap<String, Vec<Vec<f64>>>,
    /// Contrast of the material ("mass" or "stiffness").
    pub contrast: String,
}

/// Evaluate a design once more with modes and signals and write it.
pub fn write_best_design(ev: &Evaluator, genome: &str, path: &Path) -> Result<DesignFile, Error> {
    let g = ev.genome(genome)?;
    let mut e = ev.evaluate(&g, Options { modes: true, keep_traces: true, ..Options::default() })?;
    let traces = e.traces.take().unwrap_or_default();
    let scene = &*ev.scene().with_ports_of(&g);
    let sys = crate::physics::system::System::new(scene, &g);
    let d = DesignFile {
        evaluation: e,
        mass: sys.mass.clone(),
        stiffness: sys.stiffness.clone(),
        radius: sys.radius.clone(),
        lx: sys.boundary.lx,
        ly: sys.boundary.ly,
        inputs: scene.ports.inputs.clone(),
        bias: scene.ports.bias.clone(),
        output: scene.ports.output,
        more_outputs: scene.ports.more_outputs.clone(),
        output_signal: traces.output.into_iter().map(|(c, v)| (c.label().to_string(), v)).collect(),
        more_output_signals: traces.more_outputs.into_iter().map(|(c, v)| (c.label().to_string(), v)).collect(),
        contrast: scene.material.contrast.name(),
    };
    io::write_json(path, &d)?;
    Ok(d)
}
