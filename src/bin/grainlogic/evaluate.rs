//! `grainlogic evaluate`: one genome in a scene.

use anyhow::{Context, Result};
use grainlogic::output::{text, Format};
use grainlogic::physics::dynamics::Observer;
use grainlogic::recording::{Recorder, Recording};
use grainlogic::viewer::{self, Target};
use grainlogic::{Evaluator, Genome, Options, Scene};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// A preset name or a scene TOML file.
    #[arg(long, default_value = grainlogic::scene::DEFAULT_PRESET)]
    scene: String,
    /// 0/1 per particle; default: the scene's example genome.
    #[arg(long, allow_hyphen_values = true)]
    genome: Option<String>,
    /// Compute the modes and band gap even if the fitness does not read them.
    #[arg(long)]
    modes: bool,
    /// Also run from the relaxed packing moved by EPS (a length; 1e-13 to
    /// 1e-11 is a good choice) and report the largest relative change of
    /// a gain, flagging the evaluation chaotic when that change over
    /// EPS/D exceeds 1e6. A response that jumps changes by about the same
    /// amount whatever EPS, so a large EPS can hide it.
    #[arg(long, value_name = "EPS", allow_hyphen_values = true)]
    twin: Option<f64>,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    format: Format,
    /// Archive the evaluation in full (trajectories, drives, modes) to this MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Adaptive mode: automatic time step, and the run doubled until the
    /// lock-in gains change by less than TOL (relative).
    #[arg(long, value_name = "TOL", allow_hyphen_values = true)]
    tolerance: Option<f64>,
    /// Show the evaluation in Rerun: save:FILE.rrd, spawn, connect or connect:URL.
    #[arg(long, value_name = "TARGET")]
    rerun: Option<String>,
    #[command(flatten)]
    view: crate::replay::ViewFlags,
    /// Record every K-th step only.
    #[arg(long, value_name = "K", default_value_t = 1)]
    record_every: usize,
    /// Also draw the design's packing, vibrational spectrum and output
    /// response (`packing`, `spectrum`, `response`, SVG and PNG, with
    /// `design.json`) into this folder.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let target = a.rerun.as_deref().map(Target::parse).transpose()?;
    let view = a.view.options()?;
    let mut loaded = Scene::load(&a.scene)?;
    if let Some(t) = a.tolerance {
        loaded.scene.integration.tolerance = Some(t);
        loaded.scene.validate().map_err(|m| anyhow::anyhow!("--tolerance {t}: {m}"))?;
    }
    let ev = Evaluator::new(loaded);
    let genome = match &a.genome {
        Some(g) => ev.genome(g)?,
        None => Genome::example(ev.scene()),
    };
    let mut recorder = match &a.record {
        Some(p) => Some(Recorder::create(p, a.record_every, &ev.loaded, &genome)?),
        None => None,
    };
    let e = match &target {
        // For the viewer alone: logged while it runs.
        Some(t) if recorder.is_none() && a.twin.is_none() => viewer::show_live(t, &ev, &genome, a.modes, view)?.0,
        _ => {
            let opts = Options {
                modes: a.modes,
                twin: a.twin,
                keep_traces: recorder.is_some(),
                observer: recorder.as_mut().map(|r| r as &mut dyn Observer),
                ..Options::default()
            };
            let mut e =
                ev.evaluate(&genome, opts).with_context(|| format!("evaluating {genome} in {}", ev.loaded.origin))?;
            let traces = e.traces.take();
            if let Some(r) = recorder {
                let path = r.finish(&ev, &e, traces.as_ref())?;
                eprintln!("recorded {}", path.display());
                if let Some(t) = &target {
                    // The view of the archive: what a replay shows.
                    viewer::show(t, Recording::read(&path)?, view)?;
                }
            } else if let Some(t) = &target {
                viewer::show_live(t, &ev, &genome, a.modes, view)?;
            }
            e
        }
    };
    match a.format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&e)?),
        Format::Text => print!("{}", text::evaluation_named(&e, &ev.scene().fitness.objectives)),
    }
    if let Some(dir) = &a.plot {
        let files = grainlogic::studies::figures::design(&ev, &e.genome, dir)?;
        eprintln!("{} files written to {}", files.len(), dir.display());
    }
    Ok(ExitCode::SUCCESS)
}
