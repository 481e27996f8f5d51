//! `grainlogic slurm COMMAND ...`: a run as a Slurm array job of its
//! independent tasks and a merge job that waits for them.

use crate::{evolve, paper, random_search};
use anyhow::{Context, Result};
use grainlogic::cluster::slurm::{self, Job, Kind, Options};
use grainlogic::Scene;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

#[derive(clap::Subcommand)]
pub enum Which {
    /// A random search as N shards (`random-search --shard I/N`).
    RandomSearch {
        #[command(flatten)]
        run: random_search::Args,
        /// Shards: array tasks, each evaluating its slice of the samples.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=grainlogic::cluster::MAX_SHARDS as u64))]
        shards: u64,
        #[command(flatten)]
        slurm: SlurmArgs,
    },
    /// An evolution, one task per replicate (`evolve --replicate R`).
    Evolve {
        #[command(flatten)]
        run: evolve::Args,
        #[command(flatten)]
        slurm: SlurmArgs,
    },
    /// The paper's experiments, one task per random search and replicate (`paper --task K`).
    Paper {
        #[command(flatten)]
        run: paper::Args,
        #[command(flatten)]
        slurm: SlurmArgs,
    },
}

/// How the jobs are submitted.
#[derive(clap::Args)]
pub struct SlurmArgs {
    /// Only write the scripts into OUT/slurm/ and print them.
    #[arg(long)]
    dry_run: bool,
    /// The partition to run in.
    #[arg(long)]
    partition: Option<String>,
    /// A task's time limit (sbatch --time, e.g. 02:00:00).
    #[arg(long)]
    time: Option<String>,
    /// At most this many tasks at once (the array's % throttle).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    array_max: Option<u64>,
    /// CPUs per task; each task runs that many threads.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=4096))]
    cpus_per_task: u64,
    /// A further sbatch argument for every job (repeatable), e.g. --sbatch-arg=--mem=2G.
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
    /// Wait for the jobs to end and report how the run ended (non-zero
    /// exit if it did not merge).
    #[arg(long)]
    wait: bool,
}

/// A scene argument as a task on another node needs it: a preset's name,
/// or the file's absolute path.
pub fn scene_arg(scene: &str) -> Result<String> {
    if grainlogic::scene::PRESETS.iter().any(|(n, _)| *n == scene) {
        return Ok(scene.to_string());
    }
    let p = std::fs::canonicalize(scene).with_context(|| format!("--scene {scene}: not a preset, nor a file"))?;
    Ok(p.display().to_string())
}

fn absolute(p: &Path) -> Result<PathBuf> {
    Ok(if p.is_absolute() { p.to_path_buf() } else { std::env::current_dir()?.join(p) })
}

pub fn run(which: Which) -> Result<ExitCode> {
    let (kind, out, tasks, args, s) = match which {
        Which::RandomSearch { run, shards, slurm } => {
            let scene = Scene::load(&run.scene_name())?.scene;
            let out = absolute(&run.out(&scene.name))?;
            let args = run.task_args(&scene, shards as usize, &out)?;
            (Kind::RandomSearch, out, shards as usize, args, slurm)
        }
        Which::Evolve { run, slurm } => {
            let scene = Scene::load(&run.scene_name())?.scene;
            let mut cfg = run.config(&scene)?;
            cfg.out = absolute(&cfg.out)?;
            let args = run.task_args(&cfg, &cfg.out)?;
            (Kind::Evolve, cfg.out.clone(), cfg.replicates, args, slurm)
        }
        Which::Paper { run, slurm } => {
            let out = absolute(run.out())?;
            let args = run.task_args(&out)?;
            (Kind::Paper, out, grainlogic::studies::paper::tasks()?.len(), args, slurm)
        }
    };
    let program = std::env::current_exe().context("the path of this program")?;
    let job = Job {
        kind,
        out,
        tasks,
        program,
        workdir: std::env::current_dir()?,
        task_args: args,
        options: Options {
            partition: s.partition,
            time: s.time,
            array_max: s.array_max.map(|m| m as usize),
            cpus_per_task: s.cpus_per_task as usize,
            sbatch_args: s.sbatch_args,
        },
    };
    if !s.dry_run {
        // Before the scripts are rewritten: a running submission keeps its own.
        slurm::ensure_idle(&job)?;
    }
    let p = slurm::prepare(&job)?;
    let list = |v: &[usize]| if v.is_empty() { "none".to_string() } else { slurm::array_spec(v) };
    println!(
        "{} {}: {} tasks, {} done ({}), {} to run ({})",
        kind.name(),
        job.out.display(),
        tasks,
        p.done.len(),
        list(&p.done),
        p.todo.len(),
        list(&p.todo)
    );
    if p.merged {
        println!("already merged: nothing to submit");
        return Ok(ExitCode::SUCCESS);
    }
    let merge_cmd = format!(
        "sbatch --parsable{} {}",
        if p.array_script.is_some() { " --dependency=afterok:ARRAY_JOB --kill-on-invalid-dep=yes" } else { "" },
        p.merge_script.display()
    );
    if s.dry_run {
        for script in p.array_script.iter().chain([&p.merge_script]) {
            println!("--- {}", script.display());
            print!("{}", std::fs::read_to_string(script)?);
        }
        if let Some(a) = &p.array_script {
            println!("would run: sbatch --parsable {}", a.display());
        }
        println!("would run: {merge_cmd}");
        return Ok(ExitCode::SUCCESS);
    }
    let jobs = slurm::submit(&job, &p)?;
    if let Some(a) = &jobs.array {
        println!("submitted array job {a} (tasks {})", slurm::array_spec(&jobs.tasks));
    }
    if let Some(m) = &jobs.merge {
        match &jobs.array {
            Some(a) => println!("submitted merge job {m} (runs after every task of {a} succeeds)"),
            None => println!("submitted merge job {m}"),
        }
    }
    println!("logs: {}", job.out.join("slurm").join("logs").display());
    if !s.wait {
        return Ok(ExitCode::SUCCESS);
    }
    let o = slurm::wait(&job, &jobs, Duration::from_millis(500))?;
    if o.merged && o.failed.is_empty() {
        println!("merged after {:.1} s: {}", o.seconds, job.out.display());
        return Ok(ExitCode::SUCCESS);
    }
    let mut msg = format!(
        "the run in {} did not merge: merge job {} {}",
        job.out.display(),
        jobs.merge.as_deref().unwrap_or("-"),
        o.merge_state.as_deref().map(|s| format!("ended {s}")).unwrap_or_else(|| "was cancelled or failed".into())
    );
    for (k, log) in &o.failed {
        msg += &format!("\n  task {k} did not finish; its log ends:\n    {}", log.replace('\n', "\n    "));
    }
    msg += "\nfix the cause and run the same command again: it submits only the unfinished tasks";
    anyhow::bail!(msg)
}
