//! `grainlogic paper`: the paper's five experiments.

use crate::progress::Bars;
use anyhow::Result;
use grainlogic::studies::paper::{self, PaperConfig};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// Output folder.
    #[arg(long, default_value = "out/paper")]
    out: PathBuf,
    /// A scaled-down run for a smoke test.
    #[arg(long)]
    quick: bool,
    /// Base seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Continue evolutions from their checkpoints.
    #[arg(long)]
    resume: bool,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let cfg = PaperConfig { out: a.out, quick: a.quick, seed: a.seed, resume: a.resume };
    let mut bars = Bars::new();
    let results = paper::run(&cfg, &mut bars)?;
    bars.finish();
    print!("{}", paper::summary_lines(&results));
    println!("results: {}", paper::results_path(&cfg.out).display());
    Ok(ExitCode::SUCCESS)
}
