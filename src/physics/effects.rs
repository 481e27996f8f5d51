//! Per-interaction definitions of every effect.
//!
//! Conventions: for a contact, `(dx, dy) = p_i - p_j` (minimum image); the
//! force on `i` is `f * (dx, dy)` and on `j` its negative. Hessian blocks are
//! `[xx, xy, yy]`, entering `K[i][i]` and `K[j][j]` with `+H` and `K[i][j]`,
//! `K[j][i]` with `-H`.

use crate::physics::simd::Real;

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
/// (`Real`).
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
    let a = contact_normal_stiffness(k, d);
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

/// A wall's stiffness along its normal, `k / R^2`: its force is
/// `k/R^2 (R - g)` for a gap `g < R`.
#[inline(always)]
pub fn wall_normal_stiffness(k: f64, radius: f64) -> f64 {
    k / (radius * radius)
}

/// Wall Hessian: `d2V/dg2 = k/R^2` along the wall normal when touching.
#[inline(always)]
pub fn wall_hessian(k: f64, radius: f64, gap: f64) -> f64 {
    if gap < radius {
        wall_normal_stiffness(k, radius)
    } else {
        0.0
    }
}

/// A contact's stiffness along its normal, `k / d^2`: its force is
/// `k/d^2 (d - r)` along the line of centres (the `n n^T` part of
/// [`contact_hessian`]).
#[inline(always)]
pub fn contact_normal_stiffness(k: f64, d: f64) -> f64 {
    k / (d * d)
}

/// The trapezoid's excess over a step in which a one-sided linear spring
/// engages or lets go.
///
/// The second-order scheme's kick takes a step's impulse of a force by the
/// trapezoid, `h/2 (F0 + F1)`. A contact and a wall are one-sided springs:
/// a force `s delta` along the normal at a depth `delta > 0`, none at
/// `delta <= 0`, so the force has a kink where the depth changes sign.
/// Where that happens within a step, the trapezoid overstates the impulse
/// by `h/2 s e` (for a depth linear in time over the step), an error of
/// the step's first order that lands on the grid by chance: it leaves a
/// gain an error of order `h^2` that changes irregularly with `h`, which
/// Richardson extrapolation cannot remove. The kick takes it off.
///
/// Returns `(e, de/d delta0, de/d delta1)` for the depths at the step's
/// start and end when their signs differ, else `None`:
/// `e = -delta0 delta1 / |delta1 - delta0|`, which vanishes as either end
/// approaches the kink (so the corrected step is continuous with an
/// ordinary one).
#[inline(always)]
pub fn crossing_excess(delta0: f64, delta1: f64) -> Option<(f64, f64, f64)> {
    if (delta0 > 0.0) == (delta1 > 0.0) {
        return None;
    }
    let u = delta1 - delta0;
    let e = -(delta0 * delta1) / u.abs();
    let w = u * u.abs();
    Some((e, -(delta1 * delta1) / w, (delta0 * delta0) / w))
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

/// Viscous damping, the dissipation (Rayleigh function) `R = B/2 |v|^2`:
/// the force `-B v` on a disk moving at `v`, written with `neg_b = -B`. Its
/// velocity Jacobian is `-B I`; it has no energy, so it enters neither the
/// relaxations nor the modes. The integrators' kicks call it and
/// [`add_damping_force`].
#[inline(always)]
pub fn damping_force<T: Real>(neg_b: T, v: T) -> T {
    neg_b * v
}

/// `f` plus the damping force [`damping_force`], as one fused multiply-add.
#[inline(always)]
pub fn add_damping_force<T: Real>(f: T, neg_b: T, v: T) -> T {
    v.mul_add(neg_b, f)
}
