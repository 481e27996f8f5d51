//! `grainlogic evolve`: AFPO (the main job) or NSGA-II.

use crate::progress::{Bars, ViewerObserver};
use anyhow::Result;
use clap::Parser;
use grainlogic::output::{text, Format};
use grainlogic::scene::limits;
use grainlogic::scene::Named;
use grainlogic::search::{AlgorithmKind, EvolveConfig, RecordPolicy};
use grainlogic::viewer::{Target, Viewer};
use grainlogic::{Evaluator, Scene};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// A preset name or a scene TOML file.
    #[arg(long, default_value = grainlogic::scene::DEFAULT_PRESET)]
    scene: String,
    /// Population size; default: the scene's `search.population`.
    #[arg(long)]
    population: Option<usize>,
    /// Generations; default: the scene's `search.generations`.
    #[arg(long)]
    generations: Option<usize>,
    /// Independent replicates; default: the scene's `search.replicates`.
    #[arg(long)]
    replicates: Option<usize>,
    /// Seed; replicate r uses seed + r.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The search: AFPO on the scene's fitness (as the paper), or NSGA-II
    /// on the scene's objectives (`fitness.objectives`).
    #[arg(long, value_enum, default_value = "afpo")]
    algorithm: AlgorithmKind,
    /// Output folder; default: out/evolve-SCENE.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Which designs to archive as MCAP recordings: none, each replicate's
    /// best (replicate-r/best.mcap), or all of each final population.
    #[arg(long, value_enum, default_value = "none")]
    record: RecordPolicy,
    /// Continue from the checkpoints in the output folder.
    #[arg(long)]
    resume: bool,
    /// Run replicate R alone (seed + R) into OUT/replicate-R/;
    /// `grainlogic merge OUT` writes the summary when all are done.
    #[arg(long, value_name = "R")]
    replicate: Option<usize>,
    /// Stop after this many generations in this process (the checkpoint
    /// lets `--resume` continue).
    #[arg(long, hide = true)]
    stop_after: Option<usize>,
    /// Show the evolution in Rerun: save:FILE.rrd, spawn, connect or connect:URL.
    #[arg(long, value_name = "TARGET")]
    rerun: Option<String>,
    /// Output format of the summary.
    #[arg(long, value_enum, default_value = "text")]
    format: Format,
}

/// `grainlogic evolve` with every flag at its default.
#[derive(Parser)]
struct Alone {
    #[command(flatten)]
    args: Args,
}

impl Args {
    /// The scene as given.
    pub fn scene_name(&self) -> String {
        self.scene.clone()
    }

    /// The main job: the flags' defaults, as `grainlogic evolve` alone.
    pub fn default_job() -> Args {
        Alone::parse_from(["evolve"]).args
    }
}

impl Args {
    /// The run's settings in a scene.
    pub fn config(&self, scene: &Scene) -> Result<EvolveConfig> {
        let s = &scene.search;
        let cfg = EvolveConfig {
            population: self.population.unwrap_or(s.population),
            generations: self.generations.unwrap_or(s.generations),
            replicates: self.replicates.unwrap_or(s.replicates),
            seed: if self.seed == 0 { 1 } else { self.seed },
            out: self.out.clone().unwrap_or_else(|| PathBuf::from(format!("out/evolve-{}", scene.name))),
            resume: self.resume,
            stop_after: self.stop_after,
            record: self.record,
            algorithm: self.algorithm,
        };
        if cfg.population < 2 || cfg.generations < 1 || cfg.replicates < 1 {
            anyhow::bail!("--population must be at least 2, --generations and --replicates at least 1");
        }
        for (flag, v, max) in [
            ("--population", cfg.population, limits::POPULATION),
            ("--generations", cfg.generations, limits::GENERATIONS),
            ("--replicates", cfg.replicates, limits::REPLICATES),
        ] {
            limits::at_most(flag, v, max).map_err(anyhow::Error::msg)?;
        }
        Ok(cfg)
    }

    /// A task's arguments when the replicates run as tasks into `out`:
    /// each resumes from its checkpoint if it has one.
    pub fn task_args(&self, cfg: &EvolveConfig, out: &std::path::Path) -> Result<Vec<String>> {
        if self.replicate.is_some() || self.rerun.is_some() || self.stop_after.is_some() {
            anyhow::bail!("--replicate and --rerun: the tasks are the replicates, and they run unwatched");
        }
        let record = match cfg.record {
            RecordPolicy::None => "none",
            RecordPolicy::Best => "best",
            RecordPolicy::All => "all",
        };
        Ok([
            "evolve",
            "--scene",
            &crate::slurm::scene_arg(&self.scene)?,
            "--population",
            &cfg.population.to_string(),
            "--generations",
            &cfg.generations.to_string(),
            "--replicates",
            &cfg.replicates.to_string(),
            "--seed",
            &cfg.seed.to_string(),
            "--algorithm",
            &cfg.algorithm.name(),
            "--out",
            &out.display().to_string(),
            "--record",
            record,
            "--replicate",
            grainlogic::cluster::slurm::TASK,
            "--resume",
        ]
        .map(String::from)
        .to_vec())
    }
}

pub fn run(a: Args) -> Result<ExitCode> {
    let ev = Evaluator::new(Scene::load(&a.scene)?);
    let cfg = a.config(ev.scene())?;
    if let Some(r) = a.replicate {
        if a.rerun.is_some() {
            anyhow::bail!("--rerun shows a whole run; it does not go with --replicate");
        }
        eprintln!(
            "evolving {} with {}: replicate {r} of {}, P = {}, {} generations, seed {} -> {}",
            ev.scene().name,
            algorithm_label(&cfg, ev.scene()),
            cfg.replicates,
            cfg.population,
            cfg.generations,
            cfg.seed.wrapping_add(r as u64),
            cfg.replicate_dir(r).display()
        );
        let mut bars = Bars::new();
        let f = grainlogic::search::evolve_replicate(&ev, &cfg, r, &mut bars)?;
        bars.finish();
        match a.format {
            Format::Json => println!("{}", serde_json::to_string_pretty(&f)?),
            Format::Text => println!(
                "replicate {r}: best {:.4} ({}) after {} of {} generations -> {}; `grainlogic merge {}` when all {} are done",
                f.result.best.fitness,
                f.result.best.genome,
                f.result.generations,
                cfg.generations,
                cfg.replicate_dir(r).display(),
                cfg.out.display(),
                cfg.replicates
            ),
        }
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!(
        "evolving {} with {}: {} replicates, P = {}, {} generations, seed {} -> {}",
        ev.scene().name,
        algorithm_label(&cfg, ev.scene()),
        cfg.replicates,
        cfg.population,
        cfg.generations,
        cfg.seed,
        cfg.out.display()
    );
    let mut bars = Bars::new();
    let summary = match &a.rerun {
        None => grainlogic::search::evolve(&ev, &cfg, &mut bars)?,
        Some(t) => {
            let viewer = Viewer::open(&Target::parse(t)?, &format!("evolve {}", ev.scene().name))?;
            viewer.send_evolution_layout(cfg.replicates)?;
            let mut obs = ViewerObserver { bars: &mut bars, viewer: &viewer, ev: &ev, error: None };
            let s = grainlogic::search::evolve(&ev, &cfg, &mut obs)?;
            if let Some(e) = obs.error.take() {
                return Err(e.into());
            }
            viewer.close()?;
            s
        }
    };
    bars.finish();
    match a.format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&summary)?),
        Format::Text => print!("{}", text::evolution(&summary, &cfg.out)),
    }
    Ok(ExitCode::SUCCESS)
}

/// "AFPO", or "NSGA-II on OBJECTIVES".
fn algorithm_label(cfg: &EvolveConfig, scene: &Scene) -> String {
    match cfg.algorithm {
        AlgorithmKind::Afpo => "AFPO".into(),
        AlgorithmKind::Nsga2 => {
            let o: Vec<String> =
                scene.fitness.objectives(scene.ports.case_set()).iter().map(|o| o.text().to_string()).collect();
            format!("NSGA-II on {}", o.join(", "))
        }
    }
}
