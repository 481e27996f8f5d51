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

use crate::error::Error;
use crate::physics::dynamics::{run_lanes, LaneSpec, Observer, RunConfig, RunInfo};
use crate::physics::effects;
use crate::physics::share::{self, Lane, LaneEnd, Share};
use crate::physics::system::System;
use crate::scene::{Direction, Effect};
use nalgebra::{DMatrix, DVector};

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

/// The largest number of Newton iterations.
const MAX_NEWTON: usize = 8;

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

/// A period's end: the state, the output at each step, the monodromy if
/// asked for.
type PeriodEnd = (Vec<f64>, Vec<f64>, Option<DMatrix<f64>>);

/// The integrator of one case: its free disks, neighbour list and drive.
struct Model<'a> {
    p: &'a Problem<'a>,
    /// Free particle indices, and each particle's free index.
    free: Vec<usize>,
    slot: Vec<Option<usize>>,
    /// Contact pairs within reach.
    pairs: Vec<Pair>,
    /// Positions the list was built at, and its skin.
    built_x: Vec<f64>,
    built_y: Vec<f64>,
    skin: f64,
    /// Whether a pair's periodic image is fixed between builds (see
    /// [`Pair::shift`]); in a box so narrow that it is not, each
    /// separation is wrapped anew.
    image_fixed: bool,
    dt: f64,
    /// `1 / (1 + B dt / 2m)` per particle, and `B / m`.
    implicit: Vec<f64>,
    b_over_m: Vec<f64>,
    inv_m: Vec<f64>,
    /// `sin(omega dt n)`, n = 0..=N.
    phase: Vec<f64>,
    /// The positions at the start of the step, and the springs that
    /// engaged or let go within it ([`effects::crossing_excess`]).
    start_x: Vec<f64>,
    start_y: Vec<f64>,
    crossings: Vec<Crossing>,
    /// How many crossings the steps so far have had.
    crossed: usize,
}

/// A one-sided spring that engaged or let go within a step: what the
/// tangent needs of the kick's correction `-h/2 s e n` (on `i`; on `j`
/// its negative).
#[derive(Clone, Copy)]
struct Crossing {
    i: usize,
    /// The other disk of a contact; `None` for a wall.
    j: Option<usize>,
    /// The normal stiffness times the excess and its derivatives by the
    /// depths at the step's start and end.
    se: f64,
    de0: f64,
    de1: f64,
    /// The unit normals at the step's start and end, along which the
    /// spring pushes `i` (for a contact from `j` to `i`, along which the
    /// depth falls as the centres part).
    n0: [f64; 2],
    n1: [f64; 2],
    /// Whether the spring is compressed at the end (engaging) rather than
    /// at the start, and a contact's centres' distance there (`None` for a
    /// wall, whose normal does not turn).
    engaging: bool,
    r: Option<f64>,
}

/// A pair within reach, with what its force needs that does not change
/// between list builds.
#[derive(Clone, Copy)]
struct Pair {
    i: usize,
    j: usize,
    /// Contact stiffness and distance.
    k: f64,
    d: f64,
    /// `k * (1/d)`, `1/d` and `d^2`.
    k_over_d: f64,
    inv_d: f64,
    d2: f64,
    /// The periodic image: `x_i - x_j + shift` is the wrapped separation.
    /// A disk moves less than half the skin between builds, so in a box
    /// wider than twice a pair's reach plus the skin the image of a pair
    /// within reach cannot change before the next build, and adding the
    /// shift is the same operation as the box's wrap.
    shift: f64,
}

/// Positions, velocities and accelerations of every particle.
#[derive(Clone)]
struct State {
    x: Vec<f64>,
    y: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    ax: Vec<f64>,
    ay: Vec<f64>,
}

impl<'a> Model<'a> {
    fn new(p: &'a Problem<'a>) -> Model<'a> {
        let sys = p.sys;
        let n = sys.n;
        let free = p.free();
        let mut slot = vec![None; n];
        for (f, &i) in free.iter().enumerate() {
            slot[i] = Some(f);
        }
        let dt = p.dt();
        let b = sys.damping().unwrap_or(0.0);
        let inv_m: Vec<f64> = sys.mass.iter().map(|m| 1.0 / m).collect();
        let implicit = inv_m.iter().map(|im| 1.0 / (1.0 + b * dt * 0.5 * im)).collect();
        let b_over_m = inv_m.iter().map(|im| b * im).collect();
        let phase = p.phases();
        let mut m = Model {
            p,
            free,
            slot,
            pairs: Vec::new(),
            built_x: Vec::new(),
            built_y: Vec::new(),
            skin: 0.3 * sys.diameter,
            // A pair within reach moves apart by at most the skin before
            // the next build: its separation stays below half the box.
            image_fixed: !sys.boundary.periodic_x || 0.5 * sys.boundary.lx > sys.max_pair_d() + 1.3 * sys.diameter,
            dt,
            implicit,
            b_over_m,
            inv_m,
            phase,
            start_x: vec![0.0; n],
            start_y: vec![0.0; n],
            crossings: Vec::new(),
            crossed: 0,
        };
        m.build(p.x0, p.y0);
        m
    }

    /// The contact list: every pair within reach plus the skin.
    fn build(&mut self, x: &[f64], y: &[f64]) {
        let sys = self.p.sys;
        self.pairs.clear();
        if sys.effects.contains(Effect::Contact) {
            for i in 0..sys.n {
                for j in i + 1..sys.n {
                    let d = sys.pair_d(i, j);
                    let raw = x[i] - x[j];
                    let dx = sys.boundary.wrap(raw);
                    let dy = y[i] - y[j];
                    let reach = d + self.skin;
                    if dx * dx + dy * dy < reach * reach {
                        let k = sys.pair_k(i, j);
                        let inv_d = 1.0 / d;
                        let shift = match dx - raw {
                            s if s > 0.0 => sys.boundary.lx,
                            s if s < 0.0 => -sys.boundary.lx,
                            _ => 0.0,
                        };
                        self.pairs.push(Pair { i, j, k, d, k_over_d: k * inv_d, inv_d, d2: d * d, shift });
                    }
                }
            }
        }
        self.built_x = x.to_vec();
        self.built_y = y.to_vec();
    }

    /// A pair's x separation, wrapped into the box.
    #[inline(always)]
    fn separation(&self, x: &[f64], p: &Pair) -> f64 {
        if self.image_fixed {
            x[p.i] - x[p.j] + p.shift
        } else {
            self.p.sys.boundary.wrap(x[p.i] - x[p.j])
        }
    }

    /// Rebuild the list if some disk moved more than half the skin.
    fn refresh(&mut self, x: &[f64], y: &[f64]) {
        let b = self.p.sys.boundary;
        let half = 0.5 * self.skin;
        let moved = (0..x.len()).any(|i| {
            let dx = b.wrap(x[i] - self.built_x[i]);
            let dy = y[i] - self.built_y[i];
            dx * dx + dy * dy > half * half
        });
        if moved {
            self.build(x, y);
        }
    }

    /// Set the inputs to their drive at step `k`.
    fn drive(&self, x: &mut [f64], y: &mut [f64], k: usize) {
        let s = self.phase[k];
        for (n, &i) in self.p.driven.iter().enumerate() {
            let along = self.p.amps[n] * s;
            match self.p.direction {
                Direction::X => {
                    x[i] = self.p.x0[i] + along;
                    y[i] = self.p.y0[i];
                }
                Direction::Y => {
                    y[i] = self.p.y0[i] + along;
                    x[i] = self.p.x0[i];
                }
            }
        }
    }

    /// The conservative forces at positions `x, y`.
    fn forces(&self, x: &[f64], y: &[f64], fx: &mut [f64], fy: &mut [f64]) {
        let sys = self.p.sys;
        let b = &sys.boundary;
        fx.fill(0.0);
        fy.fill(0.0);
        for p in &self.pairs {
            let (i, j) = (p.i, p.j);
            let dx = self.separation(x, p);
            let dy = y[i] - y[j];
            let r2 = dx * dx + dy * dy;
            if r2 >= p.d2 {
                // Apart: no force (the factor's positive part is 0).
                continue;
            }
            let f = effects::contact_force_factor(p.k_over_d, p.inv_d, r2);
            fx[i] += f * dx;
            fy[i] += f * dy;
            fx[j] -= f * dx;
            fy[j] -= f * dy;
        }
        if sys.effects.contains(Effect::Walls) {
            for i in 0..sys.n {
                let inv_r = 1.0 / sys.radius[i];
                fy[i] += effects::wall_force(sys.stiffness[i], inv_r, y[i]);
                fy[i] -= effects::wall_force(sys.stiffness[i], inv_r, b.ly - y[i]);
            }
        }
        if let Some(kt) = sys.tether() {
            for i in 0..sys.n {
                let s = effects::tether_stiffness(kt, sys.radius[i]);
                fx[i] -= s * b.wrap(x[i] - sys.anchor_x[i]);
                fy[i] -= s * (y[i] - sys.anchor_y[i]);
            }
        }
    }

    /// The full state at phase 0 from a shooting state.
    fn unpack(&mut self, s: &[f64]) -> State {
        let [mut x, mut y, vx, vy] = unpack_free(&self.free, s, self.p.x0, self.p.y0);
        let n = x.len();
        self.drive(&mut x, &mut y, 0);
        self.refresh(&x, &y);
        let (mut ax, mut ay) = (vec![0.0; n], vec![0.0; n]);
        self.forces(&x, &y, &mut ax, &mut ay);
        for i in 0..n {
            ax[i] = ax[i] * self.inv_m[i] - self.b_over_m[i] * vx[i];
            ay[i] = ay[i] * self.inv_m[i] - self.b_over_m[i] * vy[i];
        }
        State { x, y, vx, vy, ax, ay }
    }

    fn pack(&self, st: &State) -> Vec<f64> {
        pack_free(&self.free, &st.x, &st.y, &st.vx, &st.vy)
    }

    /// One step, from step `k` to `k + 1`; the free disks only (the inputs
    /// are set to their drive).
    fn step(&mut self, st: &mut State, k: usize, fx: &mut [f64], fy: &mut [f64]) {
        let (dt, dt2h, half) = (self.dt, 0.5 * self.dt * self.dt, 0.5 * self.dt);
        self.start_x.copy_from_slice(&st.x);
        self.start_y.copy_from_slice(&st.y);
        for &i in &self.free {
            st.x[i] += st.vx[i] * dt + st.ax[i] * dt2h;
            st.y[i] += st.vy[i] * dt + st.ay[i] * dt2h;
        }
        self.drive(&mut st.x, &mut st.y, k + 1);
        self.refresh(&st.x, &st.y);
        self.forces(&st.x, &st.y, fx, fy);
        self.find_crossings(&st.x, &st.y);
        for c in &self.crossings {
            // The trapezoid's excess impulse off the kick.
            let (gx, gy) = if c.engaging { (c.n1[0], c.n1[1]) } else { (c.n0[0], c.n0[1]) };
            let (gx, gy) = (c.se * gx * half, c.se * gy * half);
            st.vx[c.i] -= gx * self.inv_m[c.i];
            st.vy[c.i] -= gy * self.inv_m[c.i];
            if let Some(j) = c.j {
                st.vx[j] += gx * self.inv_m[j];
                st.vy[j] += gy * self.inv_m[j];
            }
        }
        for &i in &self.free {
            let (acx, acy) = (fx[i] * self.inv_m[i], fy[i] * self.inv_m[i]);
            st.vx[i] = (st.vx[i] + (st.ax[i] + acx) * half) * self.implicit[i];
            st.vy[i] = (st.vy[i] + (st.ay[i] + acy) * half) * self.implicit[i];
            st.ax[i] = acx - self.b_over_m[i] * st.vx[i];
            st.ay[i] = acy - self.b_over_m[i] * st.vy[i];
        }
    }

    /// The springs that engaged or let go between the step's start
    /// (`start_x`, `start_y`) and `x, y`, into `crossings`.
    fn find_crossings(&mut self, x: &[f64], y: &[f64]) {
        self.crossings.clear();
        let sys = self.p.sys;
        for p in &self.pairs {
            let (i, j) = (p.i, p.j);
            let (dx0, dy0) = (self.separation(&self.start_x, p), self.start_y[i] - self.start_y[j]);
            let (dx1, dy1) = (self.separation(x, p), y[i] - y[j]);
            let (r20, r21) = (dx0 * dx0 + dy0 * dy0, dx1 * dx1 + dy1 * dy1);
            if (r20 < p.d2) == (r21 < p.d2) {
                continue;
            }
            let (r0, r1) = (r20.sqrt(), r21.sqrt());
            let Some((e, de0, de1)) = effects::crossing_excess(p.d - r0, p.d - r1) else { continue };
            let s = effects::contact_normal_stiffness(p.k, p.d);
            let engaging = r21 < p.d2;
            self.crossings.push(Crossing {
                i,
                j: Some(j),
                se: s * e,
                de0: s * de0,
                de1: s * de1,
                n0: [dx0 / r0, dy0 / r0],
                n1: [dx1 / r1, dy1 / r1],
                engaging,
                r: Some(if engaging { r1 } else { r0 }),
            });
        }
        if sys.effects.contains(Effect::Walls) {
            let ly = sys.boundary.ly;
            for &i in &self.free {
                let r = sys.radius[i];
                // The floor pushes up, the ceiling down; the depth is the
                // radius less the gap.
                for (g0, g1, up) in [(self.start_y[i], y[i], 1.0), (ly - self.start_y[i], ly - y[i], -1.0)] {
                    let Some((e, de0, de1)) = effects::crossing_excess(r - g0, r - g1) else { continue };
                    let s = effects::wall_normal_stiffness(sys.stiffness[i], r);
                    let n = [0.0, up];
                    self.crossings.push(Crossing {
                        i,
                        j: None,
                        se: s * e,
                        de0: s * de0,
                        de1: s * de1,
                        n0: n,
                        n1: n,
                        engaging: r - g1 > 0.0,
                        r: None,
                    });
                }
            }
        }
        self.crossed += self.crossings.len();
    }

    /// The tangent of the crossings' correction: for each, the change of
    /// `-h/2 s e n / m` by the columns' displacements at the step's start
    /// (`q0`) and end (`q1`), added into the velocity rows `tv` (row-major,
    /// `m` columns).
    fn crossing_tangent(&self, q0: &[f64], q1: &[f64], tv: &mut [f64], m: usize) {
        let half = 0.5 * self.dt;
        let row = |r: usize| r * m..(r + 1) * m;
        let mut dg = vec![[0.0; 2]; m];
        for c in &self.crossings {
            let (fi, fj) = (self.slot[c.i], c.j.and_then(|j| self.slot[j]));
            // The relative displacement (i less j) of each column, x and y,
            // at the start and at the end.
            let rel = |q: &[f64], comp: usize, col: usize| {
                let a = fi.map_or(0.0, |f| q[2 * f * m + comp * m + col]);
                let b = fj.map_or(0.0, |f| q[2 * f * m + comp * m + col]);
                a - b
            };
            let ne = if c.engaging { c.n1 } else { c.n0 };
            for (col, g) in dg.iter_mut().enumerate() {
                let (u0, u1) = ([rel(q0, 0, col), rel(q0, 1, col)], [rel(q1, 0, col), rel(q1, 1, col)]);
                // The depth falls as the centres part along the normal.
                let dd0 = -(c.n0[0] * u0[0] + c.n0[1] * u0[1]);
                let dd1 = -(c.n1[0] * u1[0] + c.n1[1] * u1[1]);
                let dse = c.de0 * dd0 + c.de1 * dd1;
                let mut v = [dse * ne[0], dse * ne[1]];
                if let Some(r) = c.r {
                    // The normal turns: (I - n n^T) u / r at the compressed end.
                    let u = if c.engaging { u1 } else { u0 };
                    let along = ne[0] * u[0] + ne[1] * u[1];
                    v[0] += c.se * (u[0] - along * ne[0]) / r;
                    v[1] += c.se * (u[1] - along * ne[1]) / r;
                }
                *g = [v[0] * half, v[1] * half];
            }
            for (f, sign) in [(fi, -1.0), (fj, 1.0)] {
                let Some(f) = f else { continue };
                let im = self.inv_m[self.free[f]];
                for comp in 0..2 {
                    for (o, g) in tv[row(2 * f + comp)].iter_mut().zip(&dg) {
                        *o += sign * g[comp] * im;
                    }
                }
            }
        }
    }

    /// The Hessian of the conservative effects at `x, y` on the free rows,
    /// as the terms [`apply_terms`] applies, appended to `terms`: each
    /// contact's 2x2 block in the order of the list, then each free row's
    /// own stiffness (walls, tether).
    fn hessian_terms(&self, x: &[f64], y: &[f64], terms: &mut Vec<Term>) {
        let sys = self.p.sys;
        let b = &sys.boundary;
        for p in &self.pairs {
            let (i, j) = (p.i, p.j);
            let dx = self.separation(x, p);
            let dy = y[i] - y[j];
            if dx * dx + dy * dy >= p.d2 {
                continue;
            }
            let h = effects::contact_hessian(p.k, p.d, dx, dy);
            if h == [0.0; 3] {
                continue;
            }
            match (self.slot[i], self.slot[j]) {
                (Some(fi), Some(fj)) => terms.push(Term::Pair(fi, fj, h)),
                (Some(fi), None) => terms.push(Term::First(fi, h)),
                (None, Some(fj)) => terms.push(Term::Second(fj, h)),
                (None, None) => {}
            }
        }
        for (f, &i) in self.free.iter().enumerate() {
            let mut diag = [0.0, 0.0];
            if sys.effects.contains(Effect::Walls) {
                diag[1] += effects::wall_hessian(sys.stiffness[i], sys.radius[i], y[i])
                    + effects::wall_hessian(sys.stiffness[i], sys.radius[i], b.ly - y[i]);
            }
            if let Some(kt) = sys.tether() {
                let s = effects::tether_stiffness(kt, sys.radius[i]);
                diag[0] += s;
                diag[1] += s;
            }
            for (c, dg) in diag.into_iter().enumerate() {
                if dg != 0.0 {
                    terms.push(Term::Diagonal(2 * f + c, dg));
                }
            }
        }
    }

    /// Integrate one period from shooting state `s`: the state at its end,
    /// the output at each step, and with `tangent` the monodromy.
    fn period(&mut self, s: &[f64], tangent: bool) -> Result<PeriodEnd, Error> {
        // The tangent's loops run over its columns, which AVX2 takes four
        // at a time (1.5x less time in tangent periods than SSE2 on the
        // and-mass-steady bench, the same results bit for bit), and
        // AVX-512 eight (0.92x the AVX2 build's time on an AMD Zen 5).
        #[cfg(target_arch = "x86_64")]
        if tangent && std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F, checked just above.
            return unsafe { self.period_avx512(s, tangent) };
        }
        #[cfg(target_arch = "x86_64")]
        if tangent && std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { self.period_avx2(s, tangent) };
        }
        self.period_impl(s, tangent)
    }

    /// [`Model::period_impl`] compiled with AVX2 (and without FMA: every
    /// operation rounds as in the portable build, four columns at a time).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn period_avx2(&mut self, s: &[f64], tangent: bool) -> Result<PeriodEnd, Error> {
        self.period_impl(s, tangent)
    }

    /// [`Model::period_impl`] compiled with AVX-512F (without FMA), eight
    /// columns at a time.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn period_avx512(&mut self, s: &[f64], tangent: bool) -> Result<PeriodEnd, Error> {
        self.period_impl(s, tangent)
    }

    /// [`Model::period`]'s integration.
    #[inline(always)]
    fn period_impl(&mut self, s: &[f64], tangent: bool) -> Result<PeriodEnd, Error> {
        let nf = self.free.len();
        let (d, m) = (2 * nf, 4 * nf);
        let mut st = self.unpack(s);
        let n = st.x.len();
        let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
        let mut out = Vec::with_capacity(self.p.steps * self.p.outputs.len());
        // The tangent: displacements, velocities and accelerations of the
        // free rows, for m columns (row-major), and the Hessian's terms at
        // the step's end, worked out once and then applied to all columns.
        let mut tq = Vec::new();
        let mut tv = Vec::new();
        let mut ta = Vec::new();
        let mut hq = Vec::new();
        let mut tq0 = Vec::new();
        let mut terms = Vec::new();
        if tangent {
            tq = vec![0.0; d * m];
            tv = vec![0.0; d * m];
            for r in 0..d {
                tq[r * m + r] = 1.0;
                tv[r * m + d + r] = 1.0;
            }
            hq = vec![0.0; d * m];
            self.hessian_terms(&st.x, &st.y, &mut terms);
            apply_terms(&terms, &tq, m, &mut hq);
            ta = vec![0.0; d * m];
            self.close_tangent(&hq, &tv, &mut ta, m);
        }
        let (dt, dt2h, half) = (self.dt, 0.5 * self.dt * self.dt, 0.5 * self.dt);
        for k in 0..self.p.steps {
            self.step(&mut st, k, &mut fx, &mut fy);
            if !st.x.iter().chain(&st.y).all(|v| v.is_finite()) {
                return Err(Error::Numerical {
                    context: "steady state".into(),
                    message: format!("a disk left the finite numbers at step {k} of a period"),
                });
            }
            let along = match self.p.direction {
                Direction::X => &st.x,
                Direction::Y => &st.y,
            };
            out.extend(self.p.outputs.iter().map(|&o| along[o]));
            if tangent {
                for ((q, v), a) in tq.iter_mut().zip(&tv).zip(&ta) {
                    *q += v * dt + a * dt2h;
                }
                if !self.crossings.is_empty() {
                    // The columns at the step's start, for the crossings.
                    tq0.clear();
                    tq0.extend(tq.iter().zip(&tv).zip(&ta).map(|((q, v), a)| q - (v * dt + a * dt2h)));
                    self.crossing_tangent(&tq0, &tq, &mut tv, m);
                }
                terms.clear();
                self.hessian_terms(&st.x, &st.y, &mut terms);
                hq.fill(0.0);
                apply_terms(&terms, &tq, m, &mut hq);
                for (r, chunk) in hq.chunks_mut(m).enumerate() {
                    let i = self.free[r / 2];
                    let (im, c, bm) = (self.inv_m[i], self.implicit[i], self.b_over_m[i]);
                    let rows = r * m..(r + 1) * m;
                    for ((h, v), a) in chunk.iter_mut().zip(&mut tv[rows.clone()]).zip(&mut ta[rows]) {
                        let ac = -(*h * im);
                        *v = (*v + (*a + ac) * half) * c;
                        *a = ac - bm * *v;
                    }
                }
            }
        }
        let end = self.pack(&st);
        let mono = tangent.then(|| {
            let mut mm = DMatrix::zeros(m, m);
            for r in 0..d {
                for c in 0..m {
                    mm[(r, c)] = tq[r * m + c];
                    mm[(d + r, c)] = tv[r * m + c];
                }
            }
            mm
        });
        Ok((end, out, mono))
    }

    /// The tangent's accelerations at phase 0: `-H dq / m - B dv / m`.
    fn close_tangent(&self, hq: &[f64], tv: &[f64], ta: &mut [f64], m: usize) {
        for (r, ((a, h), v)) in ta.chunks_mut(m).zip(hq.chunks(m)).zip(tv.chunks(m)).enumerate() {
            let i = self.free[r / 2];
            let (im, bm) = (self.inv_m[i], self.b_over_m[i]);
            for ((a, h), v) in a.iter_mut().zip(h).zip(v) {
                *a = -(h * im) - bm * v;
            }
        }
    }
}

/// The rows of free disks `a` and `b` (their x and y rows, `2 m` values
/// each) of a row-major block of `m` columns, both mutable (`a != b`).
fn two_rows(out: &mut [f64], a: usize, b: usize, m: usize) -> (&mut [f64], &mut [f64]) {
    let w = 2 * m;
    if a < b {
        let (lo, hi) = out.split_at_mut(b * w);
        (&mut lo[a * w..(a + 1) * w], &mut hi[..w])
    } else {
        let (lo, hi) = out.split_at_mut(a * w);
        (&mut hi[..w], &mut lo[b * w..(b + 1) * w])
    }
}

/// A term of the Hessian on the free rows ([`Model::hessian_terms`]).
#[derive(Clone, Copy)]
enum Term {
    /// A contact between free disks (their free indices) and its 2x2
    /// block `[xx, xy, yy]`.
    Pair(usize, usize, [f64; 3]),
    /// A contact of a free disk, first of the pair, with an input.
    First(usize, [f64; 3]),
    /// A contact of an input with a free disk, second of the pair.
    Second(usize, [f64; 3]),
    /// A free row's own stiffness (walls, tether).
    Diagonal(usize, f64),
}

/// `H dq` from the Hessian's `terms`, for `m` columns of free-disk
/// displacements (row-major, row `2f + c`), added into `out`.
#[inline(always)]
fn apply_terms(terms: &[Term], dq: &[f64], m: usize, out: &mut [f64]) {
    // A free disk's x and y rows, together.
    let disk = |f: usize| 2 * f * m..2 * (f + 1) * m;
    // The force on i of each column, `g = h (dq_i - dq_j)` (an input's dq
    // is 0), and on j its negative: one product a pair, the same bits as
    // each disk's own (negation is exact).
    let force = |h: &[f64; 3], ux: f64, uy: f64| (h[0] * ux + h[1] * uy, h[1] * ux + h[2] * uy);
    for t in terms {
        match *t {
            Term::Pair(fi, fj, h) => {
                let (oi, oj) = two_rows(out, fi, fj, m);
                let (oix, oiy) = oi.split_at_mut(m);
                let (ojx, ojy) = oj.split_at_mut(m);
                let (qix, qiy) = dq[disk(fi)].split_at(m);
                let (qjx, qjy) = dq[disk(fj)].split_at(m);
                let rows = oix.iter_mut().zip(oiy.iter_mut()).zip(ojx.iter_mut().zip(ojy.iter_mut()));
                let cols = qix.iter().zip(qiy).zip(qjx.iter().zip(qjy));
                for (((ix, iy), (jx, jy)), ((ax, ay), (bx, by))) in rows.zip(cols) {
                    let (gx, gy) = force(&h, ax - bx, ay - by);
                    *ix += gx;
                    *iy += gy;
                    *jx -= gx;
                    *jy -= gy;
                }
            }
            Term::First(fi, h) => {
                let (ox, oy) = out[disk(fi)].split_at_mut(m);
                let (qx, qy) = dq[disk(fi)].split_at(m);
                for ((ix, iy), (ax, ay)) in ox.iter_mut().zip(oy.iter_mut()).zip(qx.iter().zip(qy)) {
                    let (gx, gy) = force(&h, *ax, *ay);
                    *ix += gx;
                    *iy += gy;
                }
            }
            Term::Second(fj, h) => {
                let (ox, oy) = out[disk(fj)].split_at_mut(m);
                let (qx, qy) = dq[disk(fj)].split_at(m);
                for ((jx, jy), (bx, by)) in ox.iter_mut().zip(oy.iter_mut()).zip(qx.iter().zip(qy)) {
                    let (gx, gy) = force(&h, -bx, -by);
                    *jx -= gx;
                    *jy -= gy;
                }
            }
            Term::Diagonal(r, dg) => {
                let row = r * m..(r + 1) * m;
                for (o, q) in out[row.clone()].iter_mut().zip(&dq[row]) {
                    *o += dg * q;
                }
            }
        }
    }
}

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
    fn step(&self, f: &[f64]) -> Vec<f64> {
        self.apply(f).into_iter().map(|v| -v).collect()
    }

    /// Broyden's update of the inverse from a step `ds` that changed the
    /// residual by `df`: `H += (ds - H df) (ds^T H) / (ds^T H df)`, which
    /// makes `H df = ds`. Skipped where the denominator is not safely
    /// away from 0.
    fn update(&mut self, ds: &[f64], df: &[f64]) {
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

/// Several cases of one packing (the same system, packing, ports, drive
/// frequency and steps per period; their amplitudes differ) run together
/// from rest for `periods` whole periods, as a shooting state each: a warm
/// start for Newton where the linear response is no start at all. They
/// run as lanes of the driven dynamics (`dynamics::run_lanes`, four at a
/// time), with the same scheme and step as the period map and the drive
/// table of one period repeated, so each lane follows the period map's
/// trajectory from rest up to the rounding of the dynamics' fused
/// multiply-adds (the same on every machine). That run costs about what
/// one case's periods cost here alone.
pub fn warm_up(problems: &[Problem<'_>], periods: usize) -> Result<Vec<Vec<f64>>, Error> {
    let Some(p) = problems.first() else { return Ok(Vec::new()) };
    let cfg = lane_config(p, periods, false);
    let free = p.free();
    let labels: Vec<String> =
        problems.iter().map(|q| format!("warm-up of the case {:?}", &q.amps[..q.driven.len()])).collect();
    let specs: Vec<LaneSpec<'_>> = problems
        .iter()
        .zip(&labels)
        .map(|(q, label)| LaneSpec { sys: q.sys, x0: q.x0, y0: q.y0, amps: q.amps, label, v0: None })
        .collect();
    let ends = run_all(p, cfg, &specs)?;
    Ok(ends.iter().map(|e| pack_free(&free, &e.state[0], &e.state[1], &e.state[2], &e.state[3])).collect())
}

/// `lanes` run under `cfg`, four at a time, a short run filled with `p`'s
/// packing at rest: through `p`'s share where it has one, else here.
fn run_all(p: &Problem<'_>, cfg: RunConfig, lanes: &[LaneSpec<'_>]) -> Result<Vec<LaneEnd>, Error> {
    match p.share {
        Some(s) => s.pool.run(s.me, cfg, lanes.iter().map(Lane::of).collect(), Lane::of(&at_rest(p))),
        None => share::run_in_fours(&cfg, lanes, at_rest(p)),
    }
}

/// [`warm_up`] for at most `periods` periods, ended early where every
/// problem's run has settled: from period `first` on, every `every`
/// periods, each run's change over its last period (the period map's
/// scaled residual) is looked at, and the warm-up ends once all are below
/// the residual's tolerance. A run that has settled stays on its orbit, so
/// going on would only repeat it (the basin is the same); the design's
/// slowest case decides. The states each reached, and the periods run.
pub fn warm_up_settling(
    problems: &[Problem<'_>],
    periods: usize,
    first: usize,
    every: usize,
) -> Result<(Vec<Vec<f64>>, usize), Error> {
    let (first, every) = (first.max(1), every.max(1));
    if first >= periods {
        return Ok((warm_up(problems, periods)?, periods));
    }
    let mut states = warm_up(problems, first - 1)?;
    let mut ran = first - 1;
    let go_on = |states: &[Vec<f64>], n: usize| {
        let from: Vec<&[f64]> = states.iter().map(|s| s.as_slice()).collect();
        warm_up_from(problems, &from, n)
    };
    loop {
        // The check's period.
        let next = go_on(&states, 1)?;
        ran += 1;
        let settled = problems.iter().zip(&next).zip(&states).all(|((p, e), s)| p.residual(e, s).1 < p.tolerance());
        states = next;
        if settled || ran >= periods {
            return Ok((states, ran));
        }
        let n = (every - 1).min(periods - ran);
        if n > 0 {
            states = go_on(&states, n)?;
            ran += n;
        }
        if ran >= periods {
            return Ok((states, ran));
        }
    }
}

/// [`warm_up`] continued: each problem's run from `states` (where an
/// earlier warm-up left it, at the drive's phase 0) for `periods` more
/// periods, as lanes; the state each reaches.
pub fn warm_up_from(problems: &[Problem<'_>], states: &[&[f64]], periods: usize) -> Result<Vec<Vec<f64>>, Error> {
    let refs: Vec<&Problem<'_>> = problems.iter().collect();
    let labels = vec!["warm-up"; problems.len()];
    Ok(from_states(&refs, states, &labels, periods, None)?.into_iter().map(|(end, _)| end).collect())
}

/// A period from a state: the state at its end, and the outputs at each
/// step (interleaved as [`Orbit::output`]).
pub type PeriodRun = (Vec<f64>, Vec<f64>);

/// The driven dynamics' configuration that follows the period map of `p`
/// for `periods` periods: its scheme and step, and the drive table of one
/// period repeated (sample k of the dynamics sets the inputs after the
/// drift to (k + 1) dt: the period map's phase k + 1); with `outputs`,
/// every output of the problem read.
fn lane_config(p: &Problem<'_>, periods: usize, outputs: bool) -> RunConfig {
    let (n, dt) = (p.steps, p.dt());
    let phase = p.phases();
    let table: std::sync::Arc<[f64]> = (0..periods * n).map(|k| phase[k % n + 1]).collect();
    RunConfig {
        dt,
        steps: periods * n,
        scheme: crate::scene::Scheme::SecondOrder,
        neighbor_list: crate::scene::NeighborList::Exact,
        waveform: p.waveform.clone(),
        driven: p.driven.clone(),
        output: p.outputs[0],
        more_outputs: if outputs { p.outputs[1..].to_vec() } else { Vec::new() },
        direction: p.direction,
        initial_velocity: None,
        drive: Some(table),
    }
}

/// A lane that fills a run of lanes: `p`'s packing at rest, undriven.
fn at_rest<'b>(p: &Problem<'b>) -> LaneSpec<'b> {
    LaneSpec { sys: p.sys, x0: p.x0, y0: p.y0, amps: p.amps, label: "00", v0: None }.at_rest()
}

/// One period of the period map of each problem from its state, the
/// problems (cases of one packing at the same steps per period) run
/// together as lanes of the driven dynamics, four at a time: the state at
/// each period's end and its outputs at each step (interleaved as
/// [`Orbit::output`]). Each lane follows [`Model::period`] up to the
/// rounding of the dynamics' fused multiply-adds (the same on every
/// machine), at about the cost of one problem's period alone.
pub fn periods_in_lanes(problems: &[&Problem<'_>], states: &[&[f64]]) -> Result<Vec<PeriodRun>, Error> {
    let labels = vec!["refinement"; problems.len()];
    from_states(problems, states, &labels, 1, None)
}

/// `periods` periods of each problem from its state, as
/// [`periods_in_lanes`] runs them, shown to `observer` (each lane labelled
/// with its case's label in `labels`): the steady response run once more
/// to be recorded or viewed.
pub fn replay(
    problems: &[&Problem<'_>],
    states: &[&[f64]],
    labels: &[&str],
    periods: usize,
    observer: &mut dyn Observer,
) -> Result<(), Error> {
    from_states(problems, states, labels, periods, Some(observer)).map(|_| ())
}

/// An observer shown only the first `lanes` lanes of a run (those of the
/// problems; the rest fill the run), and told the relaxed packing `rest`
/// as the run's start (the lanes start where their states have them).
struct FirstLanes<'a, 'o> {
    inner: &'a mut (dyn Observer + 'o),
    lanes: usize,
    rest: (&'a [f64], &'a [f64]),
}

impl Observer for FirstLanes<'_, '_> {
    fn start(&mut self, info: &RunInfo) {
        let mut info = info.clone();
        info.labels.truncate(self.lanes);
        info.amplitudes.truncate(self.lanes);
        (info.x0, info.y0) = (self.rest.0.to_vec(), self.rest.1.to_vec());
        self.inner.start(&info);
    }
    fn frame(&mut self, lane: usize, step: usize, x: &[f64], y: &[f64]) {
        if lane < self.lanes {
            self.inner.frame(lane, step, x, y);
        }
    }
    fn wants(&self, step: usize) -> bool {
        self.inner.wants(step)
    }
}

/// `periods` periods of each problem from its state, four problems at a
/// time as lanes, with an observer of the problems' lanes if given.
fn from_states(
    problems: &[&Problem<'_>],
    states: &[&[f64]],
    labels: &[&str],
    periods: usize,
    observer: Option<&mut dyn Observer>,
) -> Result<Vec<PeriodRun>, Error> {
    let Some(p) = problems.first() else { return Ok(Vec::new()) };
    let cfg = lane_config(p, periods, true);
    let free = p.free();
    // Each lane's starting positions and velocities: the relaxed packing
    // with the free disks where its state has them (the driven disks at
    // their drive's phase 0, their rest).
    let full: Vec<[Vec<f64>; 4]> =
        problems.iter().zip(states).map(|(q, s)| unpack_free(&free, s, q.x0, q.y0)).collect();
    let specs: Vec<LaneSpec<'_>> = problems
        .iter()
        .zip(&full)
        .zip(labels)
        .map(|((q, [x, y, vx, vy]), label)| {
            let v0 = Some((vx.as_slice(), vy.as_slice()));
            LaneSpec { sys: q.sys, x0: x, y0: y, amps: q.amps, label, v0 }
        })
        .collect();
    let ends = match observer {
        Some(inner) => share::run_in_fours_by(&specs, at_rest(p), |lanes, used| {
            let mut first = FirstLanes { inner: &mut *inner, lanes: used, rest: (p.x0, p.y0) };
            run_lanes(lanes, &cfg, Some(&mut first))
        })?,
        None => run_all(p, cfg, &specs)?,
    };
    let k = p.outputs.len();
    Ok(ends
        .into_iter()
        .map(|e| {
            let mut out = vec![0.0; e.output.len() * k];
            for (n, v) in e.output.iter().enumerate() {
                out[n * k] = *v;
            }
            for (j, more) in e.more_outputs.iter().enumerate() {
                for (n, v) in more.iter().enumerate() {
                    out[n * k + j + 1] = *v;
                }
            }
            let [x, y, vx, vy] = &e.state;
            (pack_free(&free, x, y, vx, vy), out)
        })
        .collect())
}

/// The orbits of several problems (cases of one packing at one level of
/// refinement, the same steps per period) by chord steps from their starts
/// with their chords, as [`solve`] takes them, every round's periods
/// integrated together as lanes ([`periods_in_lanes`]). A case whose chord
/// stops contracting by [`CHORD_CONTRACTION`], or whose line search fails,
/// goes on alone in [`solve`] from where it got to (which then integrates
/// a fresh Jacobian, as it would have).
pub fn solve_chords_in_lanes(
    problems: &[Problem<'_>],
    starts: Vec<Vec<f64>>,
    chords: Vec<Chord>,
) -> Result<Vec<Solved>, Error> {
    struct Case {
        s: Vec<f64>,
        f: Vec<f64>,
        out: Vec<f64>,
        norm: f64,
        chord: Chord,
        periods: usize,
        /// The current direction and step length of its line search, and
        /// the trials made along it.
        search: Option<(Vec<f64>, f64, usize)>,
        /// Done: converged, or handed on to `solve`.
        done: bool,
        alone: bool,
    }
    let refs: Vec<&Problem<'_>> = problems.iter().collect();
    let first = periods_in_lanes(&refs, &starts.iter().map(|s| s.as_slice()).collect::<Vec<_>>())?;
    let mut cases: Vec<Case> = starts
        .into_iter()
        .zip(chords)
        .zip(first)
        .zip(problems)
        .map(|(((s, chord), (end, out)), p)| {
            let (f, norm) = p.residual(&end, &s);
            let done = norm < p.tolerance();
            Case { s, f, out, norm, chord, periods: 1, search: None, done, alone: false }
        })
        .collect();
    // Each round, every open case's next trial.
    while cases.iter().any(|c| !c.done) {
        let open: Vec<usize> = (0..cases.len()).filter(|&k| !cases[k].done).collect();
        let mut trials = Vec::with_capacity(open.len());
        for &k in &open {
            let c = &mut cases[k];
            let (delta, lambda, _) = c.search.get_or_insert_with(|| (c.chord.step(&c.f), 1.0, 0));
            trials.push(c.s.iter().zip(delta.iter()).map(|(s, d)| s + *lambda * d).collect::<Vec<f64>>());
        }
        let qs: Vec<&Problem<'_>> = open.iter().map(|&k| &problems[k]).collect();
        let ends = periods_in_lanes(&qs, &trials.iter().map(|t| t.as_slice()).collect::<Vec<_>>())?;
        for ((&k, trial), (end, out)) in open.iter().zip(trials).zip(ends) {
            let (c, p) = (&mut cases[k], &problems[k]);
            c.periods += 1;
            let (ft, nt) = p.residual(&end, &trial);
            let (_, lambda, tries) = c.search.as_mut().expect("set");
            if descends(nt, c.norm, *lambda) {
                let full = *lambda == 1.0;
                let contraction = nt / c.norm;
                let ds: Vec<f64> = trial.iter().zip(&c.s).map(|(a, b)| a - b).collect();
                let df: Vec<f64> = ft.iter().zip(&c.f).map(|(a, b)| a - b).collect();
                (c.s, c.out, c.f, c.norm) = (trial, out, ft, nt);
                c.search = None;
                if c.norm < p.tolerance() {
                    c.done = true;
                    continue;
                }
                c.chord.update(&ds, &df);
                if contraction > CHORD_CONTRACTION || !full {
                    (c.done, c.alone) = (true, true);
                }
            } else {
                *lambda *= 0.5;
                *tries += 1;
                if *tries == LINE_SEARCH_TRIALS {
                    (c.done, c.alone) = (true, true);
                }
            }
        }
    }
    cases
        .into_iter()
        .zip(problems)
        .map(|(c, p)| {
            if c.alone {
                let mut o = solve(p, c.s, None)?;
                o.orbit.periods += c.periods;
                return Ok(o);
            }
            let converged = c.norm < p.tolerance();
            Ok(Solved {
                orbit: Orbit { state: c.s, output: c.out, residual: c.norm, newton: 0, periods: c.periods, converged },
                monodromy: None,
                chord: Some(c.chord),
            })
        })
        .collect()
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

/// Integrate `periods` whole periods from `state`, returning the state at
/// the end of each and the output of the last `keep` periods.
pub fn long_run(
    p: &Problem<'_>,
    state: &[f64],
    periods: usize,
    keep: usize,
) -> Result<(Vec<Vec<f64>>, Vec<f64>), Error> {
    let mut model = Model::new(p);
    let mut s = state.to_vec();
    let mut ends = Vec::with_capacity(periods);
    let mut kept = Vec::new();
    for k in 0..periods {
        let (e, o, _) = model.period(&s, false)?;
        if k + keep >= periods {
            kept.extend(o);
        }
        ends.push(e.clone());
        s = e;
    }
    Ok((ends, kept))
}

/// A long run of a problem ([`long_runs_in_lanes`]).
pub struct LongRun {
    /// The states at the ends of its last periods, oldest first.
    pub ends: Vec<Vec<f64>>,
    /// The state at the start of its kept periods.
    pub start: Vec<f64>,
    /// Its outputs over them (interleaved as [`Orbit::output`]).
    pub signal: Vec<f64>,
}

/// [`long_run`] of several problems (cases of one packing at the same
/// steps per period) from their states, `periods` periods each, as lanes
/// of the driven dynamics, four at a time (as [`periods_in_lanes`]: about
/// the cost of one problem's run alone): the states at the ends of each
/// one's last `ends` periods and its outputs over its last `keep` (at most
/// `periods`, and `ends` at most `keep`).
pub fn long_runs_in_lanes(
    problems: &[&Problem<'_>],
    states: &[&[f64]],
    periods: usize,
    keep: usize,
    ends: usize,
) -> Result<Vec<LongRun>, Error> {
    let keep = keep.min(periods);
    let ends = ends.min(keep);
    let labels = vec!["long run"; problems.len()];
    let mut now: Vec<Vec<f64>> = states.iter().map(|s| s.to_vec()).collect();
    // `stretch` periods on from `now`: each one's outputs over them.
    let run = |now: &mut Vec<Vec<f64>>, stretch: usize| -> Result<Vec<Vec<f64>>, Error> {
        let from: Vec<&[f64]> = now.iter().map(|s| s.as_slice()).collect();
        let done = from_states(problems, &from, &labels, stretch, None)?;
        let (ends, outs) = done.into_iter().unzip();
        *now = ends;
        Ok(outs)
    };
    // The periods before those kept, the kept ones before the last
    // `ends`, and those one at a time.
    if periods > keep {
        run(&mut now, periods - keep)?;
    }
    let mut runs: Vec<LongRun> =
        now.iter().map(|s| LongRun { ends: Vec::with_capacity(ends), start: s.clone(), signal: Vec::new() }).collect();
    if keep > ends {
        for (r, out) in runs.iter_mut().zip(run(&mut now, keep - ends)?) {
            r.signal = out;
        }
    }
    for _ in 0..ends {
        for ((r, out), end) in runs.iter_mut().zip(run(&mut now, 1)?).zip(&now) {
            r.signal.extend(out);
            r.ends.push(end.clone());
        }
    }
    Ok(runs)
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
mod tests {
    use super::*;
    use crate::physics::relax;
    use crate::{Genome, Scene};
    use rand::{Rng, SeedableRng};

    /// A relaxed damped packing of a preset (second-order scheme).
    fn relaxed(preset: &str, genome: &str) -> (System, Vec<f64>, Vec<f64>, Scene) {
        let scene = Scene::load(preset).unwrap().scene;
        let g = Genome::parse(genome, &scene).unwrap();
        let mut sys = System::new(&scene, &g);
        let r = relax::relax(&sys, &scene.relaxation, System::min_pair_k(&scene), scene.integration.neighbor_list);
        sys.set_anchors(&r.x, &r.y);
        (sys, r.x, r.y, scene)
    }

    /// A case of a relaxed packing at `steps` a period.
    fn problem<'a>(
        sys: &'a System,
        x: &'a [f64],
        y: &'a [f64],
        scene: &Scene,
        amps: [f64; 2],
        steps: usize,
    ) -> Problem<'a> {
        Problem {
            sys,
            x0: x,
            y0: y,
            driven: scene.ports.driven(),
            outputs: scene.ports.outputs(),
            direction: scene.ports.direction,
            omega: scene.drive.omega,
            waveform: crate::physics::dynamics::Waveform::single(scene.drive.omega),
            amps: crate::physics::dynamics::padded(&amps),
            steps,
            share: None,
        }
    }

    #[test]
    fn the_monodromy_is_the_period_maps_derivative() {
        let (sys, x, y, scene) = relaxed("and-mass", "111111111101000100101111100100");
        let p = problem(&sys, &x, &y, &scene, [0.01, 0.01], 60);
        let mut model = Model::new(&p);
        let s = linear_response(&p).unwrap();
        let (_, _, mono) = model.period(&s, true).unwrap();
        let mono = mono.unwrap();
        // The period has contacts that engage or let go, whose kick
        // corrections the tangent follows.
        assert!(model.crossed > 0, "no crossings");
        // Central differences of P, column by column.
        let h = 1e-7;
        let mut worst: f64 = 0.0;
        for c in [0, 1, 7, 30, s.len() / 2, s.len() / 2 + 5, s.len() - 1] {
            let mut a = s.clone();
            let mut b = s.clone();
            a[c] += h;
            b[c] -= h;
            let (pa, _, _) = model.period(&a, false).unwrap();
            let (pb, _, _) = model.period(&b, false).unwrap();
            for r in 0..s.len() {
                let fd = (pa[r] - pb[r]) / (2.0 * h);
                worst = worst.max((fd - mono[(r, c)]).abs() / (1.0 + mono[(r, c)].abs()));
            }
        }
        assert!(worst < 1e-5, "monodromy against central differences: {worst:e}");
    }

    #[test]
    fn the_extrapolated_gain_converges_at_fourth_order_where_contacts_open_and_close() {
        // Case 11 of a design whose contacts engage and let go along its
        // orbit: without the kick's crossing correction, the Richardson
        // values' changes wander in sign and fall only about 4 times a
        // level (an irregular h^2 error); with it the gain's error is a
        // smooth series in h^2 and they fall 11 to 20 times a level.
        let (sys, x, y, scene) = relaxed("and-mass-steady", "101000001101110000111111000001");
        // The first level's steps a period at the evaluator's time step, and
        // five finer (the irregular error shows from the fourth).
        let base = 135;
        let coarse = problem(&sys, &x, &y, &scene, [0.01, 0.01], base);
        let mut s = warm_up(std::slice::from_ref(&coarse), 200).unwrap().pop().unwrap();
        let mut gains = Vec::new();
        let mut crossed = 0;
        for level in 0..6 {
            let p = problem(&sys, &x, &y, &scene, [0.01, 0.01], base << level);
            let o = solve(&p, s, None).unwrap();
            assert!(o.orbit.converged, "level {level}: residual {:e}", o.orbit.residual);
            let mut model = Model::new(&p);
            model.period(&o.orbit.state, false).unwrap();
            crossed += model.crossed;
            gains.push(amplitude_at_drive(&o.orbit.output, 1) / 0.02);
            s = o.orbit.state;
        }
        assert!(crossed >= 5, "the orbits have {crossed} crossings");
        let rich: Vec<f64> = gains.windows(2).map(|w| w[1] + (w[1] - w[0]) / 3.0).collect();
        let changes: Vec<f64> = rich.windows(2).map(|w| w[1] - w[0]).collect();
        for c in changes.windows(2) {
            assert!(c[1].abs() < c[0].abs() / 8.0, "Richardson changes {changes:?} (gains {gains:?})");
        }
    }

    #[test]
    fn the_period_maps_forces_are_the_systems_in_wide_and_narrow_boxes() {
        for columns in [6, 4] {
            let mut scene = Scene::load("and-mass-steady").unwrap().scene;
            scene.lattice.columns = columns;
            scene.ports.output = 5 * columns - 3;
            let genome: String = (0..5 * columns).map(|k| if k % 3 == 0 { '1' } else { '0' }).collect();
            let g = Genome::parse(&genome, &scene).unwrap();
            let mut sys = System::new(&scene, &g);
            let r = relax::relax(&sys, &scene.relaxation, System::min_pair_k(&scene), scene.integration.neighbor_list);
            sys.set_anchors(&r.x, &r.y);
            let p = problem(&sys, &r.x, &r.y, &scene, [0.01, 0.01], 60);
            let mut model = Model::new(&p);
            // A narrow box wraps every separation anew.
            assert_eq!(model.image_fixed, columns == 6, "{columns} columns");
            // Disks moved by up to a tenth of a diameter, some across the
            // periodic edge: the list is rebuilt and the forces agree.
            let x: Vec<f64> =
                r.x.iter().enumerate().map(|(i, v)| v + 0.01 * ((i * 7 % 11) as f64 - 5.0) / 5.0).collect();
            let y: Vec<f64> =
                r.y.iter().enumerate().map(|(i, v)| v + 0.01 * ((i * 5 % 7) as f64 - 3.0) / 3.0).collect();
            model.refresh(&x, &y);
            let (mut fx, mut fy) = (vec![0.0; sys.n], vec![0.0; sys.n]);
            model.forces(&x, &y, &mut fx, &mut fy);
            let (gx, gy) = sys.forces(&x, &y, sys.dynamic_effects());
            for i in 0..sys.n {
                let scale = 1.0 + gx[i].abs() + gy[i].abs();
                assert!((fx[i] - gx[i]).abs() + (fy[i] - gy[i]).abs() < 1e-12 * scale, "{columns} columns, disk {i}");
            }
        }
    }

    #[test]
    fn the_tangent_period_gives_the_same_bits_with_and_without_avx2_or_avx512() {
        let (sys, x, y, scene) = relaxed("and-mass-steady", "101010100000000011101111011000");
        let p = problem(&sys, &x, &y, &scene, [0.01, 0.01], 135);
        let s = linear_response(&p).unwrap();
        // The dispatched period (AVX-512 or AVX2 where the CPU has them),
        // and each of those builds the CPU can run, against the portable
        // build of the same code.
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (end_p, out_p, mono_p) = Model::new(&p).period_impl(&s, true).unwrap();
        let mono_p = mono_p.unwrap();
        let mut runs = vec![Model::new(&p).period(&s, true).unwrap()];
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2, checked just above.
                runs.push(unsafe { Model::new(&p).period_avx2(&s, true) }.unwrap());
            }
            if std::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU supports AVX-512F, checked just above.
                runs.push(unsafe { Model::new(&p).period_avx512(&s, true) }.unwrap());
            }
        }
        for (end, out, mono) in &runs {
            assert_eq!(bits(end), bits(&end_p));
            assert_eq!(bits(out), bits(&out_p));
            assert_eq!(bits(mono.as_ref().unwrap().as_slice()), bits(mono_p.as_slice()));
        }
        let mono = mono_p;
        // And it is a monodromy: not the identity, finite.
        assert!(mono.iter().all(|v| v.is_finite()));
        assert!((mono.clone() - DMatrix::identity(mono.nrows(), mono.ncols())).norm() > 0.1);
    }

    #[test]
    fn a_period_in_lanes_is_the_period_map_from_any_state() {
        let (sys, x, y, scene) = relaxed("and-mass-steady", "111111111101000100101111100100");
        // Five cases (two runs of lanes, the second padded), each from a
        // moving state: its linear response pushed off by a few periods.
        let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01], [0.005, 0.01], [0.01, 0.002]];
        let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 136)).collect();
        let starts: Vec<Vec<f64>> = problems
            .iter()
            .map(|p| {
                let s = linear_response(p).unwrap();
                long_run(p, &s, 3, 0).unwrap().0.pop().unwrap()
            })
            .collect();
        let refs: Vec<&Problem<'_>> = problems.iter().collect();
        let lanes = periods_in_lanes(&refs, &starts.iter().map(|s| s.as_slice()).collect::<Vec<_>>()).unwrap();
        assert_eq!(lanes.len(), cases.len());
        for ((p, s), (end, out)) in problems.iter().zip(&starts).zip(&lanes) {
            let (want_end, want_out, _) = Model::new(p).period(s, false).unwrap();
            // The state moved by a good part of the amplitude over the
            // period; the lanes' fused multiply-adds round differently.
            assert!(distance(p, s, &want_end) > 1e-3, "{:?}", p.amps);
            let d = distance(p, end, &want_end);
            assert!(d < 1e-11, "{:?}: lanes' end {d:e} from the map's", p.amps);
            assert_eq!(out.len(), want_out.len());
            let amp = p.amps.iter().cloned().fold(0.0, f64::max);
            for (a, b) in out.iter().zip(&want_out) {
                assert!((a - b).abs() < 1e-11 * amp, "{:?}: output {a} against {b}", p.amps);
            }
        }
    }

    #[test]
    fn the_warm_up_in_lanes_follows_the_period_map_from_rest() {
        let (sys, x, y, scene) = relaxed("and-mass-steady", "111111111101000100101111100100");
        // Five cases: two runs of lanes, the second with three padded.
        let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01], [0.005, 0.01], [0.01, 0.002]];
        let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 136)).collect();
        let warm = warm_up(&problems, 20).unwrap();
        assert_eq!(warm.len(), cases.len());
        for (p, w) in problems.iter().zip(&warm) {
            let (ends, _) = long_run(p, &rest_state(p), 20, 0).unwrap();
            let by_map = ends.last().unwrap();
            // The same scheme; only the rounding of fused multiply-adds
            // differs. The response itself is of order 1 in these units.
            let d = distance(p, w, by_map);
            assert!(d < 1e-9, "case {:?}: warm-up {d:e} from the period map's run", p.amps);
            assert!(distance(p, w, &rest_state(p)) > 1e-2, "case {:?} did not move", p.amps);
        }
    }

    #[test]
    fn a_designs_linear_responses_are_each_cases_own_and_superpose() {
        let (sys, x, y, scene) = relaxed("and-mass-steady", "111111111101000100101111100100");
        let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01]];
        let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 136)).collect();
        let shared = linear_responses(&problems).unwrap();
        for (p, s) in problems.iter().zip(&shared) {
            assert_eq!(s, &linear_response(p).unwrap(), "case {:?}", p.amps);
        }
        // Both inputs driven: the sum of each alone (about the rest).
        let rest = rest_state(&problems[0]);
        for k in 0..rest.len() {
            let sum = (shared[0][k] - rest[k]) + (shared[1][k] - rest[k]);
            let both = shared[2][k] - rest[k];
            assert!((both - sum).abs() < 1e-15, "entry {k}: {both:e} against {sum:e}");
        }
        assert!(shared[2].iter().zip(&rest).any(|(s, r)| (s - r).abs() > 1e-4), "no response");
    }

    #[test]
    fn designs_side_by_side_share_their_runs_and_each_keeps_its_bits() {
        // Four designs of one scene (the same packing, their masses
        // differ), three cases each: a warm-up and a period from its end,
        // each design alone, then the four side by side.
        let genomes = [
            "111111111101000100101111100100",
            "001011011101000001111101101001",
            "010011001101011111111001011001",
            "101101110001100010011110001100",
        ];
        let designs: Vec<_> = genomes.iter().map(|g| relaxed("and-mass-steady", g)).collect();
        let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01]];
        let work = |(sys, x, y, scene): &(System, Vec<f64>, Vec<f64>, Scene), share: Option<Share<'_>>| {
            let problems: Vec<Problem<'_>> =
                cases.iter().map(|&a| Problem { share, ..problem(sys, x, y, scene, a, 136) }).collect();
            let warm = warm_up(&problems, 3).unwrap();
            let refs: Vec<&Problem<'_>> = problems.iter().collect();
            let next = periods_in_lanes(&refs, &warm.iter().map(|s| s.as_slice()).collect::<Vec<_>>()).unwrap();
            (warm, next)
        };
        let alone: Vec<_> = designs.iter().map(|d| work(d, None)).collect();
        let tasks: Vec<share::Task<'_, _>> =
            designs.iter().map(|d| -> share::Task<'_, _> { Box::new(move |s| work(d, Some(s))) }).collect();
        let (together, runs) = share::side_by_side(tasks);
        for ((a, t), g) in alone.iter().zip(&together).zip(genomes) {
            assert!(a == t, "{g}: another result side by side");
        }
        // Twelve lanes a round in three runs, where alone each design
        // takes one (its fourth lane idle): two rounds.
        assert_eq!(runs, 6);
        assert!(alone[0].0 != alone[1].0, "the designs differ");
    }

    #[test]
    fn a_warm_up_ends_once_every_case_has_settled_and_not_before() {
        let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01]];
        // A stiffness design whose three orbits attract fast (spectral
        // radii 0.67 to 0.74): its runs settle within 100 periods.
        let (sys, x, y, scene) = relaxed("and-stiffness-steady", "010001010111001110001000001001");
        let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 330)).collect();
        let (states, ran) = warm_up_settling(&problems, 100, 50, 10).unwrap();
        // (It settles at 80: the check at 70 is looked at below.)
        assert!(ran > 50 && ran < 100 && (ran - 50) % 10 == 0, "ran {ran} periods");
        let full = warm_up(&problems, 100).unwrap();
        for ((p, s), f) in problems.iter().zip(&states).zip(&full) {
            // Settled: a period more moves it by less than the tolerance
            // (the period map's rounding aside), and the full warm-up ends
            // on the same orbit.
            let (end, _, _) = Model::new(p).period(s, false).unwrap();
            assert!(distance(p, &end, s) < 2.0 * p.tolerance(), "case {:?}", p.amps);
            assert!(distance(p, f, s) < 1e-9, "case {:?}: {:e} from the full warm-up", p.amps, distance(p, f, s));
        }
        // Not before: at the check before, some case had not settled.
        let before = warm_up(&problems, ran - 11).unwrap();
        let from: Vec<&[f64]> = before.iter().map(|s| s.as_slice()).collect();
        let next = warm_up_from(&problems, &from, 1).unwrap();
        let open = problems.iter().zip(&next).zip(&before).any(|((p, e), s)| distance(p, e, s) >= p.tolerance());
        assert!(open, "every case had settled by period {}", ran - 10);
        // A mass design's heavy disks ring for longer: its warm-up runs
        // all 100 periods, the same bits as in one run.
        let (sys, x, y, scene) = relaxed("and-mass-steady", "111111111101000100101111100100");
        let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 136)).collect();
        let (states, ran) = warm_up_settling(&problems, 100, 50, 10).unwrap();
        assert_eq!(ran, 100);
        assert_eq!(states, warm_up(&problems, 100).unwrap());
    }

    #[test]
    fn long_runs_in_lanes_follow_the_period_map_and_keep_their_last_periods() {
        let (sys, x, y, scene) = relaxed("and-mass-steady", "111111111101000100101111100100");
        // Five cases (two runs of lanes, the second padded), from rest.
        let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01], [0.005, 0.01], [0.01, 0.002]];
        let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 136)).collect();
        let refs: Vec<&Problem<'_>> = problems.iter().collect();
        let rests: Vec<Vec<f64>> = problems.iter().map(rest_state).collect();
        let starts: Vec<&[f64]> = rests.iter().map(|s| s.as_slice()).collect();
        let (periods, keep, last) = (12, 6, 3);
        let runs = long_runs_in_lanes(&refs, &starts, periods, keep, last).unwrap();
        assert_eq!(runs.len(), cases.len());
        for ((p, rest), run) in problems.iter().zip(&rests).zip(&runs) {
            let (ends, out) = long_run(p, rest, periods, keep).unwrap();
            // The same scheme; only the rounding of fused multiply-adds
            // differs (the response is of order 1 in these units).
            let d = distance(p, &run.start, &ends[periods - keep - 1]);
            assert!(d < 1e-9, "case {:?}: the kept periods' start {d:e} off", p.amps);
            assert_eq!(run.ends.len(), last);
            for (k, end) in run.ends.iter().enumerate() {
                let d = distance(p, end, &ends[periods - last + k]);
                assert!(d < 1e-9, "case {:?}: end {k} {d:e} off", p.amps);
            }
            assert!(distance(p, &run.ends[last - 1], &run.ends[last - 2]) > 1e-3, "case {:?} settled", p.amps);
            assert_eq!(run.signal.len(), out.len());
            let amp = p.amps.iter().cloned().fold(0.0, f64::max);
            let worst = run.signal.iter().zip(&out).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(worst < 1e-9 * amp, "case {:?}: outputs {worst:e} off", p.amps);
        }
    }

    #[test]
    fn a_solve_for_stability_finds_the_same_orbit_with_its_own_monodromy() {
        let (sys, x, y, scene) = relaxed("and-mass-steady", "001011011101000001111101101001");
        let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01]];
        let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 134)).collect();
        let warm = warm_up(&problems, 100).unwrap();
        let mut own = 0;
        for (p, w) in problems.iter().zip(warm) {
            let usual = solve(p, w.clone(), None).unwrap();
            let found = solve_for_stability(p, w).unwrap();
            let (a, b) = (&usual.orbit, &found.orbit);
            assert!(b.converged, "{:?}", p.amps);
            // The same steps: the tangent beside the first and the last
            // changes nothing of the trajectory, and the first period
            // gives the first Newton step's Jacobian, a period less.
            assert_eq!((&a.state, &a.output, a.residual, a.newton), (&b.state, &b.output, b.residual, b.newton));
            assert!(a.newton >= 1, "{:?}: the warm-up did not settle it", p.amps);
            assert_eq!(a.periods, b.periods + 1, "{:?}", p.amps);
            let (m, at) = found.monodromy.as_ref().expect("a monodromy");
            if *at == b.state {
                // Taken with the step that reached the orbit: the orbit's
                // own, as a tangent period there gives it.
                assert_eq!(*m, monodromy(p, &b.state).unwrap(), "{:?}", p.amps);
                own += 1;
            }
            // From the orbit itself: no Newton step, one period, and that
            // period's monodromy the orbit's.
            let again = solve_for_stability(p, b.state.clone()).unwrap();
            assert!(again.orbit.converged && again.orbit.newton == 0 && again.orbit.periods == 1, "{:?}", p.amps);
            assert_eq!(again.orbit.state, b.state);
            let (m, at) = again.monodromy.as_ref().expect("the orbit's monodromy");
            assert_eq!((m, at), (&monodromy(p, &b.state).unwrap(), &b.state), "{:?}", p.amps);
        }
        // The step that reached the orbit carried the tangent in these cases.
        assert!(own >= 2, "{own} of {} cases", cases.len());
    }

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
