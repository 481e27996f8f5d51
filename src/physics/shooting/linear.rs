//! The linear response at the relaxed packing: Newton's start for a
//! weakly nonlinear case.

use super::{rest_state, Problem};
use crate::error::Error;
use crate::scene::Direction;
use nalgebra::{DMatrix, DVector};

/// The linear response at the relaxed packing, as a shooting state at
/// phase 0: `(K - w^2 M + i w B) u = f` for the free disks, with the
/// inputs' displacement `amps sin(w t)` along the drive and `K` the Hessian
/// of the dynamics' conservative effects; for a drive of several
/// components, the sum of each one's response (a linear system's
/// responses superpose).
pub fn linear_response(p: &Problem<'_>) -> Result<Vec<f64>, Error> {
    Ok(linear_responses(std::slice::from_ref(p))?.remove(0))
}

/// [`linear_response`] of several problems of one packing (the cases of a
/// design: the same system, rest positions, inputs, direction and
/// waveform, `problems[0]`'s, with their own amplitudes): the Hessian is
/// assembled and each drive component's matrix factored once for all of
/// them (each problem's solve is the same, bit for bit, as alone).
pub fn linear_responses(problems: &[Problem<'_>]) -> Result<Vec<Vec<f64>>, Error> {
    let Some(p) = problems.first() else { return Ok(Vec::new()) };
    let sys = p.sys;
    let k = sys.hessian(p.x0, p.y0, sys.dynamic_effects());
    let free = p.free();
    let nf = free.len();
    let d = 2 * nf;
    let mut states: Vec<Vec<f64>> = problems.iter().map(rest_state).collect();
    for &(w, weight) in p.waveform.components() {
        let lu = response_matrix(p, &k, &free, w).lu();
        for (q, s) in problems.iter().zip(states.iter_mut()) {
            let amps = q.amps.map(|a| a * weight);
            let u = lu.solve(&response_rhs(p, &k, &free, amps)).ok_or_else(|| Error::Numerical {
                context: "steady state".into(),
                message: "the linear response's matrix is singular (a free disk with no stiffness?)".into(),
            })?;
            // x(0) = Re(u), v(0) = Re(i w u) = -w Im(u).
            for fa in 0..nf {
                s[2 * fa] += u[2 * fa];
                s[2 * fa + 1] += u[2 * fa + 1];
                s[d + 2 * fa] += -w * u[d + 2 * fa];
                s[d + 2 * fa + 1] += -w * u[d + 2 * fa + 1];
            }
        }
    }
    Ok(states)
}

/// The real form of the free disks' linear response matrix at `w`,
/// `K - w^2 M + i w B`, unknowns `[Re u; Im u]`.
fn response_matrix(p: &Problem<'_>, k: &DMatrix<f64>, free: &[usize], w: f64) -> DMatrix<f64> {
    let sys = p.sys;
    let d = 2 * free.len();
    let b = sys.damping().unwrap_or(0.0);
    let mut a = DMatrix::<f64>::zeros(2 * d, 2 * d);
    for (fa, &i) in free.iter().enumerate() {
        for c in 0..2 {
            let r = 2 * fa + c;
            for (fb, &j) in free.iter().enumerate() {
                for e in 0..2 {
                    let col = 2 * fb + e;
                    let kij = k[(2 * i + c, 2 * j + e)];
                    a[(r, col)] = kij;
                    a[(d + r, d + col)] = kij;
                }
            }
            a[(r, r)] -= w * w * sys.mass[i];
            a[(d + r, d + r)] -= w * w * sys.mass[i];
            a[(r, d + r)] = -w * b;
            a[(d + r, r)] = w * b;
        }
    }
    a
}

/// The right-hand side of the linear response to the inputs driven with
/// `amps sin(w t)` ([`response_matrix`]).
fn response_rhs(
    p: &Problem<'_>,
    k: &DMatrix<f64>,
    free: &[usize],
    amps: crate::physics::dynamics::Amplitudes,
) -> DVector<f64> {
    let d = 2 * free.len();
    // The drive `amps sin(w t) = Im(amps e^{iwt})`: the force on the free
    // dofs is `-K_fi amps`, in the imaginary part of the complex
    // amplitude's convention `x = Re(u e^{iwt})` with `u = -i amps`.
    let dir = match p.direction {
        Direction::X => 0,
        Direction::Y => 1,
    };
    let mut rhs = DVector::<f64>::zeros(2 * d);
    for (fa, &i) in free.iter().enumerate() {
        for c in 0..2 {
            let mut f = 0.0;
            for (n, &inp) in p.driven.iter().enumerate() {
                f -= k[(2 * i + c, 2 * inp + dir)] * amps[n];
            }
            // u_input = -i amps: real part 0, imaginary part -amps.
            rhs[d + 2 * fa + c] = -f;
        }
    }
    rhs
}
