//! The `grainlogic` command line: parses arguments, calls the library, prints.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use grainlogic::{Evaluator, Genome, Options, Scene};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "grainlogic", version, about = "Evolve acoustic logic gates in simulated granular metamaterials")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    Text,
    Json,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate one genome in a scene.
    Evaluate {
        /// A preset name or a scene TOML file.
        #[arg(long, default_value = grainlogic::scene::DEFAULT_PRESET)]
        scene: String,
        /// 0/1 per particle; default: the scene's example genome.
        #[arg(long)]
        genome: Option<String>,
        /// Compute the modes and band gap even if the fitness does not read them.
        #[arg(long)]
        modes: bool,
        /// Also run from the relaxed packing moved by EPS and report the
        /// largest relative change of a gain.
        #[arg(long, value_name = "EPS")]
        twin: Option<f64>,
        /// Output format.
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        which: BenchWhich,
    },
    /// List or show the embedded scenes.
    Scene {
        #[command(subcommand)]
        action: SceneAction,
    },
}

#[derive(Subcommand)]
enum BenchWhich {
    /// Evaluations per second for each preset, on one thread and on all threads.
    Throughput {
        /// Evaluations per measurement (band-gap scenes use 20 times as many).
        #[arg(long, default_value_t = 200)]
        evaluations: usize,
        /// Seed of the random genomes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output format.
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
    },
}

#[derive(Subcommand)]
enum SceneAction {
    /// List the presets.
    List,
    /// Print a preset (or scene file) as TOML that can be passed back with --scene.
    Show {
        /// Preset name or file.
        name: String,
    },
}

fn main() -> ExitCode {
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
    let cli = Cli::parse();
    match cli.command {
        None => evaluate(grainlogic::scene::DEFAULT_PRESET, None, false, None, Format::Text),
        Some(Command::Evaluate { scene, genome, modes, twin, format }) => {
            evaluate(&scene, genome.as_deref(), modes, twin, format)
        }
        Some(Command::Bench { which }) => match which {
            BenchWhich::Throughput { evaluations, seed, format } => {
                let rows = grainlogic::bench::throughput_presets(evaluations, seed)?;
                match format {
                    Format::Json => println!("{}", serde_json::to_string_pretty(&rows)?),
                    Format::Text => {
                        println!(
                            "{:<15} {:>8} {:>12} {:>14} {:>16}",
                            "scene", "steps", "ms/eval (1)", "evals/s (1)", "evals/s (all)"
                        );
                        for r in &rows {
                            println!(
                                "{:<15} {:>8} {:>12.3} {:>14.1} {:>11.1} ({} threads)",
                                r.scene,
                                r.steps_per_eval,
                                r.ms_per_eval_1_thread,
                                r.evals_per_s_1_thread,
                                r.evals_per_s_all_threads,
                                r.threads
                            );
                        }
                    }
                }
                Ok(ExitCode::SUCCESS)
            }
        },
        Some(Command::Scene { action }) => {
            match action {
                SceneAction::List => {
                    for (name, text) in grainlogic::scene::PRESETS {
                        let s = Scene::from_toml(text, name)?;
                        println!("{name:<15} {}", s.description);
                    }
                }
                SceneAction::Show { name } => {
                    let loaded = Scene::load(&name)?;
                    print!("{}", loaded.scene.to_toml());
                }
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn evaluate(scene: &str, genome: Option<&str>, modes: bool, twin: Option<f64>, format: Format) -> Result<ExitCode> {
    let loaded = Scene::load(scene)?;
    let ev = Evaluator::new(loaded);
    let genome = match genome {
        Some(g) => ev.genome(g)?,
        None => Genome::example(ev.scene()),
    };
    let opts = Options { modes, twin, ..Options::default() };
    let e = ev.evaluate(&genome, opts).with_context(|| format!("evaluating {genome} in {}", ev.loaded.origin))?;
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&e)?),
        Format::Text => print!("{}", grainlogic::report::evaluation_text(&e)),
    }
    Ok(ExitCode::SUCCESS)
}
