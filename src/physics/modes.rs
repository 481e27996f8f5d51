//! Vibrational modes of a relaxed packing and its band gap.

use crate::error::Error;
use crate::physics::band::{self, SymBand};
use crate::physics::system::{HessianBlocks, System};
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
    let values = band_eigenvalues(&weighted_blocks(sys, x, y, which), sys.n)?;
    let mut all: Vec<f64> = values.iter().map(|l| l.abs().sqrt()).collect();
    all.sort_by(f64::total_cmp);
    let first = all.partition_point(|&f| f <= ZERO_MODE);
    let frequencies = all.split_off(first);
    // The frequencies always come from the band solver, so they are the
    // same bits with or without shapes; the shapes, when kept, from
    // nalgebra's dense solver, paired with them rank by rank.
    let shapes = keep_shapes.then(|| {
        let eig = nalgebra::SymmetricEigen::new(weighted_hessian(sys, x, y, which));
        let mut order: Vec<(f64, usize)> =
            eig.eigenvalues.iter().enumerate().map(|(i, &l)| (l.abs().sqrt(), i)).collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut m = nalgebra::DMatrix::<f64>::zeros(2 * sys.n, frequencies.len());
        for (c, &(_, i)) in order[first..].iter().enumerate() {
            m.set_column(c, &eig.eigenvectors.column(i));
        }
        m
    });
    Ok(Modes { band_gap: band_gap(&frequencies), frequencies, shapes })
}

/// The eigenvalues of the matrix `h` holds (`n` disks), ascending, by the
/// band solver ([`band`]): the disks numbered in the order (theirs or
/// reverse Cuthill-McKee's) that gives the narrower band.
pub fn band_eigenvalues(h: &HessianBlocks, n: usize) -> Result<Vec<f64>, Error> {
    let edges: Vec<(usize, usize)> = h.pairs.iter().map(|&(i, j, _)| (i, j)).collect();
    let identity: Vec<usize> = (0..n).collect();
    let mut pos = vec![0; n];
    for (k, &v) in band::reverse_cuthill_mckee(n, &edges).iter().enumerate() {
        pos[v] = k;
    }
    let pos = if band::spread(&pos, &edges) < band::spread(&identity, &edges) { pos } else { identity };
    let dofs = 2 * n;
    let width = (2 * band::spread(&pos, &edges) + 1).min(dofs.saturating_sub(1)).max(1);
    let mut a = SymBand::zeros(dofs, width);
    for (i, d) in h.diagonal.iter().enumerate() {
        let k = 2 * pos[i];
        a.add(k, k, d[0][0]);
        a.add(k + 1, k, d[1][0]);
        a.add(k + 1, k + 1, d[1][1]);
    }
    for &(i, j, blk) in &h.pairs {
        for (r, row) in blk.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                a.add(2 * pos[i] + r, 2 * pos[j] + c, -v);
            }
        }
    }
    a.eigenvalues()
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

/// The blocks of `M^-1/2 K M^-1/2`: K's blocks ([`System::hessian_blocks`])
/// scaled by the masses (each block is symmetric, so K's block at `(j, i)`
/// is the pair's block too).
fn weighted_blocks(sys: &System, x: &[f64], y: &[f64], which: EffectSet) -> HessianBlocks {
    let mut h = sys.hessian_blocks(x, y, which);
    let w: Vec<f64> = sys.mass.iter().map(|m| 1.0 / m.sqrt()).collect();
    for (i, d) in h.diagonal.iter_mut().enumerate() {
        d.iter_mut().flatten().for_each(|v| *v *= w[i] * w[i]);
    }
    for (i, j, blk) in h.pairs.iter_mut() {
        blk.iter_mut().flatten().for_each(|v| *v *= w[*i] * w[*j]);
    }
    h
}

/// An upper bound on the largest eigenfrequency of `M^-1/2 K M^-1/2`
/// (Gershgorin's circles), without an eigensolve; linear in the disks.
pub fn max_frequency_upper(sys: &System, x: &[f64], y: &[f64], which: EffectSet) -> f64 {
    let h = weighted_blocks(sys, x, y, which);
    let mut rows: Vec<[f64; 2]> =
        h.diagonal.iter().map(|d| [d[0][0].abs() + d[0][1].abs(), d[1][0].abs() + d[1][1].abs()]).collect();
    for &(i, j, blk) in &h.pairs {
        for a in 0..2 {
            rows[i][a] += blk[a][0].abs() + blk[a][1].abs();
            rows[j][a] += blk[a][0].abs() + blk[a][1].abs();
        }
    }
    rows.iter().flatten().fold(0.0, |m: f64, &r| m.max(r)).sqrt()
}

/// A lower bound on the largest eigenfrequency: a power iteration, whose
/// Rayleigh quotients never exceed the largest |eigenvalue| and converge to
/// it; each product is a pass over the blocks.
pub fn max_frequency_lower(sys: &System, x: &[f64], y: &[f64], which: EffectSet) -> f64 {
    let h = weighted_blocks(sys, x, y, which);
    let n = sys.n;
    let product = |v: &[[f64; 2]], u: &mut [[f64; 2]]| {
        for ((ui, d), vi) in u.iter_mut().zip(&h.diagonal).zip(v) {
            *ui = [d[0][0] * vi[0] + d[0][1] * vi[1], d[1][0] * vi[0] + d[1][1] * vi[1]];
        }
        for &(i, j, b) in &h.pairs {
            let (vi, vj) = (v[i], v[j]);
            for a in 0..2 {
                u[i][a] -= b[a][0] * vj[0] + b[a][1] * vj[1];
                u[j][a] -= b[a][0] * vi[0] + b[a][1] * vi[1];
            }
        }
    };
    let norm = |v: &[[f64; 2]]| v.iter().flatten().map(|a| a * a).sum::<f64>().sqrt();
    let mut v: Vec<[f64; 2]> =
        (0..n).map(|i| [2 * i, 2 * i + 1].map(|d| 1.0 + 0.37 * ((d * 7919) % 13) as f64)).collect();
    let v0 = norm(&v);
    v.iter_mut().flatten().for_each(|a| *a /= v0);
    let mut u = vec![[0.0; 2]; n];
    let mut lambda: f64 = 0.0;
    for _ in 0..300 {
        product(&v, &mut u);
        let un = norm(&u);
        if un == 0.0 {
            break;
        }
        let dot: f64 = v.iter().flatten().zip(u.iter().flatten()).map(|(a, b)| a * b).sum();
        lambda = lambda.max(dot.abs());
        for (vi, ui) in v.iter_mut().zip(&u) {
            *vi = [ui[0] / un, ui[1] / un];
        }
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
