//! The effects and the force loop against independent expectations:
//! finite differences of the energies, and the all-pairs definitions.

use crate::physics::kernel::{conservative_forces, particle_force, to_lanes, LaneConstants, Neighbors, Pair};
use crate::physics::simd::Pack;
use crate::physics::system::System;
use crate::scene::{Effect, EffectSet, NeighborList};
use crate::{Genome, Scene};

const ALL: EffectSet = EffectSet::CONSERVATIVE;

/// A tethered stiffness-contrast system with a disordered, overlapping
/// configuration: every effect is active somewhere.
fn messy_system() -> (System, Vec<f64>, Vec<f64>) {
    messy("101100111000101011110000111010", None)
}

/// [`messy_system`] of two disk sizes (`genome.sizes`): contacts between
/// disks of unlike radii too.
fn messy_sized() -> (System, Vec<f64>, Vec<f64>) {
    let (sys, x, y) = messy("101100111000101011110000111010/011010011100101000111010010110", Some([0.95, 1.08]));
    assert!(sys.radius.iter().any(|&r| r != sys.radius[0]), "two sizes");
    (sys, x, y)
}

fn messy(genome: &str, sizes: Option<[f64; 2]>) -> (System, Vec<f64>, Vec<f64>) {
    let mut scene = Scene::load("and-stiffness").unwrap().scene;
    scene.effects.tether = Some(crate::scene::Tether { k: 1.3 });
    scene.genome.sizes = sizes;
    let g = Genome::parse(genome, &scene).unwrap();
    let mut sys = System::new(&scene, &g);
    let (mut x, mut y) = (sys.site_x.clone(), sys.site_y.clone());
    for i in 0..sys.n {
        let a = 2.399963229728653 * i as f64;
        x[i] += 0.004 * a.cos();
        y[i] += 0.004 * a.sin();
    }
    // Push the bottom row into the wall and the top row into the other.
    for i in 0..6 {
        y[i] -= 0.003;
        y[24 + i] += 0.002;
    }
    let anchors: (Vec<f64>, Vec<f64>) = (x.iter().map(|v| v - 0.001).collect(), y.iter().map(|v| v + 0.0007).collect());
    sys.set_anchors(&anchors.0, &anchors.1);
    (sys, x, y)
}

/// `(x, y)` with coordinate `dim` (0 = x, 1 = y) of particle `i` moved by `h`.
fn moved(x: &[f64], y: &[f64], i: usize, dim: usize, h: f64) -> (Vec<f64>, Vec<f64>) {
    let (mut x, mut y) = (x.to_vec(), y.to_vec());
    if dim == 0 {
        x[i] += h;
    } else {
        y[i] += h;
    }
    (x, y)
}

#[test]
fn every_effect_force_is_minus_the_energy_gradient() {
    for (sys, x, y) in [messy_system(), messy_sized()] {
        let h = 1e-7;
        for which in
            [Effect::Contact, Effect::Walls, Effect::Tether].map(|e| EffectSet::NONE.with(e)).into_iter().chain([ALL])
        {
            let (fx, fy) = sys.forces(&x, &y, which);
            let scale = fx.iter().chain(&fy).map(|f| f.abs()).fold(0.0, f64::max);
            assert!(scale > 1e-3, "{which:?}: the configuration must exercise the effect");
            for i in 0..sys.n {
                for (dim, f) in [(0, fx[i]), (1, fy[i])] {
                    let ((xp, yp), (xm, ym)) = (moved(&x, &y, i, dim, h), moved(&x, &y, i, dim, -h));
                    let grad = (sys.energy(&xp, &yp, which) - sys.energy(&xm, &ym, which)) / (2.0 * h);
                    assert!(
                        (f + grad).abs() < 1e-6 * scale,
                        "{which:?} particle {i} dim {dim}: F = {f}, -dV = {}",
                        -grad
                    );
                }
            }
        }
    }
}

#[test]
fn every_effect_hessian_is_the_force_jacobian() {
    for (sys, x, y) in [messy_system(), messy_sized()] {
        let h = 1e-7;
        for which in
            [Effect::Contact, Effect::Walls, Effect::Tether].map(|e| EffectSet::NONE.with(e)).into_iter().chain([ALL])
        {
            let k = sys.hessian(&x, &y, which);
            let scale = k.iter().map(|v| v.abs()).fold(0.0, f64::max);
            assert!(scale > 1.0);
            assert!((&k - k.transpose()).abs().max() < 1e-12 * scale, "{which:?}: Hessian not symmetric");
            for b in 0..2 * sys.n {
                let (i, dim) = (b / 2, b % 2);
                let ((xp, yp), (xm, ym)) = (moved(&x, &y, i, dim, h), moved(&x, &y, i, dim, -h));
                let (fxp, fyp) = sys.forces(&xp, &yp, which);
                let (fxm, fym) = sys.forces(&xm, &ym, which);
                for a in 0..2 * sys.n {
                    let (fp, fm) = if a % 2 == 0 { (fxp[a / 2], fxm[a / 2]) } else { (fyp[a / 2], fym[a / 2]) };
                    let fd = -(fp - fm) / (2.0 * h);
                    assert!((k[(a, b)] - fd).abs() < 1e-5 * scale, "{which:?} K[{a},{b}] = {} vs FD {fd}", k[(a, b)]);
                }
            }
        }
    }
}

/// The force loop's conservative forces on `L` lanes of `sys` at `(x, y)`.
fn lane_forces<const L: usize>(
    sys: &System,
    mode: NeighborList,
    x: &[[f64; L]],
    y: &[[f64; L]],
) -> (Vec<[f64; L]>, Vec<[f64; L]>, Neighbors<L>) {
    let (x, y) = (x.to_vec(), y.to_vec());
    let mut nb = Neighbors::<L>::new(sys, mode, &x, &y);
    let c = LaneConstants::<L>::new(sys);
    let (mut fx, mut fy) = (vec![[0.0; L]; sys.n], vec![[0.0; L]; sys.n]);
    conservative_forces::<L>(sys, &c, &mut nb, &x, &y, &mut fx, &mut fy);
    (fx, fy, nb)
}

#[test]
fn the_fast_force_loop_equals_the_all_pairs_definition() {
    let (sys, x, y) = messy_system();
    let (rx, ry) = sys.forces(&x, &y, ALL);
    let scale = rx.iter().chain(&ry).map(|f| f.abs()).fold(0.0, f64::max);
    for mode in [NeighborList::Exact, NeighborList::Published] {
        let (fx, fy, _) = lane_forces::<4>(&sys, mode, &to_lanes(&x), &to_lanes(&y));
        let (gx, gy, _) = lane_forces::<1>(&sys, mode, &to_lanes(&x), &to_lanes(&y));
        for i in 0..sys.n {
            for l in 0..4 {
                assert!((fx[i][l] - rx[i]).abs() < 1e-13 * scale && (fy[i][l] - ry[i]).abs() < 1e-13 * scale);
                assert_eq!(fx[i][l].to_bits(), gx[i][0].to_bits(), "lanes of 4 and 1 differ bit-wise");
                assert_eq!(fy[i][l].to_bits(), gy[i][0].to_bits());
            }
        }
    }
}

#[test]
fn pairs_apart_on_the_lattice_are_taken_alone_exactly_and_lane_by_lane() {
    // Rows squeezed together until disks two rows apart overlap, so that
    // pairs that are not neighbours on the lattice touch: the lower three
    // rows in lane 1, the upper three in lane 3 (each lists pairs the other
    // does not).
    let (sys, x, y) = messy_system();
    let squeeze = |rows: std::ops::Range<usize>| -> Vec<f64> {
        let mid = y[6 * (rows.start + 1)];
        y.iter().enumerate().map(|(i, &v)| if rows.contains(&(i / 6)) { mid + 0.6 * (v - mid) } else { v }).collect()
    };
    let (lower, upper) = (squeeze(0..3), squeeze(2..5));
    let packings = [(&x, &y), (&x, &lower), (&x, &y), (&x, &upper)];
    let xl: Vec<[f64; 4]> = (0..sys.n).map(|i| packings.map(|p| p.0[i])).collect();
    let yl: Vec<[f64; 4]> = (0..sys.n).map(|i| packings.map(|p| p.1[i])).collect();
    for mode in [NeighborList::Exact, NeighborList::Published] {
        let (fx, fy, nb) = lane_forces::<4>(&sys, mode, &xl, &yl);
        let touching = |p: &Pair<4>, x: &[f64], y: &[f64]| {
            let (i, j) = (p.i as usize, p.j as usize);
            let (dx, dy) = (sys.boundary.wrap(x[i] - x[j]), y[i] - y[j]);
            (dx * dx + dy * dy).sqrt() < sys.pair_d(i, j)
        };
        for ys in [&lower, &upper] {
            let alone = nb.singles().iter().filter(|(p, _)| touching(p, &x, ys)).count();
            assert!(alone >= 3, "{mode:?}: {alone} touching pairs taken alone");
        }
        assert!(
            nb.singles().iter().all(|(p, _)| p.mask[0] == 0.0 && p.mask[2] == 0.0),
            "{mode:?}: lanes 0 and 2 list none"
        );
        for (a, b) in [(1, 3), (3, 1)] {
            let only = nb.singles().iter().filter(|(p, _)| p.mask[a] != 0.0 && p.mask[b] == 0.0).count();
            assert!(only > 0, "{mode:?}: lane {b} lists every pair lane {a} does");
        }
        for (l, (px, py)) in packings.into_iter().enumerate() {
            let (rx, ry) = sys.forces(px, py, ALL);
            let scale = rx.iter().chain(&ry).map(|f| f.abs()).fold(0.0, f64::max);
            let (gx, gy, _) = lane_forces::<1>(&sys, mode, &to_lanes(px), &to_lanes(py));
            for i in 0..sys.n {
                let err = (fx[i][l] - rx[i]).abs().max((fy[i][l] - ry[i]).abs());
                assert!(err < 1e-13 * scale, "{mode:?} lane {l} particle {i}: off by {err:e} of {scale:e}");
                assert_eq!(fx[i][l].to_bits(), gx[i][0].to_bits(), "{mode:?} lane {l}: depends on the other lanes");
                assert_eq!(fy[i][l].to_bits(), gy[i][0].to_bits(), "{mode:?} lane {l}: depends on the other lanes");
            }
        }
    }
}

#[test]
fn four_inverse_roots_together_are_within_a_few_ulp() {
    use crate::physics::effects::inverse_roots4;
    // Squared contact distances over many scales, and a deterministic spread.
    let mut worst = 0.0f64;
    let mut v = 0.37f64;
    for k in 0..20_000 {
        v = (v * 3.9 * (1.0 - v)).clamp(1e-3, 1.0 - 1e-3); // logistic map
        let scale = 10f64.powi(k % 9 - 4);
        let a = [v * scale, (1.0 - v) * scale, (0.5 + v) * scale, (2.0 - v) * scale];
        let inv = inverse_roots4(a);
        for (x, r) in a.iter().zip(inv) {
            let exact = 1.0 / x.sqrt();
            worst = worst.max(((r - exact) / exact).abs() / f64::EPSILON);
        }
    }
    eprintln!("worst error of inverse_roots4: {worst:.2} epsilon");
    assert!(worst <= 4.0, "worst error {worst} units of epsilon");
    assert!(worst > 0.0, "the shared division rounds differently from 1/sqrt somewhere");
}

#[test]
fn the_tether_skips_its_minimum_image_only_where_it_is_the_identity() {
    let (mut sys, x, y) = messy_system();
    assert!(sys.boundary.periodic_x);
    let (xl, yl) = (to_lanes::<4>(&x), to_lanes::<4>(&y));
    let nb = Neighbors::<4>::new(&sys, NeighborList::Exact, &xl, &yl);
    let b = sys.boundary;
    assert!(nb.tethers_image_free(&b, &LaneConstants::<4>::new(&sys)), "anchors 0.001 from the disks");
    // One anchor half a box away: its displacement needs the minimum image.
    let mut ax = sys.anchor_x.clone();
    ax[7] += 0.5 * b.lx;
    let ay = sys.anchor_y.clone();
    sys.set_anchors(&ax, &ay);
    let c = LaneConstants::<4>::new(&sys);
    assert!(!nb.tethers_image_free(&b, &c));
    // Without contacts no lists are kept, so nothing is known.
    let mut loose = sys.clone();
    loose.effects = loose.effects.without(Effect::Contact);
    let nb0 = Neighbors::<4>::new(&loose, NeighborList::Exact, &xl, &yl);
    sys.set_anchors(&x, &y);
    assert!(!nb0.tethers_image_free(&b, &LaneConstants::<4>::new(&sys)));
    // With and without the image, the tether force is the same where the
    // image is free, and not where it is not.
    let force = |sys: &System, wrap: bool| {
        let c = LaneConstants::<4>::new(sys);
        let zero = (Pack([0.0; 4]), Pack([0.0; 4]));
        let (fx, _) =
            particle_force::<4, Pack<4>, false, true>(&b, &c.particles[7], Pack(xl[7]), Pack(yl[7]), zero, wrap);
        fx.0[0]
    };
    let near: Vec<f64> = x.iter().map(|v| v - 0.003).collect();
    sys.set_anchors(&near, &y);
    assert!(force(&sys, true) != 0.0 && force(&sys, true) == force(&sys, false));
    let mut far = near.clone();
    far[7] += 0.5 * b.lx + 0.01;
    sys.set_anchors(&far, &y);
    assert!(force(&sys, true) != force(&sys, false));
}

/// A 16 x 14 stiffness-contrast packing, each lane distorted differently
/// (in lane 3 strongly enough for pairs apart on the lattice to touch), in
/// a periodic box and in a walled one.
#[test]
fn a_large_distorted_packing_finds_every_contact_the_all_pairs_sum_does() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for periodic in [true, false] {
        let mut scene = Scene::load("and-stiffness").unwrap().scene;
        scene.lattice.rows = 16;
        scene.lattice.columns = 14;
        scene.boundary.periodic_x = periodic;
        scene.ports.output = 15 * 14 + 7;
        let g = Genome::random(&scene, &mut rng);
        let sys = System::new(&scene, &g);
        let jitter = [0.0, 0.002, 0.01, 0.03];
        let packing: Vec<(Vec<f64>, Vec<f64>)> = jitter
            .iter()
            .map(|&a| {
                let x = sys.site_x.iter().map(|v| v + a * rng.random_range(-1.0..1.0)).collect();
                let y = sys.site_y.iter().map(|v| v + a * rng.random_range(-1.0..1.0)).collect();
                (x, y)
            })
            .collect();
        let xl: Vec<[f64; 4]> = (0..sys.n).map(|i| std::array::from_fn(|l| packing[l].0[i])).collect();
        let yl: Vec<[f64; 4]> = (0..sys.n).map(|i| std::array::from_fn(|l| packing[l].1[i])).collect();
        let (fx, fy, nb) = lane_forces::<4>(&sys, NeighborList::Exact, &xl, &yl);
        assert!(nb.singles().iter().any(|(p, _)| p.mask[3] != 0.0), "lane 3 lists pairs apart on the lattice");
        for (l, (px, py)) in packing.iter().enumerate() {
            let (rx, ry) = sys.forces(px, py, ALL);
            let scale = rx.iter().chain(&ry).map(|f| f.abs()).fold(0.0, f64::max);
            for i in 0..sys.n {
                let err = (fx[i][l] - rx[i]).abs().max((fy[i][l] - ry[i]).abs());
                assert!(err < 1e-13 * scale, "periodic {periodic}, lane {l}, particle {i}: off by {err:e}");
            }
        }
    }
}

#[test]
fn the_stability_bounds_bracket_the_largest_eigenfrequency() {
    use crate::physics::modes::{max_frequency_lower, max_frequency_upper};
    let (mut sys, x, y) = messy_system();
    // Unequal masses, so that the weighting matters.
    for (i, m) in sys.mass.iter_mut().enumerate() {
        *m = 1.0 + 9.0 * (i % 3 == 0) as u8 as f64;
    }
    let k = sys.hessian(&x, &y, ALL);
    let n2 = 2 * sys.n;
    let w = nalgebra::DMatrix::from_fn(n2, n2, |a, b| k[(a, b)] / (sys.mass[a / 2] * sys.mass[b / 2]).sqrt());
    let gershgorin = (0..n2).map(|a| (0..n2).map(|b| w[(a, b)].abs()).sum::<f64>()).fold(0.0, f64::max).sqrt();
    let exact = nalgebra::SymmetricEigen::new(w).eigenvalues.iter().fold(0.0f64, |m, l| m.max(l.abs())).sqrt();
    let (upper, lower) = (max_frequency_upper(&sys, &x, &y, ALL), max_frequency_lower(&sys, &x, &y, ALL));
    assert!((upper - gershgorin).abs() < 1e-12 * gershgorin, "Gershgorin from blocks {upper}, dense {gershgorin}");
    assert!(lower <= exact * (1.0 + 1e-12) && exact <= upper, "{lower} <= {exact} <= {upper}");
    assert!(lower > 0.99 * exact, "the power iteration reaches {lower} of {exact}");
}

#[test]
fn the_crossing_excess_is_the_trapezoids_error_over_a_kinked_step() {
    // A depth linear in time over a step of length 1, of either sign at
    // either end: the trapezoid's value less the integral of its positive
    // part (by the midpoint rule on a fine grid), against e/2.
    let positive = |d0: f64, d1: f64| {
        let n = 200_000;
        (0..n).map(|k| (d0 + (d1 - d0) * (k as f64 + 0.5) / n as f64).max(0.0)).sum::<f64>() / n as f64
    };
    for (d0, d1) in [(-1.0, 1.0), (0.3, -0.7), (-2e-3, 5e-4), (4.0, -1e-3), (-0.2, 3.0)] {
        let (e, de0, de1) = crate::physics::effects::crossing_excess(d0, d1).expect("a sign change");
        let over = 0.5 * (f64::max(d0, 0.0) + f64::max(d1, 0.0)) - positive(d0, d1);
        let scale = f64::max(d0.abs(), d1.abs());
        assert!((over - 0.5 * e).abs() < 1e-9 * scale, "({d0}, {d1}): excess {e}, trapezoid over by {over}");
        // Its derivatives, by central differences.
        let h = 1e-6 * scale;
        let at = |a: f64, b: f64| crate::physics::effects::crossing_excess(a, b).unwrap().0;
        let fd0 = (at(d0 + h, d1) - at(d0 - h, d1)) / (2.0 * h);
        let fd1 = (at(d0, d1 + h) - at(d0, d1 - h)) / (2.0 * h);
        assert!((fd0 - de0).abs() < 1e-6 && (fd1 - de1).abs() < 1e-6, "({d0}, {d1}): {de0} {de1} vs {fd0} {fd1}");
    }
    // No sign change, no excess: the trapezoid is exact to second order.
    assert_eq!(crate::physics::effects::crossing_excess(0.2, 0.1), None);
    assert_eq!(crate::physics::effects::crossing_excess(-0.2, -0.1), None);
    assert_eq!(crate::physics::effects::crossing_excess(0.0, -0.1), None);
}
