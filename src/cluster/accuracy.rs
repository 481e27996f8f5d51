//! `bench accuracy --shard I/N`: the accuracy study's runs (the reference
//! and each grid row) split into shards, and their merge into the report
//! the whole study writes.

use super::{Shard, ShardFile};
use crate::error::Error;
use crate::io;
use crate::scene::LoadedScene;
use crate::studies::accuracy::{self, Report, RunOutcome};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// What a shard of the study writes (`runs.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ShardRuns {
    /// The genomes compared (the same in every shard).
    pub genomes: Vec<String>,
    /// The shard's runs, in plan order.
    pub runs: Vec<RunOutcome>,
}

/// Shard `shard` of the study's runs into `out/shards/I/`.
pub fn shard(
    base: &LoadedScene,
    count: usize,
    seed: u64,
    shard: Shard,
    out: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<ShardFile, Error> {
    let t0 = Instant::now();
    io::unpublish(&shard.dir(out).join("shard.json"))?;
    let plan = accuracy::plan(base, count, seed)?;
    let range = shard.range(plan.runs.len());
    let mut runs = Vec::with_capacity(range.len());
    for k in range.clone() {
        progress(&plan.runs[k].0.label);
        runs.push(accuracy::run_one(base, &plan, k)?);
    }
    let data = ShardRuns { genomes: plan.genomes.iter().map(|g| g.to_string()).collect(), runs };
    let file = ShardFile::new("accuracy", &base.scene, seed, plan.runs.len(), shard, t0);
    let json = serde_json::to_vec_pretty(&data).expect("serializable");
    super::publish_shard(out, file, &json)
}

/// The study's shards merged into its report, written into `out` as
/// [`write`] writes it.
pub fn merge(out: &Path, shards: &[(ShardFile, Vec<u8>)]) -> Result<Report, Error> {
    let like = &shards[0].0;
    let origin = format!("{}/shards/0/shard.json", out.display());
    let scene = crate::scene::Scene::from_toml(&like.scene_toml, &origin)?;
    let base = LoadedScene { scene, source: like.scene_toml.clone(), preset: None, origin: origin.clone() };
    let mut outcomes = Vec::with_capacity(like.total.min(1024));
    let mut genomes: Option<Vec<String>> = None;
    for (f, data) in shards {
        let path = f.of().dir(out).join("runs.json");
        let part: ShardRuns = serde_json::from_slice(data)
            .map_err(|e| Error::Invalid(format!("{}: not the expected JSON: {e}", path.display())))?;
        if part.runs.len() != f.end - f.start {
            return Err(Error::Invalid(format!(
                "{}: {} runs, where shard {} holds {}",
                path.display(),
                part.runs.len(),
                f.shard,
                f.end - f.start
            )));
        }
        if genomes.get_or_insert_with(|| part.genomes.clone()) != &part.genomes {
            return Err(Error::Invalid(format!("{}: compares other genomes than shard 0", path.display())));
        }
        outcomes.extend(part.runs);
    }
    let genomes = genomes.unwrap_or_default();
    crate::scene::limits::at_most(&format!("{origin}: genomes"), genomes.len(), 100_000).map_err(Error::Invalid)?;
    let plan = accuracy::plan(&base, genomes.len().max(1), like.seed)?;
    let want: Vec<String> = plan.genomes.iter().map(|g| g.to_string()).collect();
    if want != genomes || plan.runs.len() != like.total {
        return Err(Error::Invalid(format!(
            "{origin}: not the runs of this study's plan for {} genomes of seed {} ({} runs, {} in the shards)",
            genomes.len(),
            like.seed,
            plan.runs.len(),
            like.total
        )));
    }
    for (k, (o, (s, _))) in outcomes.iter().zip(&plan.runs).enumerate() {
        if o.label != s.label || o.gains.len() != want.len() || o.fitness.len() != want.len() {
            return Err(Error::Invalid(format!(
                "{}: run {k} is {:?} with {} genomes, where the plan has {:?} with {}",
                out.join("shards").display(),
                o.label,
                o.gains.len(),
                s.label,
                want.len()
            )));
        }
    }
    let report = accuracy::assemble(&base, &plan, like.seed, outcomes)?;
    accuracy::write(out, &report)?;
    Ok(report)
}
