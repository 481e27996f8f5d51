//! Runs of lanes shared by evaluations that go on side by side.
//!
//! A steady-state evaluation integrates its cases as the lanes of four-lane
//! runs ([`dynamics::run_lanes`]), but a design has three cases, and the
//! cases still open after a warm-up, the long runs and a refinement's last
//! chord steps are often one or two: most of a run's lanes idle. Several
//! evaluations that take turns on one thread fill each other's lanes: each
//! runs on a thread of its own, one at a time, until it asks for a run
//! ([`LaneShare::run`]); when every one of them is waiting (or has
//! finished), the runs they asked for are made together, the lanes of
//! like runs (the same configuration) packed four to a run, and each goes
//! on with its own lanes' results.
//!
//! Every lane's arithmetic is the one it has alone (`run_lanes`), so each
//! evaluation's result is the same, bit for bit, whoever it shared its runs
//! with and in which order the turns fell. Only one of the evaluations
//! computes at a time, so they take one core between them.

use crate::error::Error;
use crate::physics::dynamics::{run_lanes, Amplitudes, LaneSpec, RunConfig, RunResult};
use crate::physics::kernel::same_particles;
use crate::physics::system::System;
use std::sync::{Condvar, Mutex, MutexGuard};

/// Lanes of a run.
pub const LANES: usize = 4;

/// One lane of a run asked for, owned (the run is made on another
/// evaluation's turn).
#[derive(Debug, Clone)]
pub struct Lane {
    /// The system.
    pub sys: System,
    /// Starting positions x.
    pub x0: Vec<f64>,
    /// Starting positions y.
    pub y0: Vec<f64>,
    /// The driven particles' amplitudes.
    pub amps: Amplitudes,
    /// The lane's label, for messages.
    pub label: String,
    /// Starting velocities (x, y), or at rest.
    pub v0: Option<(Vec<f64>, Vec<f64>)>,
}

impl Lane {
    /// A lane owned, from the dynamics' lane.
    pub fn of(spec: &LaneSpec<'_>) -> Lane {
        Lane {
            sys: spec.sys.clone(),
            x0: spec.x0.to_vec(),
            y0: spec.y0.to_vec(),
            amps: spec.amps,
            label: spec.label.to_string(),
            v0: spec.v0.map(|(x, y)| (x.to_vec(), y.to_vec())),
        }
    }

    /// The lane as the dynamics takes it.
    pub fn spec(&self) -> LaneSpec<'_> {
        LaneSpec {
            sys: &self.sys,
            x0: &self.x0,
            y0: &self.y0,
            amps: self.amps,
            label: &self.label,
            v0: self.v0.as_ref().map(|(x, y)| (x.as_slice(), y.as_slice())),
        }
    }
}

/// What a lane of a run gives back.
#[derive(Debug, Clone, Default)]
pub struct LaneEnd {
    /// Positions and velocities (x, y, vx, vy) of every particle at the end.
    pub state: [Vec<f64>; 4],
    /// The output at each step.
    pub output: Vec<f64>,
    /// The further outputs at each step.
    pub more_outputs: Vec<Vec<f64>>,
}

/// `lanes` run under `cfg`, four at a time in their order, a short last
/// run's idle lanes filled with `filler` (a relaxed packing at rest, which
/// never moves): the end of each lane. The first failing run's error.
pub fn run_in_fours(cfg: &RunConfig, lanes: &[LaneSpec<'_>], filler: LaneSpec<'_>) -> Result<Vec<LaneEnd>, Error> {
    run_in_fours_by(lanes, filler, |specs, _| run_lanes(specs, cfg, None))
}

/// [`run_in_fours`] with each four-lane run made by `run`, which is told
/// how many of its lanes are `lanes`' (the rest fill it): for a run shown
/// to an observer.
pub fn run_in_fours_by(
    lanes: &[LaneSpec<'_>],
    filler: LaneSpec<'_>,
    mut run: impl FnMut([LaneSpec<'_>; LANES], usize) -> Result<RunResult, Error>,
) -> Result<Vec<LaneEnd>, Error> {
    let mut ends = Vec::with_capacity(lanes.len());
    for group in lanes.chunks(LANES) {
        let specs: [LaneSpec<'_>; LANES] = std::array::from_fn(|l| group.get(l).copied().unwrap_or(filler));
        let mut done = run(specs, group.len())?;
        for (lane, state) in done.lanes.iter_mut().zip(done.final_states.iter_mut()).take(group.len()) {
            ends.push(LaneEnd {
                state: std::mem::take(state),
                output: std::mem::take(&mut lane.output),
                more_outputs: std::mem::take(&mut lane.more_outputs),
            });
        }
    }
    Ok(ends)
}

/// A run asked for: its configuration, lanes and filler (the packing at
/// rest of the lanes' system).
struct Request {
    cfg: RunConfig,
    lanes: Vec<Lane>,
    filler: Lane,
}

impl Request {
    /// Whether this run's lanes and `other`'s can be lanes of the same
    /// runs: the same configuration, and the same particles, box and
    /// effects (`run_lanes` requires them).
    fn joins(&self, other: &Request) -> bool {
        self.cfg == other.cfg && same_particles(&self.filler.sys, &other.filler.sys)
    }

    fn alone(&self) -> Result<Vec<LaneEnd>, Error> {
        let specs: Vec<LaneSpec<'_>> = self.lanes.iter().map(Lane::spec).collect();
        run_in_fours(&self.cfg, &specs, self.filler.spec())
    }
}

/// Where each evaluation is.
enum Slot {
    /// May compute (on its turn).
    Runnable,
    /// Waits for the run it asked for.
    Waiting(Box<Request>),
    /// Its run is made: runnable, with the result to take.
    Ready(Result<Vec<LaneEnd>, Error>),
    /// Finished.
    Done,
}

struct Inner {
    /// The evaluation whose turn it is.
    turn: usize,
    slots: Vec<Slot>,
    /// Four-lane runs made so far.
    runs: usize,
}

/// The runs of lanes shared by a fixed number of evaluations, each on a
/// thread of its own (see the module's documentation). Each thread calls
/// [`LaneShare::enter`] before it computes and [`LaneShare::leave`] when it
/// has finished (also when it fails).
pub struct LaneShare {
    inner: Mutex<Inner>,
    turn: Condvar,
}

impl std::fmt::Debug for LaneShare {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LaneShare")
    }
}

/// One evaluation's place in a [`LaneShare`].
#[derive(Debug, Clone, Copy)]
pub struct Share<'a> {
    /// The shared runs.
    pub pool: &'a LaneShare,
    /// This evaluation's index in it.
    pub me: usize,
}

impl LaneShare {
    /// Runs shared by `n` evaluations, the first one's turn first.
    pub fn new(n: usize) -> LaneShare {
        let slots = (0..n).map(|_| Slot::Runnable).collect();
        LaneShare { inner: Mutex::new(Inner { turn: 0, slots, runs: 0 }), turn: Condvar::new() }
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A thread that panicked holding the lock left the slots as they
        // were: they are still consistent.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Wait for evaluation `me`'s first turn.
    pub fn enter(&self, me: usize) {
        let g = self.lock();
        drop(self.turn.wait_while(g, |i| i.turn != me).unwrap_or_else(|e| e.into_inner()));
    }

    /// Evaluation `me` has finished: the turn passes on.
    pub fn leave(&self, me: usize) {
        let mut g = self.lock();
        g.slots[me] = Slot::Done;
        drop(self.pass(g, me));
    }

    /// `lanes` run under `cfg` (`filler` fills a short run) for evaluation
    /// `me`, on its turn: made with the other evaluations' runs once all
    /// of them wait or have finished. The end of each lane, as
    /// [`run_in_fours`] gives them.
    pub fn run(&self, me: usize, cfg: RunConfig, lanes: Vec<Lane>, filler: Lane) -> Result<Vec<LaneEnd>, Error> {
        let mut g = self.lock();
        g.slots[me] = Slot::Waiting(Box::new(Request { cfg, lanes, filler }));
        g = self.pass(g, me);
        match std::mem::replace(&mut g.slots[me], Slot::Runnable) {
            Slot::Ready(result) => result,
            _ => unreachable!("an evaluation's turn comes back once its run is made"),
        }
    }

    /// Give the turn to the next evaluation that may compute (after `me`,
    /// round the circle); where none may, make the runs asked for first.
    /// Returns once it is `me`'s turn again, or at once if `me` is done.
    fn pass<'g>(&'g self, mut g: MutexGuard<'g, Inner>, me: usize) -> MutexGuard<'g, Inner> {
        let n = g.slots.len();
        let next =
            |g: &Inner| (1..=n).map(|k| (me + k) % n).find(|&j| matches!(g.slots[j], Slot::Runnable | Slot::Ready(_)));
        let j = match next(&g) {
            Some(j) => j,
            None => {
                g.runs += make_runs(&mut g.slots);
                match next(&g) {
                    Some(j) => j,
                    // Every evaluation has finished.
                    None => return g,
                }
            }
        };
        g.turn = j;
        self.turn.notify_all();
        if matches!(g.slots[me], Slot::Done) {
            return g;
        }
        self.turn.wait_while(g, |i| i.turn != me).unwrap_or_else(|e| e.into_inner())
    }
}

/// Make every waiting evaluation's run: the lanes of runs with the same
/// configuration together, four at a time, in the evaluations' order.
/// Where a shared run fails, each of its requests is made alone, so that
/// each gets the error (or the result) it would have had alone. The
/// four-lane runs made.
fn make_runs(slots: &mut [Slot]) -> usize {
    let mut waiting: Vec<(usize, Box<Request>)> = Vec::new();
    for (k, slot) in slots.iter_mut().enumerate() {
        if matches!(slot, Slot::Waiting(_)) {
            if let Slot::Waiting(r) = std::mem::replace(slot, Slot::Runnable) {
                waiting.push((k, r));
            }
        }
    }
    let mut groups: Vec<Vec<(usize, Box<Request>)>> = Vec::new();
    for (k, r) in waiting {
        match groups.iter_mut().find(|g| g[0].1.joins(&r)) {
            Some(g) => g.push((k, r)),
            None => groups.push(vec![(k, r)]),
        }
    }
    let fours = |lanes: usize| lanes.div_ceil(LANES);
    let mut runs = 0;
    for group in groups {
        let shared = (group.len() > 1).then(|| {
            let specs: Vec<LaneSpec<'_>> = group.iter().flat_map(|(_, r)| r.lanes.iter().map(Lane::spec)).collect();
            run_in_fours(&group[0].1.cfg, &specs, group[0].1.filler.spec()).ok()
        });
        match shared.flatten() {
            Some(ends) => {
                runs += fours(ends.len());
                let mut ends = ends.into_iter();
                for (k, r) in &group {
                    slots[*k] = Slot::Ready(Ok(ends.by_ref().take(r.lanes.len()).collect()));
                }
            }
            None => {
                for (k, r) in &group {
                    runs += fours(r.lanes.len());
                    slots[*k] = Slot::Ready(r.alone());
                }
            }
        }
    }
    runs
}

/// A task of [`side_by_side`]: an evaluation given its place in the share.
pub type Task<'a, T> = Box<dyn FnOnce(Share<'_>) -> T + Send + 'a>;

/// Run `tasks` side by side, one thread each, sharing their runs of lanes
/// through one [`LaneShare`] (each task is given its [`Share`]): their
/// results in their order, and the four-lane runs made for them. A task
/// that panics passes its turn on, and the panic is raised again here.
pub fn side_by_side<T: Send>(tasks: Vec<Task<'_, T>>) -> (Vec<T>, usize) {
    let pool = LaneShare::new(tasks.len());
    let results = std::thread::scope(|scope| {
        let handles: Vec<_> = tasks
            .into_iter()
            .enumerate()
            .map(|(me, task)| {
                let pool = &pool;
                scope.spawn(move || {
                    struct Leave<'p>(&'p LaneShare, usize);
                    impl Drop for Leave<'_> {
                        fn drop(&mut self) {
                            self.0.leave(self.1);
                        }
                    }
                    pool.enter(me);
                    let _leave = Leave(pool, me);
                    task(Share { pool, me })
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p))).collect()
    });
    let runs = pool.lock().runs;
    (results, runs)
}
