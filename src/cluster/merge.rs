//! `grainlogic merge DIR`: the files of a run's tasks combined into what
//! the run writes in one process. Shards of a random search become its
//! `samples.jsonl`, histogram and `summary.json`; shards of the accuracy
//! grid its report; replicates of an evolution its `summary.json`; the
//! paper's parts its `results.md` and `results.json`. A task missing,
//! half-written or of another run is named, never skipped.

use super::{Shard, ShardFile};
use crate::error::Error;
use crate::io;
use crate::search::{self, EvolveSummary, RandomSummary, Record};
use crate::studies::{accuracy, figures, paper};
use std::path::Path;

/// What a merge wrote.
#[derive(Debug, Clone)]
pub enum Merged {
    /// A random search's summary.
    RandomSearch(RandomSummary),
    /// The accuracy report.
    Accuracy(Box<accuracy::Report>),
    /// An evolution's summary.
    Evolve(EvolveSummary),
    /// The paper's experiments.
    Paper(Vec<paper::ExperimentResult>),
}

/// Merge the tasks of the run in `out`, whatever kind it is.
pub fn merge(out: &Path) -> Result<Merged, Error> {
    if !out.is_dir() {
        return Err(Error::Invalid(format!("{}: not a folder", out.display())));
    }
    if out.join("shards").is_dir() {
        let shards = read_shards(out)?;
        return if shards[0].0.kind == "accuracy" {
            Ok(Merged::Accuracy(Box::new(super::accuracy::merge(out, &shards)?)))
        } else {
            Ok(Merged::RandomSearch(merge_random_search(out, &shards)?))
        };
    }
    if out.join(paper::TASKS_FILE).exists() {
        return Ok(Merged::Paper(paper::publish(out)?));
    }
    if out.join(search::replicate_folder(0)).is_dir() {
        io::unpublish(&out.join("summary.json"))?;
        let runs = search::read_replicates(out)?;
        return Ok(Merged::Evolve(search::publish_evolution(out, &runs)?));
    }
    Err(Error::Invalid(format!(
        "{}: nothing to merge (expected shards/ of a random search or of `bench accuracy`, replicate-*/ of an \
         evolution, or the parts of a `paper` run)",
        out.display()
    )))
}

/// Every shard of the split run in `out`, in order, each with its data,
/// checked to be finished, unchanged since and of one run.
pub fn read_shards(out: &Path) -> Result<Vec<(ShardFile, Vec<u8>)>, Error> {
    let root = out.join("shards");
    let mut found: Vec<usize> = Vec::new();
    for e in std::fs::read_dir(&root).map_err(|e| Error::Io { path: root.display().to_string(), source: e })? {
        let e = e.map_err(|e| Error::Io { path: root.display().to_string(), source: e })?;
        if let Some(i) = e.file_name().to_str().and_then(|n| n.parse::<usize>().ok()) {
            found.push(i);
        }
    }
    found.sort_unstable();
    // The split is read off the first shard that finished.
    let first = found
        .iter()
        .map(|&i| root.join(i.to_string()).join("shard.json"))
        .find(|p| p.exists())
        .ok_or_else(|| Error::Invalid(format!("{}: no shard has finished (no shard.json)", root.display())))?;
    let like: ShardFile = io::read_json(&first)?;
    let n = like.shards;
    let most = crate::scene::limits::SAMPLES;
    if n == 0 || n > super::MAX_SHARDS || like.total > most || like.start > like.end || like.end > like.total {
        return Err(Error::Invalid(format!(
            "{}: shards {n}, items {}..{} of {}",
            first.display(),
            like.start,
            like.end,
            like.total
        )));
    }
    if let Some(&extra) = found.iter().find(|&&i| i >= n) {
        return Err(Error::Invalid(format!(
            "{}: a shard of another split (the run has {n} shards, 0 to {}); remove it or merge elsewhere",
            root.join(extra.to_string()).display(),
            n - 1
        )));
    }
    let mut shards = Vec::with_capacity(n.min(found.len()));
    for i in 0..n {
        let (f, data) = super::read_shard(out, Shard { index: i, count: n }, Some((&like, &first)))?;
        shards.push((f, data));
    }
    Ok(shards)
}

/// The shards of a random search merged into its files (as
/// [`figures::write_random_search`] writes them for a whole search).
fn merge_random_search(out: &Path, shards: &[(ShardFile, Vec<u8>)]) -> Result<RandomSummary, Error> {
    let like = &shards[0].0;
    if like.kind != "random-search" {
        return Err(Error::Invalid(format!("{}: shards of {:?}, which merge does not know", out.display(), like.kind)));
    }
    let scene = crate::scene::Scene::from_toml(&like.scene_toml, &format!("{}/shards/0/shard.json", out.display()))?;
    io::unpublish(&out.join("summary.json"))?;
    let mut records: Vec<Record> = Vec::with_capacity(like.total.min(crate::scene::limits::SAMPLES));
    let mut seconds = 0.0;
    for (f, data) in shards {
        let path = f.of().dir(out).join("samples.jsonl");
        let text =
            std::str::from_utf8(data).map_err(|_| Error::Invalid(format!("{}: not UTF-8 text", path.display())))?;
        let part: Vec<Record> = io::parse_jsonl(text, &path)?;
        if part.len() != f.end - f.start {
            return Err(Error::Invalid(format!(
                "{}: {} samples, where shard {} holds {}",
                path.display(),
                part.len(),
                f.shard,
                f.end - f.start
            )));
        }
        // Sample k is the search's k-th genome, whoever evaluated it.
        for (k, r) in part.iter().enumerate() {
            let want = search::sample_genome(&scene, like.seed, f.start + k).to_string();
            if r.genome != want {
                return Err(Error::Invalid(format!(
                    "{}: line {}: genome {:?}, where sample {} of seed {} is {want}",
                    path.display(),
                    k + 1,
                    r.genome,
                    f.start + k,
                    like.seed
                )));
            }
        }
        records.extend(part);
        seconds += f.seconds;
    }
    let summary = search::summarize(&like.scene, &like.fitness, like.seed, &records, seconds);
    figures::write_random_search(out, &records, &summary)
}
