//! The viewer with Rerun: streams, files and the entities logged.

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
        let front: Vec<[f32; 2]> = log.ages.iter().zip(&log.fitnesses).map(|(&a, &f)| [a as f32, f as f32]).collect();
        self.rec.log(format!("{base}/age_fitness"), &rerun::Points2D::new(front).with_radii([0.15])).map_err(rr_err)?;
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
