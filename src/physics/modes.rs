//! Vibrational modes of a relaxed packing and its band gap.

use crate::error::Error;
use crate::physics::system::System;
use crate::scene::EffectSet;
use serde::{Deserialize, Serialize};

/// Eigenfrequencies below this are the free translation and are dropped.
pub const ZERO_MODE: f64 = 1e-4;

/// The widest gap between consecutive eigenfrequencies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BandGap {
    /// `high - low`.
    pub width: f64,
    /// The frequency below the gap.
    pub low: f64,
    /// The frequency above the gap.
    pub high: f64,
}

/// Modes of a packing.
#[derive(Debug, Clone)]
pub struct Modes {
    /// Eigenfrequencies above [`ZERO_MODE`], ascending.
    pub frequencies: Vec<f64>,
    /// Mass-weighted eigenvectors as columns (same order), if kept.
    pub shapes: Option<nalgebra::DMatrix<f64>>,
    /// The band gap, if there are at least two frequencies.
    pub band_gap: Option<BandGap>,
}

/// Largest residual force (sum of |F| components) at which modes are trusted.
pub const FORCE_BALANCE: f64 = 1e-6;

/// Modes of the dynamical matrix `M^-1/2 K M^-1/2` at `(x, y)`, with K the
/// Hessian of the chosen effects. Refuses a packing that is not force-balanced.
pub fn modes(sys: &System, x: &[f64], y: &[f64], which: EffectSet, keep_shapes: bool) -> Result<Modes, Error> {
    let (fx, fy) = sys.forces(x, y, sys.dynamic_effects());
    let residual: f64 = fx.iter().chain(&fy).map(|f| f.abs()).sum();
    if residual.is_nan() || residual >= FORCE_BALANCE {
        return Err(Error::Numerical {
            context: "modes".into(),
            message: format!(
                "the packing is not force-balanced (sum |F| = {residual:.3e} > {FORCE_BALANCE:.0e}); modes would be meaningless"
            ),
        });
    }
    let k = weighted_hessian(sys, x, y, which);
    let n2 = 2 * sys.n;
    let eig = nalgebra::SymmetricEigen::new(k);
    let mut order: Vec<(f64, usize)> = eig.eigenvalues.iter().enumerate().map(|(i, &l)| (l.abs().sqrt(), i)).collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    let kept: Vec<(f64, usize)> = order.into_iter().filter(|&(f, _)| f > ZERO_MODE).collect();
    let frequencies: Vec<f64> = kept.iter().map(|&(f, _)| f).collect();
    let shapes = keep_shapes.then(|| {
        let mut m = nalgebra::DMatrix::<f64>::zeros(n2, kept.len());
        for (c, &(_, i)) in kept.iter().enumerate() {
            m.set_column(c, &eig.eigenvectors.column(i));
        }
        m
    });
    Ok(Modes { band_gap: band_gap(&frequencies), frequencies, shapes })
}

/// The widest gap between consecutive sorted frequencies (the first if tied).
pub fn band_gap(freqs: &[f64]) -> Option<BandGap> {
    let mut best: Option<BandGap> = None;
    for p in freqs.windows(2) {
        let width = p[1] - p[0];
        if best.is_none_or(|b| width > b.width) {
            best = Some(BandGap { width, low: p[0], high: p[1] });
        }
    }
    best
}

fn weighted_hessian(sys: &System, x: &[f64], y: &[f64], which: EffectSet) -> nalgebra::DMatrix<f64> {
    let mut k = sys.hessian(x, y, which);
    let n2 = 2 * sys.n;
    let w: Vec<f64> = (0..n2).map(|d| 1.0 / sys.mass[d / 2].sqrt()).collect();
    for a in 0..n2 {
        for b in 0..n2 {
            k[(a, b)] *= w[a] * w[b];
        }
    }
    k
}

/// An upper bound on the largest eigenfrequency of `M^-1/2 K M^-1/2`
/// (Gershgorin's circles), without an eigensolve.
pub fn max_frequency_upper(sys: &System, x: &[f64], y: &[f64], which: EffectSet) -> f64 {
    let k = weighted_hessian(sys, x, y, which);
    let n2 = k.nrows();
    (0..n2).map(|a| (0..n2).map(|b| k[(a, b)].abs()).sum::<f64>()).fold(0.0, f64::max).sqrt()
}

/// A lower bound on the largest eigenfrequency: a power iteration, whose
/// Rayleigh quotients never exceed the largest |eigenvalue| and converge to it.
pub fn max_frequency_lower(sys: &System, x: &[f64], y: &[f64], which: EffectSet) -> f64 {
    let k = weighted_hessian(sys, x, y, which);
    let n2 = k.nrows();
    let mut v = nalgebra::DVector::<f64>::from_fn(n2, |i, _| 1.0 + 0.37 * ((i * 7919) % 13) as f64);
    v /= v.norm();
    let mut lambda: f64 = 0.0;
    for _ in 0..300 {
        let u = &k * &v;
        let norm = u.norm();
        if norm == 0.0 {
            break;
        }
        lambda = lambda.max(v.dot(&u).abs());
        v = u / norm;
    }
    lambda.sqrt()
}

/// Refuse a time step beyond velocity Verlet's stability limit `2/w_max`.
/// The check is cheap when the step is below the limit of Gershgorin's
/// bound, and otherwise uses a power-iteration estimate of `w_max` (a lower
/// bound, so only a step that is certainly unstable is refused).
pub fn check_stability(sys: &System, x: &[f64], y: &[f64], dt: f64) -> Result<(), Error> {
    let which = sys.dynamic_effects();
    let upper = max_frequency_upper(sys, x, y, which);
    if upper == 0.0 || dt * upper <= 2.0 {
        return Ok(());
    }
    let lower = max_frequency_lower(sys, x, y, which);
    if dt * lower > 2.0 {
        return Err(Error::UnstableStep { dt, limit: 2.0 / lower, w_max: lower });
    }
    Ok(())
}
