//! Evaluations of several genomes of one scene together: their cases share
//! four-lane runs (the steady estimator's evaluations go on side by side
//! and share theirs, [`crate::physics::share`]) and, where the genome moves
//! the equilibrium, their relaxations share four-lane force loops; each
//! result is the one a lone evaluation gives, bit for bit.

use super::*;
use crate::physics::share::{self, Share};

impl Evaluator {
    /// [`Evaluator::relaxed`] for each of `systems`, with the work each
    /// counts. Where the genome moves the equilibrium they relax four at a
    /// time as the lanes of one run, each with the result it has alone.
    fn relaxed_many(&self, systems: &[&System]) -> Vec<(Arc<Relaxed>, Work)> {
        let alone = |s: &System| {
            let mut work = Work::default();
            (self.relaxed(s, &mut work), work)
        };
        let scene = self.scene();
        if !scene.genome_moves_equilibrium() {
            return systems.iter().map(|s| alone(s)).collect();
        }
        let (k, list) = (System::min_pair_k(scene), scene.integration.neighbor_list);
        let mut out = Vec::with_capacity(systems.len());
        for chunk in systems.chunks(LANES) {
            // A short chunk fills its idle lanes with its first system.
            let lanes: [&System; LANES] = std::array::from_fn(|l| chunk.get(l).copied().unwrap_or(chunk[0]));
            match (chunk.len() > 1).then(|| relax::relax_together(lanes, &scene.relaxation, k, list)).flatten() {
                Some(relaxed) => {
                    self.relaxations.fetch_add(chunk.len(), Ordering::Relaxed);
                    let work = Work { relaxations: 1, ..Work::default() };
                    out.extend(relaxed.into_iter().take(chunk.len()).map(|r| (Arc::new(r), work)));
                }
                None => out.extend(chunk.iter().map(|s| alone(s))),
            }
        }
        out
    }

    /// Evaluate genomes of this scene together, in their order, each with
    /// default [`Options`]: the input cases of all of them are integrated as
    /// the lanes of as few runs as possible (four lanes each, where one
    /// evaluation of three cases leaves a lane idle; the steady estimator's
    /// evaluations go on side by side, each on a thread of its own and one
    /// computing at a time, and share the runs they ask for, as
    /// [`crate::physics::share`] says), and where the genome
    /// moves the equilibrium they relax four at a time in the same way
    /// ([`relax::relax_together`]). Every result is the
    /// one [`Evaluator::evaluate`] gives, bit for bit, except `seconds`,
    /// which is the whole call's time divided by the number of genomes.
    pub fn evaluate_many(&self, genomes: &[Genome]) -> Vec<Result<Evaluation, Error>> {
        let t0 = Instant::now();
        let mut out: Vec<Option<Result<Evaluation, Error>>> = genomes.iter().map(|_| None).collect();
        // The evaluations that can share runs: cases to simulate, the
        // scene's fixed-length run, the same time step.
        let mut batch: Vec<(usize, Setup)> = Vec::new();
        let mut steady: Vec<(usize, Setup)> = Vec::new();
        let mut systems = Vec::new();
        for (k, g) in genomes.iter().enumerate() {
            // A genome that places its own ports is evaluated in its own
            // scene ([`Evaluator::evaluate`]).
            if self.ports_scene(g).is_some() {
                out[k] = Some(self.evaluate(g, Options::default()));
                continue;
            }
            match self.system(g) {
                Err(e) => out[k] = Some(Err(e)),
                Ok(sys) => systems.push((k, sys)),
            }
        }
        let relaxed = self.relaxed_many(&systems.iter().map(|(_, s)| s).collect::<Vec<_>>());
        for ((k, sys), (relaxed, work)) in systems.into_iter().zip(relaxed) {
            let g = &genomes[k];
            match self.setup_relaxed(t0, sys, relaxed, work, false, false) {
                Err(e) => out[k] = Some(Err(e)),
                Ok(s) => {
                    let joins = |first: &Setup| first.cfg.dt.to_bits() == s.cfg.dt.to_bits();
                    let fits = !s.cases.is_empty()
                        && self.scene().integration.tolerance.is_none()
                        && s.est.estimator != crate::scene::Estimator::Steady
                        && batch.first().is_none_or(|(_, f)| joins(f));
                    if fits {
                        batch.push((k, s));
                    } else if s.est.estimator == crate::scene::Estimator::Steady && !s.cases.is_empty() {
                        steady.push((k, s));
                    } else {
                        out[k] = Some(self.complete(g, s, Options::default()));
                    }
                }
            }
        }
        // The steady evaluations go on side by side, sharing their runs
        // of lanes.
        let tasks: Vec<share::Task<'_, _>> = steady
            .into_iter()
            .map(|(k, s)| -> share::Task<'_, _> {
                let g = &genomes[k];
                Box::new(move |share: Share<'_>| {
                    (k, self.complete(g, s, Options { share: Some(share), ..Options::default() }))
                })
            })
            .collect();
        for (k, r) in share::side_by_side(tasks).0 {
            out[k] = Some(r);
        }
        let jobs: Vec<(usize, usize)> =
            batch.iter().enumerate().flat_map(|(b, (_, s))| (0..s.cases.len()).map(move |c| (b, c))).collect();
        let mut lanes: Vec<Vec<Option<dynamics::LaneResult>>> =
            batch.iter().map(|(_, s)| vec![None; s.cases.len()]).collect();
        let amplitude = self.scene().drive.amplitude;
        for chunk in jobs.chunks(LANES) {
            let spec = |&(b, c): &(usize, usize)| {
                let s: &Setup = &batch[b].1;
                dynamics::LaneSpec {
                    sys: &s.sys,
                    x0: &s.relaxed.x,
                    y0: &s.relaxed.y,
                    amps: self.scene().ports.amplitudes(s.cases[c], amplitude),
                    label: s.cases[c].label(),
                    v0: None,
                }
            };
            // A short last run fills its idle lanes with its first packing
            // at rest, which never rebuilds a neighbour list.
            let specs: [dynamics::LaneSpec<'_>; LANES] =
                std::array::from_fn(|l| chunk.get(l).map(spec).unwrap_or_else(|| spec(&chunk[0]).at_rest()));
            // A failed run leaves its evaluations to be repeated alone below,
            // which reports the error of the one that fails.
            if let Ok(mut run) = dynamics::run_lanes(specs, &batch[chunk[0].0].1.cfg, None) {
                for (l, &(b, c)) in chunk.iter().enumerate() {
                    lanes[b][c] = Some(std::mem::take(&mut run.lanes[l]));
                }
            }
        }
        for ((k, mut s), lanes) in batch.into_iter().zip(lanes) {
            let g = &genomes[k];
            let result = match lanes.into_iter().collect::<Option<Vec<_>>>() {
                Some(lanes) => {
                    s.work.cases += s.cases.len();
                    s.work.steps += s.cases.len() * s.cfg.steps;
                    self.measure(&s.relaxed, &s.cfg, &s.cases, &s.est, &lanes).and_then(|(spectrum, extremes)| {
                        self.conclude(
                            g,
                            s,
                            Simulated { spectrum, steady: None, extremes, twin: None, adaptive: None, traces: None },
                        )
                    })
                }
                None => self.complete(g, s, Options::default()),
            };
            out[k] = Some(result);
        }
        let share = t0.elapsed().as_secs_f64() / genomes.len().max(1) as f64;
        out.into_iter()
            .map(|r| {
                let mut r = r.expect("every genome has a result");
                if let Ok(e) = r.as_mut() {
                    e.seconds = share;
                }
                r
            })
            .collect()
    }
}
