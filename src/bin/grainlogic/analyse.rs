//! `grainlogic analyse`: gains, fitness and band gap from recordings alone.

use anyhow::{Context, Result};
use grainlogic::output::{text, Format};
use grainlogic::recording::analyse::{self, AnalyseOptions};
use grainlogic::recording::Recording;
use grainlogic::scene::Estimator;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// Recordings, or folders searched (recursively) for `.mcap` files.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Measure the output at this angular frequency instead of the drive's.
    #[arg(long, allow_hyphen_values = true)]
    omega: Option<f64>,
    /// Estimator (default: the recording's).
    #[arg(long, value_enum)]
    estimator: Option<Estimator>,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    format: Format,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let opts = AnalyseOptions { omega: a.omega, estimator: a.estimator };
    let files = analyse::recordings_in(&a.files)?;
    let mut out = Vec::new();
    for f in &files {
        let rec = Recording::read_signals(f)?;
        let e = analyse::analyse(&rec, opts).with_context(|| format!("analysing {}", f.display()))?;
        match a.format {
            Format::Text => {
                println!("== {}", f.display());
                print!("{}", text::evaluation_named(&e, &analyse::objective_names(&rec)));
            }
            Format::Json => out.push(e),
        }
    }
    if a.format == Format::Json {
        if out.len() == 1 {
            println!("{}", serde_json::to_string_pretty(&out[0])?);
        } else {
            println!("{}", serde_json::to_string_pretty(&out)?);
        }
    }
    Ok(ExitCode::SUCCESS)
}
