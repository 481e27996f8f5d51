//! Newton shooting on the period map: the chord (an approximate inverse
//! of `M - I`, with Broyden's updates), the globalised solve, and the
//! orbit's stability.

use super::period::Model;
use super::{descends, distance, linear_responses, periods_in_lanes, Orbit, Problem};
use super::{CHORD_CONTRACTION, LINE_SEARCH_TRIALS};
use crate::error::Error;
use nalgebra::{DMatrix, DVector};

/// The largest number of Newton iterations (fresh Jacobians) of a solve.
const MAX_NEWTON: usize = 8;

/// An approximate inverse of the shooting Jacobian `M - I`, from a
/// monodromy `M`, improved by Broyden's ("good") rank-one updates as the
/// steps taken with it show how the map really responds. Passed from a
/// solve to the next finer one (a chord), it saves the tangent there.
///
/// The inverse is never formed: `M - I` is kept as its LU factors, and
/// the updates as the rank-one terms they add, `H = (M - I)^-1 + sum u w^T`.
/// A solve with the factors costs what a product with the inverse did,
/// and the factorisation a quarter of the inverse (nalgebra's
/// `try_inverse` solves for every column of the identity): at the
/// `-steady` presets' 112 x 112 that was 7% of an evaluation's time.
///
/// Solves and products are loops in a fixed order, so they give the same
/// bits on every machine.
#[derive(Debug, Clone)]
pub struct Chord {
    base: Box<Base>,
    /// The updates' terms `(u, w)`, oldest first.
    updates: Vec<(Vec<f64>, Vec<f64>)>,
    dim: usize,
}

/// The inverse of `M - I` before any update.
#[derive(Debug, Clone)]
enum Base {
    /// `P (M - I) = L U`: the unit lower factor, the upper one, and `P`.
    Factors { l: DMatrix<f64>, u: DMatrix<f64>, p: nalgebra::linalg::PermutationSequence<nalgebra::Dyn> },
    /// A dense inverse, row-major: where `M - I` is singular (a direction
    /// the map leaves neutral, such as a disk with no contact) its
    /// least-squares (pseudo-) inverse; after [`MAX_TERMS`] updates, the
    /// updated inverse folded into one matrix.
    Dense(Vec<f64>),
}

/// Updates kept as terms before they are folded into a dense inverse
/// (each adds two vectors to every product; Newton and a refinement's
/// levels make a few to a few dozen).
const MAX_TERMS: usize = 64;

impl Chord {
    /// The inverse of `m - I`; where that is singular the least-squares
    /// (pseudo-) inverse.
    pub fn from_monodromy(m: &DMatrix<f64>) -> Chord {
        let dim = m.nrows();
        let mut j = m.clone();
        for k in 0..dim {
            j[(k, k)] -= 1.0;
        }
        let lu = j.clone().lu();
        let u = lu.u();
        // Pivots so small that a solve could overflow count as singular
        // (as an inverse with entries that are not finite did).
        let pivots = u.diagonal().map(f64::abs);
        let regular = lu.is_invertible()
            && u.iter().all(|v| v.is_finite())
            && pivots.min() > f64::EPSILON * f64::EPSILON * pivots.max();
        let base = if regular {
            Base::Factors { l: lu.l(), u, p: lu.p().clone() }
        } else {
            let svd = j.svd(true, true);
            let eps = 1e-12 * svd.singular_values.max();
            let inv = svd.pseudo_inverse(eps).unwrap_or_else(|_| DMatrix::zeros(dim, dim));
            Base::Dense((0..dim * dim).map(|k| inv[(k / dim, k % dim)]).collect())
        };
        Chord { base: Box::new(base), updates: Vec::new(), dim }
    }

    /// `(M - I)^-1 v`, or with `transposed` `(M - I)^-T v`.
    fn base_apply(&self, v: &[f64], transposed: bool) -> Vec<f64> {
        match self.base.as_ref() {
            Base::Factors { l, u, p } => {
                let mut b = DVector::from_column_slice(v);
                // Singularity was ruled out when the factors were made.
                if transposed {
                    let _ = u.tr_solve_upper_triangular_mut(&mut b);
                    let _ = l.tr_solve_lower_triangular_mut(&mut b);
                    p.inv_permute_rows(&mut b);
                } else {
                    p.permute_rows(&mut b);
                    let _ = l.solve_lower_triangular_with_diag_mut(&mut b, 1.0);
                    let _ = u.solve_upper_triangular_mut(&mut b);
                }
                b.as_slice().to_vec()
            }
            Base::Dense(inv) => {
                let n = self.dim;
                if transposed {
                    let mut out = vec![0.0; n];
                    for (row, x) in inv.chunks(n).zip(v) {
                        for (o, h) in out.iter_mut().zip(row) {
                            *o += x * h;
                        }
                    }
                    out
                } else {
                    inv.chunks(n).map(|row| row.iter().zip(v).map(|(a, b)| a * b).sum()).collect()
                }
            }
        }
    }

    /// `H v`, or with `transposed` `H^T v`.
    fn product(&self, v: &[f64], transposed: bool) -> Vec<f64> {
        let mut out = self.base_apply(v, transposed);
        for (u, w) in &self.updates {
            let (a, b) = if transposed { (w, u) } else { (u, w) };
            let c: f64 = b.iter().zip(v).map(|(x, y)| x * y).sum();
            for (o, x) in out.iter_mut().zip(a) {
                *o += c * x;
            }
        }
        out
    }

    /// `H v`.
    fn apply(&self, v: &[f64]) -> Vec<f64> {
        self.product(v, false)
    }

    /// The Newton step `-H f`.
    pub(super) fn step(&self, f: &[f64]) -> Vec<f64> {
        self.apply(f).into_iter().map(|v| -v).collect()
    }

    /// Broyden's update of the inverse from a step `ds` that changed the
    /// residual by `df`: `H += (ds - H df) (ds^T H) / (ds^T H df)`, which
    /// makes `H df = ds`. Skipped where the denominator is not safely
    /// away from 0.
    pub(super) fn update(&mut self, ds: &[f64], df: &[f64]) {
        let hdf = self.apply(df);
        let denom: f64 = ds.iter().zip(&hdf).map(|(a, b)| a * b).sum();
        let scale = ds.iter().map(|v| v * v).sum::<f64>().sqrt() * hdf.iter().map(|v| v * v).sum::<f64>().sqrt();
        let safe = denom.is_finite() && scale.is_finite() && denom.abs() > 1e-6 * scale;
        if !safe {
            return;
        }
        if self.updates.len() == MAX_TERMS {
            self.fold();
        }
        // ds^T H (a row vector).
        let dsh = self.product(ds, true);
        let u = ds.iter().zip(&hdf).map(|(d, h)| (d - h) / denom).collect();
        self.updates.push((u, dsh));
    }

    /// The inverse with its updates as one dense matrix (the base then).
    fn fold(&mut self) {
        let n = self.dim;
        let mut inv = vec![0.0; n * n];
        let mut e = vec![0.0; n];
        for c in 0..n {
            e[c] = 1.0;
            for (r, v) in self.product(&e, false).into_iter().enumerate() {
                inv[r * n + c] = v;
            }
            e[c] = 0.0;
        }
        *self.base = Base::Dense(inv);
        self.updates.clear();
    }
}

/// What [`solve`] found.
pub struct Solved {
    /// The orbit.
    pub orbit: Orbit,
    /// The last monodromy integrated, with the state it was taken at
    /// (with [`solve_for_stability`], the orbit's own where the step
    /// that reached it carried the tangent).
    pub monodromy: Option<(DMatrix<f64>, Vec<f64>)>,
    /// The Jacobian's inverse as the last step left it, for a finer solve.
    pub chord: Option<Chord>,
}

/// Find the periodic orbit from `start` (a state a run from rest has
/// reached, say). `chord`, from a coarser solve of the same map, is tried
/// first as the Jacobian (chord steps with Broyden updates), before any
/// tangent is integrated. Newton goes on to its last iteration, as an
/// orbit found there may be one a long run approaches too slowly to be
/// seen settling.
pub fn solve(p: &Problem<'_>, start: Vec<f64>, chord: Option<Chord>) -> Result<Solved, Error> {
    solve_within(p, start, chord, f64::INFINITY, false)
}

/// [`solve`] without a chord, for an orbit whose stability is examined
/// next: a step expected to reach the orbit (its residual foreseen below
/// the tolerance) integrates the tangent beside its period, so that when
/// it does, the orbit's monodromy comes with the period that found the
/// orbit instead of one more tangent period after it. (The trajectory is
/// the same with or without the tangent, so the orbit and its monodromy
/// have the same bits either way; a step that falls short wastes its
/// tangent.) The first period, from `start`, carries the tangent too: it
/// is the orbit's monodromy where the start is already on the orbit (a
/// warm-up that settled), and otherwise the first Newton step's Jacobian,
/// which is taken at the start all the same.
pub fn solve_for_stability(p: &Problem<'_>, start: Vec<f64>) -> Result<Solved, Error> {
    solve_within(p, start, None, f64::INFINITY, true)
}

/// The scaled distance from an orbit within which a monodromy taken there
/// serves as the orbit's own (for its stability, and the refinement's
/// chord).
pub const MONODROMY_REACH: f64 = 1e-8;

/// Whether a Newton or chord step from the scaled residual `norm` is
/// expected to leave less than `tol`: a Newton step (`contraction` none)
/// leaves about the residual's square (10 `norm^2` is taken), a chord step
/// about the last step's contraction (twice it is taken). Replayed on the
/// Newton steps of 20 + 20 all-periodic designs and 40 + 40 random ones of
/// `and-mass-steady`, `and-stiffness-steady`, `xor-mass-steady` and
/// `xor-stiffness-steady`, this foresaw 191 of the 238 steps that reached
/// an orbit, and wrongly 6 that did not; on the 20 all-periodic mass
/// designs, 48 of the 49 steps that carried the tangent reached the orbit.
fn reaches(norm: f64, contraction: Option<f64>, tol: f64) -> bool {
    match contraction {
        None => 10.0 * norm * norm < tol,
        Some(c) => 2.0 * c * norm < tol,
    }
}

/// Scaled residual of the linear response below which a case is weakly
/// nonlinear: its orbit lies about that close to the linear response, and
/// Newton starts there. (The linear response is the continuous system's,
/// so at a small drive its residual is the period map's own step error,
/// about 1e-3 at the presets' steps; the presets' drive leaves 0.07 to 1.)
pub const NEAR_LINEAR: f64 = 1e-2;

/// Newton from the linear response for each case of a design that is
/// weakly nonlinear (the linear response's residual below
/// [`NEAR_LINEAR`]), as at a small drive: there it reaches the orbit in a
/// step or two, and to the rounding of the linear solution. Otherwise
/// nothing is solved (the case's outcome is its linear response, not
/// converged, after its one period): a strong drive opens and closes
/// contacts, Newton from there finds an orbit for only about a third of
/// the presets' cases, and some of those are not the one a run from rest
/// settles on. The linear responses share their factors
/// ([`linear_responses`]) and their periods run together as lanes; a
/// weakly nonlinear case is then solved as alone, from its first period
/// again (counted twice, as it is run twice).
pub fn solve_near_linear_all(problems: &[Problem<'_>]) -> Result<Vec<Solved>, Error> {
    let starts = linear_responses(problems)?;
    let refs: Vec<&Problem<'_>> = problems.iter().collect();
    let from: Vec<&[f64]> = starts.iter().map(|s| s.as_slice()).collect();
    let probes = periods_in_lanes(&refs, &from)?;
    let mut out = Vec::with_capacity(problems.len());
    for ((p, start), (end, output)) in problems.iter().zip(starts).zip(probes) {
        let (_, residual) = p.residual(&end, &start);
        out.push(if residual < NEAR_LINEAR {
            let mut solved = solve_within(p, start, None, NEAR_LINEAR, true)?;
            // The probe's period is counted too.
            solved.orbit.periods += 1;
            solved
        } else {
            let orbit = Orbit { state: start, output, residual, newton: 0, periods: 1, converged: false };
            Solved { orbit, monodromy: None, chord: None }
        });
    }
    Ok(out)
}

/// [`solve`], unless the start's residual is `limit` or more; with
/// `for_stability`, as [`solve_for_stability`].
fn solve_within(
    p: &Problem<'_>,
    start: Vec<f64>,
    chord: Option<Chord>,
    limit: f64,
    for_stability: bool,
) -> Result<Solved, Error> {
    let mut model = Model::new(p);
    let mut s = start;
    let dim = s.len();
    let tol = p.tolerance();
    let mut periods = 0;
    let mut newton = 0;
    let mut jac = chord.filter(|c| c.dim == dim);
    // Without a chord and with no residual limit, the first fresh
    // Jacobian (or the orbit's monodromy) is taken at the start: the
    // first period carries the tangent.
    let carry = for_stability && jac.is_none() && limit.is_infinite();
    let (end, mut out, mut first_mono) = model.period(&s, carry)?;
    periods += 1;
    let (mut f, mut norm) = p.residual(&end, &s);
    let mut last_mono = None;
    // With a chord from a coarser step (a refinement, started near its
    // orbit) the chord steps go on while they contract at all well: a
    // fresh monodromy at a fine step costs as many periods as the state
    // has entries.
    let enough = if jac.is_some() { CHORD_CONTRACTION } else { 0.25 };
    let mut fresh = false;
    while norm >= tol && norm < limit && newton < MAX_NEWTON {
        if jac.is_none() {
            // A fresh Jacobian: the monodromy at the current state (the
            // first period's, at the start, where it carried the tangent).
            let mono = match first_mono.take() {
                Some(m) => m,
                None => {
                    let (_, o2, mono) = model.period(&s, true)?;
                    periods += 1;
                    out = o2;
                    mono.expect("asked for")
                }
            };
            newton += 1;
            jac = Some(Chord::from_monodromy(&mono));
            last_mono = Some((mono, s.clone()));
            fresh = true;
        }
        // Chord steps with it, updated, while they contract well.
        let mut first = true;
        let mut stuck = false;
        let mut contraction = None;
        loop {
            let j = jac.as_mut().expect("set");
            let delta = j.step(&f);
            // Backtracking line search on the scaled residual; the full
            // step carries the tangent where it is expected to reach the
            // orbit.
            let mut lambda = 1.0;
            let mut accepted = None;
            for trial_no in 0..LINE_SEARCH_TRIALS {
                let trial: Vec<f64> = s.iter().zip(&delta).map(|(s, d)| s + lambda * d).collect();
                // (Not where the last monodromy already serves.)
                let along = for_stability
                    && trial_no == 0
                    && reaches(norm, contraction, tol)
                    && last_mono.as_ref().is_none_or(|(_, at)| distance(p, at, &trial) >= MONODROMY_REACH);
                let (e, o, mono) = model.period(&trial, along)?;
                periods += 1;
                let (ft, nt) = p.residual(&e, &trial);
                if descends(nt, norm, lambda) {
                    if nt < tol {
                        if let Some(m) = mono {
                            last_mono = Some((m, trial.clone()));
                        }
                    }
                    accepted = Some((trial, o, ft, nt));
                    break;
                }
                lambda *= 0.5;
            }
            let Some((trial, o, ft, nt)) = accepted else {
                // Not even a short step along a fresh Newton direction
                // lowers the residual: Newton has failed here.
                stuck = first && fresh;
                break;
            };
            first = false;
            let ratio = nt / norm;
            contraction = Some(ratio);
            let ds: Vec<f64> = trial.iter().zip(&s).map(|(a, b)| a - b).collect();
            let df: Vec<f64> = ft.iter().zip(&f).map(|(a, b)| a - b).collect();
            (s, out, f, norm) = (trial, o, ft, nt);
            if norm < tol {
                break;
            }
            j.update(&ds, &df);
            if ratio > enough || lambda < 1.0 {
                break;
            }
        }
        if stuck {
            break;
        }
        if norm >= tol {
            // The next pass integrates a fresh Jacobian.
            jac = None;
        }
    }
    if let Some(m) = first_mono {
        // The start was on the orbit: its monodromy.
        last_mono = Some((m, s.clone()));
    }
    let converged = norm < tol;
    Ok(Solved {
        orbit: Orbit { state: s, output: out, residual: norm, newton, periods, converged },
        monodromy: last_mono,
        chord: jac,
    })
}

/// The monodromy at an orbit's state (one more tangent period).
pub fn monodromy(p: &Problem<'_>, state: &[f64]) -> Result<DMatrix<f64>, Error> {
    let mut model = Model::new(p);
    Ok(model.period(state, true)?.2.expect("asked for"))
}

/// The spectral radius of a monodromy: the largest modulus of its
/// eigenvalues ([`eigenvalues`](crate::physics::eigenvalues); where its
/// iteration does not converge, nalgebra's real Schur form).
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    crate::physics::eigenvalues::spectral_radius(m.as_slice(), m.nrows())
        .unwrap_or_else(|| crate::physics::eigenvalues::nalgebra_spectral_radius(m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_factored_chord_with_its_update_terms_is_the_updated_dense_inverse() {
        // Broyden's updates on an explicit inverse, the textbook way, against
        // the chord's factors and terms, past the point where the terms are
        // folded into one matrix.
        let n = 6;
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let m = DMatrix::from_fn(n, n, |i, j| (if i == j { 0.5 } else { 0.0 }) + rng.random_range(-0.2..0.2));
        let mut chord = Chord::from_monodromy(&m);
        let mut h = (m.clone() - DMatrix::identity(n, n)).try_inverse().unwrap();
        for k in 0..MAX_TERMS + 10 {
            let ds = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
            let df = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
            let hdf = &h * &df;
            let dsh = ds.transpose() * &h;
            if ds.dot(&hdf).abs() > 1e-6 * ds.norm() * hdf.norm() {
                h += (&ds - &hdf) * &dsh / ds.dot(&hdf);
            }
            chord.update(ds.as_slice(), df.as_slice());
            let scale = h.amax();
            for c in 0..n {
                let e: Vec<f64> = (0..n).map(|r| if r == c { 1.0 } else { 0.0 }).collect();
                for (r, v) in chord.apply(&e).iter().enumerate() {
                    assert!((v - h[(r, c)]).abs() < 1e-9 * scale, "update {k}: H[{r},{c}] {v} against {}", h[(r, c)]);
                }
            }
            // The secant condition of the last update.
            for (a, b) in chord.apply(df.as_slice()).iter().zip(ds.iter()) {
                assert!((a - b).abs() < 1e-9 * scale, "update {k}: H df {a} against ds {b}");
            }
        }
    }

    #[test]
    fn a_direction_the_map_leaves_neutral_is_solved_in_the_least_squares_sense() {
        // M has the eigenvalue 1 (a disk that nothing holds): M - I is
        // singular, and the step is the least-squares one, 0 along it.
        let m = DMatrix::from_diagonal(&DVector::from_column_slice(&[1.0, 0.5, 0.2]));
        let mut chord = Chord::from_monodromy(&m);
        let step = chord.step(&[0.3, 0.1, 0.4]);
        for (a, b) in step.iter().zip([0.0, 0.2, 0.5]) {
            assert!((a - b).abs() < 1e-15, "least-squares step {a} against {b}");
        }
        // Updates work on it as on the factors.
        let (ds, df) = ([0.01, 0.02, -0.03], [0.004, -0.01, 0.02]);
        chord.update(&ds, &df);
        for (a, b) in chord.apply(&df).iter().zip(ds) {
            assert!((a - b).abs() < 1e-15, "secant condition H df = ds: {a} against {b}");
        }
    }

    #[test]
    fn broydens_update_makes_the_inverse_map_the_step_it_saw() {
        // A monodromy with a known inverse of M - I, then one update.
        let m = DMatrix::from_row_slice(3, 3, &[0.5, 0.1, 0.0, -0.2, 0.3, 0.1, 0.0, 0.05, 0.9]);
        let mut chord = Chord::from_monodromy(&m);
        let mut j = m.clone();
        for k in 0..3 {
            j[(k, k)] -= 1.0;
        }
        let f = [0.3, -0.1, 0.2];
        let want = j.clone().lu().solve(&DVector::from_column_slice(&f)).unwrap();
        for (a, b) in chord.step(&f).iter().zip(want.iter()) {
            assert!((a + b).abs() < 1e-14, "chord step {a} against -J^-1 f {}", -b);
        }
        // A step ds that changed the residual by df, not what J predicts.
        let (ds, df) = ([0.01, 0.02, -0.03], [0.004, -0.01, 0.02]);
        chord.update(&ds, &df);
        for (a, b) in chord.apply(&df).iter().zip(ds) {
            assert!((a - b).abs() < 1e-15, "secant condition H df = ds: {a} against {b}");
        }
        // Directions orthogonal to H^T ds are left as they were.
        let hds = {
            let h0 = j.clone().try_inverse().unwrap();
            let mut v = [0.0; 3];
            for r in 0..3 {
                for c in 0..3 {
                    v[c] += ds[r] * h0[(r, c)];
                }
            }
            v
        };
        // u orthogonal to hds: H u unchanged.
        let u = [hds[1], -hds[0], 0.0];
        let before = Chord::from_monodromy(&m).apply(&u);
        for (a, b) in chord.apply(&u).iter().zip(before) {
            assert!((a - b).abs() < 1e-14, "an orthogonal direction moved: {a} against {b}");
        }
    }
}
