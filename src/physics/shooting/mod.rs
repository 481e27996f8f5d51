//! The periodic orbit of the driven packing, by Newton shooting on the
//! period map (`docs/model.md`, the steady-state estimator).
//!
//! The state is the free disks' positions and velocities at the drive's
//! phase 0. The period map `P` integrates one drive period of `N` steps of
//! the second-order scheme (velocity Verlet with trapezoidal damping, as
//! `dynamics` with `scheme = "second-order"`, the inputs set to their drive
//! at each step). A fixed point `s = P(s)` is the steady state. Newton's
//! method needs the monodromy `M = dP/ds`, integrated here beside the
//! trajectory from the variational (tangent) equations, whose stiffness is
//! each effect's Hessian (`effects`, the same definitions as the forces and
//! the modes). Newton starts from a state a run from rest has reached
//! (`warm_up`), or, for a weakly nonlinear case, from the linear response
//! at the relaxed packing (`(K - w^2 M + i w B) u = f`); a line search on
//! the residual globalises it.
//!
//! Every operation is a plain IEEE multiply or add in a fixed order (no
//! fused multiply-add, no library kernel that picks its code by CPU), so the
//! orbit is the same bit for bit on every machine. (The tangent's loops
//! run four columns at a time where the CPU has AVX2: the same operations
//! on each entry, so the same bits.)

use crate::physics::share::Share;
use crate::physics::system::System;
use crate::scene::Direction;

mod lanes;
mod linear;
mod newton;
mod period;

pub use lanes::{
    long_runs_in_lanes, periods_in_lanes, replay, solve_chords_in_lanes, warm_up, warm_up_from, warm_up_settling,
    LongRun, PeriodRun,
};
pub use linear::{linear_response, linear_responses};
pub use newton::{
    monodromy, solve, solve_for_stability, solve_near_linear_all, spectral_radius, Chord, Solved, MONODROMY_REACH,
    NEAR_LINEAR,
};
pub use period::long_run;

/// What the shooting solves for one case.
#[derive(Debug, Clone)]
pub struct Problem<'a> {
    /// The system (anchors set).
    pub sys: &'a System,
    /// The relaxed packing.
    pub x0: &'a [f64],
    /// The relaxed packing, y.
    pub y0: &'a [f64],
    /// The driven particles (inputs, then bias ports).
    pub driven: Vec<usize>,
    /// The output particles (one at least).
    pub outputs: Vec<usize>,
    /// Drive direction.
    pub direction: Direction,
    /// The angular frequency of the drive's period `T = 2 pi / omega`:
    /// the drive's own for one sinusoid, the components' common period
    /// for several.
    pub omega: f64,
    /// The drive's waveform; each component a whole harmonic of `omega`.
    pub waveform: crate::physics::dynamics::Waveform,
    /// The driven particles' amplitudes in this case (0: not driven).
    pub amps: crate::physics::dynamics::Amplitudes,
    /// Steps per drive period.
    pub steps: usize,
    /// Where the problem's evaluation shares its runs of lanes with others
    /// that go on beside it ([`share`](crate::physics::share)); `None`
    /// runs them here.
    pub share: Option<Share<'a>>,
}

impl Problem<'_> {
    /// The free disks (all but the driven ones), in the order of the state.
    pub fn free(&self) -> Vec<usize> {
        (0..self.sys.n).filter(|i| !self.driven.contains(i)).collect()
    }

    /// The time step, `T / N`.
    fn dt(&self) -> f64 {
        2.0 * std::f64::consts::PI / self.omega / self.steps as f64
    }

    /// The drive's phase factor (`sin(omega dt k)` for one sinusoid, see
    /// [`Waveform::at`](crate::physics::dynamics::Waveform::at)) at the
    /// steps k = 0..=N of a period.
    fn phases(&self) -> Vec<f64> {
        let dt = self.dt();
        (0..=self.steps).map(|k| self.waveform.at(dt, k)).collect()
    }

    /// The scaled residual under which the orbit is taken as found:
    /// [`RESIDUAL_TOLERANCE`], or at a very small drive the rounding floor
    /// of a period's arithmetic (1e-14 in positions, absolute).
    fn tolerance(&self) -> f64 {
        let a = self.amps.iter().cloned().fold(0.0, f64::max).max(f64::MIN_POSITIVE);
        RESIDUAL_TOLERANCE.max(1e-14 / a)
    }

    /// The residual `P(s) - s` of a period from `s` that ended at `end`,
    /// and its scaled norm (positions over the amplitude, velocities over
    /// amplitude times omega).
    fn residual(&self, end: &[f64], s: &[f64]) -> (Vec<f64>, f64) {
        let f: Vec<f64> = end.iter().zip(s).map(|(e, s)| e - s).collect();
        (f, distance(self, end, s))
    }

    /// The highest angular frequency in the drive: velocities are scaled
    /// by the amplitude times it.
    pub fn omega_max(&self) -> f64 {
        self.waveform.components().iter().map(|c| c.0).fold(self.omega, f64::max)
    }
}

/// A shooting state (the free disks' x, y, then vx, vy) from every
/// particle's positions and velocities.
fn pack_free(free: &[usize], x: &[f64], y: &[f64], vx: &[f64], vy: &[f64]) -> Vec<f64> {
    let nf = free.len();
    let mut s = vec![0.0; 4 * nf];
    for (f, &i) in free.iter().enumerate() {
        s[2 * f] = x[i];
        s[2 * f + 1] = y[i];
        s[2 * nf + 2 * f] = vx[i];
        s[2 * nf + 2 * f + 1] = vy[i];
    }
    s
}

/// Every particle's positions and velocities (x, y, vx, vy) from a
/// shooting state: the packing `x0, y0` at rest with the free disks where
/// the state has them.
fn unpack_free(free: &[usize], s: &[f64], x0: &[f64], y0: &[f64]) -> [Vec<f64>; 4] {
    let nf = free.len();
    let (mut x, mut y) = (x0.to_vec(), y0.to_vec());
    let (mut vx, mut vy) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    for (f, &i) in free.iter().enumerate() {
        (x[i], y[i]) = (s[2 * f], s[2 * f + 1]);
        (vx[i], vy[i]) = (s[2 * nf + 2 * f], s[2 * nf + 2 * f + 1]);
    }
    [x, y, vx, vy]
}

/// How a case's steady state was found.
#[derive(Debug, Clone)]
pub struct Orbit {
    /// The state at phase 0 (free disks' x, y, then vx, vy).
    pub state: Vec<f64>,
    /// The outputs' coordinates at each step of one period (n = 1..=N),
    /// interleaved: sample n of output j at `n * outputs + j`.
    pub output: Vec<f64>,
    /// The scaled residual `|P(s) - s|` (max norm, positions over the
    /// amplitude, velocities over amplitude times omega).
    pub residual: f64,
    /// Newton iterations (monodromies integrated).
    pub newton: usize,
    /// Periods integrated, the tangent's included (each of those counted
    /// as one).
    pub periods: usize,
    /// Whether the residual fell below the tolerance.
    pub converged: bool,
}

/// A refinement's chord steps go on while each leaves at most this
/// fraction of the residual.
const CHORD_CONTRACTION: f64 = 0.7;

/// Trials of a line search, each half the last step.
const LINE_SEARCH_TRIALS: usize = 8;

/// Whether a trial step of length `lambda` (of the Newton step) that left
/// the scaled residual `trial` from `norm` is taken: Armijo's sufficient
/// decrease.
fn descends(trial: f64, norm: f64, lambda: f64) -> bool {
    trial < (1.0 - 1e-4 * lambda) * norm
}

/// Residual (scaled) below which the orbit is taken as found.
pub const RESIDUAL_TOLERANCE: f64 = 1e-10;

/// The packing at rest as a shooting state.
pub fn rest_state(p: &Problem<'_>) -> Vec<f64> {
    let free = p.free();
    let mut s = vec![0.0; 4 * free.len()];
    for (f, &i) in free.iter().enumerate() {
        s[2 * f] = p.x0[i];
        s[2 * f + 1] = p.y0[i];
    }
    s
}

/// The scaled distance between two states of a problem.
pub fn distance(p: &Problem<'_>, a: &[f64], b: &[f64]) -> f64 {
    let amp = p.amps.iter().cloned().fold(0.0, f64::max).max(f64::MIN_POSITIVE);
    let half = a.len() / 2;
    a.iter()
        .zip(b)
        .enumerate()
        .map(|(k, (x, y))| (x - y).abs() / if k < half { amp } else { amp * p.omega_max() })
        .fold(0.0, f64::max)
}

/// The amplitude at `omega` of a signal holding `periods` whole periods:
/// the exact discrete Fourier coefficient at bin `periods`, `2 |X| / L`.
pub fn amplitude_at_drive(signal: &[f64], periods: usize) -> f64 {
    let l = signal.len() as f64;
    let (mut re, mut im) = (0.0, 0.0);
    for (n, v) in signal.iter().enumerate() {
        let ph = 2.0 * std::f64::consts::PI * (periods as f64) * (n as f64) / l;
        re += v * ph.cos();
        im -= v * ph.sin();
    }
    2.0 * (re * re + im * im).sqrt() / l
}

#[cfg(test)]
mod tests;
