//! The Rerun viewer: live logging, `.rrd` files and replays.
//!
//! An evaluation is first gathered into an [`EvaluationView`], from a live
//! run or from an archived recording alike, and only then logged, so that a
//! replay and a live evaluation of the same genome log the same data.
//! Trajectories and time series go out column by column (`send_columns`).

pub mod draw;
pub mod layout;

use crate::error::Error;
use crate::recording::{Recording, Track};
use crate::scene::{Case, Named, PairRule};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// How an evaluation is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewOptions {
    /// Steps between drawn frames (default: [`frame_every`]).
    pub every: Option<u64>,
    /// Factor by which the disks' displacements from their relaxed
    /// positions are drawn enlarged (`--rerun-magnify`); 1 draws them as
    /// they are. Contacts and the response are computed from the true
    /// positions.
    pub magnify: f64,
}

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions { every: None, magnify: 1.0 }
    }
}

impl ViewOptions {
    /// Checked options: `magnify` a finite number from 1 to 1000.
    pub fn new(every: Option<u64>, magnify: Option<f64>) -> Result<ViewOptions, Error> {
        let magnify = magnify.unwrap_or(1.0);
        if !(magnify.is_finite() && (1.0..=1000.0).contains(&magnify)) {
            return Err(Error::Invalid(format!("--rerun-magnify {magnify}: expected a number from 1 to 1000")));
        }
        if every == Some(0) {
            return Err(Error::Invalid("--rerun-every 0: expected a number of steps of at least 1".into()));
        }
        Ok(ViewOptions { every, magnify })
    }
}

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
/// this many as it goes, and a replay in the same blocks. Each block is a
/// chunk per entity to encode, which costs more than its frames (a paper
/// run, about 900 frames a case, is one block); a long run still reaches
/// the viewer as it goes, every 2048 frames (about 70 drive periods).
pub const BLOCK_FRAMES: usize = 2048;

/// Drawn frames of a case, with their samples of the time series.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Block {
    /// The frames.
    pub frames: Track,
    /// Each input's displacement from its rest position, per frame.
    pub drive: Vec<Vec<f64>>,
    /// The output's displacement along the drive, per frame.
    pub output: Vec<f64>,
    /// The further outputs' displacements, per frame (in the order of
    /// `ports.more_outputs`).
    pub more_outputs: Vec<Vec<f64>>,
}

impl Block {
    fn clear(&mut self) {
        self.frames.clear();
        for d in self.drive.iter_mut().chain(&mut self.more_outputs) {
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
    /// The further outputs' displacements, per drawn sample.
    pub more_outputs: Vec<Vec<f64>>,
    /// Magnitude spectrum of the output's second half, from every sample: (omega, |X|).
    pub spectrum: (Vec<f64>, Vec<f64>),
    /// The same of each further output, in the order of `more_outputs`.
    pub more_spectra: Vec<(Vec<f64>, Vec<f64>)>,
    /// The gain of this case.
    pub gain: f64,
    /// Its gain at each of the drive's frequencies (the first is `gain`).
    pub gains: Vec<f64>,
    /// With the steady estimator: the case's status and its gain's error
    /// estimate, as the truth table shows them.
    pub steady: Option<String>,
    /// Each disk's response at the drive frequency, from the drawn frames.
    pub response: draw::Response,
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
    /// Bias particles (driven in every case).
    pub bias: Vec<usize>,
    /// Output particle.
    pub output: usize,
    /// Further output particles (marked as outputs; the signals show the
    /// first's).
    pub more_outputs: Vec<usize>,
    /// Box.
    pub lx: f64,
    /// Box height.
    pub ly: f64,
    /// Drive frequency (the first component's).
    pub omega: f64,
    /// Every drive frequency, the first first (empty: `omega` alone).
    pub drive: Vec<f64>,
    /// Cases by label.
    pub cases: BTreeMap<String, CaseView>,
    /// Eigenfrequencies, when computed.
    pub eigenfrequencies: Option<Vec<f64>>,
    /// Band gap (width, low, high), when computed.
    pub band_gap: Option<(f64, f64, f64)>,
    /// Fitness name and value.
    pub fitness: (String, f64),
    /// Disk masses.
    pub mass: Vec<f64>,
    /// Disk stiffnesses.
    pub stiffness: Vec<f64>,
    /// How stiffnesses combine for a contact.
    pub pair_rule: Option<PairRule>,
    /// Whether x is periodic.
    pub periodic_x: bool,
    /// Whether the drive is along y (else x).
    pub along_y: bool,
    /// The drive amplitude.
    pub drive_amplitude: f64,
    /// Whether the modes are (or will be) computed.
    pub with_modes: bool,
    /// Mass-weighted mode shapes as columns of `2n` rows (x, y per disk), column-major.
    pub mode_shapes: Option<Vec<f64>>,
    /// How it is drawn.
    pub options: ViewOptions,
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
                    more_outputs: self.more_outputs.iter().map(|d| d[a..b].to_vec()).collect(),
                }
            })
            .collect()
    }
}

/// A value per drive frequency: those listed, or `one` alone.
fn per_frequency(listed: &[f64], one: f64) -> Vec<f64> {
    if listed.is_empty() {
        vec![one]
    } else {
        listed.to_vec()
    }
}

impl CaseView {
    /// The gain at each drive frequency, or the one gain.
    pub fn gains_or_gain(&self) -> Vec<f64> {
        per_frequency(&self.gains, self.gain)
    }
}

impl EvaluationView {
    /// Every drive frequency (`omega` alone when none is listed).
    pub fn drive_frequencies(&self) -> Vec<f64> {
        per_frequency(&self.drive, self.omega)
    }

    /// The input particles, the bias particles, then the outputs.
    pub fn ports(&self) -> Vec<usize> {
        self.driven().into_iter().chain([self.output]).chain(self.more_outputs.iter().copied()).collect()
    }

    /// The driven particles: the inputs, then the bias particles.
    pub fn driven(&self) -> Vec<usize> {
        self.inputs.iter().chain(&self.bias).copied().collect()
    }

    /// The relaxed positions, as drawn.
    pub fn rest(&self) -> Vec<[f32; 2]> {
        self.x0.iter().zip(&self.y0).map(|(&x, &y)| [x as f32, y as f32]).collect()
    }

    /// The smallest and largest stiffness a contact between two of the
    /// packing's disks can have (from the disks' distinct stiffnesses).
    pub fn contact_stiffness_range(&self) -> (f64, f64) {
        let rule = self.pair_rule.unwrap_or(PairRule::Series);
        let mut ks: Vec<f64> = self.stiffness.iter().copied().filter(|k| k.is_finite()).collect();
        ks.sort_by(f64::total_cmp);
        ks.dedup();
        let all: Vec<f64> = ks.iter().flat_map(|&a| ks.iter().map(move |&b| rule.combine(a, b))).collect();
        let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = all.iter().copied().fold(0.0, f64::max);
        if lo.is_finite() {
            (lo, hi)
        } else {
            (1.0, 1.0)
        }
    }

    /// The packing part of the view of `genome` in `scene`, whose system is
    /// `sys`: what a live run and an evolution's best design share.
    fn packing(scene: &crate::scene::Scene, sys: &crate::physics::system::System, genome: &crate::Genome) -> Self {
        let scene = &*scene.with_ports_of(genome);
        EvaluationView {
            scene: scene.name.clone(),
            genome: genome.to_string(),
            radius: sys.radius.clone(),
            bits: genome.bits.clone(),
            contrast: scene.material.contrast.name(),
            inputs: scene.ports.inputs.to_vec(),
            bias: scene.ports.bias.to_vec(),
            output: scene.ports.output,
            more_outputs: scene.ports.more_outputs.clone(),
            lx: sys.boundary.lx,
            ly: sys.boundary.ly,
            mass: sys.mass.clone(),
            stiffness: sys.stiffness.clone(),
            pair_rule: Some(sys.pair_rule),
            periodic_x: sys.boundary.periodic_x,
            ..EvaluationView::default()
        }
    }

    /// What the contact network needs of the packing.
    pub fn contacts(&self) -> draw::Contacts {
        draw::Contacts {
            radius: self.radius.clone(),
            stiffness: self.stiffness.clone(),
            pair_rule: self.pair_rule,
            lx: self.lx,
            periodic_x: self.periodic_x,
        }
    }

    /// The material values of bits 0 and 1 that the genome switches, by
    /// the disks that have them.
    pub fn material_values(&self) -> [Option<f64>; 2] {
        let values = if self.contrast == "stiffness" { &self.stiffness } else { &self.mass };
        let mut out = [None, None];
        for (&b, &v) in self.bits.iter().zip(values) {
            out[usize::from(b != 0)].get_or_insert(v);
        }
        out
    }

    /// The drawn position of disk `i` at `p`: its displacement from the
    /// relaxed position enlarged by the magnification.
    pub fn drawn(&self, i: usize, p: [f32; 2]) -> [f32; 2] {
        let m = self.options.magnify;
        if m == 1.0 {
            return p;
        }
        let (x0, y0) = (self.x0.get(i).copied().unwrap_or(0.0), self.y0.get(i).copied().unwrap_or(0.0));
        [(x0 + m * (f64::from(p[0]) - x0)) as f32, (y0 + m * (f64::from(p[1]) - y0)) as f32]
    }

    /// The response of the disks of case view `c` at the drive frequency.
    fn response_of(&self, c: &CaseView) -> draw::Response {
        let f = &c.frames;
        let n = f.particles;
        let rest = if self.along_y { &self.y0 } else { &self.x0 };
        let axis = usize::from(self.along_y);
        if rest.len() != n || f.positions.len() != f.len() * n {
            return draw::Response::default();
        }
        draw::response(&f.times, n, self.omega, |k, i| f64::from(f.positions[k * n + i][axis]) - rest[i])
    }

    /// The view of a recording, archived or gathered live (no simulation):
    /// what is drawn every `every` steps (by default [`frame_every`]; a
    /// multiple of the recording's own decimation), the spectrum and gains
    /// from every sample.
    pub fn from_recording(mut rec: Recording, options: ViewOptions) -> Result<EvaluationView, Error> {
        let every_asked = options.every;
        let bad = |what: &str| Error::Invalid(format!("{}: the recording has no {what}", rec.path.display()));
        let scene = rec.scene.clone().ok_or_else(|| bad("/scene"))?;
        let p = rec.packing.clone().ok_or_else(|| bad("/packing"))?;
        let e = rec.evaluation.clone().ok_or_else(|| bad("/evaluation"))?;
        let analysed = crate::recording::analyse::analyse(&rec, Default::default())?;
        let along_y = p.direction == "y";
        let inputs: Vec<usize> = p.inputs.iter().map(|&i| i as usize).collect();
        let bias: Vec<usize> = p.bias.iter().map(|&i| i as usize).collect();
        let driven: Vec<usize> = inputs.iter().chain(&bias).copied().collect();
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
        let drive_omegas: Vec<f64> = analysed.first_output_spectrum().iter().map(|a| a.omega).collect();
        let mut cases = BTreeMap::new();
        for (label, series) in std::mem::take(&mut rec.outputs) {
            let output: Vec<f64> = series.iter().map(|v| v - rest(out)).collect();
            let drive: Vec<Vec<f64>> = match rec.inputs.get(&label) {
                Some(s) => s.iter().zip(&driven).map(|(s, &i)| s.iter().map(|v| v - rest(i)).collect()).collect(),
                None => Vec::new(),
            };
            let top = drive_omegas.iter().copied().fold(e.omega, f64::max);
            let steady = e.estimator == crate::scene::Estimator::Steady.name();
            let spectrum = spectrum(&output, dt, top, steady);
            let thin = |s: &[f64]| s.iter().step_by(stride).copied().collect::<Vec<f64>>();
            // Sample k was taken at step k * every, as the recorder writes it.
            let steps: Vec<u64> = (0..output.len() as u64).step_by(stride).map(|k| k * every).collect();
            let times = steps.iter().map(|&s| s as f64 * e.dt).collect();
            let frames = rec.track(&label, p.x.len(), drawn).unwrap_or_default();
            if frames.positions.len() != frames.len() * p.x.len() {
                return Err(Error::Invalid(format!(
                    "{}: a frame of {} does not hold one position per disk ({})",
                    rec.path.display(),
                    crate::recording::topics::frames(&label),
                    p.x.len()
                )));
            }
            let gain = Case::from_label(&label).and_then(|c| analysed.gains.get(c)).unwrap_or(0.0);
            let gains = analysed
                .first_output_spectrum()
                .iter()
                .map(|a| Case::from_label(&label).and_then(|c| a.gains.get(c)).unwrap_or(0.0))
                .collect();
            let more: Vec<Vec<f64>> = p
                .more_outputs
                .iter()
                .zip(rec.more_outputs.get(&label).map(Vec::as_slice).unwrap_or_default())
                .map(|(&o, s)| s.iter().map(|v| v - rest(o as usize)).collect())
                .collect();
            let more_spectra = more.iter().map(|s| self::spectrum(s, dt, top, steady)).collect();
            let more_outputs = more.iter().map(|s| thin(s)).collect();
            let (drive, output) = (drive.iter().map(|d| thin(d)).collect(), thin(&output));
            let steady = analysed.steady.as_ref().and_then(|m| m.get(&label)).map(steady_summary);
            cases.insert(
                label,
                CaseView {
                    steps,
                    times,
                    frames,
                    spectrum,
                    more_spectra,
                    drive,
                    output,
                    more_outputs,
                    gain,
                    gains,
                    steady,
                    ..Default::default()
                },
            );
        }
        let bits = scene.genome.split(':').next().unwrap_or_default().bytes().map(|b| b - b'0').collect();
        let n2 = 2 * p.x.len();
        let mode_shapes = rec.modes.as_ref().map(|m| m.shapes.clone()).filter(|s| {
            let cols = rec.modes.as_ref().map_or(0, |m| m.frequencies.len());
            !s.is_empty() && s.len() == n2 * cols && s.iter().all(|v| v.is_finite())
        });
        let mut view = EvaluationView {
            scene: analysed.scene.clone(),
            labels: cases.keys().cloned().collect(),
            genome: scene.genome.clone(),
            x0: p.x.clone(),
            y0: p.y.clone(),
            radius: p.radius.clone(),
            bits,
            contrast: p.contrast.clone(),
            inputs,
            bias,
            output: out,
            more_outputs: p.more_outputs.iter().map(|&i| i as usize).collect(),
            lx: p.lx,
            ly: p.ly,
            omega: e.omega,
            drive: drive_omegas,
            cases,
            eigenfrequencies: rec.modes.as_ref().map(|m| m.frequencies.clone()),
            band_gap: rec.modes.as_ref().and_then(|m| m.band_gap.as_ref()).map(|b| (b.width, b.low, b.high)),
            fitness: (e.fitness_name.clone(), analysed.fitness.value),
            mass: p.mass.clone(),
            stiffness: p.stiffness.clone(),
            pair_rule: PairRule::from_name(&p.pair_rule),
            periodic_x: p.periodic_x,
            along_y,
            drive_amplitude: e.amplitude,
            with_modes: rec.modes.is_some(),
            mode_shapes,
            options,
        };
        view.respond();
        Ok(view)
    }

    /// Each case's response at the drive, from its frames.
    fn respond(&mut self) {
        let responses: Vec<draw::Response> = self.cases.values().map(|c| self.response_of(c)).collect();
        for (c, r) in self.cases.values_mut().zip(responses) {
            c.response = r;
        }
    }
}

/// Show a recording (read back or gathered live) at `target`, drawn as
/// `options` say; returns its number of cases.
pub fn show(target: &Target, rec: Recording, options: ViewOptions) -> Result<usize, Error> {
    let view = EvaluationView::from_recording(rec, options)?;
    let viewer = Viewer::open(target, &format!("{} {}", view.scene, view.genome))?;
    viewer.log_evaluation(&view)?;
    viewer.close()?;
    Ok(view.cases.len())
}

/// The view of a design that an evolution shows per generation: its
/// relaxed packing and materials (no cases).
pub fn design_view(ev: &crate::Evaluator, genome: &str) -> Result<EvaluationView, Error> {
    let g = ev.genome(genome)?;
    let e = ev.evaluate(&g, crate::Options::default())?;
    let sys = crate::physics::system::System::new(ev.scene(), &g);
    let cases = e
        .gains
        .iter()
        .map(|(c, gain)| (c.label().to_string(), CaseView { gain, ..Default::default() }))
        .collect::<BTreeMap<_, _>>();
    Ok(EvaluationView {
        labels: cases.keys().cloned().collect(),
        x0: e.relaxed.x,
        y0: e.relaxed.y,
        cases,
        fitness: (e.fitness.name.clone(), e.fitness.value),
        ..EvaluationView::packing(ev.scene(), &sys, &g)
    })
}

/// Logs a run to the viewer while it is simulated: the packing when the
/// run starts, then the drawn frames in blocks of [`BLOCK_FRAMES`], so that
/// the viewer's threads encode them while the simulation goes on.
pub struct LiveLogger<'a> {
    viewer: &'a Viewer,
    /// The packing part of the view, completed when the run starts.
    view: EvaluationView,
    every: u64,
    info: Option<crate::physics::dynamics::RunInfo>,
    blocks: Vec<Block>,
    /// Every drawn frame per lane, for the response at the drive.
    kept: Vec<Track>,
    /// The frames of earlier runs' cases (a steady evaluation replays its
    /// cases in a run per length of their stretch), by case label.
    done: BTreeMap<String, Track>,
    error: Option<Error>,
}

impl<'a> LiveLogger<'a> {
    /// A logger of `genome` in `ev`'s scene, drawn as `options` say, with
    /// room for the modes if they are computed.
    pub fn new(
        viewer: &'a Viewer,
        ev: &crate::Evaluator,
        genome: &crate::Genome,
        with_modes: bool,
        options: ViewOptions,
    ) -> Self {
        let sys = crate::physics::system::System::new(ev.scene(), genome);
        let view = EvaluationView { with_modes, options, ..EvaluationView::packing(ev.scene(), &sys, genome) };
        LiveLogger {
            viewer,
            view,
            every: 1,
            info: None,
            blocks: Vec::new(),
            kept: Vec::new(),
            done: BTreeMap::new(),
            error: None,
        }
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

    /// Log what is left of the run; the first error of the run, if any,
    /// or the frames drawn, by case label.
    pub fn finish(mut self) -> Result<BTreeMap<String, Track>, Error> {
        for lane in 0..self.blocks.len() {
            self.flush(lane);
        }
        if let Some(e) = self.error {
            return Err(e);
        }
        let labels = self.info.map(|i| i.labels).unwrap_or_default();
        self.done.extend(labels.into_iter().zip(self.kept));
        Ok(self.done)
    }
}

impl crate::physics::dynamics::Observer for LiveLogger<'_> {
    fn start(&mut self, info: &crate::physics::dynamics::RunInfo) {
        // A run after another: the earlier run's cases are done.
        for lane in 0..self.blocks.len() {
            self.flush(lane);
        }
        if let Some(earlier) = self.info.take() {
            self.done.extend(earlier.labels.into_iter().zip(std::mem::take(&mut self.kept)));
        }
        self.every = self.view.options.every.unwrap_or_else(|| frame_every(info.dt, info.omega, 1)).max(1);
        self.view.x0 = info.x0.clone();
        self.view.y0 = info.y0.clone();
        self.view.labels = self.done.keys().cloned().chain(info.labels.iter().cloned()).collect();
        self.view.omega = info.omega;
        self.view.drive = info.waveform.components().iter().map(|c| c.0).collect();
        self.view.along_y = info.direction == crate::scene::Direction::Y;
        let n = info.x0.len();
        let block = Block {
            frames: Track::new(n),
            drive: vec![Vec::with_capacity(BLOCK_FRAMES); info.driven.len()],
            more_outputs: vec![Vec::with_capacity(BLOCK_FRAMES); info.more_outputs.len()],
            ..Block::default()
        };
        self.blocks = vec![block; info.labels.len()];
        self.kept = vec![Track::new(n); info.labels.len()];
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
        self.kept[lane].push(step as u64, step as f64 * info.dt, x, y);
        for (d, &i) in b.drive.iter_mut().zip(&info.driven) {
            d.push(along[i] - rest[i]);
        }
        b.output.push(along[info.output] - rest[info.output]);
        for (d, &o) in b.more_outputs.iter_mut().zip(&info.more_outputs) {
            d.push(along[o] - rest[o]);
        }
        if b.frames.len() == BLOCK_FRAMES {
            self.flush(lane);
        }
    }
}

/// Evaluate `genome` and show it at `target` while it runs (drawn as
/// `options` say); the evaluation and its number of cases.
pub fn show_live(
    target: &Target,
    ev: &crate::Evaluator,
    genome: &crate::Genome,
    modes: bool,
    options: ViewOptions,
) -> Result<(crate::Evaluation, usize), Error> {
    let viewer = Viewer::open(target, &format!("{} {genome}", ev.scene().name))?;
    let mut logger = LiveLogger::new(&viewer, ev, genome, modes, options);
    let (e, rec) = crate::recording::in_memory(ev, genome, modes, Some(&mut logger))?;
    let frames = logger.finish()?;
    let mut view = EvaluationView::from_recording(rec, options)?;
    // The recording in memory holds the signals only; the frames are those
    // the logger drew, the same a replay of a recording draws.
    for (label, track) in frames {
        if let Some(c) = view.cases.get_mut(&label) {
            c.frames = track;
        }
    }
    view.respond();
    viewer.log_results(&view)?;
    viewer.close()?;
    Ok((e, view.cases.len()))
}

/// A steady case's status and error estimate, briefly.
fn steady_summary(c: &crate::evaluate::steady::SteadyCase) -> String {
    let error = c.error.map(|e| format!(" ± {e:.1e}")).unwrap_or_default();
    match c.status.as_str() {
        "subharmonic" => format!("subharmonic (period {}){error}", c.order),
        s => format!("{s}{error}"),
    }
}

/// The output's magnitude spectrum, up to four times the drive frequency:
/// of the run's second half, or of the whole of a `steady` response's
/// stretch (whole periods of it, from the start).
fn spectrum(s: &[f64], dt: f64, omega: f64, steady: bool) -> (Vec<f64>, Vec<f64>) {
    let from = if steady { 0 } else { s.len() / 2 };
    let (w, m) = crate::evaluate::measure::spectrum(&s[from..], dt);
    let keep: Vec<usize> = (1..w.len()).filter(|&k| w[k] <= 4.0 * omega).collect();
    (keep.iter().map(|&k| w[k]).collect(), keep.iter().map(|&k| m[k]).collect())
}

#[cfg(feature = "rerun")]
#[path = "rerun.rs"]
mod imp;
#[cfg(not(feature = "rerun"))]
#[path = "stub.rs"]
mod imp;

pub use imp::Viewer;
