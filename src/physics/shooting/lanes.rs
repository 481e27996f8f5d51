//! Periods run as lanes of the driven dynamics (`dynamics::run_lanes`),
//! through a search's shared runs where there is one: the warm-ups from
//! rest, single periods from states, the refinements' chord steps and the
//! long runs.

use super::{descends, pack_free, solve, unpack_free, Chord, Orbit, Problem, Solved};
use super::{CHORD_CONTRACTION, LINE_SEARCH_TRIALS};
use crate::error::Error;
use crate::physics::dynamics::{run_lanes, LaneSpec, Observer, RunConfig, RunInfo};
use crate::physics::share::{self, Lane, LaneEnd};

/// Several cases of one packing (the same system, packing, ports, drive
/// frequency and steps per period; their amplitudes differ) run together
/// from rest for `periods` whole periods, as a shooting state each: a warm
/// start for Newton where the linear response is no start at all. They
/// run as lanes of the driven dynamics (`dynamics::run_lanes`, four at a
/// time), with the same scheme and step as the period map and the drive
/// table of one period repeated, so each lane follows the period map's
/// trajectory from rest up to the rounding of the dynamics' fused
/// multiply-adds (the same on every machine). That run costs about what
/// one case's periods cost here alone.
pub fn warm_up(problems: &[Problem<'_>], periods: usize) -> Result<Vec<Vec<f64>>, Error> {
    let Some(p) = problems.first() else { return Ok(Vec::new()) };
    let cfg = lane_config(p, periods, false);
    let free = p.free();
    let labels: Vec<String> =
        problems.iter().map(|q| format!("warm-up of the case {:?}", &q.amps[..q.driven.len()])).collect();
    let specs: Vec<LaneSpec<'_>> = problems
        .iter()
        .zip(&labels)
        .map(|(q, label)| LaneSpec { sys: q.sys, x0: q.x0, y0: q.y0, amps: q.amps, label, v0: None })
        .collect();
    let ends = run_all(p, cfg, &specs)?;
    Ok(ends.iter().map(|e| pack_free(&free, &e.state[0], &e.state[1], &e.state[2], &e.state[3])).collect())
}

/// `lanes` run under `cfg`, four at a time, a short run filled with `p`'s
/// packing at rest: through `p`'s share where it has one, else here.
fn run_all(p: &Problem<'_>, cfg: RunConfig, lanes: &[LaneSpec<'_>]) -> Result<Vec<LaneEnd>, Error> {
    match p.share {
        Some(s) => s.pool.run(s.me, cfg, lanes.iter().map(Lane::of).collect(), Lane::of(&at_rest(p))),
        None => share::run_in_fours(&cfg, lanes, at_rest(p)),
    }
}

/// [`warm_up`] for at most `periods` periods, ended early where every
/// problem's run has settled: from period `first` on, every `every`
/// periods, each run's change over its last period (the period map's
/// scaled residual) is looked at, and the warm-up ends once all are below
/// the residual's tolerance. A run that has settled stays on its orbit, so
/// going on would only repeat it (the basin is the same); the design's
/// slowest case decides. The states each reached, and the periods run.
pub fn warm_up_settling(
    problems: &[Problem<'_>],
    periods: usize,
    first: usize,
    every: usize,
) -> Result<(Vec<Vec<f64>>, usize), Error> {
    let (first, every) = (first.max(1), every.max(1));
    if first >= periods {
        return Ok((warm_up(problems, periods)?, periods));
    }
    let mut states = warm_up(problems, first - 1)?;
    let mut ran = first - 1;
    let go_on = |states: &[Vec<f64>], n: usize| {
        let from: Vec<&[f64]> = states.iter().map(|s| s.as_slice()).collect();
        warm_up_from(problems, &from, n)
    };
    loop {
        // The check's period.
        let next = go_on(&states, 1)?;
        ran += 1;
        let settled = problems.iter().zip(&next).zip(&states).all(|((p, e), s)| p.residual(e, s).1 < p.tolerance());
        states = next;
        if settled || ran >= periods {
            return Ok((states, ran));
        }
        let n = (every - 1).min(periods - ran);
        if n > 0 {
            states = go_on(&states, n)?;
            ran += n;
        }
        if ran >= periods {
            return Ok((states, ran));
        }
    }
}

/// [`warm_up`] continued: each problem's run from `states` (where an
/// earlier warm-up left it, at the drive's phase 0) for `periods` more
/// periods, as lanes; the state each reaches.
pub fn warm_up_from(problems: &[Problem<'_>], states: &[&[f64]], periods: usize) -> Result<Vec<Vec<f64>>, Error> {
    let refs: Vec<&Problem<'_>> = problems.iter().collect();
    let labels = vec!["warm-up"; problems.len()];
    Ok(from_states(&refs, states, &labels, periods, None)?.into_iter().map(|(end, _)| end).collect())
}

/// A period from a state: the state at its end, and the outputs at each
/// step (interleaved as [`Orbit::output`]).
pub type PeriodRun = (Vec<f64>, Vec<f64>);

/// The driven dynamics' configuration that follows the period map of `p`
/// for `periods` periods: its scheme and step, and the drive table of one
/// period repeated (sample k of the dynamics sets the inputs after the
/// drift to (k + 1) dt: the period map's phase k + 1); with `outputs`,
/// every output of the problem read.
fn lane_config(p: &Problem<'_>, periods: usize, outputs: bool) -> RunConfig {
    let (n, dt) = (p.steps, p.dt());
    let phase = p.phases();
    let table: std::sync::Arc<[f64]> = (0..periods * n).map(|k| phase[k % n + 1]).collect();
    RunConfig {
        dt,
        steps: periods * n,
        scheme: crate::scene::Scheme::SecondOrder,
        neighbor_list: crate::scene::NeighborList::Exact,
        waveform: p.waveform.clone(),
        driven: p.driven.clone(),
        output: p.outputs[0],
        more_outputs: if outputs { p.outputs[1..].to_vec() } else { Vec::new() },
        direction: p.direction,
        initial_velocity: None,
        drive: Some(table),
    }
}

/// A lane that fills a run of lanes: `p`'s packing at rest, undriven.
fn at_rest<'b>(p: &Problem<'b>) -> LaneSpec<'b> {
    LaneSpec { sys: p.sys, x0: p.x0, y0: p.y0, amps: p.amps, label: "00", v0: None }.at_rest()
}

/// One period of the period map of each problem from its state, the
/// problems (cases of one packing at the same steps per period) run
/// together as lanes of the driven dynamics, four at a time: the state at
/// each period's end and its outputs at each step (interleaved as
/// [`Orbit::output`]). Each lane follows [`Model::period`] up to the
/// rounding of the dynamics' fused multiply-adds (the same on every
/// machine), at about the cost of one problem's period alone.
pub fn periods_in_lanes(problems: &[&Problem<'_>], states: &[&[f64]]) -> Result<Vec<PeriodRun>, Error> {
    let labels = vec!["refinement"; problems.len()];
    from_states(problems, states, &labels, 1, None)
}

/// `periods` periods of each problem from its state, as
/// [`periods_in_lanes`] runs them, shown to `observer` (each lane labelled
/// with its case's label in `labels`): the steady response run once more
/// to be recorded or viewed.
pub fn replay(
    problems: &[&Problem<'_>],
    states: &[&[f64]],
    labels: &[&str],
    periods: usize,
    observer: &mut dyn Observer,
) -> Result<(), Error> {
    from_states(problems, states, labels, periods, Some(observer)).map(|_| ())
}

/// An observer shown only the first `lanes` lanes of a run (those of the
/// problems; the rest fill the run), and told the relaxed packing `rest`
/// as the run's start (the lanes start where their states have them).
struct FirstLanes<'a, 'o> {
    inner: &'a mut (dyn Observer + 'o),
    lanes: usize,
    rest: (&'a [f64], &'a [f64]),
}

impl Observer for FirstLanes<'_, '_> {
    fn start(&mut self, info: &RunInfo) {
        let mut info = info.clone();
        info.labels.truncate(self.lanes);
        info.amplitudes.truncate(self.lanes);
        (info.x0, info.y0) = (self.rest.0.to_vec(), self.rest.1.to_vec());
        self.inner.start(&info);
    }
    fn frame(&mut self, lane: usize, step: usize, x: &[f64], y: &[f64]) {
        if lane < self.lanes {
            self.inner.frame(lane, step, x, y);
        }
    }
    fn wants(&self, step: usize) -> bool {
        self.inner.wants(step)
    }
}

/// `periods` periods of each problem from its state, four problems at a
/// time as lanes, with an observer of the problems' lanes if given.
fn from_states(
    problems: &[&Problem<'_>],
    states: &[&[f64]],
    labels: &[&str],
    periods: usize,
    observer: Option<&mut dyn Observer>,
) -> Result<Vec<PeriodRun>, Error> {
    let Some(p) = problems.first() else { return Ok(Vec::new()) };
    let cfg = lane_config(p, periods, true);
    let free = p.free();
    // Each lane's starting positions and velocities: the relaxed packing
    // with the free disks where its state has them (the driven disks at
    // their drive's phase 0, their rest).
    let full: Vec<[Vec<f64>; 4]> =
        problems.iter().zip(states).map(|(q, s)| unpack_free(&free, s, q.x0, q.y0)).collect();
    let specs: Vec<LaneSpec<'_>> = problems
        .iter()
        .zip(&full)
        .zip(labels)
        .map(|((q, [x, y, vx, vy]), label)| {
            let v0 = Some((vx.as_slice(), vy.as_slice()));
            LaneSpec { sys: q.sys, x0: x, y0: y, amps: q.amps, label, v0 }
        })
        .collect();
    let ends = match observer {
        Some(inner) => share::run_in_fours_by(&specs, at_rest(p), |lanes, used| {
            let mut first = FirstLanes { inner: &mut *inner, lanes: used, rest: (p.x0, p.y0) };
            run_lanes(lanes, &cfg, Some(&mut first))
        })?,
        None => run_all(p, cfg, &specs)?,
    };
    let k = p.outputs.len();
    Ok(ends
        .into_iter()
        .map(|e| {
            let mut out = vec![0.0; e.output.len() * k];
            for (n, v) in e.output.iter().enumerate() {
                out[n * k] = *v;
            }
            for (j, more) in e.more_outputs.iter().enumerate() {
                for (n, v) in more.iter().enumerate() {
                    out[n * k + j + 1] = *v;
                }
            }
            let [x, y, vx, vy] = &e.state;
            (pack_free(&free, x, y, vx, vy), out)
        })
        .collect())
}

/// The orbits of several problems (cases of one packing at one level of
/// refinement, the same steps per period) by chord steps from their starts
/// with their chords, as [`solve`] takes them, every round's periods
/// integrated together as lanes ([`periods_in_lanes`]). A case whose chord
/// stops contracting by [`CHORD_CONTRACTION`], or whose line search fails,
/// goes on alone in [`solve`] from where it got to (which then integrates
/// a fresh Jacobian, as it would have).
pub fn solve_chords_in_lanes(
    problems: &[Problem<'_>],
    starts: Vec<Vec<f64>>,
    chords: Vec<Chord>,
) -> Result<Vec<Solved>, Error> {
    struct Case {
        s: Vec<f64>,
        f: Vec<f64>,
        out: Vec<f64>,
        norm: f64,
        chord: Chord,
        periods: usize,
        /// The current direction and step length of its line search, and
        /// the trials made along it.
        search: Option<(Vec<f64>, f64, usize)>,
        /// Done: converged, or handed on to `solve`.
        done: bool,
        alone: bool,
    }
    let refs: Vec<&Problem<'_>> = problems.iter().collect();
    let first = periods_in_lanes(&refs, &starts.iter().map(|s| s.as_slice()).collect::<Vec<_>>())?;
    let mut cases: Vec<Case> = starts
        .into_iter()
        .zip(chords)
        .zip(first)
        .zip(problems)
        .map(|(((s, chord), (end, out)), p)| {
            let (f, norm) = p.residual(&end, &s);
            let done = norm < p.tolerance();
            Case { s, f, out, norm, chord, periods: 1, search: None, done, alone: false }
        })
        .collect();
    // Each round, every open case's next trial.
    while cases.iter().any(|c| !c.done) {
        let open: Vec<usize> = (0..cases.len()).filter(|&k| !cases[k].done).collect();
        let mut trials = Vec::with_capacity(open.len());
        for &k in &open {
            let c = &mut cases[k];
            let (delta, lambda, _) = c.search.get_or_insert_with(|| (c.chord.step(&c.f), 1.0, 0));
            trials.push(c.s.iter().zip(delta.iter()).map(|(s, d)| s + *lambda * d).collect::<Vec<f64>>());
        }
        let qs: Vec<&Problem<'_>> = open.iter().map(|&k| &problems[k]).collect();
        let ends = periods_in_lanes(&qs, &trials.iter().map(|t| t.as_slice()).collect::<Vec<_>>())?;
        for ((&k, trial), (end, out)) in open.iter().zip(trials).zip(ends) {
            let (c, p) = (&mut cases[k], &problems[k]);
            c.periods += 1;
            let (ft, nt) = p.residual(&end, &trial);
            let (_, lambda, tries) = c.search.as_mut().expect("set");
            if descends(nt, c.norm, *lambda) {
                let full = *lambda == 1.0;
                let contraction = nt / c.norm;
                let ds: Vec<f64> = trial.iter().zip(&c.s).map(|(a, b)| a - b).collect();
                let df: Vec<f64> = ft.iter().zip(&c.f).map(|(a, b)| a - b).collect();
                (c.s, c.out, c.f, c.norm) = (trial, out, ft, nt);
                c.search = None;
                if c.norm < p.tolerance() {
                    c.done = true;
                    continue;
                }
                c.chord.update(&ds, &df);
                if contraction > CHORD_CONTRACTION || !full {
                    (c.done, c.alone) = (true, true);
                }
            } else {
                *lambda *= 0.5;
                *tries += 1;
                if *tries == LINE_SEARCH_TRIALS {
                    (c.done, c.alone) = (true, true);
                }
            }
        }
    }
    cases
        .into_iter()
        .zip(problems)
        .map(|(c, p)| {
            if c.alone {
                let mut o = solve(p, c.s, None)?;
                o.orbit.periods += c.periods;
                return Ok(o);
            }
            let converged = c.norm < p.tolerance();
            Ok(Solved {
                orbit: Orbit { state: c.s, output: c.out, residual: c.norm, newton: 0, periods: c.periods, converged },
                monodromy: None,
                chord: Some(c.chord),
            })
        })
        .collect()
}

/// A long run of a problem ([`long_runs_in_lanes`]).
pub struct LongRun {
    /// The states at the ends of its last periods, oldest first.
    pub ends: Vec<Vec<f64>>,
    /// The state at the start of its kept periods.
    pub start: Vec<f64>,
    /// Its outputs over them (interleaved as [`Orbit::output`]).
    pub signal: Vec<f64>,
}

/// [`long_run`] of several problems (cases of one packing at the same
/// steps per period) from their states, `periods` periods each, as lanes
/// of the driven dynamics, four at a time (as [`periods_in_lanes`]: about
/// the cost of one problem's run alone): the states at the ends of each
/// one's last `ends` periods and its outputs over its last `keep` (at most
/// `periods`, and `ends` at most `keep`).
pub fn long_runs_in_lanes(
    problems: &[&Problem<'_>],
    states: &[&[f64]],
    periods: usize,
    keep: usize,
    ends: usize,
) -> Result<Vec<LongRun>, Error> {
    let keep = keep.min(periods);
    let ends = ends.min(keep);
    let labels = vec!["long run"; problems.len()];
    let mut now: Vec<Vec<f64>> = states.iter().map(|s| s.to_vec()).collect();
    // `stretch` periods on from `now`: each one's outputs over them.
    let run = |now: &mut Vec<Vec<f64>>, stretch: usize| -> Result<Vec<Vec<f64>>, Error> {
        let from: Vec<&[f64]> = now.iter().map(|s| s.as_slice()).collect();
        let done = from_states(problems, &from, &labels, stretch, None)?;
        let (ends, outs) = done.into_iter().unzip();
        *now = ends;
        Ok(outs)
    };
    // The periods before those kept, the kept ones before the last
    // `ends`, and those one at a time.
    if periods > keep {
        run(&mut now, periods - keep)?;
    }
    let mut runs: Vec<LongRun> =
        now.iter().map(|s| LongRun { ends: Vec::with_capacity(ends), start: s.clone(), signal: Vec::new() }).collect();
    if keep > ends {
        for (r, out) in runs.iter_mut().zip(run(&mut now, keep - ends)?) {
            r.signal = out;
        }
    }
    for _ in 0..ends {
        for ((r, out), end) in runs.iter_mut().zip(run(&mut now, 1)?).zip(&now) {
            r.signal.extend(out);
            r.ends.push(end.clone());
        }
    }
    Ok(runs)
}
