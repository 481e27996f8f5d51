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
#[derive(Debug, Clone)]
pub struct Neighbors<const L: usize> {
    mode: NeighborList,
    cutoff2: f64,
    trigger2: f64,
    saved_x: Lanes<L>,
    saved_y: Lanes<L>,
    lane_pairs: Vec<Vec<(u32, u32)>>,
    /// The merged list.
    pub pairs: Vec<Pair<L>>,
    /// Number of list builds over all lanes, the first ones included.
    pub builds: usize,
}

impl<const L: usize> Neighbors<L> {
    /// Build every lane's list at the given positions.
    ///
    /// Both modes list the pairs closer than `1.2 D`. `Exact` rebuilds a lane
    /// once some particle has moved more than half the skin `0.2 D` since the
    /// last build, which guarantees no contact is missed; `Published` waits
    /// for a move of the whole skin, as the published code does.
    pub fn new(sys: &System, mode: NeighborList, x: &Lanes<L>, y: &Lanes<L>) -> Self {
        let dmax = sys.max_pair_d();
        let cutoff = 1.2 * dmax;
        let skin = cutoff - dmax;
        let trigger = match mode {
            NeighborList::Exact => 0.5 * skin,
            NeighborList::Published => skin,
        };
        let mut nb = Neighbors {
            mode,
            cutoff2: cutoff * cutoff,
            trigger2: trigger * trigger,
            saved_x: x.clone(),
            saved_y: y.clone(),
            lane_pairs: vec![Vec::new(); L],
            pairs: Vec::new(),
            builds: 0,
        };
        if sys.effects.contact {
            for l in 0..L {
                nb.build_lane(sys, l, x, y);
            }
            nb.merge(sys);
        }
        nb
    }

    /// The mode this list was built in.
    pub fn mode(&self) -> NeighborList {
        self.mode
    }

    fn build_lane(&mut self, sys: &System, l: usize, x: &Lanes<L>, y: &Lanes<L>) {
        let b = &sys.boundary;
        let list = &mut self.lane_pairs[l];
        list.clear();
        let cutoff = self.cutoff2.sqrt();
        for i in 0..sys.n {
            for j in i + 1..sys.n {
                let dy = y[j][l] - y[i][l];
                if dy.abs() >= cutoff {
                    continue;
                }
                let dx = b.wrap(x[j][l] - x[i][l]);
                if dx.abs() < cutoff && dx * dx + dy * dy < self.cutoff2 {
                    list.push((i as u32, j as u32));
                }
            }
        }
        for i in 0..sys.n {
            self.saved_x[i][l] = x[i][l];
            self.saved_y[i][l] = y[i][l];
        }
        self.builds += 1;
    }

    fn merge(&mut self, sys: &System) {
        let mut all: Vec<(u32, u32)> = self.lane_pairs.iter().flatten().copied().collect();
        all.sort_unstable();
        all.dedup();
        self.pairs.clear();
        for (i, j) in all {
            let mut mask = [0.0; L];
            for (l, m) in mask.iter_mut().enumerate() {
                if self.lane_pairs[l].binary_search(&(i, j)).is_ok() {
                    *m = 1.0;
                }
            }
            let d = sys.pair_d(i as usize, j as usize);
            self.pairs.push(Pair {
                i,
                j,
                k: sys.pair_k(i as usize, j as usize),
                inv_d: 1.0 / d,
                d2: d * d,
                mask,
            });
        }
    }

    /// Rebuild the lanes whose particles have moved far enough; returns
    /// whether any list changed.
    #[inline]
    pub fn update(&mut self, sys: &System, x: &Lanes<L>, y: &Lanes<L>) -> bool {
        if !sys.effects.contact {
            return false;
        }
        let b = &sys.boundary;
        let mut moved = [0.0f64; L];
        for i in 0..sys.n {
            for l in 0..L {
                let dx = b.wrap(x[i][l] - self.saved_x[i][l]);
                let dy = y[i][l] - self.saved_y[i][l];
                let d2 = dx * dx + dy * dy;
                moved[l] = if d2 > moved[l] { d2 } else { moved[l] };
            }
        }
        let mut any = false;
        for (l, &m) in moved.iter().enumerate() {
            let rebuild = match self.mode {
                NeighborList::Exact => m > self.trigger2,
                NeighborList::Published => m >= self.trigger2,
            };
            if rebuild {
                self.build_lane(sys, l, x, y);
                any = true;
            }
        }
        if any {
            self.merge(sys);
        }
        any
    }
}

/// Conservative forces of the system's effects, for every lane.
///
/// Contacts come from the neighbour list; `fx`, `fy` are overwritten.
#[inline(always)]
pub fn conservative_forces<const L: usize>(
    sys: &System,
    pairs: &[Pair<L>],
    x: &Lanes<L>,
    y: &Lanes<L>,
    fx: &mut Lanes<L>,
    fy: &mut Lanes<L>,
) {
    let n = sys.n;
    let (fx, fy) = (&mut fx[..n], &mut fy[..n]);
    let (x, y) = (&x[..n], &y[..n]);
    for i in 0..n {
        fx[i] = [0.0; L];
        fy[i] = [0.0; L];
    }
    let b = sys.boundary;
    if sys.effects.contact {
        for p in pairs {
            let (i, j) = (p.i as usize, p.j as usize);
            let (xi, xj, yi, yj) = (x[i], x[j], y[i], y[j]);
            let mut gx = [0.0; L];
            let mut gy = [0.0; L];
            for l in 0..L {
                let dx = b.wrap(xi[l] - xj[l]);
                let dy = yi[l] - yj[l];
                let f = effects::contact_force_factor(p.k, p.inv_d, p.d2, dx * dx + dy * dy) * p.mask[l];
                gx[l] = f * dx;
                gy[l] = f * dy;
            }
            for l in 0..L {
                fx[i][l] += gx[l];
                fy[i][l] += gy[l];
                fx[j][l] -= gx[l];
                fy[j][l] -= gy[l];
            }
        }
    }
    if sys.effects.walls {
        for i in 0..n {
            let (k, r) = (sys.stiffness[i], sys.radius[i]);
            for l in 0..L {
                let yv = y[i][l];
                fy[i][l] += effects::wall_force(k, r, yv) - effects::wall_force(k, r, b.ly - yv);
            }
        }
    }
    if let Some(kt) = sys.effects.tether {
        for i in 0..n {
            let s = effects::tether_stiffness(kt, sys.radius[i]);
            let (ax, ay) = (sys.anchor_x[i], sys.anchor_y[i]);
            for l in 0..L {
                fx[i][l] -= s * b.wrap(x[i][l] - ax);
                fy[i][l] -= s * (y[i][l] - ay);
            }
        }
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
