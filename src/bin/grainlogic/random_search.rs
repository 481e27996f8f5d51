//! `grainlogic random-search`: random genomes evaluated and summarised.

use crate::progress::Bars;
use anyhow::Result;
use grainlogic::output::{text, Format};
use grainlogic::scene::limits;
use grainlogic::{Evaluator, Scene};
use std::path::PathBuf;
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
    /// Output format of the summary.
    #[arg(long, value_enum, default_value = "text")]
    format: Format,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let ev = Evaluator::new(Scene::load(&a.scene)?);
    let n = a.samples.unwrap_or(ev.scene().search.samples);
    limits::at_most("--samples", n, limits::SAMPLES).map_err(anyhow::Error::msg)?;
    let mut bars = Bars::new();
    let (records, summary) = grainlogic::search::random_search(&ev, n, a.seed, &mut bars);
    bars.finish();
    let out = a.out.unwrap_or_else(|| PathBuf::from(format!("out/random-{}", ev.scene().name)));
    let summary = grainlogic::studies::figures::write_random_search(&out, &records, &summary)?;
    match a.format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&summary)?),
        Format::Text => print!("{}", text::random_search(&summary, &out)),
    }
    Ok(ExitCode::SUCCESS)
}
