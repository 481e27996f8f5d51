//! `grainlogic random-search`: random genomes evaluated and summarised.

use crate::progress::Bars;
use anyhow::Result;
use grainlogic::cluster::{self, slurm, Shard};
use grainlogic::output::{text, Format};
use grainlogic::scene::limits;
use grainlogic::{Evaluator, Scene};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// A preset name or a scene TOML file.
    #[arg(long, default_value = grainlogic::scene::DEFAULT_PRESET)]
    scene: String,
    /// Number of genomes; default: the scene's `search.samples`.
    #[arg(long)]
    samples: Option<usize>,
    /// Seed of the genomes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Folder for samples.jsonl, summary.json and the histogram.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Evaluate only shard I of N (from 0) into OUT/shards/I/; sample k is
    /// the same in any split. `grainlogic merge OUT` combines the shards.
    #[arg(long, value_name = "I/N", allow_hyphen_values = true)]
    shard: Option<Shard>,
    /// Output format of the summary.
    #[arg(long, value_enum, default_value = "text")]
    format: Format,
}

impl Args {
    /// The scene as given.
    pub fn scene_name(&self) -> String {
        self.scene.clone()
    }

    /// Its output folder.
    pub fn out(&self, scene: &str) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from(format!("out/random-{scene}")))
    }

    /// A task's arguments when the search runs as `shards` tasks into `out`.
    pub fn task_args(&self, scene: &Scene, shards: usize, out: &Path) -> Result<Vec<String>> {
        if self.shard.is_some() {
            anyhow::bail!("--shard: the tasks are the shards; give --shards N instead");
        }
        Ok(vec![
            "random-search".into(),
            "--scene".into(),
            crate::slurm::scene_arg(&self.scene)?,
            "--samples".into(),
            self.samples.unwrap_or(scene.search.samples).to_string(),
            "--seed".into(),
            self.seed.to_string(),
            "--out".into(),
            out.display().to_string(),
            "--shard".into(),
            format!("{}/{shards}", slurm::TASK),
        ])
    }
}

pub fn run(a: Args) -> Result<ExitCode> {
    let ev = Evaluator::new(Scene::load(&a.scene)?);
    let n = a.samples.unwrap_or(ev.scene().search.samples);
    limits::at_most("--samples", n, limits::SAMPLES).map_err(anyhow::Error::msg)?;
    let out = a.out(&ev.scene().name);
    let mut bars = Bars::new();
    if let Some(shard) = a.shard {
        let f = cluster::random_search_shard(&ev, n, a.seed, shard, &out, &mut bars)?;
        bars.finish();
        match a.format {
            Format::Json => println!("{}", serde_json::to_string_pretty(&f)?),
            Format::Text => println!(
                "shard {shard}: samples {}..{} of {} -> {} ({:.1} s); `grainlogic merge {}` when all are done",
                f.start,
                f.end,
                f.total,
                shard.dir(&out).display(),
                f.seconds,
                out.display()
            ),
        }
        return Ok(ExitCode::SUCCESS);
    }
    let (records, summary) = grainlogic::search::random_search(&ev, n, a.seed, &mut bars);
    bars.finish();
    let summary = grainlogic::studies::figures::write_random_search(&out, &records, &summary)?;
    match a.format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&summary)?),
        Format::Text => print!("{}", text::random_search(&summary, &out)),
    }
    Ok(ExitCode::SUCCESS)
}
