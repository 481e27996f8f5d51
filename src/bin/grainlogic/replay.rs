//! `grainlogic replay`: an archived evaluation shown in Rerun.

use anyhow::Result;
use grainlogic::recording::Recording;
use grainlogic::viewer::{self, Target};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The recording.
    file: PathBuf,
    /// save:FILE.rrd, spawn, connect or connect:URL.
    #[arg(long, value_name = "TARGET")]
    rerun: String,
    /// Log every K-th step (default: about 30 frames per drive period).
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
    rerun_every: Option<u64>,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let target = Target::parse(&a.rerun)?;
    let rec = Recording::read(&a.file)?;
    let cases = viewer::show(&target, rec, a.rerun_every)?;
    eprintln!("replayed {} ({cases} cases, no simulation)", a.file.display());
    Ok(ExitCode::SUCCESS)
}
