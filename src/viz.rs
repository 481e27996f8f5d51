//! The Rerun viewer: live logging, `.rrd` files and replays.
//!
//! An evaluation is first gathered into an [`EvaluationView`], from a live
//! run or from an archived recording alike, and only then logged, so that a
//! replay and a live evaluation of the same genome log the same data.
//! Trajectories and time series go out column by column (`send_columns`).

use crate::error::Error;
use crate::record::Recording;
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

/// One case of an evaluation, as shown.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CaseView {
    /// Steps of the frames.
    pub steps: Vec<u64>,
    /// Simulated time of each frame.
    pub times: Vec<f64>,
    /// Every particle's position, frame after frame (`particles` per frame),
    /// as the viewer draws them.
    pub positions: Vec<[f32; 2]>,
    /// Particles per frame.
    pub particles: usize,
    /// Each input's displacement from its rest position, per frame.
    pub drive: Vec<Vec<f64>>,
    /// The output's displacement along the drive, per frame.
    pub output: Vec<f64>,
    /// Magnitude spectrum of the output's second half: (omega, |X|).
    pub spectrum: (Vec<f64>, Vec<f64>),
    /// The gain of this case.
    pub gain: f64,
}

/// Everything an evaluation shows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EvaluationView {
    /// Scene name.
    pub scene: String,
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

impl EvaluationView {
    /// The view of an archived recording (no simulation).
    pub fn from_recording(rec: &Recording) -> Result<EvaluationView, Error> {
        let bad = |what: &str| Error::Invalid(format!("{}: the recording has no {what}", rec.path.display()));
        let scene = rec.scene.as_ref().ok_or_else(|| bad("/scene"))?;
        let p = rec.packing.as_ref().ok_or_else(|| bad("/packing"))?;
        let e = rec.evaluation.as_ref().ok_or_else(|| bad("/evaluation"))?;
        let analysed = crate::analyse::analyse(rec, Default::default())?;
        let along_y = p.direction == "y";
        let inputs: Vec<usize> = p.inputs.iter().map(|&i| i as usize).collect();
        let out = p.output as usize;
        let rest = |i: usize| if along_y { p.y[i] } else { p.x[i] };
        let dt = e.dt * e.record_every.max(1) as f64;
        let mut cases = BTreeMap::new();
        for (label, frames) in &rec.frames {
            let drives = rec.drives.get(label).cloned().unwrap_or_default();
            let output: Vec<f64> =
                frames.iter().map(|f| (if along_y { f.y[out] } else { f.x[out] }) - rest(out)).collect();
            let drive =
                (0..inputs.len()).map(|k| drives.iter().map(|d| d.position[k] - rest(inputs[k])).collect()).collect();
            cases.insert(
                label.clone(),
                CaseView {
                    steps: frames.iter().map(|f| f.step).collect(),
                    times: frames.iter().map(|f| f.time).collect(),
                    positions: frames
                        .iter()
                        .flat_map(|f| f.x.iter().zip(&f.y).map(|(&a, &b)| [a as f32, b as f32]))
                        .collect(),
                    particles: p.x.len(),
                    spectrum: spectrum(&output, dt, e.omega),
                    drive,
                    output,
                    gain: analysed.gains.get(&format!("G{label}")).copied().unwrap_or(0.0),
                },
            );
        }
        let bits = scene.genome.bytes().map(|b| b - b'0').collect();
        Ok(EvaluationView {
            scene: analysed.scene.clone(),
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
            let n = v.x0.len();
            for (label, c) in &v.cases {
                let time = || TimeColumn::new_duration_secs("time", c.times.iter().copied());
                let step = || TimeColumn::new_sequence("step", c.steps.iter().map(|&s| s as i64));
                let base = format!("case/{label}");
                self.box_lines(&base, v.lx, v.ly)?;
                // Disks: radii and colours once, positions as one column of frames.
                self.rec
                    .log_static(
                        format!("{base}/disks"),
                        &rerun::Points2D::update_fields().with_radii(radii.clone()).with_colors(colors.clone()),
                    )
                    .map_err(rr_err)?;
                let pos = c.positions.clone();
                let cols = rerun::Points2D::update_fields()
                    .with_positions(pos)
                    .columns(std::iter::repeat_n(n, c.times.len()))
                    .map_err(rr_err)?;
                self.rec.send_columns(format!("{base}/disks"), [time(), step()], cols).map_err(rr_err)?;
                // Ports: inputs red, output green.
                let ports: Vec<usize> = v.inputs.iter().copied().chain([v.output]).collect();
                let port_colors: Vec<[u8; 4]> =
                    ports.iter().map(|&i| if i == v.output { [0, 170, 0, 255] } else { [220, 30, 30, 255] }).collect();
                let port_labels: Vec<String> =
                    ports.iter().map(|&i| if i == v.output { format!("out {i}") } else { format!("in {i}") }).collect();
                self.rec
                    .log_static(
                        format!("{base}/ports"),
                        &rerun::Points2D::update_fields()
                            .with_radii(ports.iter().map(|&i| 0.45 * v.radius[i] as f32).collect::<Vec<_>>())
                            .with_colors(port_colors)
                            .with_labels(port_labels),
                    )
                    .map_err(rr_err)?;
                let ppos: Vec<[f32; 2]> =
                    c.positions.chunks(c.particles.max(1)).flat_map(|frame| ports.iter().map(|&i| frame[i])).collect();
                let cols = rerun::Points2D::update_fields()
                    .with_positions(ppos)
                    .columns(std::iter::repeat_n(ports.len(), c.times.len()))
                    .map_err(rr_err)?;
                self.rec.send_columns(format!("{base}/ports"), [time(), step()], cols).map_err(rr_err)?;
                // Time series.
                for (k, d) in c.drive.iter().enumerate() {
                    let cols = rerun::Scalars::new(d.iter().copied()).columns_of_unit_batches().map_err(rr_err)?;
                    self.rec
                        .send_columns(format!("{base}/signals/input_{}", v.inputs[k]), [time(), step()], cols)
                        .map_err(rr_err)?;
                }
                let cols = rerun::Scalars::new(c.output.iter().copied()).columns_of_unit_batches().map_err(rr_err)?;
                self.rec.send_columns(format!("{base}/signals/output_x"), [time(), step()], cols).map_err(rr_err)?;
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
