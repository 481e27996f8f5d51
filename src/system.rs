//! The physical system: box, disks and the effects acting on them.
//!
//! Boundary conditions (the periodic box) are kept apart from the energies:
//! [`Boundary::wrap`] is the only place the minimum image is taken. Each
//! effect is written once, in [`effects`], as an energy (or a dissipation)
//! with its gradient and Hessian; the integrator, the relaxers and the mode
//! solver all call those definitions.

use crate::genome::Genome;
use crate::scene::{Contrast, EffectName, PairRule, Scene};
use crate::simd::Real;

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
    /// number or a vector of them ([`Real`]).
    #[inline(always)]
    pub fn wrap<T: Real>(&self, dx: T) -> T {
        let lx = T::splat(if self.periodic_x { self.lx } else { 0.0 });
        let half = 0.5 * self.lx;
        let up = dx.above(T::splat(half), lx);
        let down = dx.below(T::splat(-half), lx);
        dx - up + down
    }
}

/// Per-interaction definitions of every effect.
///
/// Conventions: for a contact, `(dx, dy) = p_i - p_j` (minimum image); the
/// force on `i` is `f * (dx, dy)` and on `j` its negative. Hessian blocks are
/// `[xx, xy, yy]`, entering `K[i][i]` and `K[j][j]` with `+H` and `K[i][j]`,
/// `K[j][i]` with `-H`.
pub mod effects {
    use crate::simd::Real;

    /// Contact energy `V = k/2 (1 - r/d)^2` for `r < d`, else 0.
    #[inline(always)]
    pub fn contact_energy(k: f64, d: f64, r: f64) -> f64 {
        if r < d {
            let s = 1.0 - r / d;
            0.5 * k * s * s
        } else {
            0.0
        }
    }

    /// Contact force factor `f = -V'(r)/r = k (1 - r/d) / (d r)`, written with
    /// `inv_d = 1/d` and `k_over_d = k * inv_d`: `f = k_over_d (1/r - inv_d)`;
    /// zero when not touching. Computed without branches (`1/r - 1/d` is
    /// negative exactly when the disks do not touch, and is clamped at 0) so
    /// that force loops vectorise; `T` is a number or a vector of them
    /// ([`Real`]).
    #[inline(always)]
    pub fn contact_force_factor<T: Real>(k_over_d: T, inv_d: T, r2: T) -> T {
        contact_force_factor_at(k_over_d, inv_d, T::splat(1.0) / r2.sqrt())
    }

    /// [`contact_force_factor`] from the inverse distance `inv_r = 1/r`.
    #[inline(always)]
    pub fn contact_force_factor_at<T: Real>(k_over_d: T, inv_d: T, inv_r: T) -> T {
        k_over_d * (inv_r - inv_d).positive_part()
    }

    /// The inverse square roots of four numbers with five operations of the
    /// divider (four roots and one division) instead of eight:
    /// `1/sqrt(a0) = sqrt(a1) / (sqrt(a0) sqrt(a1))`, and the two products
    /// share one division. Each is within a few units in the last place of
    /// the correctly rounded value (the error of a root common to numerator
    /// and denominator cancels); the force loops compute the contacts' `1/r`
    /// four pairs at a time this way, as the divider bounds their speed.
    #[inline(always)]
    pub fn inverse_roots4<T: Real>(a: [T; 4]) -> [T; 4] {
        let u = [a[0].sqrt(), a[1].sqrt(), a[2].sqrt(), a[3].sqrt()];
        let (p, q) = (u[0] * u[1], u[2] * u[3]);
        let w = T::splat(1.0) / (p * q);
        let (ip, iq) = (q * w, p * w);
        [u[1] * ip, u[0] * ip, u[3] * iq, u[2] * iq]
    }

    /// Contact Hessian block `H = (k/d^2) n n^T - k (1 - r/d)/(d r) (I - n n^T)`.
    pub fn contact_hessian(k: f64, d: f64, dx: f64, dy: f64) -> [f64; 3] {
        let r2 = dx * dx + dy * dy;
        if r2 >= d * d {
            return [0.0; 3];
        }
        let r = r2.sqrt();
        let (nx, ny) = (dx / r, dy / r);
        let a = k / (d * d);
        let b = k * (1.0 - r / d) / (d * r);
        [a * nx * nx - b * (1.0 - nx * nx), (a + b) * nx * ny, a * ny * ny - b * (1.0 - ny * ny)]
    }

    /// Wall energy `V = k/2 (1 - g/R)^2` for a gap `g < R` between the
    /// disk's centre and the wall, else 0.
    #[inline(always)]
    pub fn wall_energy(k: f64, radius: f64, gap: f64) -> f64 {
        if gap < radius {
            let s = 1.0 - gap / radius;
            0.5 * k * s * s
        } else {
            0.0
        }
    }

    /// Wall force magnitude `-dV/dg = k (1 - g/R)/R` (pushing away from the
    /// wall), zero when not touching; written with `inv_r = 1/R` and without
    /// branches so that it vectorises; `T` is a number or a vector of them.
    #[inline(always)]
    pub fn wall_force<T: Real>(k: T, inv_r: T, gap: T) -> T {
        k * (T::splat(1.0) - gap * inv_r).positive_part() * inv_r
    }

    /// Wall Hessian: `d2V/dg2 = k/R^2` along the wall normal when touching.
    #[inline(always)]
    pub fn wall_hessian(k: f64, radius: f64, gap: f64) -> f64 {
        if gap < radius {
            k / (radius * radius)
        } else {
            0.0
        }
    }

    /// Tether energy `V = kt/2 |u|^2 / R^2` for a displacement `u` from the anchor.
    #[inline(always)]
    pub fn tether_energy(kt: f64, radius: f64, ux: f64, uy: f64) -> f64 {
        0.5 * kt * (ux * ux + uy * uy) / (radius * radius)
    }

    /// Tether stiffness `kt / R^2`: force `-kt/R^2 u`, Hessian `kt/R^2 I`.
    #[inline(always)]
    pub fn tether_stiffness(kt: f64, radius: f64) -> f64 {
        kt / (radius * radius)
    }

    /// Damping dissipation (Rayleigh function) `R = B/2 |v|^2`; force `-B v`,
    /// damping matrix `B I`.
    #[inline(always)]
    pub fn damping_dissipation(b: f64, vx: f64, vy: f64) -> f64 {
        0.5 * b * (vx * vx + vy * vy)
    }
}

/// The effects a system uses, resolved from a scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveEffects {
    /// Disk-disk contacts.
    pub contact: bool,
    /// Walls in y.
    pub walls: bool,
    /// Tether stiffness, if tethered.
    pub tether: Option<f64>,
    /// Damping coefficient, if damped.
    pub damping: Option<f64>,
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
    /// Effects in use.
    pub effects: ActiveEffects,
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
            radius: vec![0.5 * diameter; n],
            mass,
            stiffness,
            pair_rule: scene.material.pair_rule,
            effects: ActiveEffects {
                contact: e.contact,
                walls: e.walls,
                tether: e.tether.as_ref().map(|t| t.k),
                damping: e.damping.as_ref().map(|d| d.b).filter(|&b| b > 0.0),
            },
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

    /// Set the tether anchors.
    pub fn set_anchors(&mut self, x: &[f64], y: &[f64]) {
        self.anchor_x = x.to_vec();
        self.anchor_y = y.to_vec();
    }

    /// Total potential energy of the chosen conservative effects, over all pairs.
    pub fn energy(&self, x: &[f64], y: &[f64], which: &[EffectName]) -> f64 {
        let mut e = 0.0;
        let b = &self.boundary;
        if which.contains(&EffectName::Contact) {
            for i in 0..self.n {
                for j in i + 1..self.n {
                    let dx = b.wrap(x[i] - x[j]);
                    let dy = y[i] - y[j];
                    e += effects::contact_energy(self.pair_k(i, j), self.pair_d(i, j), (dx * dx + dy * dy).sqrt());
                }
            }
        }
        if which.contains(&EffectName::Walls) {
            for ((&k, &r), &yi) in self.stiffness.iter().zip(&self.radius).zip(y) {
                e += effects::wall_energy(k, r, yi) + effects::wall_energy(k, r, b.ly - yi);
            }
        }
        if let (true, Some(kt)) = (which.contains(&EffectName::Tether), self.effects.tether) {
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
    pub fn forces(&self, x: &[f64], y: &[f64], which: &[EffectName]) -> (Vec<f64>, Vec<f64>) {
        let (mut fx, mut fy) = (vec![0.0; self.n], vec![0.0; self.n]);
        let b = &self.boundary;
        if which.contains(&EffectName::Contact) {
            for i in 0..self.n {
                for j in i + 1..self.n {
                    let dx = b.wrap(x[i] - x[j]);
                    let dy = y[i] - y[j];
                    let d = self.pair_d(i, j);
                    let inv_d = 1.0 / d;
                    let f = effects::contact_force_factor(self.pair_k(i, j) * inv_d, inv_d, dx * dx + dy * dy);
                    fx[i] += f * dx;
                    fy[i] += f * dy;
                    fx[j] -= f * dx;
                    fy[j] -= f * dy;
                }
            }
        }
        if which.contains(&EffectName::Walls) {
            for i in 0..self.n {
                let inv_r = 1.0 / self.radius[i];
                fy[i] += effects::wall_force(self.stiffness[i], inv_r, y[i]);
                fy[i] -= effects::wall_force(self.stiffness[i], inv_r, b.ly - y[i]);
            }
        }
        if let (true, Some(kt)) = (which.contains(&EffectName::Tether), self.effects.tether) {
            for i in 0..self.n {
                let s = effects::tether_stiffness(kt, self.radius[i]);
                fx[i] -= s * b.wrap(x[i] - self.anchor_x[i]);
                fy[i] -= s * (y[i] - self.anchor_y[i]);
            }
        }
        (fx, fy)
    }

    /// The Hessian (stiffness matrix K, 2n x 2n, dof `2i` = x_i, `2i+1` = y_i)
    /// of the chosen conservative effects.
    pub fn hessian(&self, x: &[f64], y: &[f64], which: &[EffectName]) -> nalgebra::DMatrix<f64> {
        let n2 = 2 * self.n;
        let mut k = nalgebra::DMatrix::<f64>::zeros(n2, n2);
        let b = &self.boundary;
        if which.contains(&EffectName::Contact) {
            for i in 0..self.n {
                for j in i + 1..self.n {
                    let dx = b.wrap(x[i] - x[j]);
                    let dy = y[i] - y[j];
                    let h = effects::contact_hessian(self.pair_k(i, j), self.pair_d(i, j), dx, dy);
                    if h == [0.0; 3] {
                        continue;
                    }
                    let blk = [[h[0], h[1]], [h[1], h[2]]];
                    for a in 0..2 {
                        for c in 0..2 {
                            k[(2 * i + a, 2 * i + c)] += blk[a][c];
                            k[(2 * j + a, 2 * j + c)] += blk[a][c];
                            k[(2 * i + a, 2 * j + c)] -= blk[a][c];
                            k[(2 * j + a, 2 * i + c)] -= blk[a][c];
                        }
                    }
                }
            }
        }
        if which.contains(&EffectName::Walls) {
            for i in 0..self.n {
                k[(2 * i + 1, 2 * i + 1)] += effects::wall_hessian(self.stiffness[i], self.radius[i], y[i])
                    + effects::wall_hessian(self.stiffness[i], self.radius[i], b.ly - y[i]);
            }
        }
        if let (true, Some(kt)) = (which.contains(&EffectName::Tether), self.effects.tether) {
            for i in 0..self.n {
                let s = effects::tether_stiffness(kt, self.radius[i]);
                k[(2 * i, 2 * i)] += s;
                k[(2 * i + 1, 2 * i + 1)] += s;
            }
        }
        k
    }

    /// The conservative effects the dynamics uses.
    pub fn dynamic_effects(&self) -> Vec<EffectName> {
        let mut v = Vec::new();
        if self.effects.contact {
            v.push(EffectName::Contact);
        }
        if self.effects.walls {
            v.push(EffectName::Walls);
        }
        if self.effects.tether.is_some() {
            v.push(EffectName::Tether);
        }
        v
    }

    /// Kinetic energy.
    pub fn kinetic(&self, vx: &[f64], vy: &[f64]) -> f64 {
        (0..self.n).map(|i| 0.5 * self.mass[i] * (vx[i] * vx[i] + vy[i] * vy[i])).sum()
    }
}
