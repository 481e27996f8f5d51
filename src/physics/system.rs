//! The physical system: box, disks and the effects acting on them.
//!
//! Boundary conditions (the periodic box) are kept apart from the energies:
//! [`Boundary::wrap`] is the only place the minimum image is taken. Each
//! effect is written once, in [`effects`], as an energy (or a dissipation)
//! with its gradient and Hessian; the integrator, the relaxers and the mode
//! solver all call those definitions.

use crate::physics::effects;
use crate::physics::simd::Real;
use crate::scene::genome::Genome;
use crate::scene::{Contrast, Effect, EffectSet, PairRule, Scene};

/// The box: width `lx` (periodic or not) and height `ly` (walls at 0 and ly).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Boundary {
    /// Box width.
    pub lx: f64,
    /// Box height.
    pub ly: f64,
    /// Whether x is periodic.
    pub periodic_x: bool,
}

impl Boundary {
    /// The minimum image of an x separation (identity if not periodic).
    /// Equal, bit for bit, to `dx - round(dx/lx)*lx` for `|dx| < 1.5 lx`.
    /// Written without branches so that loops over it vectorise; `T` is a
    /// number or a vector of them (`Real`).
    #[inline(always)]
    pub fn wrap<T: Real>(&self, dx: T) -> T {
        let lx = T::splat(if self.periodic_x { self.lx } else { 0.0 });
        let half = 0.5 * self.lx;
        let up = dx.above(T::splat(half), lx);
        let down = dx.below(T::splat(-half), lx);
        dx - up + down
    }
}

/// A Hessian as 2x2 blocks ([`System::hessian_blocks`]).
#[derive(Debug, Clone, PartialEq)]
pub struct HessianBlocks {
    /// Per disk, its diagonal block.
    pub diagonal: Vec<[[f64; 2]; 2]>,
    /// Per pair in contact `(i, j, H)`: K holds `-H` at `(i, j)` and
    /// `(j, i)` (and `H` is summed into both diagonal blocks).
    pub pairs: Vec<(usize, usize, [[f64; 2]; 2])>,
}

/// A packing's disks and the effects acting on them.
#[derive(Debug, Clone)]
pub struct System {
    /// Number of disks.
    pub n: usize,
    /// The box.
    pub boundary: Boundary,
    /// Disk radii.
    pub radius: Vec<f64>,
    /// Disk masses.
    pub mass: Vec<f64>,
    /// Disk stiffnesses.
    pub stiffness: Vec<f64>,
    /// How stiffnesses combine for a contact.
    pub pair_rule: PairRule,
    /// The effects in use.
    pub effects: EffectSet,
    /// Tether stiffness `kt` (used when the effects hold the tether).
    pub tether_k: f64,
    /// Damping coefficient `B` (used when the effects hold damping).
    pub damping_b: f64,
    /// Tether anchors (the relaxed positions); empty until set.
    pub anchor_x: Vec<f64>,
    /// Tether anchors, y.
    pub anchor_y: Vec<f64>,
    /// Lattice sites x, the relaxation's starting point.
    pub site_x: Vec<f64>,
    /// Lattice sites y.
    pub site_y: Vec<f64>,
    /// The common disk diameter D.
    pub diameter: f64,
}

impl System {
    /// Build the system a scene describes for a genome.
    pub fn new(scene: &Scene, genome: &Genome) -> System {
        let l = &scene.lattice;
        let n = scene.particles();
        let d0 = l.spacing;
        let h = 3f64.sqrt() / 2.0;
        let lx = d0 * l.columns as f64;
        let ly = (l.rows as f64 - 1.0) * h * d0 + d0;
        let phi0 = n as f64 * std::f64::consts::PI * d0 * d0 / 4.0 / (lx * ly);
        let diameter = d0 * (1.0 + l.compression / phi0).sqrt();
        let mut site_x = vec![0.0; n];
        let mut site_y = vec![0.0; n];
        for row in 0..l.rows {
            for col in 0..l.columns {
                let i = row * l.columns + col;
                site_x[i] = col as f64 * d0 + if row % 2 == 1 { 0.5 * d0 } else { 0.0 };
                site_y[i] = row as f64 * h * d0 + 0.5 * d0;
            }
        }
        let value = |i: usize| scene.material.values[usize::from(genome.bits[i] != 0)];
        let (mass, stiffness): (Vec<f64>, Vec<f64>) = match scene.material.contrast {
            Contrast::Mass => ((0..n).map(value).collect(), vec![1.0; n]),
            Contrast::Stiffness => (vec![1.0; n], (0..n).map(value).collect()),
        };
        let e = &scene.effects;
        System {
            n,
            boundary: Boundary { lx, ly, periodic_x: scene.boundary.periodic_x },
            radius: match (scene.genome.sizes, &genome.sizes) {
                (Some(rel), Some(s)) => s.iter().map(|&b| 0.5 * diameter * rel[usize::from(b != 0)]).collect(),
                (Some(rel), None) => vec![0.5 * diameter * rel[0]; n],
                (None, _) => vec![0.5 * diameter; n],
            },
            mass,
            stiffness,
            pair_rule: scene.material.pair_rule,
            effects: scene.effect_set(),
            tether_k: e.tether.as_ref().map_or(0.0, |t| t.k),
            damping_b: e.damping.as_ref().map_or(0.0, |d| d.b),
            anchor_x: Vec::new(),
            anchor_y: Vec::new(),
            site_x,
            site_y,
            diameter,
        }
    }

    /// Contact stiffness of disks i and j.
    #[inline]
    pub fn pair_k(&self, i: usize, j: usize) -> f64 {
        self.pair_rule.combine(self.stiffness[i], self.stiffness[j])
    }

    /// Contact distance of disks i and j.
    #[inline]
    pub fn pair_d(&self, i: usize, j: usize) -> f64 {
        self.radius[i] + self.radius[j]
    }

    /// The largest contact distance.
    pub fn max_pair_d(&self) -> f64 {
        2.0 * self.radius.iter().cloned().fold(0.0, f64::max)
    }

    /// The smallest contact stiffness the material values can give.
    pub fn min_pair_k(scene: &Scene) -> f64 {
        let [a, b] = scene.material.values;
        match scene.material.contrast {
            Contrast::Mass => 1.0,
            Contrast::Stiffness => {
                let r = scene.material.pair_rule;
                r.combine(a, a).min(r.combine(b, b)).min(r.combine(a, b))
            }
        }
    }

    /// The tether stiffness, if the system is tethered.
    pub fn tether(&self) -> Option<f64> {
        self.effects.contains(Effect::Tether).then_some(self.tether_k)
    }

    /// The damping coefficient, if the system is damped.
    pub fn damping(&self) -> Option<f64> {
        self.effects.contains(Effect::Damping).then_some(self.damping_b)
    }

    /// Set the tether anchors.
    pub fn set_anchors(&mut self, x: &[f64], y: &[f64]) {
        self.anchor_x = x.to_vec();
        self.anchor_y = y.to_vec();
    }

    /// Call `f(i, j, dx, dy)` for every pair `i < j` with its separation
    /// `p_i - p_j` (minimum image): the all-pairs sums below.
    fn each_pair(&self, x: &[f64], y: &[f64], mut f: impl FnMut(usize, usize, f64, f64)) {
        for i in 0..self.n {
            for j in i + 1..self.n {
                f(i, j, self.boundary.wrap(x[i] - x[j]), y[i] - y[j]);
            }
        }
    }

    /// Total potential energy of the chosen conservative effects, over all pairs.
    pub fn energy(&self, x: &[f64], y: &[f64], which: EffectSet) -> f64 {
        let mut e = 0.0;
        let b = &self.boundary;
        if which.contains(Effect::Contact) {
            self.each_pair(x, y, |i, j, dx, dy| {
                e += effects::contact_energy(self.pair_k(i, j), self.pair_d(i, j), (dx * dx + dy * dy).sqrt());
            });
        }
        if which.contains(Effect::Walls) {
            for ((&k, &r), &yi) in self.stiffness.iter().zip(&self.radius).zip(y) {
                e += effects::wall_energy(k, r, yi) + effects::wall_energy(k, r, b.ly - yi);
            }
        }
        if let (true, Some(kt)) = (which.contains(Effect::Tether), self.tether()) {
            for i in 0..self.n {
                let ux = b.wrap(x[i] - self.anchor_x[i]);
                let uy = y[i] - self.anchor_y[i];
                e += effects::tether_energy(kt, self.radius[i], ux, uy);
            }
        }
        e
    }

    /// Forces (minus the energy gradient) of the chosen conservative effects,
    /// over all pairs. The reference against which faster force loops are tested.
    pub fn forces(&self, x: &[f64], y: &[f64], which: EffectSet) -> (Vec<f64>, Vec<f64>) {
        let (mut fx, mut fy) = (vec![0.0; self.n], vec![0.0; self.n]);
        let b = &self.boundary;
        if which.contains(Effect::Contact) {
            self.each_pair(x, y, |i, j, dx, dy| {
                let d = self.pair_d(i, j);
                let inv_d = 1.0 / d;
                let f = effects::contact_force_factor(self.pair_k(i, j) * inv_d, inv_d, dx * dx + dy * dy);
                fx[i] += f * dx;
                fy[i] += f * dy;
                fx[j] -= f * dx;
                fy[j] -= f * dy;
            });
        }
        if which.contains(Effect::Walls) {
            for i in 0..self.n {
                let inv_r = 1.0 / self.radius[i];
                fy[i] += effects::wall_force(self.stiffness[i], inv_r, y[i]);
                fy[i] -= effects::wall_force(self.stiffness[i], inv_r, b.ly - y[i]);
            }
        }
        if let (true, Some(kt)) = (which.contains(Effect::Tether), self.tether()) {
            for i in 0..self.n {
                let s = effects::tether_stiffness(kt, self.radius[i]);
                fx[i] -= s * b.wrap(x[i] - self.anchor_x[i]);
                fy[i] -= s * (y[i] - self.anchor_y[i]);
            }
        }
        (fx, fy)
    }

    /// The Hessian (stiffness matrix K, 2n x 2n, dof `2i` = x_i, `2i+1` = y_i)
    /// of the chosen conservative effects, dense (assembled from
    /// [`System::hessian_blocks`]).
    pub fn hessian(&self, x: &[f64], y: &[f64], which: EffectSet) -> nalgebra::DMatrix<f64> {
        let h = self.hessian_blocks(x, y, which);
        let mut k = nalgebra::DMatrix::<f64>::zeros(2 * self.n, 2 * self.n);
        for (i, blk) in h.diagonal.iter().enumerate() {
            for a in 0..2 {
                for c in 0..2 {
                    k[(2 * i + a, 2 * i + c)] = blk[a][c];
                }
            }
        }
        for &(i, j, blk) in &h.pairs {
            for a in 0..2 {
                for c in 0..2 {
                    k[(2 * i + a, 2 * j + c)] -= blk[a][c];
                    k[(2 * j + a, 2 * i + c)] -= blk[a][c];
                }
            }
        }
        k
    }

    /// The Hessian of the chosen conservative effects as 2x2 blocks: per
    /// disk its diagonal block, and per pair in contact (`i < j`, in the
    /// order of `(i, j)`) the block `H` of the contact, which enters K as
    /// `+H` on both diagonals and `-H` off them. Contacts are found through
    /// a cell list, so this is linear in the number of disks.
    pub fn hessian_blocks(&self, x: &[f64], y: &[f64], which: EffectSet) -> HessianBlocks {
        let mut diagonal = vec![[[0.0; 2]; 2]; self.n];
        let mut pairs = Vec::new();
        let b = &self.boundary;
        if which.contains(Effect::Contact) {
            let mut touching = Vec::new();
            // A pair touches only closer than its contact distance.
            crate::physics::cells::close_pairs(x, y, b, self.max_pair_d(), |i, j| touching.push((i, j)));
            touching.sort_unstable();
            for (i, j) in touching {
                let (dx, dy) = (b.wrap(x[i] - x[j]), y[i] - y[j]);
                let h = effects::contact_hessian(self.pair_k(i, j), self.pair_d(i, j), dx, dy);
                if h == [0.0; 3] {
                    continue;
                }
                let blk = [[h[0], h[1]], [h[1], h[2]]];
                for a in 0..2 {
                    for c in 0..2 {
                        diagonal[i][a][c] += blk[a][c];
                        diagonal[j][a][c] += blk[a][c];
                    }
                }
                pairs.push((i, j, blk));
            }
        }
        if which.contains(Effect::Walls) {
            for i in 0..self.n {
                diagonal[i][1][1] += effects::wall_hessian(self.stiffness[i], self.radius[i], y[i])
                    + effects::wall_hessian(self.stiffness[i], self.radius[i], b.ly - y[i]);
            }
        }
        if let (true, Some(kt)) = (which.contains(Effect::Tether), self.tether()) {
            for (i, d) in diagonal.iter_mut().enumerate() {
                let s = effects::tether_stiffness(kt, self.radius[i]);
                d[0][0] += s;
                d[1][1] += s;
            }
        }
        HessianBlocks { diagonal, pairs }
    }

    /// The conservative effects the dynamics uses.
    pub fn dynamic_effects(&self) -> EffectSet {
        self.effects.conservative()
    }

    /// Kinetic energy.
    pub fn kinetic(&self, vx: &[f64], vy: &[f64]) -> f64 {
        (0..self.n).map(|i| 0.5 * self.mass[i] * (vx[i] * vx[i] + vy[i] * vy[i])).sum()
    }
}
