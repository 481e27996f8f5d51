//! Relaxation to a force-balanced packing: steepest descent and FIRE.
//!
//! Both use unit masses (the equilibrium does not depend on masses), the
//! system's conservative forces through the same force loop as the dynamics,
//! and the scene's contact search. The tether is left out: its anchor is the
//! relaxed position itself, so it exerts no force there.
//!
//! Several systems with the same particles (the genomes of one stiffness
//! scene) relax together as the lanes of one force loop
//! ([`relax_together`]): each lane keeps its own step, mixing and counters and
//! stops at its own convergence, so it takes the same steps, bit for bit, as
//! it would alone.

use crate::physics::kernel::{conservative_forces, same_particles, LaneConstants, Lanes, Neighbors};
use crate::physics::system::System;
use crate::scene::{Effect, NeighborList, RelaxMethod, Relaxation};
use serde::Serialize;

/// The outcome of a relaxation.
#[derive(Debug, Clone, Serialize)]
pub struct Relaxed {
    /// Relaxed x.
    pub x: Vec<f64>,
    /// Relaxed y.
    pub y: Vec<f64>,
    /// Method used.
    pub method: RelaxMethod,
    /// Steps taken.
    pub steps: usize,
    /// `sum_i (|Fx_i| + |Fy_i|)` at the last force evaluation.
    pub residual: f64,
    /// Whether the residual fell below the tolerance.
    pub converged: bool,
}

/// Relax `sys` from its lattice sites.
pub fn relax(sys: &System, params: &Relaxation, min_pair_k: f64, list: NeighborList) -> Relaxed {
    let [r] = relax_lanes([sys], params, min_pair_k, list);
    r
}

/// Relax each of `systems` from its lattice sites, together: lane l's result
/// is the one [`relax`] gives for `systems[l]`, bit for bit. The systems
/// must have the same particles (`same_particles`); `None` if they do not.
///
/// A lane stops when its residual falls below the tolerance, at the step
/// cap, or when its residual leaves the finite numbers (a step too large
/// for its stiffest contact): then the residual is not finite, and the
/// result is only a report of the divergence.
pub fn relax_together<const L: usize>(
    systems: [&System; L],
    params: &Relaxation,
    min_pair_k: f64,
    list: NeighborList,
) -> Option<[Relaxed; L]> {
    systems.iter().all(|s| same_particles(systems[0], s)).then(|| relax_lanes(systems, params, min_pair_k, list))
}

fn relax_lanes<const L: usize>(
    systems: [&System; L],
    params: &Relaxation,
    min_pair_k: f64,
    list: NeighborList,
) -> [Relaxed; L] {
    let untethered = systems.map(|s| {
        let mut s = s.clone();
        s.effects = s.effects.without(Effect::Tether);
        s
    });
    let mut run = Run::new(untethered.each_ref(), list);
    let method = params.method;
    match method {
        RelaxMethod::SteepestDescent => steepest_descent(&mut run, params),
        RelaxMethod::Fire => fire(&mut run, params, min_pair_k),
    }
    std::array::from_fn(|l| Relaxed {
        x: crate::physics::kernel::lane(&run.x, l),
        y: crate::physics::kernel::lane(&run.y, l),
        method,
        steps: run.steps[l],
        residual: run.residual[l],
        converged: run.residual[l] < params.tolerance,
    })
}

/// The lanes' packings, their forces and what each lane has done.
struct Run<'a, const L: usize> {
    systems: [&'a System; L],
    consts: LaneConstants<L>,
    nb: Neighbors<L>,
    x: Lanes<L>,
    y: Lanes<L>,
    fx: Lanes<L>,
    fy: Lanes<L>,
    /// Per lane: steps taken, residual at its last force evaluation, and
    /// whether it has stopped.
    steps: [usize; L],
    residual: [f64; L],
    done: [bool; L],
}

impl<'a, const L: usize> Run<'a, L> {
    /// Every lane at its lattice sites, with its forces there.
    fn new(systems: [&'a System; L], list: NeighborList) -> Self {
        let sys = systems[0];
        let x: Lanes<L> = (0..sys.n).map(|i| systems.map(|s| s.site_x[i])).collect();
        let y: Lanes<L> = (0..sys.n).map(|i| systems.map(|s| s.site_y[i])).collect();
        let nb = Neighbors::for_lanes(systems, list, &x, &y);
        let mut run = Run {
            systems,
            consts: LaneConstants::for_lanes(systems),
            nb,
            fx: vec![[0.0; L]; sys.n],
            fy: vec![[0.0; L]; sys.n],
            x,
            y,
            steps: [0; L],
            residual: [f64::INFINITY; L],
            done: [false; L],
        };
        run.forces();
        run
    }

    /// The forces at the current positions, with the lists brought up to date.
    fn forces(&mut self) {
        let sys = self.systems[0];
        self.nb.update(sys, &self.x, &self.y);
        conservative_forces::<L>(sys, &self.consts, &mut self.nb, &self.x, &self.y, &mut self.fx, &mut self.fy);
    }

    /// Whether lane l stops at its last residual: it is below the
    /// tolerance, or it has left the finite numbers (which its caller
    /// reports; no later step could bring it back, and its forces would no
    /// longer be the ones it has alone).
    fn stops(&self, l: usize, p: &Relaxation) -> bool {
        self.residual[l] < p.tolerance || !self.residual[l].is_finite()
    }

    /// `sum_i (|Fx_i| + |Fy_i|)` of lane l.
    fn total_abs(&self, l: usize) -> f64 {
        self.fx.iter().zip(&self.fy).map(|(a, b)| a[l].abs() + b[l].abs()).sum()
    }
}

fn steepest_descent<const L: usize>(run: &mut Run<'_, L>, p: &Relaxation) {
    let h = p.sd_step * run.systems[0].diameter;
    for step in 0..p.max_steps {
        if step > 0 {
            run.forces();
        }
        for l in 0..L {
            if run.done[l] {
                continue;
            }
            for i in 0..run.x.len() {
                run.x[i][l] += run.fx[i][l] * h;
                run.y[i][l] += run.fy[i][l] * h;
            }
            run.residual[l] = run.total_abs(l);
            run.steps[l] = step + 1;
            run.done[l] = run.stops(l, p);
        }
        if !run.done.contains(&false) {
            break;
        }
    }
}

/// One lane's FIRE state.
#[derive(Clone, Copy)]
struct Fire {
    dt: f64,
    dt_max: f64,
    dt_min: f64,
    alpha: f64,
    n_pos: usize,
    n_neg: usize,
    /// `F.v` and `|F|^2` at the last force evaluation.
    power: f64,
    force2: f64,
}

/// One pass over lane l's particles after a force evaluation: the residual
/// `sum_i (|Fx_i| + |Fy_i|)` and `|F|^2`, the half kick `v += F * half`
/// and then the power `F.v`. Each sum runs in particle order from -0, as
/// `Iterator::sum` does, so that the pass gives what separate ones would.
fn after_forces<const L: usize>(
    l: usize,
    fx: &Lanes<L>,
    fy: &Lanes<L>,
    vx: &mut Lanes<L>,
    vy: &mut Lanes<L>,
    half: f64,
) -> (f64, f64, f64) {
    let (mut residual, mut force2, mut power) = (-0.0, -0.0, -0.0);
    for (((f, g), u), w) in fx.iter().zip(fy).zip(vx.iter_mut()).zip(vy.iter_mut()) {
        let (f, g) = (f[l], g[l]);
        residual += f.abs() + g.abs();
        force2 += f * f + g * g;
        u[l] += f * half;
        w[l] += g * half;
        power += u[l] * f + w[l] * g;
    }
    (residual, force2, power)
}

fn fire<const L: usize>(run: &mut Run<'_, L>, p: &Relaxation, min_pair_k: f64) {
    let n = run.x.len();
    let (mut vx, mut vy): (Lanes<L>, Lanes<L>) = (vec![[0.0; L]; n], vec![[0.0; L]; n]);
    let mut state = run.systems.map(|sys| {
        // The published step rule, kept below the Verlet stability limit of
        // the stiffest contacts (Gershgorin's bound on w_max, unit masses):
        // for the paper's materials the cap is not reached.
        let mut unit = sys.clone();
        unit.mass = vec![1.0; sys.n];
        let w_upper =
            crate::physics::modes::max_frequency_upper(&unit, &sys.site_x, &sys.site_y, sys.dynamic_effects());
        let cap = if w_upper > 0.0 { 1.8 / w_upper } else { f64::INFINITY };
        let dt0 = (p.fire_dt0 * sys.diameter * min_pair_k.sqrt()).min(cap);
        let (dt_max, dt_min) = ((p.fire_dt_max * dt0).min(cap), p.fire_dt_min * dt0);
        Fire { dt: dt0, dt_max, dt_min, alpha: p.fire_alpha_start, n_pos: 0, n_neg: 0, power: 0.0, force2: 0.0 }
    });
    for (l, s) in state.iter_mut().enumerate() {
        // At rest: the kick by zero leaves the velocities zero.
        (run.residual[l], s.force2, s.power) = after_forces(l, &run.fx, &run.fy, &mut vx, &mut vy, 0.0);
        run.done[l] = !run.residual[l].is_finite();
    }
    for step in 0..p.max_steps {
        let mut moving = [false; L];
        for l in 0..L {
            if run.done[l] {
                continue;
            }
            let s = &mut state[l];
            run.steps[l] = step + 1;
            if s.power > 0.0 {
                s.n_pos += 1;
                s.n_neg = 0;
                if s.n_pos > p.fire_n_delay {
                    s.dt = (p.fire_f_inc * s.dt).min(s.dt_max);
                    s.alpha *= p.fire_f_alpha;
                }
            } else {
                s.n_pos = 0;
                s.n_neg += 1;
                if s.n_neg > p.fire_max_uphill {
                    run.done[l] = true;
                    continue;
                }
                if step >= p.fire_n_delay {
                    if p.fire_f_dec * s.dt > s.dt_min {
                        s.dt *= p.fire_f_dec;
                    }
                    s.alpha = p.fire_alpha_start;
                    let back = s.dt / 2.0;
                    for (((x, y), u), w) in run.x.iter_mut().zip(&mut run.y).zip(&mut vx).zip(&mut vy) {
                        x[l] -= u[l] * back;
                        y[l] -= w[l] * back;
                        (u[l], w[l]) = (0.0, 0.0);
                    }
                }
            }
            // The half kick, with the squared speed after it.
            let half = s.dt / 2.0;
            let mut v2 = -0.0;
            for (((f, g), u), w) in run.fx.iter().zip(&run.fy).zip(&mut vx).zip(&mut vy) {
                u[l] += f[l] * half;
                w[l] += g[l] * half;
                v2 += u[l] * u[l] + w[l] * w[l];
            }
            let (vnorm, fnorm) = (f64::sqrt(v2), s.force2.sqrt());
            let scale = if fnorm > 0.0 { vnorm / fnorm } else { 0.0 };
            let (alpha, dt) = (s.alpha, s.dt);
            let forces = run.fx.iter().zip(&run.fy);
            for ((((f, g), u), w), (x, y)) in forces.zip(&mut vx).zip(&mut vy).zip(run.x.iter_mut().zip(&mut run.y)) {
                u[l] = (1.0 - alpha) * u[l] + alpha * scale * f[l];
                w[l] = (1.0 - alpha) * w[l] + alpha * scale * g[l];
                x[l] += u[l] * dt;
                y[l] += w[l] * dt;
            }
            moving[l] = true;
        }
        if !moving.contains(&true) {
            break;
        }
        run.forces();
        for l in (0..L).filter(|&l| moving[l]) {
            // A lane that stops here has no use for its kicked velocities.
            let s = &mut state[l];
            (run.residual[l], s.force2, s.power) = after_forces(l, &run.fx, &run.fy, &mut vx, &mut vy, s.dt / 2.0);
            run.done[l] = run.stops(l, p);
        }
    }
}
