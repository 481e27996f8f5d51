//! Physics against independent expectations: analytic oscillators, linear
//! response, and agreement between runs of one, four and precomputed lanes.

use grainlogic::physics::dynamics::{self, RunConfig};
use grainlogic::physics::system::System;
use grainlogic::scene::{Direction, NeighborList, Scheme};
use grainlogic::{Evaluator, Genome, Options, Scene};
use nalgebra::{Complex, DMatrix, DVector};
fn run_config(dt: f64, steps: usize, scheme: Scheme) -> RunConfig {
    RunConfig {
        dt,
        steps,
        scheme,
        neighbor_list: NeighborList::Exact,
        waveform: grainlogic::physics::dynamics::Waveform::single(7.0),
        driven: vec![0, 1],
        output: 2,
        more_outputs: Vec::new(),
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
    scene.ports.inputs = vec![0, 1];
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
    let k = sys.hessian(&e.relaxed.x, &e.relaxed.y, sys.dynamic_effects());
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
        let bits: Vec<bool> = (0..2).map(|k| case.driven(k)).collect();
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
        let simulated = e.gains[case];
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
    (cfg.driven, cfg.output) = (ev.scene().ports.driven(), ev.scene().ports.output);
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
    cfg.drive = Some(dynamics::drive_table(&cfg.waveform, cfg.dt, cfg.steps));
    let tabled = dynamics::run::<4>(&sys, &x0, &y0, &cfg, amps, labels, None).unwrap();
    for (a, b) in plain.lanes.iter().zip(&tabled.lanes) {
        assert!(a.output.iter().zip(&b.output).all(|(u, v)| u.to_bits() == v.to_bits()));
    }
    assert_eq!(plain.final_states, tabled.final_states);
    // And the run reads the table: a table of another drive moves the disks
    // differently.
    cfg.drive = Some(dynamics::drive_table(&dynamics::Waveform::single(cfg.waveform.omega() * 1.5), cfg.dt, cfg.steps));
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
