//! `grainlogic merge DIR`: a run's tasks combined into its files.

use anyhow::Result;
use grainlogic::cluster::merge::{self, Merged};
use grainlogic::output::{text, Format};
use grainlogic::studies::{accuracy, paper};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The run's folder: shards/ of a random search or of `bench accuracy`,
    /// replicate-*/ of an evolution, or the parts of a `paper` run.
    dir: PathBuf,
    /// Output format of the merged summary.
    #[arg(long, value_enum, default_value = "text")]
    format: Format,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let merged = merge::merge(&a.dir)?;
    if a.format == Format::Json {
        let json = match &merged {
            Merged::RandomSearch(s) => serde_json::to_string_pretty(s)?,
            Merged::Accuracy(r) => serde_json::to_string_pretty(r)?,
            Merged::Evolve(s) => serde_json::to_string_pretty(s)?,
            Merged::Paper(r) => serde_json::to_string_pretty(r)?,
        };
        println!("{json}");
        return Ok(ExitCode::SUCCESS);
    }
    match &merged {
        Merged::RandomSearch(s) => print!("{}", text::random_search(s, &a.dir)),
        Merged::Accuracy(r) => print!("{}", accuracy::table(r)),
        Merged::Evolve(s) => print!("{}", text::evolution(s, &a.dir)),
        Merged::Paper(r) => {
            print!("{}", paper::summary_lines(r));
            println!("results: {}", paper::results_path(&a.dir).display());
        }
    }
    Ok(ExitCode::SUCCESS)
}
