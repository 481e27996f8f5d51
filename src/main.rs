//! The `grainlogic` command line: parses arguments, calls the library, prints.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use grainlogic::{Evaluator, Genome, Options, Scene};
use std::path::PathBuf;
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

#[derive(Clone, Copy, ValueEnum)]
enum TableFormat {
    Table,
    Csv,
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
        /// Also run from the relaxed packing moved by EPS (a length; 1e-13 to
        /// 1e-11 is a good choice) and report the largest relative change of
        /// a gain, flagging the evaluation chaotic when that change over
        /// EPS/D exceeds 1e6. A response that jumps changes by about the same
        /// amount whatever EPS, so a large EPS can hide it.
        #[arg(long, value_name = "EPS")]
        twin: Option<f64>,
        /// Output format.
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
        /// Archive the evaluation in full (trajectories, drives, modes) to this MCAP file.
        #[arg(long, value_name = "FILE.mcap")]
        record: Option<PathBuf>,
        /// Adaptive mode: automatic time step, and the run doubled until the
        /// lock-in gains change by less than TOL (relative).
        #[arg(long, value_name = "TOL")]
        tolerance: Option<f64>,
        /// Show the evaluation in Rerun: save:FILE.rrd, spawn, connect or connect:URL.
        #[arg(long, value_name = "TARGET")]
        rerun: Option<String>,
        /// Log every K-th step to Rerun (default: about 30 frames per drive period).
        #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
        rerun_every: Option<u64>,
        /// Record every K-th step only.
        #[arg(long, value_name = "K", default_value_t = 1)]
        record_every: usize,
    },
    /// Show an archived recording in Rerun, with no simulation.
    Replay {
        /// The recording.
        file: PathBuf,
        /// save:FILE.rrd, spawn, connect or connect:URL.
        #[arg(long, value_name = "TARGET")]
        rerun: String,
        /// Log every K-th step (default: about 30 frames per drive period).
        #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
        rerun_every: Option<u64>,
    },
    /// Recompute gains, fitness and band gap from recordings alone (no simulation).
    Analyse {
        /// Recordings, or folders searched (recursively) for `.mcap` files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Measure the output at this angular frequency instead of the drive's.
        #[arg(long)]
        omega: Option<f64>,
        /// Estimator: paper or lock-in (default: the recording's).
        #[arg(long)]
        estimator: Option<String>,
        /// Output format.
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
    },
    /// Rank recordings under a new fitness expression.
    Rescore {
        /// Recordings, or folders searched for *.mcap.
        #[arg(required = true)]
        paths: Vec<PathBuf>,
        /// Expression over G11, G10, G01, band_gap, gap_low, gap_high and gain(case, omega).
        #[arg(long)]
        fitness: String,
        /// Show the best K.
        #[arg(long)]
        top: Option<usize>,
        /// Output format.
        #[arg(long, value_enum, default_value = "table")]
        format: TableFormat,
    },
    /// Random search: evaluate random genomes and summarise their fitness.
    RandomSearch {
        /// A preset name or a scene TOML file.
        #[arg(long, default_value = grainlogic::scene::DEFAULT_PRESET)]
        scene: String,
        /// Number of genomes; default: the scene's `search.samples`.
        #[arg(long)]
        samples: Option<usize>,
        /// Seed of the genomes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Folder for samples.jsonl, summary.json and the histogram.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Output format of the summary.
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
    },
    /// Evolve designs with AFPO (the main job).
    Evolve {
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
        /// Output folder; default: out/evolve-SCENE.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Which designs to archive as MCAP recordings: none, each replicate's
        /// best (replicate-r/best.mcap), or all of each final population.
        #[arg(long, value_enum, default_value = "none")]
        record: RecordWhich,
        /// Continue from the checkpoints in the output folder.
        #[arg(long)]
        resume: bool,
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
    },
    /// Reproduce the paper's five experiments and write results.md.
    Paper {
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
    },
    /// Redraw a run's figures (SVG and PNG) from its files alone.
    Report {
        /// A random-search, evolve or paper folder.
        run_dir: PathBuf,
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

#[derive(Clone, Copy, Default, PartialEq, Eq, ValueEnum)]
enum RecordWhich {
    #[default]
    None,
    Best,
    All,
}

/// What a cost benchmark measures on.
#[derive(clap::Args)]
struct CostArgs {
    /// A preset name or a scene TOML file.
    #[arg(long, default_value = "and-stiffness")]
    scene: String,
    /// Evaluations per measurement.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    evaluations: u64,
    /// Seed of the random genomes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Timed passes; each time is the fastest (others only add the
    /// machine's other load).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..))]
    repeat: u64,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    format: Format,
}

#[derive(Subcommand)]
enum BenchWhich {
    /// What accuracy costs in time: random genomes under a grid of numerical settings.
    Accuracy {
        /// A preset name or a scene TOML file.
        #[arg(long, default_value = grainlogic::scene::DEFAULT_PRESET)]
        scene: String,
        /// Random genomes to compare (at least two, for the rank correlation).
        #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u64).range(2..))]
        genomes: u64,
        /// Seed of the genomes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output format.
        #[arg(long, value_enum, default_value = "table")]
        format: TableFormat,
        /// Folder for accuracy.{json,csv,txt} and the plot (accuracy.svg, accuracy.png).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Recording overhead (time and bytes per evaluation) and analyser throughput.
    Recording(CostArgs),
    /// Cost of showing an evaluation in Rerun (logged to a .rrd file), at the
    /// default frame rate and at every step.
    Viewer(CostArgs),
    /// Evaluations per second for each preset, on one thread and on all threads.
    Throughput {
        /// Evaluations per measurement (band-gap scenes use 20 times as many).
        #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..))]
        evaluations: u64,
        /// Seed of the random genomes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Timed passes; each figure is the fastest (others only add the
        /// machine's other load).
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..))]
        repeat: u64,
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
    let cli = Cli::parse();
    match cli.command {
        None => evolve(grainlogic::scene::DEFAULT_PRESET, EvolveArgs::default(), Format::Text),
        Some(Command::RandomSearch { scene, samples, seed, out, format }) => {
            random_search(&scene, samples, seed, out, format)
        }
        Some(Command::Evolve {
            scene,
            population,
            generations,
            replicates,
            seed,
            out,
            record,
            resume,
            stop_after,
            rerun,
            format,
        }) => evolve(
            &scene,
            EvolveArgs { population, generations, replicates, seed, out, record, resume, stop_after, rerun },
            format,
        ),
        Some(Command::Paper { out, quick, seed, resume }) => {
            let cfg = grainlogic::paper::PaperConfig { out: out.clone(), quick, seed, resume };
            let mut bars = Bars::new();
            let results = grainlogic::paper::run(&cfg, &mut bars)?;
            bars.finish();
            for r in &results {
                println!(
                    "{:<15} random mean {:.4} (published code {:.3}), evolved best {:.4}",
                    r.experiment.preset, r.random.stats.mean, r.experiment.published_code_mean, r.evolved.best.fitness
                );
            }
            println!("results: {}", grainlogic::paper::results_path(&out).display());
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Report { run_dir }) => {
            let files = grainlogic::figures::report(&run_dir)?;
            for f in &files {
                println!("{}", f.display());
            }
            eprintln!("{} figure files written", files.len());
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Evaluate {
            scene,
            genome,
            modes,
            twin,
            format,
            record,
            record_every,
            tolerance,
            rerun,
            rerun_every,
        }) => evaluate(
            &scene,
            genome.as_deref(),
            modes,
            twin,
            format,
            record.as_deref(),
            record_every,
            tolerance,
            rerun.as_deref().map(|r| (r, rerun_every)),
        ),
        Some(Command::Replay { file, rerun, rerun_every }) => {
            let target = grainlogic::viz::Target::parse(&rerun)?;
            let rec = grainlogic::record::Recording::read(&file)?;
            let cases = show(&target, rec, rerun_every)?;
            eprintln!("replayed {} ({cases} cases, no simulation)", file.display());
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Analyse { files, omega, estimator, format }) => {
            analyse(&files, omega, estimator.as_deref(), format)
        }
        Some(Command::Rescore { paths, fitness, top, format }) => rescore(&paths, &fitness, top, format),
        Some(Command::Bench { which }) => match which {
            BenchWhich::Accuracy { scene, genomes, seed, format, out } => {
                let loaded = Scene::load(&scene)?;
                if !loaded.scene.needs_dynamics() {
                    anyhow::bail!(
                        "scene {scene}: its fitness simulates nothing, so there is no numerical accuracy to measure"
                    );
                }
                let mut progress = |s: &str| eprintln!("  {s}");
                let r = grainlogic::accuracy::accuracy(&loaded, genomes as usize, seed, &mut progress)?;
                let table = grainlogic::accuracy::table(&r);
                match format {
                    TableFormat::Table => print!("{table}"),
                    TableFormat::Csv => print!("{}", grainlogic::accuracy::csv(&r)),
                    TableFormat::Json => println!("{}", serde_json::to_string_pretty(&r)?),
                }
                if let Some(dir) = out {
                    grainlogic::io::write_json(&dir.join("accuracy.json"), &r)?;
                    grainlogic::io::write_atomic(&dir.join("accuracy.csv"), grainlogic::accuracy::csv(&r).as_bytes())?;
                    grainlogic::io::write_atomic(&dir.join("accuracy.txt"), table.as_bytes())?;
                    grainlogic::plot::save(&dir, "accuracy", &grainlogic::accuracy::plot(&r)?)?;
                    eprintln!("wrote {}/accuracy.{{json,csv,txt,svg,png}}", dir.display());
                }
                Ok(ExitCode::SUCCESS)
            }
            BenchWhich::Recording(CostArgs { scene, evaluations, seed, repeat, format }) => {
                let ev = Evaluator::new(Scene::load(&scene)?);
                let mut rows = Vec::new();
                let fast = Some(grainlogic::record::DEFAULT_ZSTD_LEVEL);
                for (every, level) in [(1, fast), (1, Some(-1)), (1, Some(1)), (1, None), (10, fast), (100, fast)] {
                    rows.push(grainlogic::bench::recording(
                        &ev,
                        evaluations as usize,
                        every,
                        level,
                        seed,
                        repeat as usize,
                    )?);
                }
                match format {
                    Format::Json => println!("{}", serde_json::to_string_pretty(&rows)?),
                    Format::Text => {
                        println!(
                            "{:<15} {:>6} {:>5} {:>9} {:>11} {:>9} {:>12} {:>11} {:>11} {:>9}",
                            "scene",
                            "every",
                            "zstd",
                            "ms plain",
                            "ms recorded",
                            "overhead",
                            "cpu overhead",
                            "bytes",
                            "ms analyse",
                            "speedup"
                        );
                        for r in &rows {
                            println!(
                                "{:<15} {:>6} {:>5} {:>9.2} {:>11.2} {:>8.0}% {:>12} {:>11} {:>11.2} {:>8.1}x",
                                r.scene,
                                r.record_every,
                                r.zstd_level.map_or("none".to_string(), |l| l.to_string()),
                                r.ms_plain,
                                r.ms_recorded,
                                r.overhead_percent,
                                cpu_overhead(r.cpu_ms_plain, r.cpu_ms_recorded),
                                r.bytes,
                                r.ms_analyse,
                                r.analyse_speedup
                            );
                        }
                    }
                }
                Ok(ExitCode::SUCCESS)
            }
            BenchWhich::Viewer(CostArgs { scene, evaluations, seed, repeat, format }) => {
                let ev = Evaluator::new(Scene::load(&scene)?);
                let mut rows = Vec::new();
                for every in [None, Some(1)] {
                    rows.push(grainlogic::bench::viewer(&ev, evaluations as usize, every, seed, repeat as usize)?);
                }
                match format {
                    Format::Json => println!("{}", serde_json::to_string_pretty(&rows)?),
                    Format::Text => {
                        println!(
                            "{:<15} {:>8} {:>9} {:>10} {:>9} {:>12} {:>11}",
                            "scene", "every", "ms plain", "ms logged", "overhead", "cpu overhead", "bytes"
                        );
                        for r in &rows {
                            println!(
                                "{:<15} {:>8} {:>9.2} {:>10.2} {:>8.0}% {:>12} {:>11}",
                                r.scene,
                                r.rerun_every.map_or("default".to_string(), |k| k.to_string()),
                                r.ms_plain,
                                r.ms_logged,
                                r.overhead_percent,
                                cpu_overhead(r.cpu_ms_plain, r.cpu_ms_logged),
                                r.bytes
                            );
                        }
                    }
                }
                Ok(ExitCode::SUCCESS)
            }
            BenchWhich::Throughput { evaluations, seed, repeat, format } => {
                let rows = grainlogic::bench::throughput_presets(evaluations as usize, seed, repeat as usize)?;
                match format {
                    Format::Json => println!("{}", serde_json::to_string_pretty(&rows)?),
                    Format::Text => {
                        println!("one genome at a time (as evaluate) | {} genomes at a time, their cases sharing runs (as searches)", grainlogic::search::BATCH);
                        println!(
                            "{:<24} {:>8} {:>12} {:>12} {:>14} | {:>12} {:>12} {:>14}",
                            "scene",
                            "steps",
                            "ms/eval (1)",
                            "evals/s (1)",
                            "evals/s (all)",
                            "ms/eval (1)",
                            "evals/s (1)",
                            "evals/s (all)"
                        );
                        for r in &rows {
                            println!(
                                "{:<24} {:>8} {:>12.3} {:>12.1} {:>14.1} | {:>12.3} {:>12.1} {:>14.1}",
                                r.scene,
                                r.steps_per_eval,
                                r.ms_per_eval_1_thread,
                                r.evals_per_s_1_thread,
                                r.evals_per_s_all_threads,
                                r.ms_per_eval_batched_1_thread,
                                r.evals_per_s_batched_1_thread,
                                r.evals_per_s_batched_all_threads,
                            );
                        }
                        if let Some(r) = rows.first() {
                            println!("all threads: {}", r.threads);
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

#[allow(clippy::too_many_arguments)]
fn evaluate(
    scene: &str,
    genome: Option<&str>,
    modes: bool,
    twin: Option<f64>,
    format: Format,
    record: Option<&std::path::Path>,
    record_every: usize,
    tolerance: Option<f64>,
    rerun: Option<(&str, Option<u64>)>,
) -> Result<ExitCode> {
    let target = rerun.map(|(t, _)| grainlogic::viz::Target::parse(t)).transpose()?;
    let rerun_every = rerun.and_then(|(_, k)| k);
    let mut loaded = Scene::load(scene)?;
    if let Some(t) = tolerance {
        loaded.scene.integration.tolerance = Some(t);
        loaded.scene.validate().map_err(|m| anyhow::anyhow!("--tolerance {t}: {m}"))?;
    }
    let ev = Evaluator::new(loaded);
    let genome = match genome {
        Some(g) => ev.genome(g)?,
        None => Genome::example(ev.scene()),
    };
    let mut recorder = match record {
        Some(p) => Some(grainlogic::record::Recorder::create(p, record_every, &ev.loaded, &genome)?),
        None => None,
    };
    let e = match &target {
        // For the viewer alone: logged while it runs.
        Some(t) if recorder.is_none() && twin.is_none() => {
            grainlogic::viz::show_live(t, &ev, &genome, modes, rerun_every)?.0
        }
        _ => {
            let opts = Options {
                modes,
                twin,
                keep_traces: recorder.is_some(),
                observer: recorder.as_mut().map(|r| r as &mut dyn grainlogic::dynamics::Observer),
            };
            let mut e =
                ev.evaluate(&genome, opts).with_context(|| format!("evaluating {genome} in {}", ev.loaded.origin))?;
            let traces = e.traces.take();
            if let Some(r) = recorder {
                let path = r.finish(&ev, &e, traces.as_ref().and_then(|t| t.modes.as_ref()))?;
                eprintln!("recorded {}", path.display());
                if let Some(t) = &target {
                    // The view of the archive: what a replay shows.
                    show(t, grainlogic::record::Recording::read(&path)?, rerun_every)?;
                }
            } else if let Some(t) = &target {
                grainlogic::viz::show_live(t, &ev, &genome, modes, rerun_every)?;
            }
            e
        }
    };
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&e)?),
        Format::Text => print!("{}", grainlogic::report::evaluation_text(&e)),
    }
    Ok(ExitCode::SUCCESS)
}

/// Show a recording (read back or gathered live) in the viewer, every
/// `every` steps; returns its number of cases.
fn show(target: &grainlogic::viz::Target, rec: grainlogic::record::Recording, every: Option<u64>) -> Result<usize> {
    Ok(grainlogic::viz::show(target, rec, every)?)
}

fn analyse(files: &[PathBuf], omega: Option<f64>, estimator: Option<&str>, format: Format) -> Result<ExitCode> {
    let estimator = match estimator {
        Some(n) => Some(
            grainlogic::scene::Estimator::from_name(n)
                .ok_or_else(|| anyhow::anyhow!("--estimator {n:?}: unknown estimator (paper, lock-in)"))?,
        ),
        None => None,
    };
    let opts = grainlogic::analyse::AnalyseOptions { omega, estimator };
    let files = recordings(files)?;
    let mut out = Vec::new();
    for f in &files {
        let rec = grainlogic::record::Recording::read_signals(f)?;
        let e = grainlogic::analyse::analyse(&rec, opts).with_context(|| format!("analysing {}", f.display()))?;
        match format {
            Format::Text => {
                println!("== {}", f.display());
                print!("{}", grainlogic::report::evaluation_text(&e));
            }
            Format::Json => out.push(e),
        }
    }
    if let Format::Json = format {
        if out.len() == 1 {
            println!("{}", serde_json::to_string_pretty(&out[0])?);
        } else {
            println!("{}", serde_json::to_string_pretty(&out)?);
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The recordings named, and those found in the folders named; at least one.
fn recordings(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let files = grainlogic::analyse::recording_files(paths)?;
    if files.is_empty() {
        anyhow::bail!(
            "no .mcap recordings found in {}",
            paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    Ok(files)
}

fn rescore(paths: &[PathBuf], fitness: &str, top: Option<usize>, format: TableFormat) -> Result<ExitCode> {
    let expr = grainlogic::analyse::FitnessExpr::parse(fitness)?;
    let files = recordings(paths)?;
    let (mut rows, bad) = grainlogic::analyse::rescore(&files, &expr);
    for b in &bad {
        eprintln!("skipped: {b}");
    }
    if let Some(k) = top {
        rows.truncate(k);
    }
    match format {
        TableFormat::Json => println!("{}", serde_json::to_string_pretty(&rows)?),
        TableFormat::Csv => {
            println!("rank,value,recorded_fitness,G11,G10,G01,genome,scene,file");
            for r in &rows {
                let g = |k: &str| r.gains.get(k).map(|v| v.to_string()).unwrap_or_default();
                println!(
                    "{},{},{},{},{},{},{},{},{}",
                    r.rank,
                    r.value,
                    r.recorded_fitness,
                    g("G11"),
                    g("G10"),
                    g("G01"),
                    r.genome,
                    grainlogic::io::csv_field(&r.scene),
                    grainlogic::io::csv_field(&r.file)
                );
            }
        }
        TableFormat::Table => {
            println!(
                "{:>4}  {:>12}  {:>12}  {:<30}  {:<14}  file",
                "rank", "new fitness", "recorded", "genome", "scene"
            );
            for r in &rows {
                println!(
                    "{:>4}  {:>12.6}  {:>12.6}  {:<30}  {:<14}  {}",
                    r.rank, r.value, r.recorded_fitness, r.genome, r.scene, r.file
                );
            }
            println!("{} shown of {} recordings ranked by {}", rows.len(), files.len() - bad.len(), fitness);
        }
    }
    if !bad.is_empty() && rows.is_empty() {
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Default)]
struct EvolveArgs {
    population: Option<usize>,
    generations: Option<usize>,
    replicates: Option<usize>,
    seed: u64,
    out: Option<PathBuf>,
    record: RecordWhich,
    resume: bool,
    stop_after: Option<usize>,
    rerun: Option<String>,
}

/// Progress bars on a terminal; nothing otherwise.
struct Bars {
    multi: indicatif::MultiProgress,
    bar: Option<(String, indicatif::ProgressBar)>,
    started: std::time::Instant,
    evaluations: usize,
}

impl Bars {
    fn new() -> Bars {
        Bars { multi: indicatif::MultiProgress::new(), bar: None, started: std::time::Instant::now(), evaluations: 0 }
    }

    fn bar(&mut self, key: String, len: usize, template: &str) -> &indicatif::ProgressBar {
        if self.bar.as_ref().is_none_or(|(k, _)| *k != key) {
            if let Some((_, b)) = self.bar.take() {
                b.finish();
            }
            let b = self.multi.add(indicatif::ProgressBar::new(len as u64));
            b.set_style(indicatif::ProgressStyle::with_template(template).expect("valid template"));
            self.started = std::time::Instant::now();
            self.evaluations = 0;
            self.bar = Some((key, b));
        }
        &self.bar.as_ref().unwrap().1
    }

    fn finish(&mut self) {
        if let Some((_, b)) = self.bar.take() {
            b.finish();
        }
    }
}

impl grainlogic::search::Observer for Bars {
    fn samples(&mut self, done: usize, total: usize) {
        let b = self.bar(
            format!("random {total}"),
            total,
            "random search {bar:40} {pos}/{len} samples, {per_sec}, ETA {eta}",
        );
        b.set_position(done as u64);
    }

    fn generation(&mut self, replicate: usize, log: &grainlogic::search::GenerationLog, total: usize) {
        let key = format!("replicate {replicate} {total}");
        let evals = log.evaluations;
        let b = self.bar(key, total, "replicate {prefix} {bar:30} gen {pos}/{len} | {msg} | ETA {eta}").clone();
        self.evaluations += evals;
        let rate = self.evaluations as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
        b.set_prefix(replicate.to_string());
        b.set_position(log.generation as u64 + 1);
        b.set_message(format!("best {:.4} | {:.0} evals/s", log.best_fitness, rate));
    }
}

/// Progress bars plus, per generation, the viewer.
struct ViewerObserver<'a> {
    bars: &'a mut Bars,
    viewer: &'a grainlogic::viz::Viewer,
    ev: &'a Evaluator,
    error: Option<grainlogic::Error>,
}

impl grainlogic::search::Observer for ViewerObserver<'_> {
    fn generation(&mut self, replicate: usize, log: &grainlogic::search::GenerationLog, total: usize) {
        self.bars.generation(replicate, log, total);
        let view = self.ev.genome(&log.best_genome).and_then(|g| {
            let e = self.ev.evaluate(&g, Options::default())?;
            let sys = grainlogic::system::System::new(self.ev.scene(), &g);
            Ok(grainlogic::viz::EvaluationView {
                genome: e.genome.clone(),
                x0: e.relaxed.x.clone(),
                y0: e.relaxed.y.clone(),
                radius: sys.radius.clone(),
                bits: g.bits.clone(),
                ..Default::default()
            })
        });
        let r = view.and_then(|v| self.viewer.log_generation(replicate, log, Some(&v)));
        if let Err(e) = r {
            self.error.get_or_insert(e);
        }
    }
}

fn random_search(
    scene: &str,
    samples: Option<usize>,
    seed: u64,
    out: Option<PathBuf>,
    format: Format,
) -> Result<ExitCode> {
    let loaded = Scene::load(scene)?;
    let ev = Evaluator::new(loaded);
    let n = samples.unwrap_or(ev.scene().search.samples);
    let mut bars = Bars::new();
    let (records, summary) = grainlogic::search::random_search(&ev, n, seed, &mut bars);
    bars.finish();
    let out = out.unwrap_or_else(|| PathBuf::from(format!("out/random-{}", ev.scene().name)));
    grainlogic::search::write_random_search(&out, &records, &summary)?;
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&summary)?),
        Format::Text => {
            let s = &summary.stats;
            println!("scene     {} ({} samples, seed {})", summary.scene, s.count, seed);
            println!(
                "{:<9} mean {:.4} ± {:.4}, median {:.4}, quartiles {:.4} / {:.4}",
                summary.fitness, s.mean, s.standard_error, s.median, s.q1, s.q3
            );
            println!("best      {:.4}  {}", summary.best.fitness, summary.best.genome);
            println!("failures  {}", summary.failures);
            println!(
                "files     {}/samples.jsonl, summary.json, histogram.svg, histogram.png ({:.1} s)",
                out.display(),
                summary.seconds
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn evolve(scene: &str, a: EvolveArgs, format: Format) -> Result<ExitCode> {
    let loaded = Scene::load(scene)?;
    let ev = Evaluator::new(loaded);
    let s = ev.scene().search.clone();
    let cfg = grainlogic::search::EvolveConfig {
        population: a.population.unwrap_or(s.population),
        generations: a.generations.unwrap_or(s.generations),
        replicates: a.replicates.unwrap_or(s.replicates),
        seed: if a.seed == 0 { 1 } else { a.seed },
        out: a.out.unwrap_or_else(|| PathBuf::from(format!("out/evolve-{}", ev.scene().name))),
        resume: a.resume,
        stop_after: a.stop_after,
        record: match a.record {
            RecordWhich::None => grainlogic::search::RecordPolicy::None,
            RecordWhich::Best => grainlogic::search::RecordPolicy::Best,
            RecordWhich::All => grainlogic::search::RecordPolicy::All,
        },
    };
    if cfg.population < 2 || cfg.generations < 1 || cfg.replicates < 1 {
        anyhow::bail!("--population must be at least 2, --generations and --replicates at least 1");
    }
    eprintln!(
        "evolving {} with AFPO: {} replicates, P = {}, {} generations, seed {} -> {}",
        ev.scene().name,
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
            let target = grainlogic::viz::Target::parse(t)?;
            let viewer = grainlogic::viz::Viewer::open(&target, &format!("evolve {}", ev.scene().name))?;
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
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&summary)?),
        Format::Text => {
            for r in &summary.replicates {
                println!(
                    "replicate {} (seed {}): best {} = {:.4}  {}  ({} evaluations, {} cache hits, {:.1} s)",
                    r.replicate,
                    r.seed,
                    summary.fitness,
                    r.best.fitness,
                    r.best.genome,
                    r.evaluations,
                    r.cache_hits,
                    r.seconds
                );
            }
            let b = &summary.best;
            println!("best design {}", b.genome);
            println!("  {} = {:.6}", summary.fitness, b.fitness);
            for (k, g) in &b.gains {
                println!("  {k} = {g:.6}");
            }
            if let Some(gap) = &b.band_gap {
                println!("  band gap {:.6} ({:.4} to {:.4})", gap.width, gap.low, gap.high);
            }
            println!("files: {}/summary.json, replicate-*/log.jsonl, population.json, best.json", cfg.out.display());
            println!("figures: grainlogic report {}", cfg.out.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// CPU time added, percent of the plain CPU time ("-" where it was not measured).
fn cpu_overhead(plain: Option<f64>, with: Option<f64>) -> String {
    match (plain, with) {
        (Some(p), Some(c)) => format!("{:.0}%", (c - p) / p * 100.0),
        _ => "-".into(),
    }
}
