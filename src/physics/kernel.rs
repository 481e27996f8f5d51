//! The force loop and the contact search, for `L` independent copies of one
//! system ("lanes") advanced together.
//!
//! The lanes of one evaluation are its input cases: they share particles,
//! masses and stiffnesses and differ only in their drive, so one pass over the
//! pairs serves all of them. Lanes may also belong to different genomes of one
//! scene (a batch of evaluations): then they share the particles' sizes and
//! the box, and each lane has its own masses, stiffnesses and packing. The loops are written once in the arithmetic of
//! [`crate::physics::simd`], and run in four-lane AVX2 registers, with FMA, when the
//! CPU has them (with the same results, bit for bit, as the portable
//! arithmetic). They are assembled from the scene's effects only: a system
//! without a tether runs no tether code, one without walls no wall code.
//! The forces come from [`crate::physics::effects`], the single definition
//! of each effect.

use crate::physics::cells;
use crate::physics::effects;
use crate::physics::simd::{Lane, Pack, Real};
use crate::physics::system::{Boundary, System};
use crate::scene::{Effect, NeighborList, PairRule};

/// Positions or velocities of `L` lanes: `v[i][l]` is particle i in lane l.
pub type Lanes<const L: usize> = Vec<[f64; L]>;

/// The number of particles below which a lane's list build tests every
/// pair rather than binning them into cells: on the 30-disk presets the
/// cell list's binning and neighbour-cell walk (integer divisions among
/// them) took longer than the 435 tests.
const ALL_PAIRS_BELOW: usize = 64;

/// A candidate contact in the neighbour list.
#[derive(Debug, Clone, Copy)]
pub struct Pair<const L: usize> {
    /// First particle.
    pub i: u32,
    /// Second particle.
    pub j: u32,
    /// Contact stiffness over contact distance, `k / d` (as `k * (1/d)`),
    /// in every lane.
    pub k_over_d: [f64; L],
    /// `k_over_d` where the pair is in that lane's list, 0 where it is not:
    /// what the force loop multiplies by.
    pub k_listed: [f64; L],
    /// Inverse contact distance.
    pub inv_d: f64,
    /// 1 where the pair is in that lane's list, 0 where it is not.
    pub mask: [f64; L],
}

impl<const L: usize> Pair<L> {
    /// Note whether lane `l` lists the pair.
    #[inline(always)]
    fn set_listed(&mut self, l: usize, listed: bool) {
        self.mask[l] = if listed { 1.0 } else { 0.0 };
        self.k_listed[l] = if listed { self.k_over_d[l] } else { 0.0 };
    }
}

/// Per-lane Verlet neighbour lists, merged into one pair list with masks.
///
/// The merged list holds each pair once (`i < j`); the force loop walks it
/// once per step. The pairs of neighbouring lattice sites come in fixed
/// groups of four ([`Group`]), the unit in which the force loop computes
/// inverse distances; a group is in the merged list when some lane lists one
/// of its pairs. The other pairs, which a lane lists only when its packing
/// is strongly distorted, are taken one by one. The groups are made once
/// from the lattice sites, and a pair taken alone has an inverse distance of
/// its own, so that a pair's arithmetic is the same whichever lanes share
/// the run.
#[derive(Debug, Clone)]
pub struct Neighbors<const L: usize> {
    mode: NeighborList,
    n: usize,
    cutoff2: f64,
    trigger2: f64,
    saved_x: Lanes<L>,
    saved_y: Lanes<L>,
    /// The pairs i < j of the system with their constants, neighbours on
    /// the lattice first, in groups of four, up to the last group that holds
    /// a pair of neighbours; `mask` holds which lanes list a pair.
    all: Vec<Group<L>>,
    /// Per particle i, the particles j > i of its pairs in `all` (a few):
    /// a lane's build looks for its other pairs (among all pairs of a small
    /// system, else through the cell list) and skips these.
    grouped: Vec<Vec<u32>>,
    /// Per lane, the other pairs its list holds (`(i, j)`, `i < j`,
    /// sorted), which a lane lists only when its packing is strongly
    /// distorted; the merge takes them one by one.
    far_listed: [Vec<(u32, u32)>; L],
    /// Per particle, its stiffness in every lane, and the pair rule: the
    /// constants of a pair of `far_listed`, made at the merge.
    stiffness: Vec<[f64; L]>,
    pair_rule: PairRule,
    /// Per particle, its radius (the same in every lane).
    radius: Vec<f64>,
    /// Whether the system has contacts (else no lists are kept).
    contacts: bool,
    /// The merged list: the groups with a pair some lane lists (a pair of
    /// such a group that no lane lists has mask and `k_listed` 0). Every
    /// pair of `all`, `far_listed`, `groups` and `singles` has both
    /// particles below `n` (the force loop relies on it).
    groups: Vec<Group<L>>,
    /// The pairs of `far_listed` some lane lists, in the order of `(i, j)`, each with
    /// whether the force loop takes its minimum image.
    singles: Vec<(Pair<L>, bool)>,
    /// The x separation below which a pair's minimum image is the pair
    /// itself until the next merge (infinite without a periodic x).
    image_free_below: f64,
    /// Per particle, whether it is so far from both walls in every lane
    /// that it cannot touch one before the next merge (set by the merge;
    /// all false without contacts, as no lists then bound the moves).
    pub wall_free: Vec<bool>,
    /// The particles that are not [`Neighbors::wall_free`].
    near_walls: Vec<usize>,
    /// Number of list builds over all lanes, the first ones included.
    pub builds: usize,
}

impl<const L: usize> Neighbors<L> {
    #[cfg(test)]
    /// Build every lane's list at the given positions.
    ///
    /// `Exact` lists the pairs closer than `1.5 D` and rebuilds a lane once
    /// some particle has moved more than half the skin (`0.25 D`) since the
    /// last build, which guarantees no contact is missed. `Published` lists
    /// the pairs closer than `1.2 D` and waits for a move of the whole skin
    /// (`0.2 D`), as the published code does, so it can miss contacts.
    pub fn new(sys: &System, mode: NeighborList, x: &Lanes<L>, y: &Lanes<L>) -> Self {
        Neighbors::for_lanes([sys; L], mode, x, y)
    }

    /// [`Neighbors::new`] for lanes of different systems with the same
    /// particles (see [`same_particles`]): lane l's contact stiffnesses
    /// come from `systems[l]`.
    pub fn for_lanes(systems: [&System; L], mode: NeighborList, x: &Lanes<L>, y: &Lanes<L>) -> Self {
        let sys = systems[0];
        let dmax = sys.max_pair_d();
        let (cutoff, trigger) = match mode {
            NeighborList::Exact => (1.5 * dmax, 0.25 * dmax),
            NeighborList::Published => (1.2 * dmax, 0.2 * dmax),
        };
        let n = sys.n;
        let contacts = sys.effects.contains(Effect::Contact);
        let mut pairs = Vec::new();
        let mut grouped = vec![Vec::new(); n];
        if contacts {
            // The pairs of neighbouring lattice sites, in the order of
            // (i, j), so that the groups of four hold the pairs that touch
            // and the merged list little else.
            let b = &sys.boundary;
            let mut near = Vec::new();
            cells::close_pairs(&sys.site_x, &sys.site_y, b, cutoff, |i, j| {
                let (dx, dy) = (b.wrap(sys.site_x[j] - sys.site_x[i]), sys.site_y[j] - sys.site_y[i]);
                if dx * dx + dy * dy < cutoff * cutoff {
                    near.push((i, j));
                }
            });
            near.sort_unstable();
            for &(i, j) in &near {
                grouped[i].push(j as u32);
            }
            // The last group is filled up with the first other pairs in
            // the order of (i, j), after the lattice's.
            let fill = near.len().div_ceil(4) * 4 - near.len();
            let first_others = (0..n).flat_map(|i| (i + 1..n).map(move |j| (i, j)));
            let others: Vec<(usize, usize)> =
                first_others.filter(|&(i, j)| !grouped[i].contains(&(j as u32))).take(fill).collect();
            for &(i, j) in &others {
                grouped[i].push(j as u32);
            }
            near.extend(others);
            for (i, j) in near {
                let inv_d = 1.0 / sys.pair_d(i, j);
                pairs.push(Pair {
                    i: i as u32,
                    j: j as u32,
                    k_over_d: systems.map(|s| s.pair_k(i, j) * inv_d),
                    k_listed: [0.0; L],
                    inv_d,
                    mask: [0.0; L],
                });
            }
        }
        // The last group is padded with a pair of zero stiffness that no
        // lane ever lists.
        let pad = Pair { i: 0, j: 1, k_over_d: [0.0; L], k_listed: [0.0; L], inv_d: 1.0, mask: [0.0; L] };
        let all: Vec<Group<L>> = pairs
            .chunks(4)
            .map(|c| Group {
                pairs: std::array::from_fn(|k| c.get(k).copied().unwrap_or(pad)),
                len: c.len(),
                wrap: true,
            })
            .collect();
        let mut nb = Neighbors {
            mode,
            n,
            cutoff2: cutoff * cutoff,
            trigger2: trigger * trigger,
            saved_x: x.clone(),
            saved_y: y.clone(),
            all,
            grouped,
            far_listed: std::array::from_fn(|_| Vec::new()),
            stiffness: (0..n).map(|i| systems.map(|s| s.stiffness[i])).collect(),
            pair_rule: sys.pair_rule,
            radius: sys.radius.clone(),
            contacts,
            groups: Vec::new(),
            singles: Vec::new(),
            // While a list is in use each particle is at most the trigger
            // from its lane's last build, as it was at the merge: from the
            // merge on, a separation changes by at most four triggers.
            image_free_below: if sys.boundary.periodic_x {
                0.5 * sys.boundary.lx - 4.0 * trigger
            } else {
                f64::INFINITY
            },
            wall_free: vec![false; n],
            near_walls: (0..n).collect(),
            builds: 0,
        };
        if contacts {
            for l in 0..L {
                nb.build_lane(sys, l, x, y);
            }
            nb.merge(sys, x, y);
        }
        nb
    }

    fn build_lane(&mut self, sys: &System, l: usize, x: &[[f64; L]], y: &[[f64; L]]) {
        let b = &sys.boundary;
        let cutoff = (self.cutoff2.sqrt(), self.cutoff2);
        for g in &mut self.all {
            let len = g.len;
            for p in &mut g.pairs[..len] {
                p.set_listed(l, within(p.i as usize, p.j as usize, l, x, y, b, cutoff));
            }
        }
        // The other pairs within the cutoff: every pair where there are
        // few particles, else through the cell list.
        let (grouped, far) = (&self.grouped, &mut self.far_listed[l]);
        far.clear();
        if self.n < ALL_PAIRS_BELOW {
            // (The test written out: as a closure it was not inlined, and
            // took twice the time.)
            for (i, mine) in grouped[..self.n].iter().enumerate() {
                for j in i + 1..self.n {
                    if within(i, j, l, x, y, b, cutoff) && !mine.contains(&(j as u32)) {
                        far.push((i as u32, j as u32));
                    }
                }
            }
        } else {
            let xl: Vec<f64> = x[..self.n].iter().map(|v| v[l]).collect();
            let yl: Vec<f64> = y[..self.n].iter().map(|v| v[l]).collect();
            cells::close_pairs(&xl, &yl, b, cutoff.0, |i, j| {
                if within(i, j, l, x, y, b, cutoff) && !grouped[i].contains(&(j as u32)) {
                    far.push((i as u32, j as u32));
                }
            });
        }
        far.sort_unstable();
        for i in 0..sys.n {
            self.saved_x[i][l] = x[i][l];
            self.saved_y[i][l] = y[i][l];
        }
        self.builds += 1;
    }

    /// Collect the groups with a pair some lane lists, in their fixed order,
    /// noting those whose every pair has an x separation so far below half
    /// the box in every lane that it cannot reach it before the next merge:
    /// their minimum image is the pair itself, and the force loop skips
    /// [`Boundary::wrap`] for them (which would return the same separation).
    /// Also notes the particles that cannot reach a wall before the next
    /// merge ([`Neighbors::wall_free`]): when the forces are computed every
    /// particle is within the trigger of where it was at its lane's last
    /// build, as it was at the merge, so it stays within two triggers of
    /// where it is now.
    fn merge(&mut self, sys: &System, x: &Lanes<L>, y: &Lanes<L>) {
        let reach = 2.0 * self.trigger2.sqrt();
        let ly = sys.boundary.ly;
        for ((free, yi), r) in self.wall_free.iter_mut().zip(y).zip(&sys.radius) {
            *free = yi.iter().all(|&y| y.min(ly - y) > r + reach);
        }
        self.near_walls.clear();
        self.near_walls.extend((0..self.n).filter(|&i| !self.wall_free[i]));
        self.groups.clear();
        let below = self.image_free_below;
        let image_free = |p: &Pair<L>| (0..L).all(|l| (x[p.i as usize][l] - x[p.j as usize][l]).abs() < below);
        let listed = |p: &Pair<L>| p.mask.iter().any(|&m| m != 0.0);
        for g in &self.all {
            if g.real().iter().any(listed) {
                self.groups.push(Group { wrap: !g.real().iter().all(image_free), ..*g });
            }
        }
        self.singles.clear();
        let mut far: Vec<(u32, u32)> = self.far_listed.iter().flatten().copied().collect();
        far.sort_unstable();
        far.dedup();
        for (i, j) in far {
            let (iu, ju) = (i as usize, j as usize);
            let inv_d = 1.0 / (self.radius[iu] + self.radius[ju]);
            let (si, sj) = (&self.stiffness[iu], &self.stiffness[ju]);
            let mut p = Pair {
                i,
                j,
                k_over_d: std::array::from_fn(|l| self.pair_rule.combine(si[l], sj[l]) * inv_d),
                k_listed: [0.0; L],
                inv_d,
                mask: [0.0; L],
            };
            for (l, listed) in self.far_listed.iter().enumerate() {
                p.set_listed(l, listed.binary_search(&(i, j)).is_ok());
            }
            self.singles.push((p, !image_free(&p)));
        }
    }

    #[cfg(test)]
    /// The pairs of the merged list taken one by one (not in groups of
    /// four), each with whether the force loop takes its minimum image.
    pub fn singles(&self) -> &[(Pair<L>, bool)] {
        &self.singles
    }

    /// The pairs lane `l` lists.
    pub fn listed(&self, l: usize) -> impl Iterator<Item = &Pair<L>> {
        let singles = self.singles.iter().map(|(p, _)| p);
        self.groups.iter().flat_map(|g| g.real()).chain(singles).filter(move |p| p.mask[l] != 0.0)
    }

    /// The trapezoid's excess impulse ([`effects::crossing_excess`]) of
    /// each contact and wall that engaged or let go between `(x0, y0)` and
    /// `(x, y)`, in every lane: `excess(i, l, fx, fy)` is handed the force
    /// `s e n` on particle `i` of lane `l` by which the kick's trapezoid
    /// overstates that step's impulse. Each pair is tested in all lanes at
    /// once and worked out lane by lane only where it engaged or let go (at
    /// about every other step in a strongly driven packing, far more seldom
    /// per pair).
    ///
    /// `touching` holds the pairs' lanes in contact at the step's start and
    /// at its end ([`Neighbors::add_contact_forces_touching`]) where the
    /// list is the same at both; without it each pair's distances at both
    /// are compared.
    #[inline(always)]
    pub fn crossings<V: Lane<L>>(
        &self,
        sys: &System,
        (x0, y0): (&Lanes<L>, &Lanes<L>),
        (x, y): (&Lanes<L>, &Lanes<L>),
        walls: bool,
        touching: Option<(&[u32], &[u32])>,
        mut excess: impl FnMut(usize, usize, f64, f64),
    ) {
        let b = &sys.boundary;
        let slots = 4 * self.groups.len() + self.singles.len();
        let touching = touching.filter(|(a, b)| a.len() == slots && b.len() == slots);
        // Most steps have no contact that engages or lets go.
        let none = touching.is_some_and(|(a, b)| a == b);
        if self.contacts && !none {
            match touching {
                Some((before, after)) => {
                    for (k, (a, z)) in before.iter().zip(after).enumerate() {
                        if a ^ z != 0 {
                            self.pair_excess(k, a ^ z, b, (x0, y0), (x, y), &mut excess);
                        }
                    }
                }
                None => {
                    for k in 0..slots {
                        let (p, wrap) = self.slot(k);
                        // SAFETY: every pair of the merged list has both
                        // particles below n, the length of each position
                        // array.
                        let (r20, r21) = unsafe {
                            if wrap {
                                (separation::<L, V, true>(p, x0, y0, b).2, separation::<L, V, true>(p, x, y, b).2)
                            } else {
                                (separation::<L, V, false>(p, x0, y0, b).2, separation::<L, V, false>(p, x, y, b).2)
                            }
                        };
                        let d = 1.0 / p.inv_d;
                        let d2 = V::splat(d * d);
                        let changed = r20.at_least(d2) ^ r21.at_least(d2);
                        if changed != 0 {
                            self.pair_excess(k, changed, b, (x0, y0), (x, y), &mut excess);
                        }
                    }
                }
            }
        }
        if walls {
            // At most steps none did (89% to 96% in the `-steady` presets'
            // runs): all the disks near a wall are tested first, without a
            // branch apiece.
            // (A loop, not a closure: a closure compiled apart from the
            // vector build would call its vector operations out of line.)
            let mut any = 0;
            for &i in &self.near_walls {
                any |= self.wall_flips::<V>(i, y0, y, b.ly);
            }
            if any != 0 {
                for &i in &self.near_walls {
                    if self.wall_flips::<V>(i, y0, y, b.ly) == 0 {
                        continue;
                    }
                    let r = self.radius[i];
                    for l in 0..L {
                        for (g0, g1, up) in [(y0[i][l], y[i][l], 1.0), (b.ly - y0[i][l], b.ly - y[i][l], -1.0)] {
                            if let Some((e, _, _)) = effects::crossing_excess(r - g0, r - g1) {
                                let k = self.stiffness[i][l];
                                excess(i, l, 0.0, up * effects::wall_normal_stiffness(k, r) * e);
                            }
                        }
                    }
                }
            }
        }
    }

    /// The pair in slot `k` of the touching masks (the groups' four slots,
    /// padding included, then the pairs taken alone), and whether its x
    /// separation wraps.
    #[inline(always)]
    fn slot(&self, k: usize) -> (&Pair<L>, bool) {
        let groups = 4 * self.groups.len();
        if k < groups {
            let g = &self.groups[k / 4];
            (&g.pairs[k % 4], g.wrap)
        } else {
            let (p, wrap) = &self.singles[k - groups];
            (p, *wrap)
        }
    }

    /// [`Neighbors::crossings`] for the pair in slot `k`, in its lanes
    /// `changed` (those that engaged or let go).
    #[inline(always)]
    fn pair_excess(
        &self,
        k: usize,
        changed: u32,
        b: &Boundary,
        (x0, y0): (&Lanes<L>, &Lanes<L>),
        (x, y): (&Lanes<L>, &Lanes<L>),
        excess: &mut impl FnMut(usize, usize, f64, f64),
    ) {
        let (p, wrap) = self.slot(k);
        let (i, j) = (p.i as usize, p.j as usize);
        let d = 1.0 / p.inv_d;
        for l in (0..L).filter(|&l| changed & (1 << l) != 0 && p.mask[l] != 0.0) {
            let at = |x: &Lanes<L>, y: &Lanes<L>| {
                let dx = x[i][l] - x[j][l];
                let dx = if wrap { b.wrap(dx) } else { dx };
                let dy = y[i][l] - y[j][l];
                (dx, dy, (dx * dx + dy * dy).sqrt())
            };
            let (s0, s1) = (at(x0, y0), at(x, y));
            let Some((e, _, _)) = effects::crossing_excess(d - s0.2, d - s1.2) else { continue };
            // Along the line of centres where the disks overlap.
            let (dx, dy, r) = if s1.2 < d { s1 } else { s0 };
            let se = p.k_over_d[l] * p.inv_d * e;
            let (gx, gy) = (se * dx / r, se * dy / r);
            excess(i, l, gx, gy);
            excess(j, l, -gx, -gy);
        }
    }

    /// Disk i's lanes whose contact with a wall may have engaged or let go
    /// between `y0` and `y` (it crossed `r` or `ly - r`).
    #[inline(always)]
    fn wall_flips<V: Lane<L>>(&self, i: usize, y0: &Lanes<L>, y: &Lanes<L>, ly: f64) -> u32 {
        let r = self.radius[i];
        let (below, top) = (V::splat(r), V::splat(ly - r));
        let (ya, yb) = (V::load(&y0[i]), V::load(&y[i]));
        (ya.at_least(below) ^ yb.at_least(below)) | (top.at_least(ya) ^ top.at_least(yb))
    }

    /// Whether, as long as the lists are in use, every particle of every
    /// lane stays closer than half the box in x to its tether anchor, so
    /// that the tether's minimum image is its displacement itself: while a
    /// list is in use each particle is within the trigger of where it was
    /// at its lane's last build. Always true without a periodic x (where
    /// the minimum image is the identity), false without contacts (no
    /// lists are kept then).
    pub fn tethers_image_free(&self, b: &Boundary, c: &LaneConstants<L>) -> bool {
        if !b.periodic_x {
            return true;
        }
        if !self.contacts {
            return false;
        }
        let limit = 0.5 * b.lx - 2.0 * self.trigger2.sqrt();
        self.saved_x.iter().zip(&c.particles).all(|(s, p)| (0..L).all(|l| (s[l] - p.anchor_x[l]).abs() < limit))
    }

    /// The squared move since the last build at which a lane's list is
    /// rebuilt: `Published` rebuilds at a move of the trigger itself, `Exact`
    /// past it.
    #[inline(always)]
    pub fn rebuild_at2(&self) -> f64 {
        match self.mode {
            NeighborList::Published => self.trigger2,
            NeighborList::Exact => self.trigger2.next_up(),
        }
    }

    /// The lanes (bit l for lane l) in which particle `i` at `(x, y)` has
    /// moved far enough since the last build to rebuild the lane's list;
    /// `rebuild_at2` is [`Neighbors::rebuild_at2`]. The move is the
    /// particle's travel (positions are never wrapped into the box), so no
    /// minimum image is taken: for any move shorter than half the box it is
    /// the same, and a longer one is not mistaken for a short one.
    #[inline(always)]
    pub fn moved<V: Lane<L>>(&self, i: usize, x: V, y: V, rebuild_at2: V) -> u32 {
        self.travel2(i, x, y).at_least(rebuild_at2)
    }

    /// The squared move of particle `i` at `(x, y)` since the last build, in
    /// every lane (see [`Neighbors::moved`]).
    #[inline(always)]
    pub fn travel2<V: Lane<L>>(&self, i: usize, x: V, y: V) -> V {
        travel2_since(&self.saved_x[i], &self.saved_y[i], x, y)
    }

    /// Every particle's position at its lane's last build, `(x, y)`.
    pub fn saved(&self) -> impl Iterator<Item = (&[f64; L], &[f64; L])> {
        self.saved_x.iter().zip(&self.saved_y)
    }

    /// Rebuild the lanes whose particles have moved far enough; returns
    /// whether any list changed.
    #[inline(always)]
    pub fn update(&mut self, sys: &System, x: &Lanes<L>, y: &Lanes<L>) -> bool {
        self.update_checking(sys, x, y, 0..self.n)
    }

    /// [`Neighbors::update`] when only `particles` can have moved past the
    /// trigger (the caller has checked the others with [`Neighbors::moved`]).
    #[inline(always)]
    pub fn update_checking(
        &mut self,
        sys: &System,
        x: &Lanes<L>,
        y: &Lanes<L>,
        particles: impl IntoIterator<Item = usize>,
    ) -> bool {
        if !sys.effects.contains(Effect::Contact) {
            return false;
        }
        let at2 = Pack::splat(self.rebuild_at2());
        let mut past = 0;
        for i in particles {
            past |= self.moved(i, Pack(x[i]), Pack(y[i]), at2);
        }
        if past == 0 {
            return false;
        }
        for l in 0..L {
            if past & (1 << l) != 0 {
                self.build_lane(sys, l, x, y);
            }
        }
        self.merge(sys, x, y);
        true
    }

    /// Add every listed contact's force to `fx`, `fy` (both particles of
    /// each pair), for every lane, in the fastest arithmetic the CPU has.
    pub fn add_contact_forces(&self, x: &Lanes<L>, y: &Lanes<L>, fx: &mut Lanes<L>, fy: &mut Lanes<L>, b: &Boundary) {
        #[cfg(target_arch = "x86_64")]
        if crate::physics::simd::avx2_fma() {
            if L == 4 {
                // SAFETY: L == 4, so `Neighbors<L>` is `Neighbors<4>` and
                // `[f64; L]` is `[f64; 4]`; the CPU supports AVX2 and FMA,
                // checked just above.
                unsafe {
                    let nb = &*(self as *const Neighbors<L> as *const Neighbors<4>);
                    let four = |v: &Lanes<L>| std::slice::from_raw_parts(v.as_ptr() as *const [f64; 4], v.len());
                    let four_mut =
                        |v: &mut Lanes<L>| std::slice::from_raw_parts_mut(v.as_mut_ptr() as *mut [f64; 4], v.len());
                    contact_forces_avx2(nb, four(x), four(y), four_mut(fx), four_mut(fy), b);
                }
            } else {
                // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                unsafe { crate::physics::simd::with_fma(|| self.add_contact_forces_in::<Pack<L>>(x, y, fx, fy, b)) };
            }
            return;
        }
        self.add_contact_forces_in::<Pack<L>>(x, y, fx, fy, b);
    }

    /// [`Neighbors::add_contact_forces`] in the arithmetic `V`: one loop over
    /// the groups, each adding its pairs' forces to both their particles in
    /// memory (a loop over all pairs has one predictable exit per pass, where
    /// a loop per particle would exit unpredictably after its few pairs),
    /// then one over the pairs taken alone, whose inverse distance is a
    /// root and a division of their own.
    #[inline(always)]
    pub fn add_contact_forces_in<V: Lane<L>>(
        &self,
        x: &[[f64; L]],
        y: &[[f64; L]],
        fx: &mut [[f64; L]],
        fy: &mut [[f64; L]],
        b: &Boundary,
    ) {
        self.add_contact_forces_touching::<V, false>(x, y, fx, fy, b, &mut Vec::new());
    }

    /// [`Neighbors::add_contact_forces_in`], with `TOUCHING` noting each
    /// pair's lanes in contact in `touching` (bit `l` for lane `l`; the
    /// groups' four slots, padding included, then the pairs taken alone),
    /// for [`Neighbors::crossings`] to compare with the step before.
    #[inline(always)]
    pub fn add_contact_forces_touching<V: Lane<L>, const TOUCHING: bool>(
        &self,
        x: &[[f64; L]],
        y: &[[f64; L]],
        fx: &mut [[f64; L]],
        fy: &mut [[f64; L]],
        b: &Boundary,
        touching: &mut Vec<u32>,
    ) {
        if TOUCHING {
            touching.resize(4 * self.groups.len() + self.singles.len(), 0);
        }
        let n = self.n;
        let (x, y, fx, fy) = (&x[..n], &y[..n], &mut fx[..n], &mut fy[..n]);
        let groups = 4 * self.groups.len();
        // SAFETY: each slice has n elements, and every pair of the merged
        // list has both particles below n (see `groups`).
        unsafe {
            for (k, g) in self.groups.iter().enumerate() {
                let t = if g.wrap {
                    add_group_forces::<L, V, true>(&g.pairs, x, y, fx, fy, b)
                } else {
                    add_group_forces::<L, V, false>(&g.pairs, x, y, fx, fy, b)
                };
                if TOUCHING {
                    touching[4 * k..4 * k + 4].copy_from_slice(&t);
                }
            }
            for (k, (p, wrap)) in self.singles.iter().enumerate() {
                let d =
                    if *wrap { separation::<L, V, true>(p, x, y, b) } else { separation::<L, V, false>(p, x, y, b) };
                let f = effects::contact_force_factor(V::load(&p.k_listed), V::splat(p.inv_d), d.2);
                if TOUCHING {
                    touching[groups + k] = f.at_least(V::splat(f64::MIN_POSITIVE));
                }
                apply_contact_force(p, d, f, fx, fy);
            }
        }
    }
}

/// The squared move from `(sx, sy)` to `(x, y)`, in every lane (see
/// [`Neighbors::travel2`]).
#[inline(always)]
pub fn travel2_since<const L: usize, V: Lane<L>>(sx: &[f64; L], sy: &[f64; L], x: V, y: V) -> V {
    let dx = x - V::load(sx);
    let dy = y - V::load(sy);
    dx * dx + dy * dy
}

/// Whether particles `i` and `j` of lane `l` are closer than the cutoff,
/// given as `(cutoff, cutoff^2)`.
#[inline(always)]
fn within<const L: usize>(
    i: usize,
    j: usize,
    l: usize,
    x: &[[f64; L]],
    y: &[[f64; L]],
    b: &Boundary,
    (cutoff, cutoff2): (f64, f64),
) -> bool {
    let dy = y[j][l] - y[i][l];
    let dx = b.wrap(x[j][l] - x[i][l]);
    dy.abs() < cutoff && dx.abs() < cutoff && dx * dx + dy * dy < cutoff2
}

/// A fixed group of four pairs, the unit of the force loop (see
/// [`Neighbors`]).
#[derive(Debug, Clone, Copy)]
pub struct Group<const L: usize> {
    /// The pairs; after the first `len`, padding that no lane lists.
    pub pairs: [Pair<L>; 4],
    /// The number of real pairs.
    pub len: usize,
    /// Whether the force loop takes the minimum image (set by the merge).
    wrap: bool,
}

impl<const L: usize> Group<L> {
    /// The real pairs.
    pub fn real(&self) -> &[Pair<L>] {
        &self.pairs[..self.len]
    }
}

/// The forces of a group of pairs added to both their particles, with the
/// four inverse distances computed together ([`effects::inverse_roots4`]);
/// returns each pair's lanes in contact (bit `l` for lane `l`).
///
/// # Safety
/// Both particles of every pair are below the length of each slice.
#[inline(always)]
unsafe fn add_group_forces<const L: usize, V: Lane<L>, const WRAP: bool>(
    pairs: &[Pair<L>; 4],
    x: &[[f64; L]],
    y: &[[f64; L]],
    fx: &mut [[f64; L]],
    fy: &mut [[f64; L]],
    b: &Boundary,
) -> [u32; 4] {
    let [p0, p1, p2, p3] = pairs;
    // SAFETY: as the caller guarantees.
    let sep = |p: &Pair<L>| unsafe { separation::<L, V, WRAP>(p, x, y, b) };
    let d = [sep(p0), sep(p1), sep(p2), sep(p3)];
    let inv = effects::inverse_roots4([d[0].2, d[1].2, d[2].2, d[3].2]);
    let mut touching = [0; 4];
    for (((p, d), inv_r), t) in pairs.iter().zip(d).zip(inv).zip(&mut touching) {
        let f = effects::contact_force_factor_at(V::load(&p.k_listed), V::splat(p.inv_d), inv_r);
        *t = f.at_least(V::splat(f64::MIN_POSITIVE));
        // SAFETY: as the caller guarantees.
        unsafe { apply_contact_force(p, d, f, fx, fy) };
    }
    touching
}

/// A pair's separation `(dx, dy, r^2)`; `WRAP` takes the minimum image of
/// the x separation.
///
/// # Safety
/// Both particles of the pair are below the length of `x` and of `y` (the
/// force loop runs once per pair and step, and the bounds checks were a
/// measurable part of it).
#[inline(always)]
unsafe fn separation<const L: usize, V: Lane<L>, const WRAP: bool>(
    p: &Pair<L>,
    x: &[[f64; L]],
    y: &[[f64; L]],
    b: &Boundary,
) -> (V, V, V) {
    let (i, j) = (p.i as usize, p.j as usize);
    debug_assert!(i < x.len() && j < x.len() && i < y.len() && j < y.len());
    // SAFETY: as the caller guarantees.
    let (xi, xj, yi, yj) = unsafe { (x.get_unchecked(i), x.get_unchecked(j), y.get_unchecked(i), y.get_unchecked(j)) };
    let dx = V::load(xi) - V::load(xj);
    let dx = if WRAP { b.wrap(dx) } else { dx };
    let dy = V::load(yi) - V::load(yj);
    (dx, dy, dy.mul_add(dy, dx * dx))
}

/// A pair's force at separation `d` with force factor `f` (see
/// [`effects::contact_force_factor`]), added to both its particles.
///
/// # Safety
/// Both particles of the pair are below the length of `fx` and of `fy`.
#[inline(always)]
unsafe fn apply_contact_force<const L: usize, V: Lane<L>>(
    p: &Pair<L>,
    d: (V, V, V),
    f: V,
    fx: &mut [[f64; L]],
    fy: &mut [[f64; L]],
) {
    let (i, j) = (p.i as usize, p.j as usize);
    debug_assert!(i < fx.len() && j < fx.len() && i < fy.len() && j < fy.len());
    let (gx, gy) = (f * d.0, f * d.1);
    // SAFETY: as the caller guarantees.
    unsafe {
        let (a, c) = (fx.get_unchecked_mut(i), fy.get_unchecked_mut(i));
        (V::load(a) + gx).store(a);
        (V::load(c) + gy).store(c);
        let (a, c) = (fx.get_unchecked_mut(j), fy.get_unchecked_mut(j));
        (V::load(a) - gx).store(a);
        (V::load(c) - gy).store(c);
    }
}

/// One particle's constants as the force loop reads them, copied to `L`
/// lanes, in one record so that a pass over the particles reads one stream.
#[derive(Debug, Clone, Copy)]
pub struct ParticleConstants<const L: usize> {
    /// Disk stiffness.
    pub stiffness: [f64; L],
    /// Inverse disk radius.
    pub inv_radius: [f64; L],
    /// Minus the tether stiffness, `-kt/R^2` (zero without a tether, and
    /// then not read), so that the force is one fused multiply-add.
    pub tether_neg: [f64; L],
    /// Tether anchor x.
    pub anchor_x: [f64; L],
    /// Tether anchor y.
    pub anchor_y: [f64; L],
    /// Inverse mass.
    pub inv_mass: [f64; L],
}

/// Every particle's [`ParticleConstants`].
#[derive(Debug, Clone)]
pub struct LaneConstants<const L: usize> {
    /// One record per particle.
    pub particles: Vec<ParticleConstants<L>>,
}

impl<const L: usize> LaneConstants<L> {
    #[cfg(test)]
    /// Expand a system's constants to `L` lanes.
    pub fn new(sys: &System) -> LaneConstants<L> {
        LaneConstants::for_lanes([sys; L])
    }

    /// Lane l's constants from `systems[l]` (systems with the same
    /// particles, see [`same_particles`]).
    pub fn for_lanes(systems: [&System; L]) -> LaneConstants<L> {
        let particles = (0..systems[0].n)
            .map(|i| {
                let tether = |s: &System| match s.tether() {
                    Some(kt) => (effects::tether_stiffness(kt, s.radius[i]), s.anchor_x[i], s.anchor_y[i]),
                    None => (0.0, 0.0, 0.0),
                };
                ParticleConstants {
                    stiffness: systems.map(|s| s.stiffness[i]),
                    inv_radius: systems.map(|s| 1.0 / s.radius[i]),
                    tether_neg: systems.map(|s| -tether(s).0),
                    anchor_x: systems.map(|s| tether(s).1),
                    anchor_y: systems.map(|s| tether(s).2),
                    inv_mass: systems.map(|s| 1.0 / s.mass[i]),
                }
            })
            .collect();
        LaneConstants { particles }
    }
}

/// The force of a particle's own effects in every lane (its walls if
/// `WALLS`, its tether if `TETHER`, each from the effect's single
/// definition), added to `f` (its contact forces), in the arithmetic `V`.
/// The effects are compile-time flags so that a loop over the particles
/// carries no code, and no branch, for an effect the system does not use.
/// `tether_wrap` false skips the minimum image of the tether's x
/// displacement, for a caller that knows it to be the displacement itself
/// ([`Neighbors::tethers_image_free`]).
#[inline(always)]
pub fn particle_force<const L: usize, V: Lane<L>, const WALLS: bool, const TETHER: bool>(
    b: &Boundary,
    c: &ParticleConstants<L>,
    x: V,
    y: V,
    f: (V, V),
    tether_wrap: bool,
) -> (V, V) {
    let (mut fx, mut fy) = f;
    if WALLS {
        let (ks, rs) = (V::load(&c.stiffness), V::load(&c.inv_radius));
        fy = fy + (effects::wall_force(ks, rs, y) - effects::wall_force(ks, rs, V::splat(b.ly) - y));
    }
    if TETHER {
        let s = V::load(&c.tether_neg);
        let u = x - V::load(&c.anchor_x);
        fx = (if tether_wrap { b.wrap(u) } else { u }).mul_add(s, fx);
        fy = (y - V::load(&c.anchor_y)).mul_add(s, fy);
    }
    (fx, fy)
}

/// Call `$body` with `$walls` and `$tether` bound as constants to the
/// system's effects.
macro_rules! with_effects {
    ($sys:expr, |$walls:ident, $tether:ident| $body:expr) => {
        match ($sys.effects.contains($crate::scene::Effect::Walls), $sys.effects.contains($crate::scene::Effect::Tether)) {
            (true, true) => $crate::physics::kernel::with_effects!(@with true, true, $walls, $tether, $body),
            (true, false) => $crate::physics::kernel::with_effects!(@with true, false, $walls, $tether, $body),
            (false, true) => $crate::physics::kernel::with_effects!(@with false, true, $walls, $tether, $body),
            (false, false) => $crate::physics::kernel::with_effects!(@with false, false, $walls, $tether, $body),
        }
    };
    (@with $w:literal, $t:literal, $walls:ident, $tether:ident, $body:expr) => {{
        const $walls: bool = $w;
        const $tether: bool = $t;
        $body
    }};
}
pub(crate) use with_effects;

/// Conservative forces of the system's effects on every particle, for every
/// lane, into `fx`, `fy` (overwritten). The contacts run in the fastest
/// arithmetic the CPU has ([`Neighbors::add_contact_forces`]); the rest in
/// the caller's.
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
    fx[..sys.n].fill([0.0; L]);
    fy[..sys.n].fill([0.0; L]);
    if sys.effects.contains(Effect::Contact) {
        nb.add_contact_forces(x, y, fx, fy, &sys.boundary);
    }
    let b = &sys.boundary;
    with_effects!(sys, |WALLS, TETHER| {
        for (((c, f), g), (x, y)) in c.particles.iter().zip(fx.iter_mut()).zip(fy.iter_mut()).zip(x.iter().zip(y)) {
            let (u, v) =
                particle_force::<L, Pack<L>, WALLS, TETHER>(b, c, Pack(*x), Pack(*y), (Pack(*f), Pack(*g)), true);
            (*f, *g) = (u.0, v.0);
        }
    })
}

/// Whether two systems can be lanes of one run: the same particles (number,
/// sizes and lattice sites), box and effects, so that they share the contact distances,
/// the neighbour-list geometry and the step loop; masses, stiffnesses and
/// tether anchors may differ.
pub fn same_particles(a: &System, b: &System) -> bool {
    a.n == b.n
        && a.radius.iter().zip(&b.radius).all(|(r, s)| r.to_bits() == s.to_bits())
        && a.boundary == b.boundary
        && a.effects == b.effects
        && a.site_x == b.site_x
        && a.site_y == b.site_y
}

#[cfg(test)]
/// Spread one configuration into `L` identical lanes.
pub fn to_lanes<const L: usize>(v: &[f64]) -> Lanes<L> {
    v.iter().map(|&a| [a; L]).collect()
}

/// Lane `l` of a lane array.
pub fn lane<const L: usize>(v: &Lanes<L>, l: usize) -> Vec<f64> {
    v.iter().map(|a| a[l]).collect()
}

/// [`Neighbors::add_contact_forces_in`] with AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn contact_forces_avx2(
    nb: &Neighbors<4>,
    x: &[[f64; 4]],
    y: &[[f64; 4]],
    fx: &mut [[f64; 4]],
    fy: &mut [[f64; 4]],
    b: &Boundary,
) {
    nb.add_contact_forces_in::<crate::physics::simd::Avx4>(x, y, fx, fy, b);
}
