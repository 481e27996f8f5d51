//! The messages of a recording, built from an evaluation; and the frames
//! of a case as the viewer draws them.

use super::{proto, Recording, SCHEMA_VERSION};
use crate::error::Error;
use crate::evaluate::steady::{CaseOrbit, Level};
use crate::evaluate::{Evaluation, Evaluator};
use crate::physics::dynamics::{Observer, RunInfo};
use crate::physics::modes::Modes;
use crate::physics::system::System;
use crate::scene::genome::Genome;
use crate::scene::{Direction, LoadedScene, Named};
use std::path::PathBuf;

/// The `/scene` message of `genome` in `scene`.
pub fn scene_message(scene: &LoadedScene, genome: &Genome) -> proto::Scene {
    proto::Scene {
        toml: scene.source.clone(),
        preset: scene.preset.clone().unwrap_or_default(),
        genome: genome.to_string(),
        tool_version: crate::VERSION.to_string(),
        origin: scene.origin.clone(),
        schema_version: SCHEMA_VERSION,
    }
}

/// The `/packing` message of the run starting at `(x, y)`.
pub fn packing_message(loaded: &LoadedScene, genome: &Genome, x: &[f64], y: &[f64]) -> proto::Packing {
    // The ports the genome places, where it places them.
    let scene = &*loaded.scene.with_ports_of(genome);
    let sys = System::new(scene, genome);
    proto::Packing {
        x: x.to_vec(),
        y: y.to_vec(),
        radius: sys.radius.clone(),
        mass: sys.mass.clone(),
        stiffness: sys.stiffness.clone(),
        lx: sys.boundary.lx,
        ly: sys.boundary.ly,
        periodic_x: sys.boundary.periodic_x,
        contrast: scene.material.contrast.name(),
        inputs: scene.ports.inputs.iter().map(|&i| i as u32).collect(),
        output: scene.ports.output as u32,
        direction: scene.ports.direction.name(),
        mode_effects: scene.mode_effects().iter().map(|m| m.name()).collect(),
        tether_k: sys.tether().unwrap_or(0.0),
        damping_b: sys.damping().unwrap_or(0.0),
        pair_rule: scene.material.pair_rule.name(),
        bias: scene.ports.bias.iter().map(|&i| i as u32).collect(),
        more_outputs: scene.ports.more_outputs.iter().map(|&i| i as u32).collect(),
    }
}

fn gap_message(g: Option<crate::physics::modes::BandGap>) -> Option<proto::BandGap> {
    g.map(|b| proto::BandGap { width: b.width, low: b.low, high: b.high })
}

/// The `/modes` message.
pub fn modes_message(m: &Modes) -> proto::Modes {
    let (shapes, rows) = match &m.shapes {
        Some(s) => (s.as_slice().to_vec(), s.nrows() as u32),
        None => (Vec::new(), 0),
    };
    proto::Modes { frequencies: m.frequencies.clone(), band_gap: gap_message(m.band_gap), shapes, rows }
}

/// The `/case/<c>/orbit` messages of a case's steady solves (level 0 first).
pub fn orbit_messages(o: &CaseOrbit) -> Vec<proto::Orbit> {
    o.levels
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let outputs = l.signal.len() / (l.steps_per_period * l.periods).max(1);
            let series = |j: usize| l.signal.iter().skip(j).step_by(outputs.max(1)).copied();
            proto::Orbit {
                level: k as u32,
                steps_per_period: l.steps_per_period as u64,
                periods: l.periods as u32,
                status: o.status.clone(),
                converged: l.converged,
                residual: l.residual,
                amplitude: o.amplitudes.clone(),
                output: series(0).collect(),
                more_outputs: (1..outputs).flat_map(series).collect(),
            }
        })
        .collect()
}

/// A case's steady solves from its `/case/<c>/orbit` messages, which must be
/// its levels 0, 1, ... in order, of one status and one drive, their
/// sizes those of a recording this version writes (no larger than the
/// messages themselves): an error saying what is wrong otherwise.
pub fn orbit_of(messages: &[proto::Orbit], outputs: usize) -> Result<CaseOrbit, String> {
    let Some(first) = messages.first() else { return Err("no orbit messages".into()) };
    let mut levels = Vec::with_capacity(messages.len());
    for (k, m) in messages.iter().enumerate() {
        if m.level as usize != k || m.status != first.status || m.amplitude != first.amplitude {
            return Err(format!(
                "message {k} is of level {} and status {:?}, with amplitudes {:?}: the messages must be levels 0, \
                 1, ... in order, of one status and one drive",
                m.level, m.status, m.amplitude
            ));
        }
        let len = m.output.len();
        if m.more_outputs.len() != len * (outputs - 1) {
            return Err(format!(
                "level {k} holds {} further output samples for {len} output samples and {} further outputs",
                m.more_outputs.len(),
                outputs - 1
            ));
        }
        let (Ok(steps), Ok(periods)) = (usize::try_from(m.steps_per_period), usize::try_from(m.periods)) else {
            return Err(format!("level {k}'s steps per period {} do not fit this machine", m.steps_per_period));
        };
        if steps.checked_mul(periods) != Some(len) {
            return Err(format!("level {k} holds {len} samples, not {periods} period(s) of {steps} steps"));
        }
        let mut signal = Vec::with_capacity(len * outputs);
        for n in 0..len {
            signal.push(m.output[n]);
            signal.extend((1..outputs).map(|j| m.more_outputs[(j - 1) * len + n]));
        }
        levels.push(Level { steps_per_period: steps, periods, converged: m.converged, residual: m.residual, signal });
    }
    Ok(CaseOrbit::recorded(first.status.clone(), first.amplitude.clone(), levels))
}

/// The `/evaluation` message of an evaluation recorded every `every` steps.
pub fn evaluation_message(ev: &Evaluator, e: &Evaluation, every: usize) -> proto::Evaluation {
    let est = ev.estimator_settings(e.dt);
    let drive = &ev.scene().drive;
    let several = if drive.more.is_empty() { Vec::new() } else { drive.components() };
    proto::Evaluation {
        gains: e.gains.iter().map(|(c, v)| (c.gain_key().to_string(), v)).collect(),
        fitness_name: e.fitness.name.clone(),
        fitness_value: e.fitness.value,
        estimator: e.estimator.clone(),
        window: est.window,
        settle: est.settle,
        omega: e.omega,
        amplitude: ev.scene().drive.amplitude,
        dt: e.dt,
        steps: e.steps as u64,
        record_every: every as u64,
        relaxations: e.work.relaxations as u64,
        cases: e.work.cases as u64,
        eigensolves: e.work.eigensolves as u64,
        work_steps: e.work.steps as u64,
        seconds: e.seconds,
        band_gap: gap_message(e.band_gap),
        result_json: serde_json::to_string(e).expect("serializable"),
        drive_omegas: several.iter().map(|c| c.omega).collect(),
        drive_amplitudes: several.iter().map(|c| c.amplitude).collect(),
    }
}

/// Evaluate `genome` and gather, in memory, what a full-rate recording of
/// it would hold, with the evaluation: the messages, except the frames,
/// which are handed to `tap` (the viewer's live logger), if any.
pub fn in_memory(
    ev: &Evaluator,
    genome: &Genome,
    modes: bool,
    mut tap: Option<&mut dyn Observer>,
) -> Result<(Evaluation, Recording), Error> {
    /// Passes the tap the frames it wants and keeps each run's description;
    /// a run's signals come from the evaluation's traces afterwards, a
    /// steady evaluation's replays' from their frames (`capture`).
    struct Collect<'t> {
        infos: Vec<RunInfo>,
        tap: Option<&'t mut dyn Observer>,
        capture: bool,
        /// Per run and lane, what its drive messages would hold.
        signals: Vec<Vec<Signals>>,
    }
    #[derive(Clone, Default)]
    struct Signals {
        output: Vec<f64>,
        more: Vec<Vec<f64>>,
        inputs: Vec<Vec<f64>>,
    }
    impl Observer for Collect<'_> {
        fn start(&mut self, info: &RunInfo) {
            if self.capture {
                let one = Signals {
                    more: vec![Vec::new(); info.more_outputs.len()],
                    inputs: vec![Vec::new(); info.driven.len()],
                    ..Signals::default()
                };
                self.signals.push(vec![one; info.labels.len()]);
            }
            self.infos.push(info.clone());
            if let Some(t) = self.tap.as_deref_mut() {
                t.start(info);
            }
        }
        fn wants(&self, step: usize) -> bool {
            self.capture || self.tap.as_deref().is_some_and(|t| t.wants(step))
        }
        fn frame(&mut self, lane: usize, step: usize, x: &[f64], y: &[f64]) {
            if let (true, Some(info), Some(run)) = (self.capture, self.infos.last(), self.signals.last_mut()) {
                let along = if info.direction == Direction::Y { y } else { x };
                if let Some(s) = run.get_mut(lane) {
                    s.output.push(along[info.output]);
                    for (m, &o) in s.more.iter_mut().zip(&info.more_outputs) {
                        m.push(along[o]);
                    }
                    for (d, &i) in s.inputs.iter_mut().zip(&info.driven) {
                        d.push(along[i]);
                    }
                }
            }
            if let Some(t) = self.tap.as_deref_mut().filter(|t| t.wants(step)) {
                t.frame(lane, step, x, y);
            }
        }
    }
    let capture = ev.scene().measurement.estimator == crate::scene::Estimator::Steady;
    let mut c = Collect { infos: Vec::new(), tap: tap.take(), capture, signals: Vec::new() };
    let mut e = ev.evaluate(
        genome,
        crate::evaluate::Options { modes, keep_traces: true, observer: Some(&mut c), ..Default::default() },
    )?;
    let mut rec = Recording::default();
    let traces = e.traces.take().unwrap_or_default();
    for (case, o) in &traces.orbits {
        rec.orbits.insert(case.label().to_string(), orbit_messages(o));
    }
    // A steady evaluation's runs replay its cases' first stretches (a run
    // per length): their signals are what the frames held.
    for (info, run) in c.infos.iter().zip(&c.signals) {
        for ((label, s), a) in info.labels.iter().zip(run).zip(&info.amplitudes) {
            rec.outputs.insert(label.clone(), s.output.clone());
            rec.more_outputs.insert(label.clone(), s.more.clone());
            rec.inputs.insert(label.clone(), s.inputs.clone());
            rec.amplitudes.insert(label.clone(), a[..info.driven.len()].to_vec());
        }
    }
    if let Some(info) = c.infos.last() {
        if c.signals.is_empty() {
            // What the frames would hold: the output as the run sampled
            // it, and the inputs where the drive put them (the same
            // expression).
            let table = crate::physics::dynamics::drive_table(&info.waveform, info.dt, info.steps);
            for (k, label) in info.labels.iter().enumerate() {
                let output = traces.output.iter().find(|(c, _)| c.label() == label).map(|(_, o)| o.clone());
                rec.outputs.insert(label.clone(), output.unwrap_or_default());
                let more = traces.more_outputs.iter().find(|(c, _)| c.label() == label).map(|(_, o)| o.clone());
                rec.more_outputs.insert(label.clone(), more.unwrap_or_default());
                let inputs = info
                    .driven
                    .iter()
                    .zip(info.amplitudes[k])
                    .map(|(&i, a)| {
                        let base = if info.direction == Direction::Y { info.y0[i] } else { info.x0[i] };
                        crate::evaluate::drive_signal(base, a, &table)
                    })
                    .collect();
                rec.inputs.insert(label.clone(), inputs);
                rec.amplitudes.insert(label.clone(), info.amplitudes[k][..info.driven.len()].to_vec());
            }
        }
        rec.packing = Some(packing_message(&ev.loaded, genome, &info.x0, &info.y0));
    }
    rec.scene = Some(scene_message(&ev.loaded, genome));
    let m = traces.modes;
    if rec.packing.is_none() {
        rec.packing = Some(packing_message(&ev.loaded, genome, &e.relaxed.x, &e.relaxed.y));
    }
    rec.modes = m.as_ref().map(modes_message);
    rec.evaluation = Some(evaluation_message(ev, &e, 1));
    rec.path = PathBuf::from(format!("(live evaluation of {genome})"));
    Ok((e, rec))
}

/// The frames of one case as the viewer draws them: steps, times and
/// every particle's position in f32, frame after frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Track {
    /// Step of each frame.
    pub steps: Vec<u64>,
    /// Simulated time of each frame.
    pub times: Vec<f64>,
    /// `particles` positions per frame.
    pub positions: Vec<[f32; 2]>,
    /// Particles per frame.
    pub particles: usize,
}

impl Track {
    /// No frames yet, of `particles` particles each.
    pub fn new(particles: usize) -> Track {
        Track { particles, ..Track::default() }
    }

    /// Add a frame.
    pub fn push(&mut self, step: u64, time: f64, x: &[f64], y: &[f64]) {
        self.steps.push(step);
        self.times.push(time);
        self.positions.extend(x.iter().zip(y).map(|(&a, &b)| [a as f32, b as f32]));
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// Whether there are no frames.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Frames `a..b`.
    pub fn range(&self, a: usize, b: usize) -> Track {
        let n = self.particles;
        Track {
            steps: self.steps[a..b].to_vec(),
            times: self.times[a..b].to_vec(),
            positions: self.positions[a * n..b * n].to_vec(),
            particles: n,
        }
    }

    /// Drop every frame.
    pub fn clear(&mut self) {
        self.steps.clear();
        self.times.clear();
        self.positions.clear();
    }
}
