//! Relaxation to a force-balanced packing: steepest descent and FIRE.
//!
//! Both use unit masses (the equilibrium does not depend on masses), the
//! system's conservative forces through the same force loop as the dynamics,
//! and the scene's contact search. The tether is left out: its anchor is the
//! relaxed position itself, so it exerts no force there.

use crate::kernel::{conservative_forces, LaneConstants, Lanes, Neighbors};
use crate::scene::{NeighborList, RelaxMethod, Relaxation};
use crate::system::System;
use serde::Serialize;

/// The outcome of a relaxation.
#[derive(Debug, Clone, Serialize)]
pub struct Relaxed {
    /// Relaxed x.
    pub x: Vec<f64>,
    /// Relaxed y.
    pub y: Vec<f64>,
    /// Method used.
    pub method: &'static str,
    /// Steps taken.
    pub steps: usize,
    /// `sum_i (|Fx_i| + |Fy_i|)` at the last force evaluation.
    pub residual: f64,
    /// Whether the residual fell below the tolerance.
    pub converged: bool,
}

fn total_abs(fx: &Lanes<1>, fy: &Lanes<1>) -> f64 {
    fx.iter().zip(fy).map(|(a, b)| a[0].abs() + b[0].abs()).sum()
}

/// Relax `sys` from its lattice sites.
pub fn relax(sys: &System, params: &Relaxation, min_pair_k: f64, list: NeighborList) -> Relaxed {
    let mut s = sys.clone();
    s.effects.tether = None;
    match params.method {
        RelaxMethod::SteepestDescent => steepest_descent(&s, params, list),
        RelaxMethod::Fire => fire(&s, params, min_pair_k, list),
    }
}

fn steepest_descent(sys: &System, p: &Relaxation, list: NeighborList) -> Relaxed {
    let n = sys.n;
    let mut x: Lanes<1> = crate::kernel::to_lanes(&sys.site_x);
    let mut y: Lanes<1> = crate::kernel::to_lanes(&sys.site_y);
    let (mut fx, mut fy) = (vec![[0.0]; n], vec![[0.0]; n]);
    let mut nb = Neighbors::<1>::new(sys, list, &x, &y);
    let consts = LaneConstants::<1>::new(sys);
    let h = p.sd_step * sys.diameter;
    let mut residual = f64::INFINITY;
    let mut steps = 0;
    for step in 0..p.max_steps {
        nb.update(sys, &x, &y);
        conservative_forces::<1>(sys, &consts, &mut nb, &x, &y, &mut fx, &mut fy);
        for i in 0..n {
            x[i][0] += fx[i][0] * h;
            y[i][0] += fy[i][0] * h;
        }
        residual = total_abs(&fx, &fy);
        steps = step + 1;
        if residual < p.tolerance {
            break;
        }
    }
    Relaxed {
        x: crate::kernel::lane(&x, 0),
        y: crate::kernel::lane(&y, 0),
        method: "steepest-descent",
        steps,
        residual,
        converged: residual < p.tolerance,
    }
}

fn fire(sys: &System, p: &Relaxation, min_pair_k: f64, list: NeighborList) -> Relaxed {
    let n = sys.n;
    // The published step rule, kept below the Verlet stability limit of the
    // stiffest contacts (Gershgorin's bound on w_max, unit masses): for the
    // paper's materials the cap is not reached.
    let mut unit = sys.clone();
    unit.mass = vec![1.0; sys.n];
    let w_upper = crate::modes::max_frequency_upper(&unit, &sys.site_x, &sys.site_y, &sys.dynamic_effects());
    let cap = if w_upper > 0.0 { 1.8 / w_upper } else { f64::INFINITY };
    let dt0 = (p.fire_dt0 * sys.diameter * min_pair_k.sqrt()).min(cap);
    let (dt_max, dt_min) = ((p.fire_dt_max * dt0).min(cap), p.fire_dt_min * dt0);
    let mut x: Lanes<1> = crate::kernel::to_lanes(&sys.site_x);
    let mut y: Lanes<1> = crate::kernel::to_lanes(&sys.site_y);
    let (mut vx, mut vy) = (vec![0.0; n], vec![0.0; n]);
    let (mut fx, mut fy) = (vec![[0.0]; n], vec![[0.0]; n]);
    let mut nb = Neighbors::<1>::new(sys, list, &x, &y);
    let consts = LaneConstants::<1>::new(sys);
    conservative_forces::<1>(sys, &consts, &mut nb, &x, &y, &mut fx, &mut fy);
    let mut alpha = p.fire_alpha_start;
    let mut dt = dt0;
    let (mut n_pos, mut n_neg) = (0usize, 0usize);
    let mut residual = total_abs(&fx, &fy);
    let mut steps = 0;
    for step in 0..p.max_steps {
        steps = step + 1;
        let power: f64 = (0..n).map(|i| vx[i] * fx[i][0] + vy[i] * fy[i][0]).sum();
        if power > 0.0 {
            n_pos += 1;
            n_neg = 0;
            if n_pos > p.fire_n_delay {
                dt = (p.fire_f_inc * dt).min(dt_max);
                alpha *= p.fire_f_alpha;
            }
        } else {
            n_pos = 0;
            n_neg += 1;
            if n_neg > p.fire_max_uphill {
                break;
            }
            if step >= p.fire_n_delay {
                if p.fire_f_dec * dt > dt_min {
                    dt *= p.fire_f_dec;
                }
                alpha = p.fire_alpha_start;
                for i in 0..n {
                    x[i][0] -= vx[i] * (dt / 2.0);
                    y[i][0] -= vy[i] * (dt / 2.0);
                    vx[i] = 0.0;
                    vy[i] = 0.0;
                }
            }
        }
        let half = dt / 2.0;
        for i in 0..n {
            vx[i] += fx[i][0] * half;
            vy[i] += fy[i][0] * half;
        }
        let vnorm = (0..n).map(|i| vx[i] * vx[i] + vy[i] * vy[i]).sum::<f64>().sqrt();
        let fnorm = (0..n).map(|i| fx[i][0] * fx[i][0] + fy[i][0] * fy[i][0]).sum::<f64>().sqrt();
        let scale = if fnorm > 0.0 { vnorm / fnorm } else { 0.0 };
        for i in 0..n {
            vx[i] = (1.0 - alpha) * vx[i] + alpha * scale * fx[i][0];
            vy[i] = (1.0 - alpha) * vy[i] + alpha * scale * fy[i][0];
            x[i][0] += vx[i] * dt;
            y[i][0] += vy[i] * dt;
        }
        nb.update(sys, &x, &y);
        conservative_forces::<1>(sys, &consts, &mut nb, &x, &y, &mut fx, &mut fy);
        residual = total_abs(&fx, &fy);
        if residual < p.tolerance {
            break;
        }
        for i in 0..n {
            vx[i] += fx[i][0] * half;
            vy[i] += fy[i][0] * half;
        }
    }
    Relaxed {
        x: crate::kernel::lane(&x, 0),
        y: crate::kernel::lane(&y, 0),
        method: "fire",
        steps,
        residual,
        converged: residual < p.tolerance,
    }
}
