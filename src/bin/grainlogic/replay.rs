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
    #[command(flatten)]
    view: ViewFlags,
}

/// How an evaluation is drawn in Rerun.
#[derive(clap::Args)]
pub struct ViewFlags {
    /// Log every K-th step to Rerun (default: about 30 frames per drive period).
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
    pub rerun_every: Option<u64>,
    /// Draw the disks' displacements from their relaxed positions M times
    /// enlarged, so that the motion can be seen (1 to 1000; default 1).
    /// Contacts and the response are computed from the true positions.
    #[arg(long, value_name = "M", allow_hyphen_values = true)]
    pub rerun_magnify: Option<f64>,
}

impl ViewFlags {
    /// The checked options.
    pub fn options(&self) -> Result<viewer::ViewOptions> {
        Ok(viewer::ViewOptions::new(self.rerun_every, self.rerun_magnify)?)
    }
}

pub fn run(a: Args) -> Result<ExitCode> {
    let target = Target::parse(&a.rerun)?;
    let options = a.view.options()?;
    let rec = Recording::read(&a.file)?;
    let cases = viewer::show(&target, rec, options)?;
    eprintln!("replayed {} ({cases} cases, no simulation)", a.file.display());
    Ok(ExitCode::SUCCESS)
}
