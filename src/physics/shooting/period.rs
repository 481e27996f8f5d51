//! The period map of one case, the scalar integrator of Newton's
//! periods, with the tangent (variational) equations integrated beside it
//! where the monodromy is asked for.

use super::{pack_free, unpack_free, Problem};
use crate::error::Error;
use crate::physics::effects;
use crate::scene::{Direction, Effect};
use nalgebra::DMatrix;

/// A period's end: the state, the output at each step, the monodromy if
/// asked for.
type PeriodEnd = (Vec<f64>, Vec<f64>, Option<DMatrix<f64>>);

/// The integrator of one case: its free disks, neighbour list and drive.
pub(super) struct Model<'a> {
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
    pub(super) fn new(p: &'a Problem<'a>) -> Model<'a> {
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
    pub(super) fn period(&mut self, s: &[f64], tangent: bool) -> Result<PeriodEnd, Error> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::relax;
    use crate::physics::shooting::tests::{problem, relaxed};
    use crate::physics::shooting::{amplitude_at_drive, linear_response, solve, warm_up};
    use crate::physics::system::System;
    use crate::{Genome, Scene};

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
}
