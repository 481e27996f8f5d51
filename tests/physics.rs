//! Physics against independent expectations: finite differences, analytic
//! oscillators, linear response, and agreement between the force loops.

use grainlogic::dynamics::{self, RunConfig};
use grainlogic::kernel::{conservative_forces, to_lanes, LaneConstants, Neighbors};
use grainlogic::scene::{Direction, EffectName, NeighborList, Scheme};
use grainlogic::system::System;
use grainlogic::{Evaluator, Genome, Options, Scene};
use nalgebra::{Complex, DMatrix, DVector};

const ALL: [EffectName; 3] = [EffectName::Contact, EffectName::Walls, EffectName::Tether];

/// A tethered stiffness-contrast system with a disordered, overlapping
/// configuration: every effect is active somewhere.
fn messy_system() -> (System, Vec<f64>, Vec<f64>) {
    let mut scene = Scene::load("and-stiffness").unwrap().scene;
    scene.effects.tether = Some(grainlogic::scene::Tether { k: 1.3 });
    let g = Genome::parse("101100111000101011110000111010", &scene).unwrap();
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
    let (sys, x, y) = messy_system();
    let h = 1e-7;
    for which in [[EffectName::Contact].as_slice(), &[EffectName::Walls], &[EffectName::Tether], &ALL] {
        let (fx, fy) = sys.forces(&x, &y, which);
        let scale = fx.iter().chain(&fy).map(|f| f.abs()).fold(0.0, f64::max);
        assert!(scale > 1e-3, "{which:?}: the configuration must exercise the effect");
        for i in 0..sys.n {
            for (dim, f) in [(0, fx[i]), (1, fy[i])] {
                let ((xp, yp), (xm, ym)) = (moved(&x, &y, i, dim, h), moved(&x, &y, i, dim, -h));
                let grad = (sys.energy(&xp, &yp, which) - sys.energy(&xm, &ym, which)) / (2.0 * h);
                assert!((f + grad).abs() < 1e-6 * scale, "{which:?} particle {i} dim {dim}: F = {f}, -dV = {}", -grad);
            }
        }
    }
}

#[test]
fn every_effect_hessian_is_the_force_jacobian() {
    let (sys, x, y) = messy_system();
    let h = 1e-7;
    for which in [[EffectName::Contact].as_slice(), &[EffectName::Walls], &[EffectName::Tether], &ALL] {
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
    let (rx, ry) = sys.forces(&x, &y, &ALL);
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
        let touching = |p: &grainlogic::kernel::Pair<4>, x: &[f64], y: &[f64]| {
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
            let (rx, ry) = sys.forces(px, py, &ALL);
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

fn run_config(dt: f64, steps: usize, scheme: Scheme) -> RunConfig {
    RunConfig {
        dt,
        steps,
        scheme,
        neighbor_list: NeighborList::Exact,
        omega: 7.0,
        inputs: [0, 1],
        output: 2,
        direction: Direction::X,
        initial_velocity: None,
        drive: None,
    }
}

/// Three far-apart disks (no contacts, no walls), each tethered.
fn tethered_trio(kt: f64, damping: Option<f64>) -> System {
    let mut scene = Scene::default();
    scene.lattice.rows = 1;
    scene.lattice.columns = 3;
    scene.lattice.compression = 0.0;
    scene.lattice.spacing = 1.0;
    scene.effects.contact = false;
    scene.effects.walls = false;
    scene.effects.tether = Some(grainlogic::scene::Tether { k: kt });
    scene.effects.damping = damping.map(|b| grainlogic::scene::Damping { b });
    scene.ports.inputs = [0, 1];
    scene.ports.output = 2;
    let g = Genome::parse("001", &scene).unwrap();
    let mut sys = System::new(&scene, &g);
    let (ax, ay) = (sys.site_x.clone(), sys.site_y.clone());
    sys.set_anchors(&ax, &ay);
    sys
}

#[test]
fn a_tethered_disk_oscillates_at_its_analytic_frequency() {
    let kt = 1.0;
    let sys = tethered_trio(kt, None);
    let (m, r) = (sys.mass[2], sys.radius[2]);
    assert_eq!(m, 10.0);
    let w = (kt / (m * r * r)).sqrt();
    let period = 2.0 * std::f64::consts::PI / w;
    let dt = period / 400.0;
    let steps = 400 * 20;
    let (mut x0, y0) = (sys.site_x.clone(), sys.site_y.clone());
    x0[2] += 1e-3;
    for scheme in [Scheme::Paper, Scheme::SecondOrder] {
        let r = dynamics::run::<1>(&sys, &x0, &y0, &run_config(dt, steps, scheme), [[0.0, 0.0]], ["--"], None).unwrap();
        let u: Vec<f64> = r.lanes[0].output.iter().map(|v| v - sys.site_x[2]).collect();
        // Upward zero crossings, linearly interpolated.
        let crossings: Vec<f64> = (1..u.len())
            .filter(|&n| u[n - 1] < 0.0 && u[n] >= 0.0)
            .map(|n| (n as f64 - 1.0 + u[n - 1] / (u[n - 1] - u[n])) * dt)
            .collect();
        assert!(crossings.len() >= 18);
        let measured = (crossings.last().unwrap() - crossings[0]) / (crossings.len() - 1) as f64;
        let rel = (measured - period).abs() / period;
        // Verlet's phase error at w dt = 2 pi/400 is (w dt)^2/24 = 1e-5.
        assert!(rel < 3e-5, "{scheme:?}: period {measured} vs {period} ({rel:.2e})");
        let amp = u.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!((amp - 1e-3).abs() < 1e-6, "undamped amplitude is kept: {amp}");
    }
}

/// Largest deviation of a damped tethered disk from the analytic solution,
/// with `per_period` steps per period over 10 periods.
fn damped_error(scheme: Scheme, per_period: usize) -> f64 {
    let (kt, b) = (1.0, 0.4);
    let sys = tethered_trio(kt, Some(b));
    let (m, r) = (sys.mass[2], sys.radius[2]);
    let w0 = (kt / (m * r * r)).sqrt();
    let gamma = b / (2.0 * m);
    let wd = (w0 * w0 - gamma * gamma).sqrt();
    let dt = 2.0 * std::f64::consts::PI / wd / per_period as f64;
    let (mut x0, y0) = (sys.site_x.clone(), sys.site_y.clone());
    x0[2] += 1e-3;
    let res = dynamics::run::<1>(&sys, &x0, &y0, &run_config(dt, per_period * 10, scheme), [[0.0, 0.0]], ["--"], None)
        .unwrap();
    // Analytic: u = A e^{-gamma t} (cos wd t + gamma/wd sin wd t). Sample n
    // is taken after the drift of step n, at t = (n + 1) dt.
    res.lanes[0]
        .output
        .iter()
        .enumerate()
        .map(|(n, v)| {
            let t = (n + 1) as f64 * dt;
            let exact = 1e-3 * (-gamma * t).exp() * ((wd * t).cos() + gamma / wd * (wd * t).sin());
            (v - sys.site_x[2] - exact).abs()
        })
        .fold(0.0, f64::max)
}

#[test]
fn a_damped_tethered_disk_follows_the_analytic_solution_at_each_schemes_order() {
    let (coarse, fine) = (damped_error(Scheme::SecondOrder, 400), damped_error(Scheme::SecondOrder, 800));
    assert!(fine < 1e-7, "second order: deviation {fine:.2e} of an amplitude 1e-3");
    let order = (coarse / fine).log2();
    assert!((order - 2.0).abs() < 0.2, "second-order scheme converges at order {order:.2}");
    let (coarse, fine) = (damped_error(Scheme::Paper, 400), damped_error(Scheme::Paper, 800));
    let order = (coarse / fine).log2();
    assert!((order - 1.0).abs() < 0.2, "the paper's lagged damping converges at order {order:.2}");
}

#[test]
fn small_drive_gains_match_the_linear_response_of_the_hessian() {
    // Unit masses decay fast (B/2m = 0.5), so a modest run reaches steady state.
    let loaded = Scene::load("and-stiffness").unwrap();
    let mut scene = loaded.scene.clone();
    scene.integration.neighbor_list = NeighborList::Exact;
    scene.integration.scheme = Scheme::SecondOrder;
    scene.integration.steps = 40_000;
    scene.drive.amplitude = 1e-7;
    scene.measurement.estimator = grainlogic::scene::Estimator::LockIn;
    let text = scene.to_toml();
    let ev = Evaluator::new(grainlogic::LoadedScene {
        scene: scene.clone(),
        source: text,
        preset: None,
        origin: "test".into(),
    });
    let g = ev.genome("101010010001010100010110001000").unwrap();
    let e = ev.evaluate(&g, Options::default()).unwrap();

    let mut sys = System::new(&scene, &g);
    sys.set_anchors(&e.relaxed.x, &e.relaxed.y);
    let k = sys.hessian(&e.relaxed.x, &e.relaxed.y, &sys.dynamic_effects());
    let (w, b) = (scene.drive.omega, 1.0);
    let n2 = 2 * sys.n;
    let driven = [2 * scene.ports.inputs[0], 2 * scene.ports.inputs[1]];
    let free: Vec<usize> =
        (0..n2).filter(|d| !driven.contains(d) && *d != driven[0] + 1 && *d != driven[1] + 1).collect();
    let dyn_m = DMatrix::<Complex<f64>>::from_fn(free.len(), free.len(), |a, c| {
        let (p, q) = (free[a], free[c]);
        let diag = if p == q { Complex::new(-w * w * sys.mass[p / 2], w * b) } else { Complex::new(0.0, 0.0) };
        Complex::new(k[(p, q)], 0.0) + diag
    });
    let lu = dyn_m.lu();
    let out = free.iter().position(|&d| d == 2 * scene.ports.output).unwrap();
    for case in grainlogic::scene::Case::ALL {
        let bits = case.bits();
        let rhs = DVector::<Complex<f64>>::from_fn(free.len(), |a, _| {
            let mut s = 0.0;
            for (kk, &d) in driven.iter().enumerate() {
                if bits[kk] {
                    s -= k[(free[a], d)];
                }
            }
            Complex::new(s, 0.0)
        });
        let u = lu.solve(&rhs).unwrap();
        let linear = u[out].norm() / bits.iter().filter(|&&on| on).count() as f64;
        let simulated = e.gains[case.gain_key()];
        let rel = (simulated - linear).abs() / linear;
        assert!(rel < 1e-4, "{}: simulated {simulated} vs linear {linear} ({rel:.2e})", case.gain_key());
    }
}

/// A preset's example genome at its relaxed packing, and a paper-scheme run
/// of `steps` from there that drives the preset's ports.
fn example_run(preset: &str, steps: usize) -> (System, Vec<f64>, Vec<f64>, RunConfig) {
    let ev = Evaluator::new(Scene::load(preset).unwrap());
    let g = Genome::example(ev.scene());
    let e = ev.evaluate(&g, Options::default()).unwrap();
    let mut sys = System::new(ev.scene(), &g);
    sys.set_anchors(&e.relaxed.x, &e.relaxed.y);
    let mut cfg = run_config(e.dt, steps, Scheme::Paper);
    (cfg.inputs, cfg.output) = (ev.scene().ports.inputs, ev.scene().ports.output);
    (sys, e.relaxed.x, e.relaxed.y, cfg)
}

#[test]
fn a_precomputed_drive_table_changes_nothing() {
    // The evaluator hands runs a table of the drive; the run computes the
    // same sines itself without one. Both must integrate the same bits.
    let (sys, x0, y0, mut cfg) = example_run("and-stiffness", 2000);
    let amps = [[0.01, 0.01], [0.01, 0.0], [0.0, 0.01], [0.01, 0.01]];
    let labels = ["11", "10", "01", "11"];
    let plain = dynamics::run::<4>(&sys, &x0, &y0, &cfg, amps, labels, None).unwrap();
    cfg.drive = Some(dynamics::drive_table(cfg.omega, cfg.dt, cfg.steps));
    let tabled = dynamics::run::<4>(&sys, &x0, &y0, &cfg, amps, labels, None).unwrap();
    for (a, b) in plain.lanes.iter().zip(&tabled.lanes) {
        assert!(a.output.iter().zip(&b.output).all(|(u, v)| u.to_bits() == v.to_bits()));
    }
    assert_eq!(plain.final_state, tabled.final_state);
    // And the run reads the table: a table of another drive moves the disks
    // differently.
    cfg.drive = Some(dynamics::drive_table(cfg.omega * 1.5, cfg.dt, cfg.steps));
    let other = dynamics::run::<4>(&sys, &x0, &y0, &cfg, amps, labels, None).unwrap();
    assert_ne!(other.lanes[0].output, plain.lanes[0].output);
}

#[test]
fn four_lanes_and_one_lane_integrate_identically() {
    let (sys, x0, y0, cfg) = example_run("and-mass", 3000);
    let amps = [[0.01, 0.01], [0.01, 0.0], [0.0, 0.01], [0.01, 0.01]];
    let four = dynamics::run::<4>(&sys, &x0, &y0, &cfg, amps, ["11", "10", "01", "11"], None).unwrap();
    for (l, amp) in amps.iter().enumerate().take(3) {
        let one = dynamics::run::<1>(&sys, &x0, &y0, &cfg, [*amp], ["x"], None).unwrap();
        assert!(
            one.lanes[0].output.iter().zip(&four.lanes[l].output).all(|(a, b)| a.to_bits() == b.to_bits()),
            "lane {l}"
        );
    }
}

#[test]
fn a_lane_at_rest_stays_put_rebuilds_nothing_and_changes_no_other_lane() {
    // Three cases of a tethered mass packing, whose disks move far enough
    // to rebuild their lists, with the fourth lane at rest.
    let (sys, x0, y0, cfg) = example_run("and-mass", 3000);
    let amps = [[0.01, 0.01], [0.01, 0.0], [0.0, 0.01], [0.0, 0.0]];
    let four = dynamics::run::<4>(&sys, &x0, &y0, &cfg, amps, ["11", "10", "01", "00"], None).unwrap();
    let mut builds = 0;
    for (l, amp) in amps.iter().enumerate().take(3) {
        let one = dynamics::run::<1>(&sys, &x0, &y0, &cfg, [*amp], ["x"], None).unwrap();
        builds += one.list_builds;
        assert!(
            one.lanes[0].output.iter().zip(&four.lanes[l].output).all(|(a, b)| a.to_bits() == b.to_bits()),
            "lane {l}"
        );
    }
    // The lane at rest is built once, with the others, and never again.
    assert!(builds > 3, "the driven lanes rebuild their lists ({builds} builds)");
    assert_eq!(four.list_builds, builds + 1);
    let rest = x0[cfg.output];
    let drift = four.lanes[3].output.iter().map(|o| (o - rest).abs()).fold(0.0, f64::max);
    assert!(drift < 1e-9 * sys.diameter, "the output at rest moves by {drift:e}");
}

#[test]
fn four_inverse_roots_together_are_within_a_few_ulp() {
    use grainlogic::system::effects::inverse_roots4;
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
    loose.effects.contact = false;
    let nb0 = Neighbors::<4>::new(&loose, NeighborList::Exact, &xl, &yl);
    sys.set_anchors(&x, &y);
    assert!(!nb0.tethers_image_free(&b, &LaneConstants::<4>::new(&sys)));
    // With and without the image, the tether force is the same where the
    // image is free, and not where it is not.
    let force = |sys: &System, wrap: bool| {
        use grainlogic::simd::Pack;
        let c = LaneConstants::<4>::new(sys);
        let zero = (Pack([0.0; 4]), Pack([0.0; 4]));
        let (fx, _) = grainlogic::kernel::particle_force::<4, Pack<4>, false, true>(
            &b,
            &c.particles[7],
            Pack(xl[7]),
            Pack(yl[7]),
            zero,
            wrap,
        );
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
