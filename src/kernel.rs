//! The force loop and the contact search, for `L` independent copies of one
//! system ("lanes") advanced together.
//!
//! The lanes of one evaluation are its input cases: they share particles,
//! masses and stiffnesses and differ only in their drive, so one pass over the
//! pairs serves all of them and the compiler can vectorise across lanes. The
//! force loop is assembled from the scene's effects only: a system without a
//! tether runs no tether code, one without walls no wall code. The forces
//! come from [`crate::system::effects`], the single definition of each effect.

use crate::scene::NeighborList;
use crate::system::{effects, System};

/// Positions or velocities of `L` lanes: `v[i][l]` is particle i in lane l.
pub type Lanes<const L: usize> = Vec<[f64; L]>;

/// A candidate contact in the neighbour list.
#[derive(Debug, Clone, Copy)]
pub struct Pair<const L: usize> {
    /// First particle.
    pub i: u32,
    /// Second particle.
    pub j: u32,
    /// Contact stiffness.
    pub k: f64,
    /// Inverse contact distance.
    pub inv_d: f64,
    /// Squared contact distance.
    pub d2: f64,
    /// 1 where the pair is in that lane's list, 0 where it is not.
    pub mask: [f64; L],
}

/// Per-lane Verlet neighbour lists, merged into one pair list with masks.
///
/// Forces are computed in two passes: one over the pairs, writing each
/// pair's force to its own slot (independent iterations, so the square roots
/// and divisions overlap), and one over the particles, summing their pairs'
/// slots in registers. This avoids the chain of read-modify-writes on the
/// same particle that a scatter loop has.
#[derive(Debug, Clone)]
pub struct Neighbors<const L: usize> {
    mode: NeighborList,
    n: usize,
    cutoff2: f64,
    trigger2: f64,
    saved_x: Lanes<L>,
    saved_y: Lanes<L>,
    /// Every pair i < j of the system with its constants; `mask` holds which
    /// lanes list it.
    all: Vec<Pair<L>>,
    /// The merged list: the pairs some lane lists.
    pub pairs: Vec<Pair<L>>,
    /// For particle i, `plus[i*plus_width..(i+1)*plus_width]` are the
    /// indices into `pairs` where i is the first particle, padded with the
    /// index of a zero slot so that every particle has the same count (a
    /// fixed trip count the branch predictor learns).
    plus: Vec<u32>,
    plus_width: usize,
    /// Likewise where i is the second particle.
    minus: Vec<u32>,
    minus_width: usize,
    count_i: Vec<usize>,
    count_j: Vec<usize>,
    gx: Lanes<L>,
    gy: Lanes<L>,
    /// Number of list builds over all lanes, the first ones included.
    pub builds: usize,
}

impl<const L: usize> Neighbors<L> {
    /// Build every lane's list at the given positions.
    ///
    /// `Exact` lists the pairs closer than `1.5 D` and rebuilds a lane once
    /// some particle has moved more than half the skin (`0.25 D`) since the
    /// last build, which guarantees no contact is missed. `Published` lists
    /// the pairs closer than `1.2 D` and waits for a move of the whole skin
    /// (`0.2 D`), as the published code does, so it can miss contacts.
    pub fn new(sys: &System, mode: NeighborList, x: &Lanes<L>, y: &Lanes<L>) -> Self {
        let dmax = sys.max_pair_d();
        let (cutoff, trigger) = match mode {
            NeighborList::Exact => (1.5 * dmax, 0.25 * dmax),
            NeighborList::Published => (1.2 * dmax, 0.2 * dmax),
        };
        let n = sys.n;
        let mut all = Vec::new();
        if sys.effects.contact {
            for i in 0..n {
                for j in i + 1..n {
                    let d = sys.pair_d(i, j);
                    all.push(Pair {
                        i: i as u32,
                        j: j as u32,
                        k: sys.pair_k(i, j),
                        inv_d: 1.0 / d,
                        d2: d * d,
                        mask: [0.0; L],
                    });
                }
            }
        }
        let mut nb = Neighbors {
            mode,
            n,
            cutoff2: cutoff * cutoff,
            trigger2: trigger * trigger,
            saved_x: x.clone(),
            saved_y: y.clone(),
            all,
            pairs: Vec::new(),
            plus: Vec::new(),
            plus_width: 0,
            minus: Vec::new(),
            minus_width: 0,
            count_i: vec![0; n],
            count_j: vec![0; n],
            gx: Vec::new(),
            gy: Vec::new(),
            builds: 0,
        };
        if sys.effects.contact {
            for l in 0..L {
                nb.build_lane(sys, l, x, y);
            }
            nb.merge();
        }
        nb
    }

    /// The mode this list was built in.
    pub fn mode(&self) -> NeighborList {
        self.mode
    }

    fn build_lane(&mut self, sys: &System, l: usize, x: &[[f64; L]], y: &[[f64; L]]) {
        let b = &sys.boundary;
        let cutoff = self.cutoff2.sqrt();
        for p in self.all.iter_mut() {
            let (i, j) = (p.i as usize, p.j as usize);
            let dy = y[j][l] - y[i][l];
            let dx = b.wrap(x[j][l] - x[i][l]);
            let listed = dy.abs() < cutoff && dx.abs() < cutoff && dx * dx + dy * dy < self.cutoff2;
            p.mask[l] = if listed { 1.0 } else { 0.0 };
        }
        for i in 0..sys.n {
            self.saved_x[i][l] = x[i][l];
            self.saved_y[i][l] = y[i][l];
        }
        self.builds += 1;
    }

    fn merge(&mut self) {
        self.pairs.clear();
        self.pairs.extend(self.all.iter().filter(|p| p.mask.iter().any(|&m| m != 0.0)));
        let n = self.n;
        let zero_slot = self.pairs.len() as u32;
        let (ci, cj) = (&mut self.count_i, &mut self.count_j);
        ci.fill(0);
        cj.fill(0);
        for p in &self.pairs {
            ci[p.i as usize] += 1;
            cj[p.j as usize] += 1;
        }
        self.plus_width = ci.iter().copied().max().unwrap_or(0);
        self.minus_width = cj.iter().copied().max().unwrap_or(0);
        self.plus.clear();
        self.plus.resize(n * self.plus_width, zero_slot);
        self.minus.clear();
        self.minus.resize(n * self.minus_width, zero_slot);
        ci.fill(0);
        cj.fill(0);
        for (q, p) in self.pairs.iter().enumerate() {
            let (i, j) = (p.i as usize, p.j as usize);
            self.plus[i * self.plus_width + ci[i]] = q as u32;
            ci[i] += 1;
            self.minus[j * self.minus_width + cj[j]] = q as u32;
            cj[j] += 1;
        }
        // One slot more than pairs: the zero slot the padding points to.
        self.gx.clear();
        self.gx.resize(self.pairs.len() + 1, [0.0; L]);
        self.gy.clear();
        self.gy.resize(self.pairs.len() + 1, [0.0; L]);
    }

    /// Rebuild the lanes whose particles have moved far enough; returns
    /// whether any list changed.
    #[inline(always)]
    pub fn update(&mut self, sys: &System, x: &Lanes<L>, y: &Lanes<L>) -> bool {
        if !sys.effects.contact {
            return false;
        }
        let b = &sys.boundary;
        // `Published` rebuilds at a move of the trigger itself, `Exact` past it.
        let trigger2 = match self.mode {
            NeighborList::Published => self.trigger2,
            NeighborList::Exact => self.trigger2.next_up(),
        };
        let n = self.n;
        let (x, y, sx, sy) = (&x[..n], &y[..n], &self.saved_x[..n], &self.saved_y[..n]);
        // Fast path: a vectorisable test of every particle in every lane.
        let mut past = [false; L];
        for i in 0..n {
            for l in 0..L {
                let dx = b.wrap(x[i][l] - sx[i][l]);
                let dy = y[i][l] - sy[i][l];
                past[l] |= dx * dx + dy * dy >= trigger2;
            }
        }
        if !past.contains(&true) {
            return false;
        }
        for (l, &r) in past.iter().enumerate() {
            if r {
                self.build_lane(sys, l, x, y);
            }
        }
        self.merge();
        true
    }
    /// The first pass: every listed pair's force into its own slot.
    #[inline(always)]
    pub fn pair_pass(&mut self, x: &Lanes<L>, y: &Lanes<L>, b: &crate::system::Boundary) {
        pair_forces(&self.pairs, x, y, &mut self.gx, &mut self.gy, b);
    }

    /// The second pass, for one particle: the sum of its pairs' forces
    /// (after [`Neighbors::pair_pass`]).
    #[inline(always)]
    pub fn contact_force_on(&self, i: usize) -> ([f64; L], [f64; L]) {
        let (gx, gy) = (&self.gx, &self.gy);
        let (wp, wm) = (self.plus_width, self.minus_width);
        let mut sx = [0.0; L];
        let mut sy = [0.0; L];
        for &q in &self.plus[i * wp..(i + 1) * wp] {
            let (a, c) = (gx[q as usize], gy[q as usize]);
            for l in 0..L {
                sx[l] += a[l];
                sy[l] += c[l];
            }
        }
        for &q in &self.minus[i * wm..(i + 1) * wm] {
            let (a, c) = (gx[q as usize], gy[q as usize]);
            for l in 0..L {
                sx[l] -= a[l];
                sy[l] -= c[l];
            }
        }
        (sx, sy)
    }
}

/// Per-lane copies of the per-particle constants the force loop reads, so
/// that each particle's constants load as one register per quantity.
#[derive(Debug, Clone)]
pub struct LaneConstants<const L: usize> {
    /// Disk stiffness.
    pub stiffness: Lanes<L>,
    /// Inverse disk radius.
    pub inv_radius: Lanes<L>,
    /// Tether stiffness `kt/R^2` (empty without a tether).
    pub tether: Lanes<L>,
    /// Tether anchors x.
    pub anchor_x: Lanes<L>,
    /// Tether anchors y.
    pub anchor_y: Lanes<L>,
    /// Inverse masses.
    pub inv_mass: Lanes<L>,
}

impl<const L: usize> LaneConstants<L> {
    /// Expand a system's constants to `L` lanes.
    pub fn new(sys: &System) -> LaneConstants<L> {
        let (tether, anchor_x, anchor_y) = match sys.effects.tether {
            Some(kt) => (
                sys.radius.iter().map(|&r| [effects::tether_stiffness(kt, r); L]).collect(),
                to_lanes(&sys.anchor_x),
                to_lanes(&sys.anchor_y),
            ),
            None => (Vec::new(), Vec::new(), Vec::new()),
        };
        LaneConstants {
            stiffness: to_lanes(&sys.stiffness),
            inv_radius: sys.radius.iter().map(|r| [1.0 / r; L]).collect(),
            tether,
            anchor_x,
            anchor_y,
            inv_mass: sys.mass.iter().map(|m| [1.0 / m; L]).collect(),
        }
    }
}

/// The conservative force on particle `i` in every lane: its contacts
/// (after [`Neighbors::pair_pass`]), its walls and its tether, each from
/// the effect's single definition and only if the system uses the effect.
#[inline(always)]
pub fn particle_force<const L: usize>(
    sys: &System,
    c: &LaneConstants<L>,
    nb: &Neighbors<L>,
    i: usize,
    x: &[f64; L],
    y: &[f64; L],
) -> ([f64; L], [f64; L]) {
    let b = &sys.boundary;
    let (mut fx, mut fy) = if sys.effects.contact { nb.contact_force_on(i) } else { ([0.0; L], [0.0; L]) };
    if sys.effects.walls {
        let (ks, rs) = (c.stiffness[i], c.inv_radius[i]);
        for l in 0..L {
            fy[l] += effects::wall_force(ks[l], rs[l], y[l]) - effects::wall_force(ks[l], rs[l], b.ly - y[l]);
        }
    }
    if sys.effects.tether.is_some() {
        let (s, ax, ay) = (c.tether[i], c.anchor_x[i], c.anchor_y[i]);
        for l in 0..L {
            fx[l] -= s[l] * b.wrap(x[l] - ax[l]);
            fy[l] -= s[l] * (y[l] - ay[l]);
        }
    }
    (fx, fy)
}

/// Conservative forces of the system's effects on every particle, for every
/// lane, into `fx`, `fy` (overwritten).
#[inline(always)]
pub fn conservative_forces<const L: usize>(
    sys: &System,
    c: &LaneConstants<L>,
    nb: &mut Neighbors<L>,
    x: &Lanes<L>,
    y: &Lanes<L>,
    fx: &mut Lanes<L>,
    fy: &mut Lanes<L>,
) {
    if sys.effects.contact {
        nb.pair_pass(x, y, &sys.boundary);
    }
    for i in 0..sys.n {
        (fx[i], fy[i]) = particle_force(sys, c, nb, i, &x[i], &y[i]);
    }
}

/// Spread one configuration into `L` identical lanes.
pub fn to_lanes<const L: usize>(v: &[f64]) -> Lanes<L> {
    v.iter().map(|&a| [a; L]).collect()
}

/// Lane `l` of a lane array.
pub fn lane<const L: usize>(v: &Lanes<L>, l: usize) -> Vec<f64> {
    v.iter().map(|a| a[l]).collect()
}

/// Each listed pair's force on its first particle, for every lane, into its
/// own slot of `gx`, `gy`.
#[inline(always)]
fn pair_forces<const L: usize>(
    pairs: &[Pair<L>],
    x: &[[f64; L]],
    y: &[[f64; L]],
    gx: &mut [[f64; L]],
    gy: &mut [[f64; L]],
    b: &crate::system::Boundary,
) {
    #[cfg(target_arch = "x86_64")]
    if L == 4 && std::is_x86_feature_detected!("avx2") {
        // SAFETY: L == 4, so `[f64; L]` is `[f64; 4]` and `Pair<L>` is
        // `Pair<4>`; the CPU supports AVX2, checked just above.
        unsafe {
            pair_forces_avx2(
                std::slice::from_raw_parts(pairs.as_ptr() as *const Pair<4>, pairs.len()),
                std::slice::from_raw_parts(x.as_ptr() as *const [f64; 4], x.len()),
                std::slice::from_raw_parts(y.as_ptr() as *const [f64; 4], y.len()),
                std::slice::from_raw_parts_mut(gx.as_mut_ptr() as *mut [f64; 4], gx.len()),
                std::slice::from_raw_parts_mut(gy.as_mut_ptr() as *mut [f64; 4], gy.len()),
                b,
            );
        }
        return;
    }
    let (gx, gy) = (&mut gx[..pairs.len()], &mut gy[..pairs.len()]);
    for (q, p) in pairs.iter().enumerate() {
        let (i, j) = (p.i as usize, p.j as usize);
        let (xi, xj, yi, yj) = (x[i], x[j], y[i], y[j]);
        for l in 0..L {
            let dx = b.wrap(xi[l] - xj[l]);
            let dy = yi[l] - yj[l];
            let f = effects::contact_force_factor(p.k, p.inv_d, dx * dx + dy * dy) * p.mask[l];
            gx[q][l] = f * dx;
            gy[q][l] = f * dy;
        }
    }
}

/// [`pair_forces`] for four lanes with AVX2: the same operations as the
/// portable loop (and [`effects::contact_force_factor`]), in the same order,
/// so the results are identical bit for bit.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn pair_forces_avx2(
    pairs: &[Pair<4>],
    x: &[[f64; 4]],
    y: &[[f64; 4]],
    gx: &mut [[f64; 4]],
    gy: &mut [[f64; 4]],
    b: &crate::system::Boundary,
) {
    use std::arch::x86_64::*;
    let lx = _mm256_set1_pd(if b.periodic_x { b.lx } else { 0.0 });
    let half = _mm256_set1_pd(0.5 * b.lx);
    let neg_half = _mm256_set1_pd(-0.5 * b.lx);
    let one = _mm256_set1_pd(1.0);
    let zero = _mm256_setzero_pd();
    let (gx, gy) = (&mut gx[..pairs.len()], &mut gy[..pairs.len()]);
    let n = x.len().min(y.len());
    for (q, p) in pairs.iter().enumerate() {
        let (i, j) = (p.i as usize, p.j as usize);
        // Every listed pair indexes particles of this system (checked at
        // merge time); the check here is a cheap guard, not a lookup.
        assert!(i < n && j < n);
        let xi = _mm256_loadu_pd(x.as_ptr().add(i) as *const f64);
        let xj = _mm256_loadu_pd(x.as_ptr().add(j) as *const f64);
        let yi = _mm256_loadu_pd(y.as_ptr().add(i) as *const f64);
        let yj = _mm256_loadu_pd(y.as_ptr().add(j) as *const f64);
        let dx = _mm256_sub_pd(xi, xj);
        let up = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(dx, half), lx);
        let down = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(dx, neg_half), lx);
        let dx = _mm256_add_pd(_mm256_sub_pd(dx, up), down);
        let dy = _mm256_sub_pd(yi, yj);
        let r2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
        let inv_r = _mm256_div_pd(one, _mm256_sqrt_pd(r2));
        let inv_d = _mm256_set1_pd(p.inv_d);
        let kd = _mm256_mul_pd(_mm256_set1_pd(p.k), inv_d);
        let f = _mm256_mul_pd(kd, _mm256_max_pd(_mm256_sub_pd(inv_r, inv_d), zero));
        let f = _mm256_mul_pd(f, _mm256_loadu_pd(p.mask.as_ptr()));
        _mm256_storeu_pd(gx[q].as_mut_ptr(), _mm256_mul_pd(f, dx));
        _mm256_storeu_pd(gy[q].as_mut_ptr(), _mm256_mul_pd(f, dy));
    }
}
