//! The steady-state estimator against independent expectations: the
//! frequency-domain linear response at a small drive, long brute-force runs
//! of the same scheme, and a case whose long run never settles.

use grainlogic::physics::relax;
use grainlogic::physics::system::System;
use grainlogic::scene::{Case, Direction, Estimator, Scheme, TimeStep};
use grainlogic::{Evaluator, Genome, LoadedScene, Options, Scene};
use nalgebra::{Complex, DMatrix, DVector};

fn loaded(scene: Scene) -> LoadedScene {
    let source = scene.to_toml();
    LoadedScene { scene, source, preset: None, origin: "test".into() }
}

fn evaluate(scene: Scene, genome: &str) -> grainlogic::Evaluation {
    let g = Genome::parse(genome, &scene).unwrap();
    Evaluator::new(loaded(scene)).evaluate(&g, Options::default()).unwrap()
}

/// The gains of the linearised packing, solved in the frequency domain:
/// `(K - w^2 M + i w B) U = i K_fi a` for the free disks, `U` the complex
/// amplitude of `x = Re(U e^{iwt})` under the inputs' `a sin(w t)`, at the
/// scene's drive frequency.
fn linear_gains(scene: &Scene, genome: &str) -> Vec<(Case, f64)> {
    linear_gains_at(scene, genome, scene.drive.omega)
}

/// The design's system (anchored at its relaxed packing) and that packing.
fn relaxed(scene: &Scene, genome: &str) -> (System, relax::Relaxed) {
    let g = Genome::parse(genome, scene).unwrap();
    let mut sys = System::new(scene, &g);
    let r = relax::relax(&sys, &scene.relaxation, System::min_pair_k(scene), scene.integration.neighbor_list);
    sys.set_anchors(&r.x, &r.y);
    (sys, r)
}

/// The largest coordinate of a disk in the relaxed packing.
fn largest_coordinate(scene: &Scene, genome: &str) -> f64 {
    let (_, r) = relaxed(scene, genome);
    r.x.iter().chain(&r.y).fold(0.0, |m: f64, v| m.max(v.abs()))
}

/// [`linear_gains`] at the angular frequency `w`.
fn linear_gains_at(scene: &Scene, genome: &str, w: f64) -> Vec<(Case, f64)> {
    let (sys, r) = relaxed(scene, genome);
    let k = sys.hessian(&r.x, &r.y, sys.dynamic_effects());
    let driven = scene.ports.driven();
    let free: Vec<usize> = (0..sys.n).filter(|i| !driven.contains(i)).collect();
    let dofs: Vec<usize> = free.iter().flat_map(|&i| [2 * i, 2 * i + 1]).collect();
    let b = sys.damping().unwrap_or(0.0);
    let dir = if scene.ports.direction == Direction::X { 0 } else { 1 };
    let a = DMatrix::<Complex<f64>>::from_fn(dofs.len(), dofs.len(), |r, c| {
        let m = sys.mass[dofs[r] / 2];
        let diag = if r == c { Complex::new(-w * w * m, w * b) } else { Complex::new(0.0, 0.0) };
        Complex::new(k[(dofs[r], dofs[c])], 0.0) + diag
    });
    let lu = a.lu();
    scene
        .simulated_cases()
        .into_iter()
        .map(|case| {
            let amps = scene.ports.amplitudes(case, scene.drive.amplitude);
            let rhs = DVector::<Complex<f64>>::from_fn(dofs.len(), |r, _| {
                let f: f64 = driven.iter().zip(&amps).map(|(&i, a)| k[(dofs[r], 2 * i + dir)] * a).sum();
                Complex::new(0.0, f)
            });
            let u = lu.solve(&rhs).unwrap();
            let out = free.iter().position(|&i| i == scene.ports.output).unwrap();
            let gain = u[2 * out + dir].norm() / amps.iter().sum::<f64>();
            (case, gain)
        })
        .collect()
}

/// The small drive of the linear-response checks (they also run at half
/// and twice it). At 1e-5 an output of some 1e-6 would be read through the
/// rounding of positions of order 1: gains no better than 1e-8 relative
/// there, whatever the numerics.
const AMPLITUDE: f64 = 1e-4;

/// The linear limit of gains at drives a, 2a and 4a. The response departs
/// from the linear one in even powers of the drive (the packing's geometric
/// nonlinearity: at 1e-4 by 3e-6 relative in xor-stiffness, four times that
/// at twice the drive; with three inputs driven, the fourth-power term is
/// some 6e-8 at 1e-4): Richardson's extrapolation in the drive removes
/// both, `(64 g(a) - 20 g(2a) + g(4a)) / 45`.
fn linear_limit(g1: f64, g2: f64, g4: f64) -> f64 {
    (64.0 * g1 - 20.0 * g2 + g4) / 45.0
}

/// At small drives the steady gains' linear limit ([`linear_limit`]) must
/// equal the frequency-domain solution to 1e-8.
#[test]
fn at_a_small_drive_the_steady_gains_are_the_linear_response() {
    for (preset, genome) in [
        ("xor-stiffness-steady", "101010010001010100010110001000"),
        ("and-mass-steady", "101011010110100000010100001111"),
    ] {
        let mut scene = Scene::load(preset).unwrap().scene;
        scene.integration.tolerance = Some(1e-10);
        let at = |a: f64| {
            let mut s = scene.clone();
            s.drive.amplitude = a;
            evaluate(s, genome)
        };
        let runs = [at(0.5 * AMPLITUDE), at(AMPLITUDE), at(2.0 * AMPLITUDE)];
        for (case, want) in linear_gains(&scene, genome) {
            for e in &runs {
                let info = &e.steady.as_ref().unwrap()[case.label()];
                assert_eq!(info.status, "periodic", "{preset} {case:?}: {info:?}");
            }
            let [g1, g2, g4] = [0, 1, 2].map(|k| runs[k].gains.get(case).unwrap());
            let plain = ((g1 - want) / want).abs();
            assert!(plain < 1e-5, "{preset} {case:?}: steady {g1} against linear {want} ({plain:e})");
            let limit = linear_limit(g1, g2, g4);
            let rel = ((limit - want) / want).abs();
            assert!(rel < 1e-8, "{preset} {case:?}: limit {limit} against linear {want} ({rel:e}); at A {g1}, 2A {g2}");
        }
    }
}

/// Ports beyond the paper's, in the linear limit: a bias port driven in
/// every case (so case 00 is measured, as NAND needs), and three inputs
/// (seven cases, run as two groups of lanes). Each case's gain divides by
/// the amplitudes of every particle it drives, bias included, and must be
/// the frequency-domain response of that drive.
#[test]
fn with_a_bias_port_or_three_inputs_the_steady_gains_are_the_linear_response() {
    let genome = "101011010110100000010100001111";
    let base = Scene::load("and-mass-steady").unwrap().scene;
    let mut biased = base.clone();
    biased.ports.bias = vec![3];
    biased.fitness.objectives = vec!["nand@7".into(), "G00".into()];
    let mut three = base.clone();
    three.ports.inputs = vec![1, 3, 5];
    three.fitness.objectives = vec!["and@7".into()];
    for (name, mut scene, cases) in [("bias", biased, 4), ("three inputs", three, 7)] {
        scene.integration.tolerance = Some(1e-10);
        scene.validate().unwrap();
        assert_eq!(scene.simulated_cases().len(), cases, "{name}");
        let at = |a: f64| {
            let mut s = scene.clone();
            s.drive.amplitude = a;
            evaluate(s, genome)
        };
        let runs = [at(0.5 * AMPLITUDE), at(AMPLITUDE), at(2.0 * AMPLITUDE)];
        let linear = linear_gains(&scene, genome);
        assert_eq!(linear.len(), cases);
        for (case, want) in linear {
            let info = &runs[0].steady.as_ref().unwrap()[case.label()];
            assert_eq!(info.status, "periodic", "{name} {case:?}: {info:?}");
            let [g1, g2, g4] = [0, 1, 2].map(|k| runs[k].gains.get(case).unwrap());
            let limit = linear_limit(g1, g2, g4);
            let rel = ((limit - want) / want).abs();
            assert!(rel < 1e-8, "{name} {case:?}: limit {limit} against linear {want} ({rel:e})");
        }
        assert_eq!(runs[0].gains.len(), cases, "{name}: every case's gain is reported");
    }
}

/// A drive of two superposed frequencies (the second of half the first's
/// amplitude), in the linear limit: each frequency's gain is the
/// frequency-domain response at that frequency alone, as the responses of
/// a linear system superpose. The common period is two periods of the
/// first; each gain is read at its own harmonic of it.
#[test]
fn at_a_small_drive_each_frequency_of_a_superposed_drive_gives_its_own_linear_response() {
    let genome = "101011010110100000010100001111";
    let mut scene = Scene::load("and-mass-steady").unwrap().scene;
    scene.integration.tolerance = Some(1e-10);
    let second = 10.5;
    let at = |a: f64| {
        let mut s = scene.clone();
        s.drive.amplitude = a;
        s.drive.more = vec![grainlogic::scene::Component { omega: second, amplitude: 0.5 * a }];
        evaluate(s, genome)
    };
    let (small, double) = (at(AMPLITUDE), at(2.0 * AMPLITUDE));
    // What no solve resolves: each step rounds the coordinates to an ulp
    // (of the largest, 1.2e-16 here), and over the N steps of the finest
    // level's period these roundings add up as a random walk would, to
    // sqrt(N) ulps, as a periodic forcing along a periodic orbit, whatever
    // the drive. In the band gap at 10.5 the output's amplitude is only
    // 5e-9 (gain 5e-5 at A = 1e-4), which 66 ulps at 32N = 4352 steps
    // resolve to 1.5e-6. The comparison allows that, over the inputs' drive,
    // as (4 g(A) - g(2A)) / 3 combines the two amplitudes.
    let ulp = f64::EPSILON * largest_coordinate(&scene, genome);
    let resolution = |e: &grainlogic::Evaluation, case: Case| {
        ulp * (e.steady.as_ref().unwrap()[case.label()].steps_per_period as f64).sqrt()
    };
    assert_eq!(small.frequencies.len(), 2);
    for (j, w) in [scene.drive.omega, second].into_iter().enumerate() {
        assert_eq!(small.frequencies[j].omega, w);
        for (case, want) in linear_gains_at(&scene, genome, w) {
            let info = &small.steady.as_ref().unwrap()[case.label()];
            assert_eq!(info.status, "periodic", "{case:?}: {info:?}");
            assert_eq!(info.errors.len(), 2, "an error estimate per frequency: {info:?}");
            let (g1, g2) =
                (small.frequencies[j].gains.get(case).unwrap(), double.frequencies[j].gains.get(case).unwrap());
            // Each gain's own error estimate (the Richardson levels stop at
            // 32N here, short of the asked 1e-10 relative: some 1e-9 at
            // omega 7, 1e-7 of the far smaller gains at 10.5, in this
            // packing's band gap): the limit must agree within 1e-8 plus
            // what those errors allow it.
            let err = |e: &grainlogic::Evaluation| e.steady.as_ref().unwrap()[case.label()].errors[j].unwrap();
            let (e1, e2) = (err(&small), err(&double));
            assert!(e1 < 1e-6 * g1 && e2 < 1e-6 * g2, "omega {w} {case:?}: error estimates {e1:e}, {e2:e}");
            let limit = (4.0 * g1 - g2) / 3.0;
            let drive: f64 = scene.ports.amplitudes(case, AMPLITUDE).iter().sum();
            let floor = (4.0 * resolution(&small, case) / drive + resolution(&double, case) / (2.0 * drive)) / 3.0;
            let allowed = 1e-8 * want + (4.0 * e1 + e2) / 3.0 + floor;
            assert!(
                (limit - want).abs() < allowed,
                "omega {w} {case:?}: limit {limit} against linear {want} (allowed {allowed:e}); at A {g1}, 2A {g2}"
            );
        }
    }
    // The gains of the first frequency are the evaluation's `gains`.
    assert_eq!(small.gains, small.frequencies[0].gains);
}

/// The scene with the second-order scheme at exactly `n` steps per period
/// and no extrapolation: the steady estimator, or a long lock-in run.
fn at_steps_per_period(preset: &str, genome: &str, n: usize, estimator: Estimator, periods: usize) -> Scene {
    let mut scene = Scene::load(preset).unwrap().scene;
    let g = Genome::parse(genome, &scene).unwrap();
    let d = System::new(&scene, &g).diameter;
    // The drive's period (its components' common period).
    let period = 2.0 * std::f64::consts::PI / scene.drive.common_period().unwrap().0;
    // A step a hair longer than T/n, so that the steady estimator takes n
    // steps (of T/n) a period.
    scene.integration.dt = TimeStep::Fraction(period / n as f64 / d * (1.0 + 1e-12));
    scene.integration.tolerance = None;
    scene.integration.scheme = Scheme::SecondOrder;
    scene.integration.steps = n * periods;
    scene.measurement.estimator = estimator;
    // The lock-in reads the last 100 periods, after every transient.
    scene.measurement.settle = Some(period * (periods - 100) as f64 * (1.0 + 1e-9));
    scene
}

#[test]
fn periodic_cases_agree_with_long_brute_force_runs() {
    for (preset, genome) in [
        ("and-mass-steady", "101011010110100000010100001111"),
        ("and-stiffness-steady", "101010010001010100010110001000"),
    ] {
        let n = 200;
        let steady = evaluate(at_steps_per_period(preset, genome, n, Estimator::Steady, 1), genome);
        let long = evaluate(at_steps_per_period(preset, genome, n, Estimator::LockIn, 1200), genome);
        for (case, want) in long.gains.iter() {
            let info = &steady.steady.as_ref().unwrap()[case.label()];
            assert_eq!(info.status, "periodic", "{preset} {case:?}: {info:?}");
            assert_eq!(info.steps_per_period, n);
            let got = steady.gains.get(case).unwrap();
            let rel = ((got - want) / want).abs();
            assert!(rel < 1e-6, "{preset} {case:?}: steady {got}, 1200 periods of brute force {want} ({rel:e})");
        }
        assert!(steady.work.steps * 10 < long.work.steps, "shooting is the cheaper route");
    }
}

/// A drive of two superposed frequencies at the preset's amplitude (the
/// nonlinear response: the two components interact): the steady gains at
/// each frequency agree with a long run of the same scheme read by a
/// lock-in at that frequency over whole common periods.
#[test]
fn a_superposed_drive_s_periodic_cases_agree_with_long_brute_force_runs() {
    let (preset, genome) = ("and-xor-mass-steady", "101011010110100000010100001111");
    // 400 steps per common period (two periods of omega 7).
    let n = 400;
    let plain = |estimator, periods| {
        let mut s = at_steps_per_period(preset, genome, n, estimator, periods);
        s.fitness.objectives.clear();
        s
    };
    let steady = evaluate(plain(Estimator::Steady, 1), genome);
    let long = evaluate(plain(Estimator::LockIn, 600), genome);
    assert_eq!(long.frequencies.len(), 2);
    for (s, l) in steady.frequencies.iter().zip(&long.frequencies) {
        assert_eq!(s.omega, l.omega);
        for (case, want) in l.gains.iter() {
            let info = &steady.steady.as_ref().unwrap()[case.label()];
            assert_eq!(info.status, "periodic", "{case:?}: {info:?}");
            let got = s.gains.get(case).unwrap();
            let rel = ((got - want) / want).abs();
            assert!(
                rel < 1e-6,
                "omega {} {case:?}: steady {got}, 600 periods of brute force {want} ({rel:e})",
                s.omega
            );
        }
    }
}

#[test]
fn a_strongly_driven_case_is_the_orbit_a_run_from_rest_settles_on() {
    // C01 of these designs: Newton from the linear response finds no orbit
    // (the first), or a stable orbit that a run from rest does not settle
    // on (the second: G01 0.0354 there, where brute force gives 0.0586).
    // Each is solved from the warm-up's state and must agree with 1200
    // periods from rest.
    let n = 136;
    for genome in ["111001001100011000000001110011", "001110110100010110000001111001"] {
        let preset = "and-mass-steady";
        let steady = evaluate(at_steps_per_period(preset, genome, n, Estimator::Steady, 1), genome);
        let info = &steady.steady.as_ref().unwrap()["01"];
        assert_eq!(info.status, "periodic", "{genome}: {info:?}");
        assert!(info.residual < 1e-9, "{genome}: {info:?}");
        assert!(info.spectral_radius.is_some_and(|r| r < 1.0), "{genome}: a stable orbit: {info:?}");
        let long = evaluate(at_steps_per_period(preset, genome, n, Estimator::LockIn, 1200), genome);
        let (got, want) = (steady.gains[Case::C01], long.gains[Case::C01]);
        let rel = ((got - want) / want).abs();
        assert!(rel < 1e-6, "{genome}: steady {got}, 1200 periods of brute force {want} ({rel:e})");
    }
}

#[test]
fn a_case_whose_long_run_never_settles_is_aperiodic_and_scored_by_its_error_bar() {
    // This design's only orbits near its drive are unstable (spectral
    // radius above 1): a long run wanders among them.
    let (preset, genome) = ("and-mass-steady", "001110101100000011111010010110");
    let n = 150;
    let steady = evaluate(at_steps_per_period(preset, genome, n, Estimator::Steady, 1), genome);
    let info = steady.steady.as_ref().unwrap();
    let aperiodic: Vec<&String> = info.iter().filter(|(_, c)| c.status == "aperiodic").map(|(k, _)| k).collect();
    assert!(!aperiodic.is_empty(), "{info:?}");
    for label in &aperiodic {
        let c = &info[label.as_str()];
        assert!(c.error.is_some_and(|e| e > 0.0) && c.spectral_radius.is_none_or(|r| r >= 1.0), "{c:?}");
    }
    // Brute force: lock-in over two successive stretches of a long run
    // disagree by far more than a settled response would.
    let early = evaluate(at_steps_per_period(preset, genome, n, Estimator::LockIn, 700), genome);
    let late = evaluate(at_steps_per_period(preset, genome, n, Estimator::LockIn, 800), genome);
    let case = Case::from_gain_key(&format!("G{}", aperiodic[0])).unwrap();
    let (a, b) = (early.gains.get(case).unwrap(), late.gains.get(case).unwrap());
    assert!(((a - b) / b).abs() > 1e-4, "case {case:?} settled after all: {a} and {b}");
    // The fitness is the pessimistic end of the error bars, below the
    // value of the central gains.
    let central = grainlogic::evaluate::fitness::value(steady_kind(), &steady.gains, None).unwrap();
    assert!(steady.fitness.value <= central, "{} against {central}", steady.fitness.value);
}

fn steady_kind() -> grainlogic::scene::FitnessKind {
    Scene::load("and-mass-steady").unwrap().scene.fitness.kind
}

/// With signals kept, a steady evaluation's trace of each case is its
/// orbit over whole periods at the evaluation's step: periodic sample for
/// sample, and its Fourier coefficient at the drive is the case's gain (to
/// the Richardson correction, 1e-5 here, which the trace, one level's
/// orbit, lacks).
#[test]
fn a_steady_evaluations_trace_is_its_orbit_over_whole_periods() {
    let genome = "101011010110100000010100001111";
    let scene = Scene::load("and-mass-steady").unwrap().scene;
    let g = Genome::parse(genome, &scene).unwrap();
    let e = Evaluator::new(loaded(scene.clone()))
        .evaluate(&g, Options { keep_traces: true, ..Options::default() })
        .unwrap();
    let traces = e.traces.as_ref().unwrap();
    let n = e.steps;
    let periods = grainlogic::evaluate::steady::TRACE_PERIODS;
    assert_eq!(traces.output.len(), 3);
    for (case, trace) in &traces.output {
        assert_eq!(e.steady.as_ref().unwrap()[case.label()].status, "periodic");
        assert_eq!(trace.len(), periods * n, "{case:?}");
        assert!(trace.iter().zip(&trace[n..]).all(|(a, b)| a == b), "{case:?}: periodic sample for sample");
        let driven = scene.ports.amplitudes(*case, scene.drive.amplitude).iter().sum::<f64>();
        let read = grainlogic::physics::shooting::amplitude_at_drive(trace, periods) / driven;
        let want = e.gains.get(*case).unwrap();
        assert!(((read - want) / want).abs() < 1e-4, "{case:?}: trace reads {read}, gain {want}");
    }
    // Its period is the evaluation's: the step times the samples.
    assert!((e.dt * n as f64 - 2.0 * std::f64::consts::PI / scene.drive.omega).abs() < 1e-12);
}

#[test]
fn a_periodic_case_says_whether_its_refinement_met_the_tolerance() {
    // In the linear limit the step's error is a clean series in h^2 and
    // h^4: a few halvings meet the preset's 1e-6. No five halvings reach
    // 1e-15, below the rounding of a period's arithmetic. Without a
    // tolerance nothing is refined, and nothing is said.
    let genome = "101011010110100000010100001111";
    let mut scene = Scene::load("and-mass-steady").unwrap().scene;
    scene.drive.amplitude = AMPLITUDE;
    for (tolerance, want) in [(Some(1e-6), Some(true)), (Some(1e-15), Some(false)), (None, None)] {
        let mut s = scene.clone();
        s.integration.tolerance = tolerance;
        let e = evaluate(s, genome);
        // The first solve's steps per period (`dt` is its period over them).
        let base = (2.0 * std::f64::consts::PI / scene.drive.omega / e.dt).round() as usize;
        for (label, c) in e.steady.as_ref().unwrap() {
            assert_eq!(c.status, "periodic", "{label}: {c:?}");
            assert_eq!(c.within_tolerance, want, "{label} at {tolerance:?}: {c:?}");
            let gain = e.gains.get(Case::from_label(label).unwrap()).unwrap();
            match tolerance {
                Some(t) if want == Some(true) => assert!(c.error.unwrap() <= t * gain.abs(), "{label}: {c:?}"),
                Some(t) => {
                    assert!(c.error.unwrap() > t * gain.abs(), "{label}: {c:?}");
                    assert_eq!(c.steps_per_period, 32 * base, "{label}: stopped at the cap of halvings");
                }
                None => assert_eq!(c.steps_per_period, base, "{label}: not refined"),
            }
        }
    }
}

#[test]
fn a_two_output_design_keeps_and_draws_every_outputs_trace() {
    // The half adder: its traces hold each output's orbit, each reading its
    // own gain, and `--plot` draws a response figure per output.
    let genome = "101010100000000011101111011000";
    let loaded_scene = Scene::load("half-adder-mass-steady").unwrap();
    let scene = loaded_scene.scene.clone();
    assert_eq!(scene.ports.outputs(), vec![27, 25]);
    let ev = Evaluator::new(loaded_scene);
    let dir = std::env::temp_dir().join(format!("grainlogic-two-output-plot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let written = grainlogic::studies::figures::design(&ev, genome, &dir).unwrap();
    for f in ["response.svg", "response.png", "response-25.svg", "response-25.png"] {
        assert!(written.contains(&dir.join(f)) && dir.join(f).exists(), "{f} in {written:?}");
    }
    let d: grainlogic::search::DesignFile =
        serde_json::from_str(&std::fs::read_to_string(dir.join("design.json")).unwrap()).unwrap();
    let periods = grainlogic::evaluate::steady::TRACE_PERIODS;
    let at_25 = d.evaluation.output_spectrum(1);
    assert_eq!(at_25.len(), 1);
    assert_eq!(at_25[0].output, Some(25));
    for (label, first) in &d.output_signal {
        let case = Case::from_label(label).unwrap();
        let more = &d.more_output_signals[label];
        assert_eq!(more.len(), 1, "{label}");
        assert_eq!(more[0].len(), first.len(), "{label}");
        let driven = scene.ports.amplitudes(case, scene.drive.amplitude).iter().sum::<f64>();
        for (signal, want) in
            [(first, d.evaluation.gains.get(case).unwrap()), (&more[0], at_25[0].gains.get(case).unwrap())]
        {
            // The trace is the finest orbit's output, not extrapolated: it
            // reads the gain up to that level's own step error (about 1e-4
            // where the refinement stops at 8N steps a period).
            let read = grainlogic::physics::shooting::amplitude_at_drive(signal, periods) / driven;
            assert!(((read - want) / want).abs() < 1e-3, "{label}: trace reads {read}, gain {want}");
        }
    }
    assert!(grainlogic::output::plot::response(&d, "x", 2).is_err(), "no third output");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_steady_evaluations_stage_clock_changes_nothing_and_covers_the_stages_it_went_through() {
    use grainlogic::evaluate::steady::StageSeconds;
    // One design whose cases are all periodic, one with an aperiodic case
    // (which runs long).
    let scene = Scene::load("and-mass-steady").unwrap().scene;
    // A fresh evaluator each time: each one relaxes the design anew.
    let ev = || Evaluator::new(loaded(scene.clone()));
    let without_seconds = |e: &grainlogic::Evaluation| {
        let mut v = serde_json::to_value(e).unwrap();
        v.as_object_mut().unwrap().remove("seconds");
        v
    };
    for (genome, runs_long) in [("001011011101000001111101101001", false), ("111111111101000100101111100100", true)] {
        let g = Genome::parse(genome, &scene).unwrap();
        let plain = ev().evaluate(&g, Options::default()).unwrap();
        let clock = std::sync::Mutex::new(StageSeconds::default());
        let timed = ev().evaluate(&g, Options { stages: Some(&clock), ..Options::default() }).unwrap();
        assert_eq!(without_seconds(&plain), without_seconds(&timed), "{genome}: the clock moved a result");
        let st = clock.into_inner().unwrap();
        let info = timed.steady.as_ref().unwrap();
        assert_eq!(info.values().any(|c| c.status == "aperiodic"), runs_long, "{genome}: {info:?}");
        assert!(st.stages().iter().all(|(_, s)| s.is_finite() && *s >= 0.0), "{genome}: {st:?}");
        // Every stage the design went through took time, and the stages
        // lie within the evaluation.
        assert!(st.probe > 0.0 && st.warm_up > 0.0 && st.newton > 0.0 && st.stability > 0.0, "{genome}: {st:?}");
        assert!(st.refinement > 0.0, "{genome}: a periodic case refined: {st:?}");
        assert!(
            st.total() <= timed.seconds,
            "{genome}: stages {} s of an evaluation of {} s",
            st.total(),
            timed.seconds
        );
        // A second evaluation with the same clock adds its own.
        let clock = std::sync::Mutex::new(st);
        ev().evaluate(&g, Options { stages: Some(&clock), ..Options::default() }).unwrap();
        let twice = clock.into_inner().unwrap();
        assert!(twice.warm_up > st.warm_up && twice.refinement > st.refinement, "{genome}: {twice:?} after {st:?}");
    }
}
