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
    /// Run part K alone (from 0: each experiment's random search, then its
    /// replicates); `grainlogic merge OUT` writes results.md when all are done.
    #[arg(long, value_name = "K")]
    task: Option<usize>,
}

impl Args {
    /// Its output folder.
    pub fn out(&self) -> &std::path::Path {
        &self.out
    }

    /// A task's arguments when the parts run as tasks into `out`: each
    /// resumes from its checkpoint if it has one.
    pub fn task_args(&self, out: &std::path::Path) -> Result<Vec<String>> {
        if self.task.is_some() {
            anyhow::bail!("--task: the tasks are the paper's parts, all of them submitted");
        }
        let mut v: Vec<String> = vec!["paper".into(), "--out".into(), out.display().to_string()];
        v.extend(["--seed".into(), self.seed.to_string()]);
        if self.quick {
            v.push("--quick".into());
        }
        v.extend(["--task".into(), grainlogic::cluster::slurm::TASK.into(), "--resume".into()]);
        Ok(v)
    }
}

pub fn run(a: Args) -> Result<ExitCode> {
    let cfg = PaperConfig { out: a.out, quick: a.quick, seed: a.seed, resume: a.resume };
    let mut bars = Bars::new();
    if let Some(k) = a.task {
        paper::run_task(&cfg, k, &mut bars)?;
        bars.finish();
        let n = paper::tasks()?.len();
        println!(
            "part {k} of {n} done in {}; `grainlogic merge {}` when all are",
            cfg.out.display(),
            cfg.out.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let results = paper::run(&cfg, &mut bars)?;
    bars.finish();
    print!("{}", paper::summary_lines(&results));
    println!("results: {}", paper::results_path(&cfg.out).display());
    Ok(ExitCode::SUCCESS)
}
