//! The `grainlogic` command line: parses arguments, calls the library,
//! prints. Each command lives in a file of its own, with its flags; `run`
//! only dispatches.

mod analyse;
mod bench;
mod evaluate;
mod evolve;
mod merge;
mod paper;
mod progress;
mod random_search;
mod replay;
mod report;
mod rescore;
mod scene;
mod slurm;

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// mimalloc rather than the system allocator: the Rerun stream encodes
/// every chunk in fresh buffers, which glibc maps and unmaps anew each time.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(name = "grainlogic", version, about = "Evolve acoustic logic gates in simulated granular metamaterials")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate one genome in a scene.
    Evaluate(evaluate::Args),
    /// Show an archived recording in Rerun, with no simulation.
    Replay(replay::Args),
    /// Recompute gains, fitness and band gap from recordings alone (no simulation).
    Analyse(analyse::Args),
    /// Rank recordings under a new fitness expression.
    Rescore(rescore::Args),
    /// Random search: evaluate random genomes and summarise their fitness.
    RandomSearch(random_search::Args),
    /// Evolve designs with AFPO (the main job).
    Evolve(evolve::Args),
    /// Reproduce the paper's five experiments and write results.md.
    Paper(paper::Args),
    /// Combine a run's shards, replicates or parts into its files.
    Merge(merge::Args),
    /// Run a random search, an evolution or the paper on a Slurm cluster.
    Slurm {
        #[command(subcommand)]
        which: slurm::Which,
    },
    /// Redraw a run's figures (SVG and PNG) from its files alone.
    Report(report::Args),
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        which: bench::Which,
    },
    /// List or show the embedded scenes.
    Scene {
        #[command(subcommand)]
        action: scene::Action,
    },
}

fn main() -> ExitCode {
    // Output piped into a reader that stops early (`| head`) ends the
    // process quietly, as for other command-line tools, instead of a panic
    // on the next print.
    #[cfg(unix)]
    // SAFETY: restoring the default action of SIGPIPE before any thread or
    // output exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    match run() {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err}");
            for cause in err.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::from(2)
        }
    }
}

fn run() -> Result<ExitCode> {
    // Without a command: the main job, `grainlogic evolve` with its defaults.
    let command = match Cli::parse().command {
        Some(c) => c,
        None => Command::Evolve(evolve::Args::default_job()),
    };
    match command {
        Command::Evaluate(a) => evaluate::run(a),
        Command::Replay(a) => replay::run(a),
        Command::Analyse(a) => analyse::run(a),
        Command::Rescore(a) => rescore::run(a),
        Command::RandomSearch(a) => random_search::run(a),
        Command::Evolve(a) => evolve::run(a),
        Command::Paper(a) => paper::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Slurm { which } => slurm::run(which),
        Command::Report(a) => report::run(a),
        Command::Bench { which } => bench::run(which),
        Command::Scene { action } => scene::run(action),
    }
}
