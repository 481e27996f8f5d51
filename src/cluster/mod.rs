//! Work beyond one process: a random search or the accuracy grid split into
//! shards, an evolution's replicates and the paper's parts run as separate
//! tasks (Slurm array tasks, see [`slurm`]), and [`merge`], which combines
//! their files into exactly what one process writes.
//!
//! A task's output is published like every run's: its data files first, its
//! completion mark (`shard.json`, a replicate's `result.json`) last, so a
//! task killed part-way leaves no mark and is found incomplete.

pub mod accuracy;
pub mod merge;
pub mod slurm;

use crate::error::Error;
use crate::evaluate::Evaluator;
use crate::io;
use crate::scene::Named;
use crate::search::{self, Observer, Record};
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Instant;

/// Most shards a run may be split into.
pub const MAX_SHARDS: usize = 1_000_000;

/// Shard `index` of `count` (`--shard I/N`, `0 <= I < N`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, from 0.
    pub index: usize,
    /// Shards in all.
    pub count: usize,
}

impl FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Shard, String> {
        let bad = || format!("{s:?} is not a shard I/N (0 <= I < N <= {MAX_SHARDS}, for example 0/4)");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (i.parse().map_err(|_| bad())?, n.parse().map_err(|_| bad())?);
        if count == 0 || index >= count || count > MAX_SHARDS {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// This shard's items of `total`: contiguous, in order, the shards'
    /// ranges covering `0..total` once.
    pub fn range(&self, total: usize) -> Range<usize> {
        let at = |i: usize| ((total as u128 * i as u128) / self.count as u128) as usize;
        at(self.index)..at(self.index + 1)
    }

    /// This shard's folder in a run folder.
    pub fn dir(&self, out: &Path) -> PathBuf {
        out.join("shards").join(self.index.to_string())
    }
}

/// A shard's `shard.json`: what it is part of and the digest of its data,
/// written last in its folder (the shard's completion mark).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardFile {
    /// What was split: `random-search` or `accuracy`.
    pub kind: String,
    /// Scene name.
    pub scene: String,
    /// The scene as TOML, so that `merge` needs nothing but the folder.
    pub scene_toml: String,
    /// Fitness name.
    pub fitness: String,
    /// Seed of the run.
    pub seed: u64,
    /// Items of the whole run (samples, or genomes of the accuracy grid).
    pub total: usize,
    /// This shard.
    pub shard: usize,
    /// Shards in all.
    pub shards: usize,
    /// First item of this shard.
    pub start: usize,
    /// One past its last item.
    pub end: usize,
    /// The digest of its data file.
    pub digest: String,
    /// Wall time (seconds).
    pub seconds: f64,
}

impl ShardFile {
    /// The file of `shard` of a run of `kind` in `scene` over `total`
    /// items from `seed`, begun at `t0`; its digest is filled in when it is
    /// published.
    pub fn new(kind: &str, scene: &crate::Scene, seed: u64, total: usize, shard: Shard, t0: Instant) -> ShardFile {
        let range = shard.range(total);
        ShardFile {
            kind: kind.into(),
            scene: scene.name.clone(),
            scene_toml: scene.to_toml(),
            fitness: scene.fitness.kind.name(),
            seed,
            total,
            shard: shard.index,
            shards: shard.count,
            start: range.start,
            end: range.end,
            digest: String::new(),
            seconds: t0.elapsed().as_secs_f64(),
        }
    }

    /// The shard it names.
    pub fn of(&self) -> Shard {
        Shard { index: self.shard, count: self.shards }
    }
}

/// The data file of a shard of `kind`.
pub fn data_file(kind: &str) -> &'static str {
    if kind == "accuracy" {
        "runs.json"
    } else {
        "samples.jsonl"
    }
}

/// Shard `shard`'s `shard.json` and data in the run folder `out`, checked:
/// finished, the shard it says, its data unchanged since, and (given `like`,
/// a shard file of the run and its path) of the same run.
pub fn read_shard(out: &Path, shard: Shard, like: Option<(&ShardFile, &Path)>) -> Result<(ShardFile, Vec<u8>), Error> {
    let (i, n) = (shard.index, shard.count);
    let dir = shard.dir(out);
    let path = dir.join("shard.json");
    if !path.exists() {
        return Err(Error::Invalid(format!(
            "{}: missing: shard {i} of {n} has not finished{}",
            path.display(),
            if dir.is_dir() { " (its folder holds a part-written run)" } else { "" }
        )));
    }
    let f: ShardFile = io::read_json(&path)?;
    let bad = |what: String| Error::Invalid(format!("{}: {what}", path.display()));
    if let Some((like, first)) = like {
        let key = |f: &ShardFile| {
            (f.kind.clone(), f.scene.clone(), f.scene_toml.clone(), f.fitness.clone(), f.seed, f.total, f.shards)
        };
        if key(&f) != key(like) {
            return Err(bad(format!(
                "of another run ({} of scene {}, seed {}, {} items in {} shards) than {} ({} of scene {}, seed {}, \
                 {} items in {} shards)",
                f.kind,
                f.scene,
                f.seed,
                f.total,
                f.shards,
                first.display(),
                like.kind,
                like.scene,
                like.seed,
                like.total,
                like.shards
            )));
        }
    }
    let want = shard.range(f.total);
    if f.of() != shard || (f.start..f.end) != want {
        return Err(bad(format!(
            "shard {} of {} holding items {}..{}, where shard {i} of {n} holds {}..{}",
            f.shard, f.shards, f.start, f.end, want.start, want.end
        )));
    }
    let data_path = dir.join(data_file(&f.kind));
    let data = std::fs::read(&data_path).map_err(|e| Error::Io { path: data_path.display().to_string(), source: e })?;
    if io::digest(&data) != f.digest {
        return Err(Error::Invalid(format!(
            "{}: not the data {} was written with (digest {} against {}): run shard {i} again",
            data_path.display(),
            path.display(),
            io::digest(&data),
            f.digest
        )));
    }
    Ok((f, data))
}

/// Write a shard's data file, then its `shard.json`.
pub(crate) fn publish_shard(out: &Path, mut file: ShardFile, data: &[u8]) -> Result<ShardFile, Error> {
    let dir = file.of().dir(out);
    io::write_atomic(&dir.join(data_file(&file.kind)), data)?;
    file.digest = io::digest(data);
    io::write_json(&dir.join("shard.json"), &file)?;
    Ok(file)
}

/// Shard `shard` of a random search of `samples` genomes from `seed`, into
/// `out/shards/I/` (`samples.jsonl`, then `shard.json`). The samples are
/// those the whole search draws at the same indices.
pub fn random_search_shard(
    ev: &Evaluator,
    samples: usize,
    seed: u64,
    shard: Shard,
    out: &Path,
    obs: &mut dyn Observer,
) -> Result<ShardFile, Error> {
    let t0 = Instant::now();
    let dir = shard.dir(out);
    io::unpublish(&dir.join("shard.json"))?;
    let records: Vec<Record> = search::random_samples(ev, seed, shard.range(samples), obs);
    let file = ShardFile::new("random-search", ev.scene(), seed, samples, shard, t0);
    publish_shard(out, file, io::jsonl(&records).as_bytes())
}
