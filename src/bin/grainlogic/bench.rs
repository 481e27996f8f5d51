//! `grainlogic bench`: what accuracy, recordings, the viewer and
//! evaluations cost in time.

use anyhow::Result;
use grainlogic::output::{text, Format, TableFormat};
use grainlogic::studies::{accuracy, bench};
use grainlogic::{Evaluator, Scene};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum Which {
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
        /// Run only shard I of N of the study's runs into OUT/shards/I/;
        /// `grainlogic merge OUT` writes the report when all are done.
        #[arg(long, value_name = "I/N", requires = "out")]
        shard: Option<grainlogic::cluster::Shard>,
    },
    /// Recording overhead (time and bytes per evaluation) and analyser throughput.
    Recording(CostArgs),
    /// Cost of showing an evaluation in Rerun (logged to a .rrd file), at the
    /// default frame rate and at every step.
    Viewer(CostArgs),
    /// The steady-state estimator on random genomes of each -steady preset:
    /// classes, periods and Newton iterations, cost beside the paper preset.
    Steady {
        /// Steady presets (default: every -steady preset).
        #[arg(long = "scene")]
        scenes: Vec<String>,
        /// Random genomes per preset.
        #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=100_000))]
        genomes: u64,
        /// Seed of the genomes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output format.
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
    },
    /// The spectral radius (the steady orbits' stability) by our
    /// eigenvalue solver and by nalgebra's, on random matrices of known
    /// radius: time and error.
    Eigenvalues {
        /// Matrix orders, comma-separated (112: a 30-disk steady case).
        #[arg(long = "size", value_delimiter = ',', default_value = "112,448")]
        sizes: Vec<usize>,
        /// Matrices per size.
        #[arg(long, default_value_t = 40, value_parser = clap::value_parser!(u64).range(1..=10_000))]
        matrices: u64,
        /// Seed of the matrices.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output format.
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
    },
    /// How time per step, per evaluation and memory grow with the lattice,
    /// from 30 to 1,600 disks, with the fitted exponents.
    Scaling {
        /// A preset name or a scene TOML file; its ports keep their places
        /// on every lattice.
        #[arg(long, default_value = grainlogic::scene::DEFAULT_PRESET)]
        scene: String,
        /// Lattices as ROWSxCOLUMNS, comma-separated.
        #[arg(long, value_delimiter = ',', value_parser = parse_size, default_value = "5x6,10x12,20x20,30x30,40x40")]
        sizes: Vec<(usize, usize)>,
        /// Random genomes timed per lattice, after a first one.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=1000))]
        genomes: u64,
        /// Also time one solve of the modes per lattice.
        #[arg(long)]
        modes: bool,
        /// Seed of the genomes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output format.
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
    },
    /// Evaluations per second for each preset, on one thread and on all threads.
    Throughput {
        /// Evaluations per measurement (band-gap scenes use 20 times as many).
        #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..))]
        evaluations: u64,
        #[command(flatten)]
        timing: Timing,
    },
}

/// What a cost benchmark measures on.
#[derive(clap::Args)]
pub struct CostArgs {
    /// A preset name or a scene TOML file.
    #[arg(long, default_value = "and-stiffness")]
    scene: String,
    /// Evaluations per measurement.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    evaluations: u64,
    #[command(flatten)]
    timing: Timing,
}

/// The genomes timed, how often, and how the figures are printed.
#[derive(clap::Args)]
pub struct Timing {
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
}

/// `ROWSxCOLUMNS`, each at least 1 and the product at most the largest
/// lattice a scene may have.
fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("{s:?} is not ROWSxCOLUMNS (for example 10x12)");
    let (r, c) = s.split_once('x').ok_or_else(bad)?;
    let (r, c): (usize, usize) = (r.parse().map_err(|_| bad())?, c.parse().map_err(|_| bad())?);
    if r == 0 || c == 0 || r.saturating_mul(c) > grainlogic::scene::limits::PARTICLES {
        return Err(format!("{s}: between 1 and {} disks", grainlogic::scene::limits::PARTICLES));
    }
    Ok((r, c))
}

/// Print rows as JSON or as the text table `table` renders.
fn print_rows<T: serde::Serialize>(rows: &[T], format: Format, table: fn(&[T]) -> String) -> Result<()> {
    match format {
        Format::Json => println!("{}", serde_json::to_string_pretty(rows)?),
        Format::Text => print!("{}", table(rows)),
    }
    Ok(())
}

pub fn run(which: Which) -> Result<ExitCode> {
    match which {
        Which::Accuracy { scene, genomes, seed, format, out, shard } => {
            let loaded = Scene::load(&scene)?;
            let mut progress = |s: &str| eprintln!("  {s}");
            if let (Some(shard), Some(dir)) = (shard, &out) {
                let f =
                    grainlogic::cluster::accuracy::shard(&loaded, genomes as usize, seed, shard, dir, &mut progress)?;
                println!(
                    "shard {shard}: runs {}..{} of {} -> {} ({:.1} s); `grainlogic merge {}` when all are done",
                    f.start,
                    f.end,
                    f.total,
                    shard.dir(dir).display(),
                    f.seconds,
                    dir.display()
                );
                return Ok(ExitCode::SUCCESS);
            }
            let r = accuracy::accuracy(&loaded, genomes as usize, seed, &mut progress)?;
            let table = accuracy::table(&r);
            match format {
                TableFormat::Table => print!("{table}"),
                TableFormat::Csv => print!("{}", accuracy::csv(&r)),
                TableFormat::Json => println!("{}", serde_json::to_string_pretty(&r)?),
            }
            if let Some(dir) = out {
                accuracy::write(&dir, &r)?;
                eprintln!("wrote {}/accuracy.{{json,csv,txt,svg,png}}", dir.display());
            }
        }
        Which::Recording(CostArgs { scene, evaluations, timing: t }) => {
            let ev = Evaluator::new(Scene::load(&scene)?);
            let rows = bench::recordings(&ev, evaluations as usize, t.seed, t.repeat as usize)?;
            print_rows(&rows, t.format, text::recording_bench)?;
        }
        Which::Viewer(CostArgs { scene, evaluations, timing: t }) => {
            let ev = Evaluator::new(Scene::load(&scene)?);
            let rows = bench::viewers(&ev, evaluations as usize, t.seed, t.repeat as usize)?;
            print_rows(&rows, t.format, text::viewer_bench)?;
        }
        Which::Steady { scenes, genomes, seed, format } => {
            let rows = bench::steady(&scenes, genomes as usize, seed)?;
            print_rows(&rows, format, text::steady_bench)?;
        }
        Which::Eigenvalues { sizes, matrices, seed, format } => {
            let rows = bench::eigenvalues(&sizes, matrices as usize, seed)?;
            print_rows(&rows, format, text::eigen_bench)?;
        }
        Which::Scaling { scene, sizes, genomes, modes, seed, format } => {
            let loaded = Scene::load(&scene)?;
            let mut progress = |s: &str| eprintln!("  {s}");
            let r = bench::scaling(&loaded, &sizes, genomes as usize, seed, modes, &mut progress)?;
            match format {
                Format::Json => println!("{}", serde_json::to_string_pretty(&r)?),
                Format::Text => print!("{}", text::scaling(&r)),
            }
        }
        Which::Throughput { evaluations, timing: t } => {
            let rows = bench::throughput_presets(evaluations as usize, t.seed, t.repeat as usize)?;
            print_rows(&rows, t.format, text::throughput)?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
