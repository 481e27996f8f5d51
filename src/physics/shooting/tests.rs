use super::period::Model;
use super::*;
use crate::physics::relax;
use crate::physics::share;
use crate::{Genome, Scene};

/// A relaxed damped packing of a preset (second-order scheme).
pub(super) fn relaxed(preset: &str, genome: &str) -> (System, Vec<f64>, Vec<f64>, Scene) {
    let scene = Scene::load(preset).unwrap().scene;
    let g = Genome::parse(genome, &scene).unwrap();
    let mut sys = System::new(&scene, &g);
    let r = relax::relax(&sys, &scene.relaxation, System::min_pair_k(&scene), scene.integration.neighbor_list);
    sys.set_anchors(&r.x, &r.y);
    (sys, r.x, r.y, scene)
}

/// A case of a relaxed packing at `steps` a period.
pub(super) fn problem<'a>(
    sys: &'a System,
    x: &'a [f64],
    y: &'a [f64],
    scene: &Scene,
    amps: [f64; 2],
    steps: usize,
) -> Problem<'a> {
    Problem {
        sys,
        x0: x,
        y0: y,
        driven: scene.ports.driven(),
        outputs: scene.ports.outputs(),
        direction: scene.ports.direction,
        omega: scene.drive.omega,
        waveform: crate::physics::dynamics::Waveform::single(scene.drive.omega),
        amps: crate::physics::dynamics::padded(&amps),
        steps,
        share: None,
    }
}

#[test]
fn a_period_in_lanes_is_the_period_map_from_any_state() {
    let (sys, x, y, scene) = relaxed("and-mass-steady", "111111111101000100101111100100");
    // Five cases (two runs of lanes, the second padded), each from a
    // moving state: its linear response pushed off by a few periods.
    let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01], [0.005, 0.01], [0.01, 0.002]];
    let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 136)).collect();
    let starts: Vec<Vec<f64>> = problems
        .iter()
        .map(|p| {
            let s = linear_response(p).unwrap();
            long_run(p, &s, 3, 0).unwrap().0.pop().unwrap()
        })
        .collect();
    let refs: Vec<&Problem<'_>> = problems.iter().collect();
    let lanes = periods_in_lanes(&refs, &starts.iter().map(|s| s.as_slice()).collect::<Vec<_>>()).unwrap();
    assert_eq!(lanes.len(), cases.len());
    for ((p, s), (end, out)) in problems.iter().zip(&starts).zip(&lanes) {
        let (want_end, want_out, _) = Model::new(p).period(s, false).unwrap();
        // The state moved by a good part of the amplitude over the
        // period; the lanes' fused multiply-adds round differently.
        assert!(distance(p, s, &want_end) > 1e-3, "{:?}", p.amps);
        let d = distance(p, end, &want_end);
        assert!(d < 1e-11, "{:?}: lanes' end {d:e} from the map's", p.amps);
        assert_eq!(out.len(), want_out.len());
        let amp = p.amps.iter().cloned().fold(0.0, f64::max);
        for (a, b) in out.iter().zip(&want_out) {
            assert!((a - b).abs() < 1e-11 * amp, "{:?}: output {a} against {b}", p.amps);
        }
    }
}

#[test]
fn the_warm_up_in_lanes_follows_the_period_map_from_rest() {
    let (sys, x, y, scene) = relaxed("and-mass-steady", "111111111101000100101111100100");
    // Five cases: two runs of lanes, the second with three padded.
    let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01], [0.005, 0.01], [0.01, 0.002]];
    let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 136)).collect();
    let warm = warm_up(&problems, 20).unwrap();
    assert_eq!(warm.len(), cases.len());
    for (p, w) in problems.iter().zip(&warm) {
        let (ends, _) = long_run(p, &rest_state(p), 20, 0).unwrap();
        let by_map = ends.last().unwrap();
        // The same scheme; only the rounding of fused multiply-adds
        // differs. The response itself is of order 1 in these units.
        let d = distance(p, w, by_map);
        assert!(d < 1e-9, "case {:?}: warm-up {d:e} from the period map's run", p.amps);
        assert!(distance(p, w, &rest_state(p)) > 1e-2, "case {:?} did not move", p.amps);
    }
}

#[test]
fn a_designs_linear_responses_are_each_cases_own_and_superpose() {
    let (sys, x, y, scene) = relaxed("and-mass-steady", "111111111101000100101111100100");
    let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01]];
    let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 136)).collect();
    let shared = linear_responses(&problems).unwrap();
    for (p, s) in problems.iter().zip(&shared) {
        assert_eq!(s, &linear_response(p).unwrap(), "case {:?}", p.amps);
    }
    // Both inputs driven: the sum of each alone (about the rest).
    let rest = rest_state(&problems[0]);
    for k in 0..rest.len() {
        let sum = (shared[0][k] - rest[k]) + (shared[1][k] - rest[k]);
        let both = shared[2][k] - rest[k];
        assert!((both - sum).abs() < 1e-15, "entry {k}: {both:e} against {sum:e}");
    }
    assert!(shared[2].iter().zip(&rest).any(|(s, r)| (s - r).abs() > 1e-4), "no response");
}

#[test]
fn designs_side_by_side_share_their_runs_and_each_keeps_its_bits() {
    // Four designs of one scene (the same packing, their masses
    // differ), three cases each: a warm-up and a period from its end,
    // each design alone, then the four side by side.
    let genomes = [
        "111111111101000100101111100100",
        "001011011101000001111101101001",
        "010011001101011111111001011001",
        "101101110001100010011110001100",
    ];
    let designs: Vec<_> = genomes.iter().map(|g| relaxed("and-mass-steady", g)).collect();
    let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01]];
    let work = |(sys, x, y, scene): &(System, Vec<f64>, Vec<f64>, Scene), share: Option<Share<'_>>| {
        let problems: Vec<Problem<'_>> =
            cases.iter().map(|&a| Problem { share, ..problem(sys, x, y, scene, a, 136) }).collect();
        let warm = warm_up(&problems, 3).unwrap();
        let refs: Vec<&Problem<'_>> = problems.iter().collect();
        let next = periods_in_lanes(&refs, &warm.iter().map(|s| s.as_slice()).collect::<Vec<_>>()).unwrap();
        (warm, next)
    };
    let alone: Vec<_> = designs.iter().map(|d| work(d, None)).collect();
    let tasks: Vec<share::Task<'_, _>> =
        designs.iter().map(|d| -> share::Task<'_, _> { Box::new(move |s| work(d, Some(s))) }).collect();
    let (together, runs) = share::side_by_side(tasks);
    for ((a, t), g) in alone.iter().zip(&together).zip(genomes) {
        assert!(a == t, "{g}: another result side by side");
    }
    // Twelve lanes a round in three runs, where alone each design
    // takes one (its fourth lane idle): two rounds.
    assert_eq!(runs, 6);
    assert!(alone[0].0 != alone[1].0, "the designs differ");
}

#[test]
fn a_warm_up_ends_once_every_case_has_settled_and_not_before() {
    let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01]];
    // A stiffness design whose three orbits attract fast (spectral
    // radii 0.67 to 0.74): its runs settle within 100 periods.
    let (sys, x, y, scene) = relaxed("and-stiffness-steady", "010001010111001110001000001001");
    let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 330)).collect();
    let (states, ran) = warm_up_settling(&problems, 100, 50, 10).unwrap();
    // (It settles at 80: the check at 70 is looked at below.)
    assert!(ran > 50 && ran < 100 && (ran - 50) % 10 == 0, "ran {ran} periods");
    let full = warm_up(&problems, 100).unwrap();
    for ((p, s), f) in problems.iter().zip(&states).zip(&full) {
        // Settled: a period more moves it by less than the tolerance
        // (the period map's rounding aside), and the full warm-up ends
        // on the same orbit.
        let (end, _, _) = Model::new(p).period(s, false).unwrap();
        assert!(distance(p, &end, s) < 2.0 * p.tolerance(), "case {:?}", p.amps);
        assert!(distance(p, f, s) < 1e-9, "case {:?}: {:e} from the full warm-up", p.amps, distance(p, f, s));
    }
    // Not before: at the check before, some case had not settled.
    let before = warm_up(&problems, ran - 11).unwrap();
    let from: Vec<&[f64]> = before.iter().map(|s| s.as_slice()).collect();
    let next = warm_up_from(&problems, &from, 1).unwrap();
    let open = problems.iter().zip(&next).zip(&before).any(|((p, e), s)| distance(p, e, s) >= p.tolerance());
    assert!(open, "every case had settled by period {}", ran - 10);
    // A mass design's heavy disks ring for longer: its warm-up runs
    // all 100 periods, the same bits as in one run.
    let (sys, x, y, scene) = relaxed("and-mass-steady", "111111111101000100101111100100");
    let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 136)).collect();
    let (states, ran) = warm_up_settling(&problems, 100, 50, 10).unwrap();
    assert_eq!(ran, 100);
    assert_eq!(states, warm_up(&problems, 100).unwrap());
}

#[test]
fn long_runs_in_lanes_follow_the_period_map_and_keep_their_last_periods() {
    let (sys, x, y, scene) = relaxed("and-mass-steady", "111111111101000100101111100100");
    // Five cases (two runs of lanes, the second padded), from rest.
    let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01], [0.005, 0.01], [0.01, 0.002]];
    let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 136)).collect();
    let refs: Vec<&Problem<'_>> = problems.iter().collect();
    let rests: Vec<Vec<f64>> = problems.iter().map(rest_state).collect();
    let starts: Vec<&[f64]> = rests.iter().map(|s| s.as_slice()).collect();
    let (periods, keep, last) = (12, 6, 3);
    let runs = long_runs_in_lanes(&refs, &starts, periods, keep, last).unwrap();
    assert_eq!(runs.len(), cases.len());
    for ((p, rest), run) in problems.iter().zip(&rests).zip(&runs) {
        let (ends, out) = long_run(p, rest, periods, keep).unwrap();
        // The same scheme; only the rounding of fused multiply-adds
        // differs (the response is of order 1 in these units).
        let d = distance(p, &run.start, &ends[periods - keep - 1]);
        assert!(d < 1e-9, "case {:?}: the kept periods' start {d:e} off", p.amps);
        assert_eq!(run.ends.len(), last);
        for (k, end) in run.ends.iter().enumerate() {
            let d = distance(p, end, &ends[periods - last + k]);
            assert!(d < 1e-9, "case {:?}: end {k} {d:e} off", p.amps);
        }
        assert!(distance(p, &run.ends[last - 1], &run.ends[last - 2]) > 1e-3, "case {:?} settled", p.amps);
        assert_eq!(run.signal.len(), out.len());
        let amp = p.amps.iter().cloned().fold(0.0, f64::max);
        let worst = run.signal.iter().zip(&out).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-9 * amp, "case {:?}: outputs {worst:e} off", p.amps);
    }
}

#[test]
fn a_solve_for_stability_finds_the_same_orbit_with_its_own_monodromy() {
    let (sys, x, y, scene) = relaxed("and-mass-steady", "001011011101000001111101101001");
    let cases = [[0.01, 0.0], [0.0, 0.01], [0.01, 0.01]];
    let problems: Vec<Problem<'_>> = cases.iter().map(|&a| problem(&sys, &x, &y, &scene, a, 134)).collect();
    let warm = warm_up(&problems, 100).unwrap();
    let mut own = 0;
    for (p, w) in problems.iter().zip(warm) {
        let usual = solve(p, w.clone(), None).unwrap();
        let found = solve_for_stability(p, w).unwrap();
        let (a, b) = (&usual.orbit, &found.orbit);
        assert!(b.converged, "{:?}", p.amps);
        // The same steps: the tangent beside the first and the last
        // changes nothing of the trajectory, and the first period
        // gives the first Newton step's Jacobian, a period less.
        assert_eq!((&a.state, &a.output, a.residual, a.newton), (&b.state, &b.output, b.residual, b.newton));
        assert!(a.newton >= 1, "{:?}: the warm-up did not settle it", p.amps);
        assert_eq!(a.periods, b.periods + 1, "{:?}", p.amps);
        let (m, at) = found.monodromy.as_ref().expect("a monodromy");
        if *at == b.state {
            // Taken with the step that reached the orbit: the orbit's
            // own, as a tangent period there gives it.
            assert_eq!(*m, monodromy(p, &b.state).unwrap(), "{:?}", p.amps);
            own += 1;
        }
        // From the orbit itself: no Newton step, one period, and that
        // period's monodromy the orbit's.
        let again = solve_for_stability(p, b.state.clone()).unwrap();
        assert!(again.orbit.converged && again.orbit.newton == 0 && again.orbit.periods == 1, "{:?}", p.amps);
        assert_eq!(again.orbit.state, b.state);
        let (m, at) = again.monodromy.as_ref().expect("the orbit's monodromy");
        assert_eq!((m, at), (&monodromy(p, &b.state).unwrap(), &b.state), "{:?}", p.amps);
    }
    // The step that reached the orbit carried the tangent in these cases.
    assert!(own >= 2, "{own} of {} cases", cases.len());
}
