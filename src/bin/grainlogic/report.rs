//! `grainlogic report`: a run's figures redrawn from its files.

use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// A random-search, evolve or paper folder.
    run_dir: PathBuf,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let files = grainlogic::studies::figures::report(&a.run_dir)?;
    for f in &files {
        println!("{}", f.display());
    }
    eprintln!("{} figure files written", files.len());
    Ok(ExitCode::SUCCESS)
}
