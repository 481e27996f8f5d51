//! Numerically hard cases: extreme contrasts, long energy-conserving runs,
//! large drives, difficult relaxations, degenerate modes, zero
//! denominators, chaotic responses, and the work a scene does not call for.

mod common;

use common::Scratch;
use grainlogic::physics::dynamics::{self, RunConfig};
use grainlogic::physics::system::System;
use grainlogic::scene::{Contrast, Direction, Effect, EffectSet, NeighborList, Scheme, TimeStep};
use grainlogic::{Evaluator, Genome, LoadedScene, Options, Scene};

fn loaded(scene: Scene) -> LoadedScene {
    let source = scene.to_toml();
    LoadedScene { scene, source, preset: None, origin: "test".into() }
}

fn extreme(contrast: Contrast) -> Scene {
    let mut s = Scene::load(if contrast == Contrast::Mass { "and-mass" } else { "and-stiffness" }).unwrap().scene;
    s.material.values = [1.0, 1000.0];
    s.integration.neighbor_list = NeighborList::Exact;
    s.integration.steps = 40_000;
    s.measurement.estimator = grainlogic::scene::Estimator::LockIn;
    s
}

#[test]
fn ratio_1000_runs_stay_finite_and_converge_with_an_automatic_step() {
    for contrast in [Contrast::Stiffness, Contrast::Mass] {
        let mut s = extreme(contrast);
        s.integration.dt = TimeStep::Auto;
        s.integration.scheme = Scheme::SecondOrder;
        // A gentle drive: the comparison is of numerics, not of a chaotic
        // response to contacts opening (see the twin test for that).
        if contrast == Contrast::Stiffness {
            s.drive.amplitude = 0.001;
        }
        let g = "101100111000101011110000111010";
        let ev = Evaluator::new(loaded(s.clone()));
        let a = ev.evaluate(&ev.genome(g).unwrap(), Options::default()).unwrap();
        assert!(a.gains.values().all(|v| v.is_finite() && v > 0.0), "{contrast:?}: {:?}", a.gains);
        for x in a.extremes.values() {
            assert!(x.max_overlap < 0.5 && x.min_wall_gap > 0.0, "{contrast:?}: bounded motion {x:?}");
        }
        // Half the step, the same simulated time: the gains agree.
        s.integration.auto_safety /= 2.0;
        s.integration.steps *= 2;
        let ev = Evaluator::new(loaded(s));
        let b = ev.evaluate(&ev.genome(g).unwrap(), Options::default()).unwrap();
        assert!((b.dt - a.dt / 2.0).abs() < 1e-15);
        for (k, v) in a.gains.iter() {
            let rel = (b.gains[k] - v).abs() / v;
            assert!(rel < 1e-3, "{contrast:?} {k:?}: {v} vs {} at half the step ({rel:.2e})", b.gains[k]);
        }
    }
}

#[test]
fn a_step_beyond_the_stability_limit_is_refused_clearly() {
    let mut s = extreme(Contrast::Stiffness);
    s.integration.dt = TimeStep::Fraction(0.5);
    let ev = Evaluator::new(loaded(s));
    let g = ev.genome("111111111111111111111111111111").unwrap();
    let err = ev.evaluate(&g, Options::default()).unwrap_err().to_string();
    assert!(err.contains("time step") && err.contains("stability limit"), "{err}");
    // The command line: a non-zero exit, the step and the limit, no NaN.
    let dir = Scratch::new("hard-unstable");
    let mut s = extreme(Contrast::Stiffness);
    s.integration.dt = TimeStep::Fraction(0.5);
    let f = dir.write("unstable.toml", &s.to_toml());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_grainlogic"))
        .args(["evaluate", "--genome", "111111111111111111111111111111", "--scene"])
        .arg(&f)
        .output()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(
        !out.status.success() && text.contains("stability limit") && !text.contains("NaN") && !text.contains("inf"),
        "{text}"
    );
}

#[test]
fn without_drive_or_damping_energy_stays_in_a_band_without_drift() {
    let mut s = Scene::load("and-stiffness").unwrap().scene;
    s.effects.damping = None;
    s.integration.neighbor_list = NeighborList::Exact;
    let g = Genome::parse("101010010001010100010110001000", &s).unwrap();
    let ev = Evaluator::new(loaded(s.clone()));
    let relaxed = ev.evaluate(&g, Options::default()).unwrap().relaxed;
    let sys = System::new(&s, &g);
    let inputs = s.ports.inputs.clone();
    // A small random velocity on the free disks (the inputs are held still).
    let mut state = 12345u64;
    let mut rnd = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let (mut vx, mut vy) = (vec![0.0; sys.n], vec![0.0; sys.n]);
    for i in 0..sys.n {
        if !inputs.contains(&i) {
            vx[i] = 0.02 * rnd();
            vy[i] = 0.02 * rnd();
        }
    }
    let dt = sys.diameter / 40.0;
    let energy = |x: &[f64], y: &[f64], vx: &[f64], vy: &[f64]| {
        let free: Vec<f64> = (0..sys.n).map(|i| if inputs.contains(&i) { 0.0 } else { 1.0 }).collect();
        let ke: f64 = (0..sys.n).map(|i| free[i] * 0.5 * sys.mass[i] * (vx[i] * vx[i] + vy[i] * vy[i])).sum();
        ke + sys.energy(x, y, EffectSet::of(&[Effect::Contact, Effect::Walls]))
    };
    let e0 = energy(&relaxed.x, &relaxed.y, &vx, &vy);
    let mut band = Vec::new();
    for steps in [1_000usize, 10_000, 100_000, 1_000_000] {
        let cfg = RunConfig {
            dt,
            steps,
            scheme: Scheme::Paper,
            neighbor_list: NeighborList::Exact,
            waveform: grainlogic::physics::dynamics::Waveform::single(7.0),
            driven: inputs.clone(),
            output: s.ports.output,
            more_outputs: Vec::new(),
            direction: Direction::X,
            initial_velocity: Some((vx.clone(), vy.clone())),
            drive: None,
        };
        let r = dynamics::run::<1>(&sys, &relaxed.x, &relaxed.y, &cfg, [[0.0, 0.0]], ["none"], None).unwrap();
        let [x, y, u, w] = &r.final_states[0];
        band.push((energy(x, y, u, w) - e0) / e0);
    }
    // Velocity Verlet: bounded O(dt^2) fluctuation, no secular drift.
    let worst = band.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    assert!(worst < 1e-3, "relative energy error {band:?}");
    assert!(band[3].abs() < 3.0 * band[0].abs().max(band[1].abs()).max(1e-6), "no drift over 10^6 steps: {band:?}");
}

#[test]
fn a_disk_sent_from_the_interior_bounces_off_the_wall() {
    // A dilute lattice (D < d0/2): disk 7 of the second row falls freely
    // through the gap of the bottom row, meets the bottom wall and, without
    // damping, comes back up at the speed it came with. The run skips the
    // wall force of disks the lists keep away from the walls; this disk starts
    // far from them, so the lists must notice it coming.
    let mut s = Scene::load("and-stiffness").unwrap().scene;
    s.lattice.compression = -0.7;
    s.effects.damping = None;
    s.integration.neighbor_list = NeighborList::Exact;
    let g = Genome::parse("000000000000000000000000000000", &s).unwrap();
    let sys = System::new(&s, &g);
    assert!(sys.diameter < 0.5 * s.lattice.spacing, "dilute: D = {}", sys.diameter);
    let (x0, y0) = (sys.site_x.clone(), sys.site_y.clone());
    let v0 = 0.5;
    let vx = vec![0.0; sys.n];
    let mut vy = vec![0.0; sys.n];
    vy[7] = -v0;
    // Down to the wall and back up past where it started.
    let (dt, fall) = (sys.diameter / 40.0, (y0[7] - sys.radius[7]) / v0);
    let cfg = RunConfig {
        dt,
        steps: (3.0 * fall / dt) as usize,
        scheme: Scheme::Paper,
        neighbor_list: NeighborList::Exact,
        waveform: grainlogic::physics::dynamics::Waveform::single(7.0),
        driven: s.ports.inputs.clone(),
        output: 7,
        more_outputs: Vec::new(),
        direction: Direction::Y,
        initial_velocity: Some((vx, vy)),
        drive: None,
    };
    let r = dynamics::run::<1>(&sys, &x0, &y0, &cfg, [[0.0, 0.0]], ["none"], None).unwrap();
    let [x, y, u, w] = &r.final_states[0];
    let lowest = r.lanes[0].output.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    assert!(lowest > 0.0 && lowest < sys.radius[7], "it touched the wall and stayed in the box: lowest y {lowest}");
    assert!(
        (w[7] - v0).abs() < 1e-3 * v0 && u[7].abs() < 1e-9,
        "it comes back at the speed it came with: ({}, {})",
        u[7],
        w[7]
    );
    assert!(y[7] > y0[7] && x[7] == x0[7], "and rises past its start: ({}, {})", x[7], y[7]);
    assert!(r.list_builds > 5, "the lists followed it: {} builds", r.list_builds);
    // Nothing else moved.
    for i in (0..sys.n).filter(|&i| i != 7) {
        assert!(x[i] == x0[i] && y[i] == y0[i], "disk {i} moved");
    }
}

#[test]
fn a_large_drive_keeps_disks_apart_and_says_who_crossed_a_wall() {
    let mut s = Scene::load("and-mass").unwrap().scene;
    s.drive.amplitude = 0.05;
    let ev = Evaluator::new(loaded(s.clone()));
    let e = ev.evaluate(&ev.genome("010101111111000110101110111110").unwrap(), Options::default()).unwrap();
    assert!(e.gains.values().all(|g| g.is_finite()));
    let text = grainlogic::output::text::evaluation(&e);
    for (case, x) in &e.extremes {
        // Contacts open and close. The driven inputs are moved kinematically
        // half a diameter into their neighbours, so overlaps can be deep, but
        // centres never pass through each other.
        assert!(x.max_overlap > 0.0 && x.max_overlap < 1.0, "case {case}: {x:?}");
        assert!(x.max_overlap_pair[0] != x.max_overlap_pair[1]);
        // The soft walls can be pushed through; then the report says which disk, when, in which case.
        if x.min_wall_gap < 0.0 {
            let line =
                format!("disk {} crossed a wall by step {} in case {case}", x.min_wall_gap_disk, x.min_wall_gap_step);
            assert!(text.contains(&line), "the report should say {line:?}:\n{text}");
        }
        assert!(x.min_wall_gap > -1.0, "case {case}: a disk centre went a whole radius through a wall");
    }
    assert!(e.extremes.values().any(|x| x.min_wall_gap < 0.0), "this drive is known to push a disk through a wall");
}

#[test]
fn fire_on_a_strongly_mixed_packing_converges_or_reports() {
    let mut s = extreme(Contrast::Stiffness);
    s.relaxation.max_steps = 200_000;
    s.integration.dt = TimeStep::Auto;
    let ev = Evaluator::new(loaded(s.clone()));
    for g in ["101010101010101010101010101010", "110011001100110011001100110011"] {
        let e = ev.evaluate(&ev.genome(g).unwrap(), Options::default()).unwrap();
        let r = &e.relaxation;
        assert!(r.residual.is_finite() && r.steps > 0);
        assert!(r.converged == (r.residual < 1e-11), "{g}: {r:?}");
    }
    // Rattlers: without compression no disk is pressed, yet relaxation ends at once.
    s.lattice.compression = 0.0;
    let ev = Evaluator::new(loaded(s));
    let e = ev.evaluate(&ev.genome("101010101010101010101010101010").unwrap(), Options::default()).unwrap();
    assert!(e.relaxation.converged, "{:?}", e.relaxation);
}

#[test]
fn packings_relaxed_together_each_take_their_own_steps_bit_for_bit() {
    use grainlogic::physics::relax::{relax, relax_together};
    use grainlogic::scene::RelaxMethod;
    // Three genomes that relax in different numbers of steps, in four lanes
    // (one twice): lanes stop at their own convergence, at a cap between
    // their step counts, or when a step too large makes them diverge.
    let genomes =
        ["101010010001010100010110001000", "000000000000000000000000000000", "111000111000111000111000111000"];
    let bits = |v: &[f64]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
    for (method, cap) in [(RelaxMethod::Fire, 400), (RelaxMethod::SteepestDescent, 1000)] {
        let mut scene = Scene::load("and-stiffness").unwrap().scene;
        scene.relaxation.method = method;
        for (max_steps, contrast) in [(100_000, 10.0), (cap, 10.0), (100_000, 1000.0)] {
            scene.material.values = [1.0, contrast];
            scene.relaxation.max_steps = max_steps;
            let systems: Vec<System> =
                genomes.iter().map(|g| System::new(&scene, &Genome::parse(g, &scene).unwrap())).collect();
            let (k, list) = (System::min_pair_k(&scene), scene.integration.neighbor_list);
            let lanes = [&systems[0], &systems[1], &systems[2], &systems[0]];
            let together = relax_together(lanes, &scene.relaxation, k, list).unwrap();
            let what = format!("{method:?}, contrast {contrast}, at most {max_steps} steps");
            let steps: Vec<usize> = together.iter().map(|r| r.steps).collect();
            let converged: Vec<bool> = together.iter().map(|r| r.converged).collect();
            let finite: Vec<bool> = together.iter().map(|r| r.residual.is_finite()).collect();
            match (max_steps, contrast) {
                (100_000, 10.0) => assert!(steps[1] < steps[2] && steps[2] < steps[0] && !converged.contains(&false)),
                (_, 10.0) => assert_eq!(converged, [false, true, false, false], "{what}: {steps:?}"),
                _ if method == RelaxMethod::Fire => assert_eq!(finite, [true; 4], "{what}"),
                // Steepest descent's fixed step is unstable on the stiffest
                // contacts: the mixed packings diverge, and stop there.
                _ => assert!(finite == [false, true, false, false] && steps[0] < max_steps, "{what}: {steps:?}"),
            }
            for (l, (sys, r)) in lanes.iter().zip(&together).enumerate() {
                let alone = relax(sys, &scene.relaxation, k, list);
                let what = format!("{what}, lane {l}: {r:?} alone {alone:?}");
                assert_eq!((r.steps, r.converged), (alone.steps, alone.converged), "{what}");
                assert_eq!(r.residual.to_bits(), alone.residual.to_bits(), "{what}");
                assert!(bits(&r.x) == bits(&alone.x) && bits(&r.y) == bits(&alone.y), "{what}");
            }
        }
    }
    // Systems with other particles cannot share a run.
    let a = Scene::load("and-stiffness").unwrap().scene;
    let mut b = a.clone();
    b.lattice.compression *= 2.0;
    let g = Genome::parse(genomes[0], &a).unwrap();
    let (sa, sb) = (System::new(&a, &g), System::new(&b, &g));
    let (k, list) = (System::min_pair_k(&a), a.integration.neighbor_list);
    assert!(relax_together([&sa, &sb], &a.relaxation, k, list).is_none());
}

#[test]
fn a_diverging_relaxation_is_reported_as_such_alone_and_in_a_batch() {
    let mut s = Scene::load("and-stiffness").unwrap().scene;
    s.material.values = [1.0, 1000.0];
    s.relaxation.method = grainlogic::scene::RelaxMethod::SteepestDescent;
    let ev = Evaluator::new(loaded(s));
    let genomes: Vec<Genome> = ["101010010001010100010110001000", "000000000000000000000000000000"]
        .iter()
        .map(|g| ev.genome(g).unwrap())
        .collect();
    let alone = ev.evaluate(&genomes[0], Options::default()).unwrap_err().to_string();
    assert!(alone.starts_with("numerical failure in relaxation (steepest-descent)"), "{alone}");
    assert!(alone.contains("(relaxation.sd_step = 0.0025)"), "{alone}");
    let together = ev.evaluate_many(&genomes);
    assert_eq!(together[0].as_ref().unwrap_err().to_string(), alone);
    assert!(together[1].as_ref().is_ok_and(|e| e.relaxation.converged), "the uniform packing is unaffected");
}

#[test]
fn degenerate_modes_of_a_ring_are_sorted_orthonormal_and_analytic() {
    // One periodic row of 8 compressed disks, no walls: a ring of springs with
    // longitudinal and (negative-stiffness) transverse branches.
    let mut s = Scene::default();
    s.lattice.rows = 1;
    s.lattice.columns = 8;
    s.lattice.compression = 0.05;
    s.effects.walls = false;
    s.ports.inputs = vec![0, 1];
    s.ports.output = 2;
    let g = Genome::parse("00000000", &s).unwrap();
    let sys = System::new(&s, &g);
    let (x, y) = (sys.site_x.clone(), sys.site_y.clone());
    let m = grainlogic::physics::modes::modes(&sys, &x, &y, EffectSet::of(&[Effect::Contact]), true).unwrap();
    let n = 8;
    let d0 = s.lattice.spacing;
    let d = sys.diameter;
    let a = 1.0 / (d * d);
    let b = (1.0 - d0 / d) / (d * d0);
    let mut want: Vec<f64> = (1..n)
        .flat_map(|q| {
            let s2 = (std::f64::consts::PI * q as f64 / n as f64).sin().powi(2);
            [(4.0 * a * s2).sqrt(), (4.0 * b * s2).sqrt()]
        })
        .collect();
    want.sort_by(f64::total_cmp);
    assert_eq!(m.frequencies.len(), want.len(), "two zero modes dropped");
    assert!(m.frequencies.windows(2).all(|w| w[0] <= w[1]), "sorted");
    for (got, w) in m.frequencies.iter().zip(&want) {
        assert!((got - w).abs() < 1e-9 * w, "{got} vs analytic {w}");
    }
    let v = m.shapes.unwrap();
    let gram = v.transpose() * &v;
    let err = (gram - nalgebra::DMatrix::<f64>::identity(want.len(), want.len())).abs().max();
    assert!(err < 1e-10, "mass-weighted shapes orthonormal to {err:.1e}");
}

#[test]
fn zero_denominators_give_defined_finite_fitness() {
    use grainlogic::evaluate::fitness::{and_ness, xor_ness};
    assert_eq!(and_ness(0.0, 0.0, 0.0), 0.0);
    assert_eq!(xor_ness(0.0, 0.0, 0.0), 0.0);
    let a = and_ness(0.3, 0.0, 0.0);
    let x = xor_ness(0.0, 0.2, 0.1);
    assert!(a.is_finite() && a >= 1e299 && x.is_finite() && x >= 1e299);
    assert!((and_ness(1.0, 1.0, 1.0) - 1.0).abs() < 1e-15 && (xor_ness(1.0, 1.0, 1.0) - 1.0).abs() < 1e-15);
}

#[test]
fn the_twin_flags_a_chaotic_genome_and_passes_a_regular_one() {
    let ev = Evaluator::new(Scene::load("and-stiffness").unwrap());
    let twin = |g: &str| {
        ev.evaluate(&ev.genome(g).unwrap(), Options { twin: Some(1e-13), ..Options::default() }).unwrap().twin.unwrap()
    };
    let regular = twin("101010010001010100010110001000");
    assert!(!regular.chaotic && regular.max_relative_change < 1e-9, "{regular:?}");
    let chaotic = twin(CHAOTIC);
    assert!(chaotic.chaotic, "{chaotic:?}");
}

/// A stiffness genome whose response is chaotic under the published
/// neighbour list: 1e-13 in the packing moves a gain by far more than a
/// regular response would.
const CHAOTIC: &str = "110110000111010110110100111100";

#[test]
fn work_not_called_for_is_not_done() {
    let mass = Evaluator::new(Scene::load("and-mass").unwrap());
    for g in ["010101111111000110101110111110", "001011100001101011111001011010", "111000111000111000111000111000"] {
        let e = mass.evaluate(&mass.genome(g).unwrap(), Options::default()).unwrap();
        assert_eq!(e.work.eigensolves, 0, "nothing reads the modes");
        assert_eq!(e.work.cases, 3);
    }
    assert_eq!(mass.relaxations(), 1, "the equilibrium of a mass contrast does not depend on the genome");
    let stiff = Evaluator::new(Scene::load("and-stiffness").unwrap());
    for g in ["101010010001010100010110001000", "010010101100000001011011011101"] {
        let e = stiff.evaluate(&stiff.genome(g).unwrap(), Options::default()).unwrap();
        assert_eq!(e.work.relaxations, 1);
    }
    assert_eq!(stiff.relaxations(), 2, "a stiffness contrast relaxes per genome");
    assert_eq!(stiff.eigensolves(), 0);
    let gap = Evaluator::new(Scene::load("bandgap-mass").unwrap());
    let e = gap.evaluate(&Genome::example(gap.scene()), Options::default()).unwrap();
    assert_eq!((e.work.cases, e.work.steps, e.work.eigensolves), (0, 0, 1), "modes only");
}

#[test]
fn the_adaptive_mode_steps_by_the_highest_mode_and_stops_when_the_gains_settle() {
    let mut s = Scene::load("and-stiffness").unwrap().scene;
    s.integration.neighbor_list = NeighborList::Exact;
    s.integration.scheme = Scheme::SecondOrder;
    s.integration.tolerance = Some(1e-4);
    s.integration.steps = 4096;
    let g = "101010010001010100010110001000";
    let ev = Evaluator::new(loaded(s.clone()));
    let genome = ev.genome(g).unwrap();
    let a = ev.evaluate(&genome, Options::default()).unwrap();
    let ad = a.adaptive.clone().expect("an adaptive evaluation reports its error");
    assert!(ad.converged && ad.error_estimate < 1e-4, "{ad:?}");
    assert_eq!(a.steps, ad.steps);

    // The step: the safety factor times the Verlet limit 2/w_max, w_max from
    // the mass-weighted Hessian of every dynamic effect.
    let sys = System::new(&s, &genome);
    let h = sys.hessian(&a.relaxed.x, &a.relaxed.y, sys.dynamic_effects());
    let inv_sqrt_m: Vec<f64> = sys.mass.iter().flat_map(|m| [1.0 / m.sqrt(); 2]).collect();
    let w = nalgebra::DMatrix::from_fn(h.nrows(), h.ncols(), |i, j| h[(i, j)] * inv_sqrt_m[i] * inv_sqrt_m[j]);
    let w_max = w.symmetric_eigenvalues().iter().cloned().fold(0.0, f64::max).sqrt();
    let expected_dt = s.integration.auto_safety * 2.0 / w_max;
    assert!((a.dt - expected_dt).abs() < 1e-12 * expected_dt, "dt {} against {expected_dt}", a.dt);

    // Runs of 4096, 8192, ... steps up to the accepted one, each simulated once.
    assert!(ad.steps >= 2 * 4096 && (ad.steps / 4096).is_power_of_two(), "{ad:?}");
    assert_eq!(a.work.steps, 3 * (2 * ad.steps - 4096), "no run is simulated twice");

    // Its gains agree with a run twice as long at the same step to within
    // a small multiple of the tolerance.
    s.integration.tolerance = None;
    s.integration.dt = TimeStep::Fraction(a.dt / sys.diameter);
    s.integration.steps = 2 * ad.steps;
    let ev = Evaluator::new(loaded(s));
    let b = ev.evaluate(&genome, Options::default()).unwrap();
    for (k, v) in a.gains.iter() {
        let rel = (b.gains[k] - v).abs() / b.gains[k];
        assert!(rel < 1e-3, "{k:?}: adaptive {v} against {} from a run twice as long ({rel:.1e})", b.gains[k]);
    }
}

#[test]
fn band_solver_frequencies_equal_the_dense_solver_on_relaxed_packings() {
    // A 20 x 20 lattice of one size, and a 10 x 12 one of two sizes (its
    // contacts irregular, numbered by reverse Cuthill-McKee): the band
    // solver's frequencies against nalgebra's dense eigenvalues of the
    // same mass-weighted Hessian.
    let mut rng = 12345u64;
    let mut bit = move || {
        rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        if (rng >> 33) & 1 == 1 {
            '1'
        } else {
            '0'
        }
    };
    for (rows, cols, sizes) in [(20, 20, None), (10, 12, Some([1.0, 1.12]))] {
        let mut s = Scene::load("and-mass").unwrap().scene;
        s.lattice.rows = rows;
        s.lattice.columns = cols;
        s.ports.output = rows * cols - 3;
        s.genome.sizes = sizes;
        let n = rows * cols;
        let mut text: String = (0..n).map(|_| bit()).collect();
        if sizes.is_some() {
            text = format!("{text}/{}", (0..n).map(|_| bit()).collect::<String>());
        }
        let g = Genome::parse(&text, &s).unwrap();
        let ev = Evaluator::new(loaded(s.clone()));
        let e = ev.evaluate(&g, Options { modes: true, ..Options::default() }).unwrap();
        let got = e.eigenfrequencies.clone().unwrap();
        let sys = System::new(&s, &g);
        let mut k = sys.hessian(&e.relaxed.x, &e.relaxed.y, s.mode_effects());
        for a in 0..2 * n {
            for b in 0..2 * n {
                k[(a, b)] /= (sys.mass[a / 2] * sys.mass[b / 2]).sqrt();
            }
        }
        let mut want: Vec<f64> = k.symmetric_eigenvalues().iter().map(|l| l.abs().sqrt()).collect();
        want.sort_by(f64::total_cmp);
        want.retain(|&f| f > grainlogic::physics::modes::ZERO_MODE);
        assert_eq!(got.len(), want.len(), "{rows} x {cols}: number of modes");
        let top = want[want.len() - 1];
        let err = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(err < 1e-12 * top, "{rows} x {cols}: frequencies differ by {err:.2e} (largest {top})");
        let gap = e.band_gap.unwrap();
        let dense = grainlogic::physics::modes::band_gap(&want).unwrap();
        assert!((gap.width - dense.width).abs() < 1e-12 * top && (gap.low - dense.low).abs() < 1e-12 * top);
    }
}
