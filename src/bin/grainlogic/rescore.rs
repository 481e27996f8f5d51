//! `grainlogic rescore`: recordings ranked under a new fitness expression.

use anyhow::Result;
use grainlogic::output::{text, TableFormat};
use grainlogic::recording::analyse;
use grainlogic::recording::rescore::{self, FitnessExpr};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// Recordings, or folders searched for *.mcap.
    #[arg(required = true)]
    paths: Vec<PathBuf>,
    /// Expression over G11, G10, G01, band_gap, gap_low, gap_high and gain(case, omega[, output]).
    #[arg(long)]
    fitness: String,
    /// Show the best K.
    #[arg(long)]
    top: Option<usize>,
    /// Output format.
    #[arg(long, value_enum, default_value = "table")]
    format: TableFormat,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let expr = FitnessExpr::parse(&a.fitness)?;
    let files = analyse::recordings_in(&a.paths)?;
    let (mut rows, bad) = rescore::rescore(&files, &expr);
    for b in &bad {
        eprintln!("skipped: {b}");
    }
    if let Some(k) = a.top {
        rows.truncate(k);
    }
    match a.format {
        TableFormat::Json => println!("{}", serde_json::to_string_pretty(&rows)?),
        TableFormat::Csv => print!("{}", text::rescore_csv(&rows)),
        TableFormat::Table => print!("{}", text::rescore_table(&rows, files.len() - bad.len(), &a.fitness)),
    }
    if !bad.is_empty() && rows.is_empty() {
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}
