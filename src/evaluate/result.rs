//! What an evaluation gives: its JSON form (`grainlogic evaluate --format
//! json`) and the signals kept for recordings and figures.

use super::Gains;
use crate::physics::modes::{BandGap, Modes};
use crate::scene::Case;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What an evaluation actually computed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Work {
    /// Relaxations run for this evaluation (0 when a shared one was reused).
    pub relaxations: usize,
    /// Input cases simulated (twin runs included).
    pub cases: usize,
    /// Symmetric eigensolves.
    pub eigensolves: usize,
    /// Time steps integrated, summed over cases.
    pub steps: usize,
}

/// A fitness value with its name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitnessValue {
    /// Fitness name, e.g. "and-ness".
    pub name: String,
    /// Its value (higher is better).
    pub value: f64,
}

/// Positions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Positions {
    /// x by particle.
    pub x: Vec<f64>,
    /// y by particle.
    pub y: Vec<f64>,
}

/// How the relaxation went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelaxInfo {
    /// Method.
    pub method: String,
    /// Steps taken.
    pub steps: usize,
    /// Residual `sum |F|`.
    pub residual: f64,
    /// Whether it reached the tolerance.
    pub converged: bool,
}

/// The perturbed-twin check of a chaotic response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Twin {
    /// Displacement applied to the relaxed packing (length).
    pub eps: f64,
    /// Largest relative change of a gain.
    pub max_relative_change: f64,
    /// `max_relative_change / (eps / D)`: how much the response amplifies
    /// the perturbation. Of order 1-100 for a regular response.
    pub amplification: f64,
    /// Whether the evaluation is flagged chaotic (amplification above
    /// [`CHAOS_AMPLIFICATION`]).
    pub chaotic: bool,
}

/// The outcome of an adaptive run (`integration.tolerance`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adaptive {
    /// The tolerance asked for.
    pub tolerance: f64,
    /// Largest relative change of a gain between the last run and the one
    /// half as long: the gains' estimated error.
    pub error_estimate: f64,
    /// Whether the error estimate is below the tolerance.
    pub converged: bool,
    /// Steps per case of the accepted run.
    pub steps: usize,
}

/// Amplification above which an evaluation is flagged chaotic.
pub const CHAOS_AMPLIFICATION: f64 = 1e6;

/// Deepest contact overlap and closest wall approach seen in a case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Extremes {
    /// Largest `1 - r/D` of a contact.
    pub max_overlap: f64,
    /// Step at which it was seen (sampled every 256 steps).
    pub max_overlap_step: usize,
    /// The two disks of that contact.
    #[serde(default)]
    pub max_overlap_pair: [usize; 2],
    /// Smallest `gap/R` of a disk to a wall (below 0: the centre crossed it).
    pub min_wall_gap: f64,
    /// Step at which it was seen.
    pub min_wall_gap_step: usize,
    /// The disk.
    #[serde(default)]
    pub min_wall_gap_disk: usize,
}

/// The result of one evaluation. Its JSON form is the interface of
/// `grainlogic evaluate --format json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Evaluation {
    /// Scene name.
    pub scene: String,
    /// Preset name, if the scene is a preset.
    pub preset: Option<String>,
    /// The genome.
    pub genome: String,
    /// Drive frequency.
    pub omega: f64,
    /// Estimator used.
    pub estimator: String,
    /// Gains of the simulated cases (at the drive's first frequency).
    pub gains: Gains,
    /// With a drive of several components: the gains at each of its
    /// frequencies, the first's first (absent for a single sinusoid).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub frequencies: Vec<crate::evaluate::gains::AtFrequency>,
    /// The fitness.
    pub fitness: FitnessValue,
    /// The values of the scene's `fitness.objectives`, in order (absent
    /// when it lists none, or when one cannot be computed).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub objectives: Vec<f64>,
    /// Why an objective could not be computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective_error: Option<String>,
    /// The band gap, when modes were computed.
    pub band_gap: Option<BandGap>,
    /// Eigenfrequencies, when modes were computed.
    pub eigenfrequencies: Option<Vec<f64>>,
    /// The positions the dynamics started from.
    pub relaxed: Positions,
    /// How the relaxation went.
    pub relaxation: RelaxInfo,
    /// Time step used (0 when nothing was integrated).
    pub dt: f64,
    /// Steps per case.
    pub steps: usize,
    /// Per-case extremes, by case label.
    pub extremes: BTreeMap<String, Extremes>,
    /// The twin check, when asked for.
    pub twin: Option<Twin>,
    /// The adaptive run, when the scene sets a tolerance.
    #[serde(default)]
    pub adaptive: Option<Adaptive>,
    /// How each case's steady state was found (estimator "steady" only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steady: Option<BTreeMap<String, super::steady::SteadyCase>>,
    /// What was computed.
    pub work: Work,
    /// Wall-clock time of the evaluation (seconds).
    pub seconds: f64,
    /// The simulated signals, when asked for (not serialized).
    #[serde(skip)]
    pub traces: Option<Traces>,
}

/// Signals kept for recording and plotting.
#[derive(Debug, Clone, Default)]
pub struct Traces {
    /// Output coordinate per step, by case.
    pub output: BTreeMap<Case, Vec<f64>>,
    /// The further outputs' coordinates per step, by case.
    pub more_outputs: BTreeMap<Case, Vec<Vec<f64>>>,
    /// Modes, when computed.
    pub modes: Option<Modes>,
    /// With the steady estimator, per case the solves its gains were read
    /// from (when the evaluation was observed, to be recorded).
    pub orbits: BTreeMap<Case, super::steady::CaseOrbit>,
}

impl Evaluation {
    /// The gains at each of the drive's frequencies: [`Evaluation::frequencies`],
    /// or for a single sinusoid its one frequency's.
    pub fn spectrum(&self) -> Vec<crate::evaluate::gains::AtFrequency> {
        if self.frequencies.is_empty() {
            vec![crate::evaluate::gains::AtFrequency { omega: self.omega, output: None, gains: self.gains }]
        } else {
            self.frequencies.clone()
        }
    }

    /// The first output's gains at each of the drive's frequencies (all of
    /// [`Evaluation::spectrum`] with one output): what the output signal
    /// that traces, plots and the viewer show gives.
    pub fn first_output_spectrum(&self) -> Vec<crate::evaluate::gains::AtFrequency> {
        self.output_spectrum(0)
    }

    /// The readings of output `k` (0: the first) at each frequency; empty
    /// if the scene has no such output.
    pub fn output_spectrum(&self, k: usize) -> Vec<crate::evaluate::gains::AtFrequency> {
        let all = self.spectrum();
        let mut outputs: Vec<Option<usize>> = Vec::new();
        for a in &all {
            if !outputs.contains(&a.output) {
                outputs.push(a.output);
            }
        }
        let Some(&want) = outputs.get(k) else { return Vec::new() };
        all.into_iter().filter(|a| a.output == want).collect()
    }
}
