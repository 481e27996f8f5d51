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
//! the modes). The first guess is the linear response at the relaxed
//! packing (`(K - w^2 M + i w B) u = f`), so Newton starts near the orbit
//! and needs no warm-up; a line search on the residual globalises it.
//!
//! Every operation is a plain IEEE multiply or add in a fixed order (no
//! fused multiply-add, no library kernel that picks its code by CPU), so the
//! orbit is the same bit for bit on every machine.

use crate::error::Error;
use crate::physics::effects;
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
    /// Input particles.
    pub inputs: [usize; 2],
    /// Output particle.
    pub output: usize,
    /// Drive direction.
    pub direction: Direction,
    /// Angular frequency.
    pub omega: f64,
    /// The two inputs' amplitudes in this case.
    pub amps: [f64; 2],
    /// Steps per drive period.
    pub steps: usize,
}

impl Problem<'_> {
    /// The free disks (all but the inputs), in the order of the state.
    pub fn free(&self) -> Vec<usize> {
        (0..self.sys.n).filter(|i| !self.inputs.contains(i)).collect()
    }
}

/// How a case's steady state was found.
#[derive(Debug, Clone)]
pub struct Orbit {
    /// The state at phase 0 (free disks' x, y, then vx, vy).
    pub state: Vec<f64>,
    /// The output coordinate at each step of one period (n = 1..=N).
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
    /// Contact pairs within reach: (i, j, k, d).
    pairs: Vec<(usize, usize, f64, f64)>,
    /// Positions the list was built at, and its skin.
    built_x: Vec<f64>,
    built_y: Vec<f64>,
    skin: f64,
    dt: f64,
    /// `1 / (1 + B dt / 2m)` per particle, and `B / m`.
    implicit: Vec<f64>,
    b_over_m: Vec<f64>,
    inv_m: Vec<f64>,
    /// `sin(omega dt n)`, n = 0..=N.
    phase: Vec<f64>,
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
        let dt = 2.0 * std::f64::consts::PI / p.omega / p.steps as f64;
        let b = sys.damping().unwrap_or(0.0);
        let inv_m: Vec<f64> = sys.mass.iter().map(|m| 1.0 / m).collect();
        let implicit = inv_m.iter().map(|im| 1.0 / (1.0 + b * dt * 0.5 * im)).collect();
        let b_over_m = inv_m.iter().map(|im| b * im).collect();
        let phase = (0..=p.steps).map(|k| ((p.omega * dt) * k as f64).sin()).collect();
        let mut m = Model {
            p,
            free,
            slot,
            pairs: Vec::new(),
            built_x: Vec::new(),
            built_y: Vec::new(),
            skin: 0.3 * sys.diameter,
            dt,
            implicit,
            b_over_m,
            inv_m,
            phase,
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
                    let dx = sys.boundary.wrap(x[i] - x[j]);
                    let dy = y[i] - y[j];
                    let reach = d + self.skin;
                    if dx * dx + dy * dy < reach * reach {
                        self.pairs.push((i, j, sys.pair_k(i, j), d));
                    }
                }
            }
        }
        self.built_x = x.to_vec();
        self.built_y = y.to_vec();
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
        for (n, &i) in self.p.inputs.iter().enumerate() {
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
        for &(i, j, k, d) in &self.pairs {
            let dx = b.wrap(x[i] - x[j]);
            let dy = y[i] - y[j];
            let inv_d = 1.0 / d;
            let f = effects::contact_force_factor(k * inv_d, inv_d, dx * dx + dy * dy);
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
        let nf = self.free.len();
        let (mut x, mut y) = (self.p.x0.to_vec(), self.p.y0.to_vec());
        let n = x.len();
        let (mut vx, mut vy) = (vec![0.0; n], vec![0.0; n]);
        for (f, &i) in self.free.iter().enumerate() {
            x[i] = s[2 * f];
            y[i] = s[2 * f + 1];
            vx[i] = s[2 * nf + 2 * f];
            vy[i] = s[2 * nf + 2 * f + 1];
        }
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
        let nf = self.free.len();
        let mut s = vec![0.0; 4 * nf];
        for (f, &i) in self.free.iter().enumerate() {
            s[2 * f] = st.x[i];
            s[2 * f + 1] = st.y[i];
            s[2 * nf + 2 * f] = st.vx[i];
            s[2 * nf + 2 * f + 1] = st.vy[i];
        }
        s
    }

    /// One step, from step `k` to `k + 1`; the free disks only (the inputs
    /// are set to their drive).
    fn step(&mut self, st: &mut State, k: usize, fx: &mut [f64], fy: &mut [f64]) {
        let (dt, dt2h, half) = (self.dt, 0.5 * self.dt * self.dt, 0.5 * self.dt);
        for &i in &self.free {
            st.x[i] += st.vx[i] * dt + st.ax[i] * dt2h;
            st.y[i] += st.vy[i] * dt + st.ay[i] * dt2h;
        }
        self.drive(&mut st.x, &mut st.y, k + 1);
        self.refresh(&st.x, &st.y);
        self.forces(&st.x, &st.y, fx, fy);
        for &i in &self.free {
            let (acx, acy) = (fx[i] * self.inv_m[i], fy[i] * self.inv_m[i]);
            st.vx[i] = (st.vx[i] + (st.ax[i] + acx) * half) * self.implicit[i];
            st.vy[i] = (st.vy[i] + (st.ay[i] + acy) * half) * self.implicit[i];
            st.ax[i] = acx - self.b_over_m[i] * st.vx[i];
            st.ay[i] = acy - self.b_over_m[i] * st.vy[i];
        }
    }

    /// `H dq` for the free rows: the Hessian of the conservative effects at
    /// `x, y` applied to `m` columns of free-disk displacements (row-major,
    /// row `2f + c`), added into `out`.
    fn hessian_apply(&self, x: &[f64], y: &[f64], dq: &[f64], m: usize, out: &mut [f64]) {
        let sys = self.p.sys;
        let b = &sys.boundary;
        let row = |r: usize| r * m..(r + 1) * m;
        let mut diff = vec![0.0; 2 * m];
        for &(i, j, k, d) in &self.pairs {
            let dx = b.wrap(x[i] - x[j]);
            let dy = y[i] - y[j];
            let h = effects::contact_hessian(k, d, dx, dy);
            if h == [0.0; 3] {
                continue;
            }
            // (dq_i - dq_j) for both coordinates; an input's dq is 0.
            let (fi, fj) = (self.slot[i], self.slot[j]);
            for c in 0..2 {
                let dst = &mut diff[c * m..(c + 1) * m];
                match (fi, fj) {
                    (Some(a), Some(bb)) => {
                        for ((o, p), q) in dst.iter_mut().zip(&dq[row(2 * a + c)]).zip(&dq[row(2 * bb + c)]) {
                            *o = p - q;
                        }
                    }
                    (Some(a), None) => dst.copy_from_slice(&dq[row(2 * a + c)]),
                    (None, Some(bb)) => {
                        for (o, q) in dst.iter_mut().zip(&dq[row(2 * bb + c)]) {
                            *o = -q;
                        }
                    }
                    (None, None) => dst.fill(0.0),
                }
            }
            let (dxr, dyr) = diff.split_at(m);
            for (f, sign) in [(fi, 1.0), (fj, -1.0)] {
                let Some(f) = f else { continue };
                for (c, (h0, h1)) in [(h[0], h[1]), (h[1], h[2])].into_iter().enumerate() {
                    let (s0, s1) = (sign * h0, sign * h1);
                    for ((o, a), bq) in out[row(2 * f + c)].iter_mut().zip(dxr).zip(dyr) {
                        *o += s0 * a + s1 * bq;
                    }
                }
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
                    for (o, q) in out[row(2 * f + c)].iter_mut().zip(&dq[row(2 * f + c)]) {
                        *o += dg * q;
                    }
                }
            }
        }
    }

    /// Integrate one period from shooting state `s`: the state at its end,
    /// the output at each step, and with `tangent` the monodromy.
    fn period(&mut self, s: &[f64], tangent: bool) -> Result<PeriodEnd, Error> {
        let nf = self.free.len();
        let (d, m) = (2 * nf, 4 * nf);
        let mut st = self.unpack(s);
        let n = st.x.len();
        let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
        let mut out = Vec::with_capacity(self.p.steps);
        // The tangent: displacements, velocities and accelerations of the
        // free rows, for m columns (row-major).
        let mut tq = Vec::new();
        let mut tv = Vec::new();
        let mut ta = Vec::new();
        let mut hq = Vec::new();
        if tangent {
            tq = vec![0.0; d * m];
            tv = vec![0.0; d * m];
            for r in 0..d {
                tq[r * m + r] = 1.0;
                tv[r * m + d + r] = 1.0;
            }
            hq = vec![0.0; d * m];
            self.hessian_apply(&st.x, &st.y, &tq, m, &mut hq);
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
            out.push(match self.p.direction {
                Direction::X => st.x[self.p.output],
                Direction::Y => st.y[self.p.output],
            });
            if tangent {
                for ((q, v), a) in tq.iter_mut().zip(&tv).zip(&ta) {
                    *q += v * dt + a * dt2h;
                }
                hq.fill(0.0);
                self.hessian_apply(&st.x, &st.y, &tq, m, &mut hq);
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

    /// The scaled residual under which the orbit is taken as found:
    /// [`RESIDUAL_TOLERANCE`], or at a very small drive the rounding floor
    /// of a period's arithmetic (1e-14 in positions, absolute).
    fn tolerance(&self) -> f64 {
        let a = self.p.amps.iter().cloned().fold(0.0, f64::max).max(f64::MIN_POSITIVE);
        RESIDUAL_TOLERANCE.max(1e-14 / a)
    }

    /// Scale of a state's entries: positions by the amplitude, velocities
    /// by amplitude times omega.
    fn scaled_norm(&self, r: &[f64]) -> f64 {
        distance(self.p, r, &vec![0.0; r.len()])
    }
}

/// The linear response at the relaxed packing, as a shooting state at
/// phase 0: `(K - w^2 M + i w B) u = f` for the free disks, with the
/// inputs' displacement `amps sin(w t)` along the drive and `K` the Hessian
/// of the dynamics' conservative effects.
pub fn linear_response(p: &Problem<'_>) -> Result<Vec<f64>, Error> {
    let sys = p.sys;
    let k = sys.hessian(p.x0, p.y0, sys.dynamic_effects());
    let free = p.free();
    let nf = free.len();
    let d = 2 * nf;
    let w = p.omega;
    let b = sys.damping().unwrap_or(0.0);
    // Real form of the complex system, unknowns [Re u; Im u].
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
            for (n, &inp) in p.inputs.iter().enumerate() {
                f -= k[(2 * i + c, 2 * inp + dir)] * p.amps[n];
            }
            // u_input = -i amps: real part 0, imaginary part -amps.
            rhs[d + 2 * fa + c] = -f;
        }
    }
    let u = a.lu().solve(&rhs).ok_or_else(|| Error::Numerical {
        context: "steady state".into(),
        message: "the linear response's matrix is singular (a free disk with no stiffness?)".into(),
    })?;
    // x(0) = Re(u), v(0) = Re(i w u) = -w Im(u).
    let mut s = vec![0.0; 4 * nf];
    for (fa, &i) in free.iter().enumerate() {
        s[2 * fa] = p.x0[i] + u[2 * fa];
        s[2 * fa + 1] = p.y0[i] + u[2 * fa + 1];
        s[d + 2 * fa] = -w * u[d + 2 * fa];
        s[d + 2 * fa + 1] = -w * u[d + 2 * fa + 1];
    }
    Ok(s)
}

/// Solve `J x = r` for the Newton step; where `J` is singular (a direction
/// the map leaves neutral) in the least-squares sense.
fn newton_step(j: &DMatrix<f64>, r: &DVector<f64>) -> DVector<f64> {
    if let Some(x) = j.clone().lu().solve(r) {
        if x.iter().all(|v| v.is_finite()) {
            return x;
        }
    }
    let svd = j.clone().svd(true, true);
    let eps = 1e-12 * svd.singular_values.max();
    svd.solve(r, eps).unwrap_or_else(|_| DVector::zeros(r.len()))
}

/// Find the periodic orbit from `start` (the linear response when `None`).
/// `chord`, a monodromy from a coarser solve of the same map, is tried
/// first as the Jacobian (chord steps), before any tangent is integrated.
///
/// Returns the orbit and the last monodromy integrated, with the state it
/// was taken at.
#[allow(clippy::type_complexity)]
pub fn solve(
    p: &Problem<'_>,
    start: Option<Vec<f64>>,
    chord: Option<&DMatrix<f64>>,
) -> Result<(Orbit, Option<(DMatrix<f64>, Vec<f64>)>), Error> {
    let mut model = Model::new(p);
    let mut s = match start {
        Some(s) => s,
        None => linear_response(p)?,
    };
    let dim = s.len();
    let tol = model.tolerance();
    let mut periods = 0;
    let mut newton = 0;
    let (end, mut out, _) = model.period(&s, false)?;
    periods += 1;
    let mut f: Vec<f64> = end.iter().zip(&s).map(|(e, s)| e - s).collect();
    let mut norm = model.scaled_norm(&f);
    let mut last_mono = None;
    let minus_identity = |m: &DMatrix<f64>| {
        let mut j = m.clone();
        for k in 0..dim {
            j[(k, k)] -= 1.0;
        }
        j
    };
    let mut jac = chord.filter(|m| m.nrows() == dim).map(minus_identity);
    let mut fresh = false;
    while norm >= tol && newton < MAX_NEWTON {
        if jac.is_none() {
            // A fresh Jacobian: the monodromy at the current state.
            let (_, o2, mono) = model.period(&s, true)?;
            periods += 1;
            newton += 1;
            out = o2;
            let mono = mono.expect("asked for");
            jac = Some(minus_identity(&mono));
            last_mono = Some((mono, s.clone()));
            fresh = true;
        }
        // Chord steps with it while they contract well.
        let mut first = true;
        let mut stuck = false;
        loop {
            let j = jac.as_ref().expect("set");
            let rhs = DVector::from_iterator(dim, f.iter().map(|v| -v));
            let delta = newton_step(j, &rhs);
            // Backtracking line search on the scaled residual.
            let mut lambda = 1.0;
            let mut accepted = None;
            for _ in 0..8 {
                let trial: Vec<f64> = s.iter().zip(delta.iter()).map(|(s, d)| s + lambda * d).collect();
                let (e, o, _) = model.period(&trial, false)?;
                periods += 1;
                let ft: Vec<f64> = e.iter().zip(&trial).map(|(e, s)| e - s).collect();
                let nt = model.scaled_norm(&ft);
                if nt < (1.0 - 1e-4 * lambda) * norm {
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
            let contraction = nt / norm;
            (s, out, f, norm) = (trial, o, ft, nt);
            if norm < tol || contraction > 0.25 || lambda < 1.0 {
                break;
            }
        }
        if stuck {
            break;
        }
        // The next pass integrates a fresh Jacobian.
        jac = None;
    }
    let converged = norm < tol;
    Ok((Orbit { state: s, output: out, residual: norm, newton, periods, converged }, last_mono))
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

/// The monodromy at an orbit's state (one more tangent period).
pub fn monodromy(p: &Problem<'_>, state: &[f64]) -> Result<DMatrix<f64>, Error> {
    let mut model = Model::new(p);
    Ok(model.period(state, true)?.2.expect("asked for"))
}

/// The spectral radius of a monodromy: the largest modulus of its
/// eigenvalues (nalgebra's real Schur form).
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    m.clone().complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max)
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

/// The scaled distance between two states of a problem.
pub fn distance(p: &Problem<'_>, a: &[f64], b: &[f64]) -> f64 {
    let amp = p.amps.iter().cloned().fold(0.0, f64::max).max(f64::MIN_POSITIVE);
    let half = a.len() / 2;
    a.iter()
        .zip(b)
        .enumerate()
        .map(|(k, (x, y))| (x - y).abs() / if k < half { amp } else { amp * p.omega })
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

    /// A relaxed damped packing of a preset (second-order scheme).
    fn relaxed(preset: &str, genome: &str) -> (System, Vec<f64>, Vec<f64>, Scene) {
        let scene = Scene::load(preset).unwrap().scene;
        let g = Genome::parse(genome, &scene).unwrap();
        let mut sys = System::new(&scene, &g);
        let r = relax::relax(&sys, &scene.relaxation, System::min_pair_k(&scene), scene.integration.neighbor_list);
        sys.set_anchors(&r.x, &r.y);
        (sys, r.x, r.y, scene)
    }

    #[test]
    fn the_monodromy_is_the_period_maps_derivative() {
        let (sys, x, y, scene) = relaxed("and-mass", "111111111101000100101111100100");
        let p = Problem {
            sys: &sys,
            x0: &x,
            y0: &y,
            inputs: scene.ports.inputs,
            output: scene.ports.output,
            direction: scene.ports.direction,
            omega: scene.drive.omega,
            amps: [0.01, 0.01],
            steps: 60,
        };
        let mut model = Model::new(&p);
        let s = linear_response(&p).unwrap();
        let (_, _, mono) = model.period(&s, true).unwrap();
        let mono = mono.unwrap();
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
}
