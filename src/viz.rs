//! The Rerun viewer: live logging, `.rrd` files and replays.
//!
//! An evaluation is first gathered into an [`EvaluationView`], from a live
//! run or from an archived recording alike, and only then logged, so that a
//! replay and a live evaluation of the same genome log the same data.
//! Trajectories and time series go out column by column (`send_columns`).

use crate::error::Error;
use crate::record::{Recording, Track};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Where the data goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// A `.rrd` file.
    Save(PathBuf),
    /// A viewer started for this run.
    Spawn,
    /// A running viewer, at its default address or the one given.
    Connect(Option<String>),
}

impl Target {
    /// Parse `save:FILE.rrd`, `spawn`, `connect` or `connect:URL`.
    pub fn parse(s: &str) -> Result<Target, Error> {
        if let Some(f) = s.strip_prefix("save:") {
            if f.is_empty() {
                return Err(Error::Invalid("--rerun save: needs a file name, e.g. save:run.rrd".into()));
            }
            return Ok(Target::Save(PathBuf::from(f)));
        }
        match s {
            "spawn" => Ok(Target::Spawn),
            "connect" => Ok(Target::Connect(None)),
            _ => match s.strip_prefix("connect:") {
                Some(url) => Ok(Target::Connect(Some(url.to_string()))),
                None => {
                    Err(Error::Invalid(format!("--rerun {s:?}: expected save:FILE.rrd, spawn, connect or connect:URL")))
                }
            },
        }
    }
}

/// Frames drawn per drive period: the disks' trajectories and the time
/// series are logged every [`frame_every`] steps (about 30 frames a period:
/// in the paper scenes every 11th step, which the viewer plays at about 36
/// frames per second of simulated time). The spectrum and the gains shown
/// are computed from every step.
pub const FRAMES_PER_PERIOD: f64 = 30.0;

/// The steps between drawn frames of a run with time step `dt` at drive
/// frequency `omega`, recorded every `record_every` steps: a multiple of
/// `record_every`, so that a replay draws the frames a live run draws.
pub fn frame_every(dt: f64, omega: f64, record_every: u64) -> u64 {
    let period = 2.0 * std::f64::consts::PI / omega;
    let k = (period / (FRAMES_PER_PERIOD * dt)).floor();
    let k = if k.is_finite() && k >= 1.0 { k as u64 } else { 1 };
    let r = record_every.max(1);
    r * k.div_ceil(r)
}

/// Drawn frames logged in one go: a live run logs its frames in blocks of
/// this many as it goes, and a replay in the same blocks.
pub const BLOCK_FRAMES: usize = 512;

/// Drawn frames of a case, with their samples of the time series.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Block {
    /// The frames.
    pub frames: Track,
    /// Each input's displacement from its rest position, per frame.
    pub drive: Vec<Vec<f64>>,
    /// The output's displacement along the drive, per frame.
    pub output: Vec<f64>,
}

impl Block {
    fn clear(&mut self) {
        self.frames.clear();
        for d in &mut self.drive {
            d.clear();
        }
        self.output.clear();
    }
}

/// One case of an evaluation, as shown.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CaseView {
    /// Step of each drawn sample of the time series (those of the frames).
    pub steps: Vec<u64>,
    /// Simulated time of each drawn sample.
    pub times: Vec<f64>,
    /// The packing's frames as drawn (every [`frame_every`] steps).
    pub frames: Track,
    /// Each input's displacement from its rest position, per drawn sample.
    pub drive: Vec<Vec<f64>>,
    /// The output's displacement along the drive, per drawn sample.
    pub output: Vec<f64>,
    /// Magnitude spectrum of the output's second half, from every sample: (omega, |X|).
    pub spectrum: (Vec<f64>, Vec<f64>),
    /// The gain of this case.
    pub gain: f64,
}

/// Everything an evaluation shows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EvaluationView {
    /// Scene name.
    pub scene: String,
    /// The labels of the cases shown.
    pub labels: Vec<String>,
    /// Genome.
    pub genome: String,
    /// Relaxed positions.
    pub x0: Vec<f64>,
    /// Relaxed positions.
    pub y0: Vec<f64>,
    /// Radii.
    pub radius: Vec<f64>,
    /// Bit per particle (material).
    pub bits: Vec<u8>,
    /// "mass" or "stiffness".
    pub contrast: String,
    /// Input particles.
    pub inputs: Vec<usize>,
    /// Output particle.
    pub output: usize,
    /// Box.
    pub lx: f64,
    /// Box height.
    pub ly: f64,
    /// Drive frequency.
    pub omega: f64,
    /// Cases by label.
    pub cases: BTreeMap<String, CaseView>,
    /// Eigenfrequencies, when computed.
    pub eigenfrequencies: Option<Vec<f64>>,
    /// Band gap (width, low, high), when computed.
    pub band_gap: Option<(f64, f64, f64)>,
    /// Fitness name and value.
    pub fitness: (String, f64),
}

impl CaseView {
    /// The drawn frames in blocks of [`BLOCK_FRAMES`], as a live run logs them.
    pub fn blocks(&self) -> Vec<Block> {
        let f = &self.frames;
        (0..f.len())
            .step_by(BLOCK_FRAMES)
            .map(|a| {
                let b = (a + BLOCK_FRAMES).min(f.len());
                Block {
                    frames: f.range(a, b),
                    drive: self.drive.iter().map(|d| d[a..b].to_vec()).collect(),
                    output: self.output[a..b].to_vec(),
                }
            })
            .collect()
    }
}

impl EvaluationView {
    /// The input particles, then the output.
    pub fn ports(&self) -> Vec<usize> {
        self.inputs.iter().copied().chain([self.output]).collect()
    }

    /// The view of a recording, archived or gathered live (no simulation):
    /// what is drawn every `every` steps (by default [`frame_every`]; a
    /// multiple of the recording's own decimation), the spectrum and gains
    /// from every sample.
    pub fn from_recording(mut rec: Recording, every_asked: Option<u64>) -> Result<EvaluationView, Error> {
        let bad = |what: &str| Error::Invalid(format!("{}: the recording has no {what}", rec.path.display()));
        let scene = rec.scene.clone().ok_or_else(|| bad("/scene"))?;
        let p = rec.packing.clone().ok_or_else(|| bad("/packing"))?;
        let e = rec.evaluation.clone().ok_or_else(|| bad("/evaluation"))?;
        let analysed = crate::analyse::analyse(&rec, Default::default())?;
        let along_y = p.direction == "y";
        let inputs: Vec<usize> = p.inputs.iter().map(|&i| i as usize).collect();
        let out = p.output as usize;
        let rest = |i: usize| if along_y { p.y[i] } else { p.x[i] };
        let every = e.record_every.max(1);
        let dt = e.dt * every as f64;
        let drawn = match every_asked {
            Some(k) => every * k.max(1).div_ceil(every),
            None => frame_every(e.dt, e.omega, every),
        };
        // Samples of the time series that are drawn: every `stride`-th.
        let stride = (drawn / every) as usize;
        let mut cases = BTreeMap::new();
        for (label, series) in std::mem::take(&mut rec.outputs) {
            let output: Vec<f64> = series.iter().map(|v| v - rest(out)).collect();
            let drive: Vec<Vec<f64>> = match rec.inputs.get(&label) {
                Some(s) => s.iter().zip(&inputs).map(|(s, &i)| s.iter().map(|v| v - rest(i)).collect()).collect(),
                None => Vec::new(),
            };
            let spectrum = spectrum(&output, dt, e.omega);
            let thin = |s: &[f64]| s.iter().step_by(stride).copied().collect::<Vec<f64>>();
            // Sample k was taken at step k * every, as the recorder writes it.
            let steps: Vec<u64> = (0..output.len() as u64).step_by(stride).map(|k| k * every).collect();
            let times = steps.iter().map(|&s| s as f64 * e.dt).collect();
            let frames = rec.track(&label, p.x.len(), drawn).unwrap_or_default();
            let gain = analysed.gains.get(&format!("G{label}")).copied().unwrap_or(0.0);
            let (drive, output) = (drive.iter().map(|d| thin(d)).collect(), thin(&output));
            cases.insert(label, CaseView { steps, times, frames, spectrum, drive, output, gain });
        }
        let bits = scene.genome.bytes().map(|b| b - b'0').collect();
        Ok(EvaluationView {
            scene: analysed.scene.clone(),
            labels: cases.keys().cloned().collect(),
            genome: scene.genome.clone(),
            x0: p.x.clone(),
            y0: p.y.clone(),
            radius: p.radius.clone(),
            bits,
            contrast: p.contrast.clone(),
            inputs,
            output: out,
            lx: p.lx,
            ly: p.ly,
            omega: e.omega,
            cases,
            eigenfrequencies: rec.modes.as_ref().map(|m| m.frequencies.clone()),
            band_gap: rec.modes.as_ref().and_then(|m| m.band_gap.as_ref()).map(|b| (b.width, b.low, b.high)),
            fitness: (e.fitness_name.clone(), analysed.fitness.value),
        })
    }
}

/// Show a recording (read back or gathered live) at `target`, drawn every
/// `every` steps (default [`frame_every`]); returns its number of cases.
pub fn show(target: &Target, rec: Recording, every: Option<u64>) -> Result<usize, Error> {
    let view = EvaluationView::from_recording(rec, every)?;
    let viewer = Viewer::open(target, &format!("{} {}", view.scene, view.genome))?;
    viewer.log_evaluation(&view)?;
    viewer.close()?;
    Ok(view.cases.len())
}

/// Logs a run to the viewer while it is simulated: the packing when the
/// run starts, then the drawn frames in blocks of [`BLOCK_FRAMES`], so that
/// the viewer's threads encode them while the simulation goes on.
pub struct LiveLogger<'a> {
    viewer: &'a Viewer,
    /// The packing part of the view, completed when the run starts.
    view: EvaluationView,
    asked: Option<u64>,
    every: u64,
    info: Option<crate::dynamics::RunInfo>,
    blocks: Vec<Block>,
    error: Option<Error>,
}

impl<'a> LiveLogger<'a> {
    /// A logger of `genome` in `ev`'s scene, drawn every `every` steps
    /// (default [`frame_every`]).
    pub fn new(viewer: &'a Viewer, ev: &crate::Evaluator, genome: &crate::Genome, every: Option<u64>) -> Self {
        let scene = ev.scene();
        let sys = crate::system::System::new(scene, genome);
        let view = EvaluationView {
            scene: scene.name.clone(),
            genome: genome.to_string(),
            radius: sys.radius.clone(),
            bits: genome.bits.clone(),
            inputs: scene.ports.inputs.to_vec(),
            output: scene.ports.output,
            lx: sys.boundary.lx,
            ly: sys.boundary.ly,
            ..EvaluationView::default()
        };
        LiveLogger { viewer, view, asked: every, every: 1, info: None, blocks: Vec::new(), error: None }
    }

    fn flush(&mut self, lane: usize) {
        let label = &self.info.as_ref().expect("started").labels[lane];
        if self.blocks[lane].frames.is_empty() || self.error.is_some() {
            return;
        }
        if let Err(e) = self.viewer.log_block(&self.view, label, &self.blocks[lane]) {
            self.error = Some(e);
        }
        self.blocks[lane].clear();
    }

    /// Log what is left of the run; the first error of the run, if any.
    pub fn finish(mut self) -> Result<(), Error> {
        for lane in 0..self.blocks.len() {
            self.flush(lane);
        }
        self.error.map_or(Ok(()), Err)
    }
}

impl crate::dynamics::Observer for LiveLogger<'_> {
    fn start(&mut self, info: &crate::dynamics::RunInfo) {
        self.every = self.asked.unwrap_or_else(|| frame_every(info.dt, info.omega, 1)).max(1);
        self.view.x0 = info.x0.clone();
        self.view.y0 = info.y0.clone();
        self.view.labels = info.labels.clone();
        let n = info.x0.len();
        let block = Block {
            frames: Track::new(n),
            drive: vec![Vec::with_capacity(BLOCK_FRAMES); info.inputs.len()],
            ..Block::default()
        };
        self.blocks = vec![block; info.labels.len()];
        self.info = Some(info.clone());
        if let Err(e) = self.viewer.log_packing(&self.view) {
            self.error.get_or_insert(e);
        }
    }

    fn wants(&self, step: usize) -> bool {
        (step as u64).is_multiple_of(self.every)
    }

    fn frame(&mut self, lane: usize, step: usize, x: &[f64], y: &[f64]) {
        if !self.wants(step) {
            return;
        }
        let info = self.info.as_ref().expect("start() comes first");
        let (along, rest) = if info.direction == crate::scene::Direction::Y { (y, &info.y0) } else { (x, &info.x0) };
        let b = &mut self.blocks[lane];
        b.frames.push(step as u64, step as f64 * info.dt, x, y);
        for (d, &i) in b.drive.iter_mut().zip(&info.inputs) {
            d.push(along[i] - rest[i]);
        }
        b.output.push(along[info.output] - rest[info.output]);
        if b.frames.len() == BLOCK_FRAMES {
            self.flush(lane);
        }
    }
}

/// Evaluate `genome` and show it at `target` while it runs (drawn every
/// `every` steps, default [`frame_every`]); the evaluation and its number of cases.
pub fn show_live(
    target: &Target,
    ev: &crate::Evaluator,
    genome: &crate::Genome,
    modes: bool,
    every: Option<u64>,
) -> Result<(crate::Evaluation, usize), Error> {
    let viewer = Viewer::open(target, &format!("{} {genome}", ev.scene().name))?;
    let mut logger = LiveLogger::new(&viewer, ev, genome, every);
    let (e, rec) = crate::record::in_memory(ev, genome, modes, Some(&mut logger))?;
    logger.finish()?;
    let view = EvaluationView::from_recording(rec, every)?;
    viewer.log_results(&view)?;
    viewer.close()?;
    Ok((e, view.cases.len()))
}

/// The output's magnitude spectrum (second half of the run), up to four
/// times the drive frequency.
fn spectrum(s: &[f64], dt: f64, omega: f64) -> (Vec<f64>, Vec<f64>) {
    let (w, m) = crate::measure::spectrum(&s[s.len() / 2..], dt);
    let keep: Vec<usize> = (1..w.len()).filter(|&k| w[k] <= 4.0 * omega).collect();
    (keep.iter().map(|&k| w[k]).collect(), keep.iter().map(|&k| m[k]).collect())
}

#[cfg(feature = "rerun")]
mod imp {
    use super::*;
    use rerun::{RecordingStream, RecordingStreamBuilder, TimeColumn};

    fn rr_err(e: impl std::fmt::Display) -> Error {
        Error::Invalid(format!("rerun: {e}"))
    }

    /// A connection to the viewer (or a file).
    pub struct Viewer {
        rec: RecordingStream,
    }

    const LIGHT: [u8; 4] = [250, 200, 90, 255];
    const HEAVY: [u8; 4] = [60, 80, 150, 255];

    impl Viewer {
        /// Open a recording stream to `target`.
        pub fn open(target: &Target, name: &str) -> Result<Viewer, Error> {
            let b = RecordingStreamBuilder::new("grainlogic").recording_name(name);
            let rec = match target {
                Target::Save(p) => b.save(p).map_err(rr_err)?,
                Target::Spawn => b.spawn().map_err(rr_err)?,
                Target::Connect(None) => b.connect_grpc().map_err(rr_err)?,
                Target::Connect(Some(url)) => b.connect_grpc_opts(url.clone()).map_err(rr_err)?,
            };
            Ok(Viewer { rec })
        }

        fn box_lines(&self, prefix: &str, lx: f64, ly: f64) -> Result<(), Error> {
            let walls = [[[0.0, 0.0], [lx as f32, 0.0]], [[0.0, ly as f32], [lx as f32, ly as f32]]];
            self.rec
                .log_static(
                    format!("{prefix}/walls"),
                    &rerun::LineStrips2D::new(walls).with_colors([[0, 0, 0, 255]]).with_radii([0.003]),
                )
                .map_err(rr_err)?;
            let sides = [[[0.0, 0.0], [0.0, ly as f32]], [[lx as f32, 0.0], [lx as f32, ly as f32]]];
            self.rec
                .log_static(
                    format!("{prefix}/periodic_box"),
                    &rerun::LineStrips2D::new(sides).with_colors([[120, 120, 120, 255]]).with_radii([0.001]),
                )
                .map_err(rr_err)
        }

        /// Log an evaluation: per case on the `time` timeline (simulated
        /// time) the packing, ports, drive and output; the output spectrum
        /// with the drive frequency; the modes and band gap; gains and fitness.
        pub fn log_evaluation(&self, v: &EvaluationView) -> Result<(), Error> {
            self.log_packing(v)?;
            for (label, c) in &v.cases {
                for b in c.blocks() {
                    self.log_block(v, label, &b)?;
                }
            }
            self.log_results(v)
        }

        /// Log what is drawn before the packing moves: the box and walls,
        /// the relaxed packing, and per case the disks' radii and colours and
        /// the ports' marks. Uses the view's packing fields and case labels only.
        pub fn log_packing(&self, v: &EvaluationView) -> Result<(), Error> {
            let colors: Vec<[u8; 4]> = v.bits.iter().map(|&b| if b == 0 { LIGHT } else { HEAVY }).collect();
            let radii: Vec<f32> = v.radius.iter().map(|&r| r as f32).collect();
            self.box_lines("packing", v.lx, v.ly)?;
            let rest: Vec<[f32; 2]> = v.x0.iter().zip(&v.y0).map(|(&x, &y)| [x as f32, y as f32]).collect();
            self.rec
                .log_static(
                    "packing/relaxed",
                    &rerun::Points2D::new(rest).with_radii(radii.clone()).with_colors(colors.clone()),
                )
                .map_err(rr_err)?;
            for label in &v.labels {
                let base = format!("case/{label}");
                self.box_lines(&base, v.lx, v.ly)?;
                // Disks: radii and colours once; positions come in blocks of frames.
                self.rec
                    .log_static(
                        format!("{base}/disks"),
                        &rerun::Points2D::update_fields().with_radii(radii.clone()).with_colors(colors.clone()),
                    )
                    .map_err(rr_err)?;
                // Ports: inputs red, output green.
                let ports = v.ports();
                let port_colors: Vec<[u8; 4]> =
                    ports.iter().map(|&i| if i == v.output { [0, 170, 0, 255] } else { [220, 30, 30, 255] }).collect();
                let port_labels: Vec<String> =
                    ports.iter().map(|&i| if i == v.output { format!("out {i}") } else { format!("in {i}") }).collect();
                let names: Vec<String> =
                    v.inputs.iter().map(|i| format!("input {i}")).chain(["output x".to_string()]).collect();
                let input_colors = [[220, 30, 30, 255], [230, 140, 30, 255]];
                let series_colors: Vec<[u8; 4]> =
                    (0..v.inputs.len()).map(|k| input_colors[k % 2]).chain([[0, 170, 0, 255]]).collect();
                self.rec
                    .log_static(
                        format!("{base}/signals"),
                        &rerun::SeriesLines::new().with_names(names).with_colors(series_colors),
                    )
                    .map_err(rr_err)?;
                self.rec
                    .log_static(
                        format!("{base}/ports"),
                        &rerun::Points2D::update_fields()
                            .with_radii(ports.iter().map(|&i| 0.45 * v.radius[i] as f32).collect::<Vec<_>>())
                            .with_colors(port_colors)
                            .with_labels(port_labels),
                    )
                    .map_err(rr_err)?;
            }
            Ok(())
        }

        /// Log a block of drawn frames of case `label`: the disks' and ports'
        /// positions and the drive and output time series, column by column.
        pub fn log_block(&self, v: &EvaluationView, label: &str, b: &Block) -> Result<(), Error> {
            let f = &b.frames;
            let time = || TimeColumn::new_duration_secs("time", f.times.iter().copied());
            let step = || TimeColumn::new_sequence("step", f.steps.iter().map(|&s| s as i64));
            let base = format!("case/{label}");
            let n = f.particles.max(1);
            let cols = rerun::Points2D::update_fields()
                .with_positions(f.positions.iter().copied())
                .columns(std::iter::repeat_n(n, f.len()))
                .map_err(rr_err)?;
            self.rec.send_columns(format!("{base}/disks"), [time(), step()], cols).map_err(rr_err)?;
            let ports = v.ports();
            let ppos: Vec<[f32; 2]> = f.positions.chunks(n).flat_map(|frame| ports.iter().map(|&i| frame[i])).collect();
            let cols = rerun::Points2D::update_fields()
                .with_positions(ppos)
                .columns(std::iter::repeat_n(ports.len(), f.len()))
                .map_err(rr_err)?;
            self.rec.send_columns(format!("{base}/ports"), [time(), step()], cols).map_err(rr_err)?;
            // The inputs' drives and the output, as the series of one plot.
            let k = b.drive.len() + 1;
            let values: Vec<f64> =
                (0..f.len()).flat_map(|j| b.drive.iter().map(move |d| d[j]).chain([b.output[j]])).collect();
            let cols = rerun::Scalars::new(values).columns(std::iter::repeat_n(k, f.len())).map_err(rr_err)?;
            self.rec.send_columns(format!("{base}/signals"), [time(), step()], cols).map_err(rr_err)
        }

        /// Log what is known once the run is over: per case the output
        /// spectrum, the drive frequency and the gain; the modes and band
        /// gap; gains and fitness.
        pub fn log_results(&self, v: &EvaluationView) -> Result<(), Error> {
            for (label, c) in &v.cases {
                let base = format!("case/{label}");
                // Spectrum, and the drive frequency as a single bar.
                let (w, m) = &c.spectrum;
                self.rec
                    .log_static(
                        format!("{base}/spectrum/output"),
                        &rerun::BarChart::new(m.as_slice()).with_abscissa(w.as_slice()),
                    )
                    .map_err(rr_err)?;
                let top = m.iter().cloned().fold(0.0, f64::max);
                self.rec
                    .log_static(
                        format!("{base}/spectrum/drive_frequency"),
                        &rerun::BarChart::new([top].as_slice())
                            .with_abscissa([v.omega].as_slice())
                            .with_color([220, 30, 30, 255]),
                    )
                    .map_err(rr_err)?;
                self.rec
                    .log_static(format!("{base}/gain"), &rerun::TextDocument::new(format!("G{label} = {:.6}", c.gain)))
                    .map_err(rr_err)?;
            }
            if let Some(f) = &v.eigenfrequencies {
                self.rec.log_static("modes/eigenfrequencies", &rerun::BarChart::new(f.as_slice())).map_err(rr_err)?;
            }
            if let Some((w, lo, hi)) = v.band_gap {
                self.rec
                    .log_static(
                        "modes/band_gap",
                        &rerun::TextDocument::new(format!("band gap {w:.6}: from {lo:.6} to {hi:.6}")),
                    )
                    .map_err(rr_err)?;
            }
            let gains: Vec<String> = v.cases.iter().map(|(l, c)| format!("G{l} = {:.6}", c.gain)).collect();
            self.rec
                .log_static(
                    "evaluation",
                    &rerun::TextDocument::new(format!(
                        "scene {}\ngenome {}\n{}\n{} = {:.6}",
                        v.scene,
                        v.genome,
                        gains.join("\n"),
                        v.fitness.0,
                        v.fitness.1
                    )),
                )
                .map_err(rr_err)
        }

        /// Log one generation of an evolution on the `generation` timeline.
        pub fn log_generation(
            &self,
            replicate: usize,
            log: &crate::search::GenerationLog,
            best: Option<&EvaluationView>,
        ) -> Result<(), Error> {
            self.rec.set_time_sequence("generation", log.generation as i64);
            let base = format!("evolve/replicate_{replicate}");
            self.rec.log(format!("{base}/fitness/best"), &rerun::Scalars::new([log.best_fitness])).map_err(rr_err)?;
            self.rec.log(format!("{base}/fitness/mean"), &rerun::Scalars::new([log.mean_fitness])).map_err(rr_err)?;
            let front: Vec<[f32; 2]> =
                log.ages.iter().zip(&log.fitnesses).map(|(&a, &f)| [a as f32, f as f32]).collect();
            self.rec
                .log(format!("{base}/age_fitness"), &rerun::Points2D::new(front).with_radii([0.15]))
                .map_err(rr_err)?;
            if let Some(v) = best {
                let colors: Vec<[u8; 4]> = v.bits.iter().map(|&b| if b == 0 { LIGHT } else { HEAVY }).collect();
                let pos: Vec<[f32; 2]> = v.x0.iter().zip(&v.y0).map(|(&x, &y)| [x as f32, y as f32]).collect();
                self.rec
                    .log(
                        format!("{base}/best_design"),
                        &rerun::Points2D::new(pos)
                            .with_radii(v.radius.iter().map(|&r| r as f32).collect::<Vec<_>>())
                            .with_colors(colors),
                    )
                    .map_err(rr_err)?;
            }
            Ok(())
        }

        /// Flush and close.
        pub fn close(self) -> Result<(), Error> {
            self.rec.flush_blocking().map_err(rr_err)
        }
    }
}

#[cfg(not(feature = "rerun"))]
mod imp {
    use super::*;

    /// Without the `rerun` feature there is no viewer.
    pub struct Viewer;

    impl Viewer {
        /// Always an error: this build has no Rerun support.
        pub fn open(_target: &Target, _name: &str) -> Result<Viewer, Error> {
            Err(Error::Invalid(
                "--rerun: this grainlogic was built without Rerun support (cargo build --features rerun)".into(),
            ))
        }
        /// Unreachable without a viewer.
        pub fn log_evaluation(&self, _v: &EvaluationView) -> Result<(), Error> {
            Ok(())
        }
        /// Unreachable without a viewer.
        pub fn log_packing(&self, _v: &EvaluationView) -> Result<(), Error> {
            Ok(())
        }
        /// Unreachable without a viewer.
        pub fn log_block(&self, _v: &EvaluationView, _label: &str, _b: &Block) -> Result<(), Error> {
            Ok(())
        }
        /// Unreachable without a viewer.
        pub fn log_results(&self, _v: &EvaluationView) -> Result<(), Error> {
            Ok(())
        }
        /// Unreachable without a viewer.
        pub fn log_generation(
            &self,
            _r: usize,
            _l: &crate::search::GenerationLog,
            _b: Option<&EvaluationView>,
        ) -> Result<(), Error> {
            Ok(())
        }
        /// Unreachable without a viewer.
        pub fn close(self) -> Result<(), Error> {
            Ok(())
        }
    }
}

pub use imp::Viewer;
