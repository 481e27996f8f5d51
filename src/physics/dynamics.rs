//! Driven dynamics: velocity Verlet with prescribed input displacements.
//!
//! Up to four input cases are advanced together as lanes of one run (see
//! `kernel`), of one genome or of several genomes of a scene
//! ([`run_lanes`]; each lane's result is the one it has in a run alone). The time loop is written once over the arithmetic of
//! `simd` and compiled for the portable baseline and with AVX2 and
//! FMA (four lanes in one register), and the faster one is chosen at run
//! time; all perform the same IEEE operations in the same order (a fused
//! multiply-add is one correctly rounded operation in each), so they give
//! identical results. The loop is also compiled once per combination of the
//! effects it can carry (walls, tether) and damping rule, so that a run
//! executes no code for an effect its system lacks.

use crate::error::Error;
use crate::physics::effects;
use crate::physics::kernel::{conservative_forces, particle_force, LaneConstants, Lanes, Neighbors};
use crate::physics::simd::{Lane, Pack, Real};
use crate::physics::system::System;
use crate::scene::{Direction, Effect, NeighborList, Scheme, MAX_DRIVEN};

/// The amplitudes of a lane's driven particles (inputs, then bias ports),
/// padded with zeros.
pub type Amplitudes = [f64; MAX_DRIVEN];

/// The amplitudes `a` (at most [`MAX_DRIVEN`]) padded with zeros.
pub fn padded(a: &[f64]) -> Amplitudes {
    std::array::from_fn(|k| a.get(k).copied().unwrap_or(0.0))
}

/// What a run integrates.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    /// Time step.
    pub dt: f64,
    /// Number of steps.
    pub steps: usize,
    /// Integration scheme.
    pub scheme: Scheme,
    /// Contact search.
    pub neighbor_list: NeighborList,
    /// The drive's waveform (one sinusoid, or several superposed).
    pub waveform: Waveform,
    /// The driven particles (the inputs, then any bias ports), at most
    /// [`MAX_DRIVEN`].
    pub driven: Vec<usize>,
    /// The output particle.
    pub output: usize,
    /// Further output particles, each read like the first (none: one output).
    pub more_outputs: Vec<usize>,
    /// Drive and read-out direction.
    pub direction: Direction,
    /// Initial velocities (x, y) of every particle; `None` starts at rest.
    pub initial_velocity: Option<(Vec<f64>, Vec<f64>)>,
    /// The drive's [`drive_table`] when precomputed (an evaluator makes it
    /// once per scene); without one, or with one shorter than `steps`, the
    /// run makes its own.
    pub drive: Option<std::sync::Arc<[f64]>>,
}

impl RunConfig {
    /// The drive table of the run's `steps` steps: the precomputed one when
    /// it is long enough, else a new one ([`drive_table`]).
    pub fn drive_table(&self) -> std::borrow::Cow<'_, [f64]> {
        match self.drive.as_deref().filter(|t| t.len() >= self.steps) {
            Some(t) => std::borrow::Cow::Borrowed(&t[..self.steps]),
            None => std::borrow::Cow::Owned(drive_table(&self.waveform, self.dt, self.steps).to_vec()),
        }
    }
}

/// The shape of the drive: the sum of components `w_j sin(omega_j t)`,
/// the weights relative to the first component's amplitude (which is 1):
/// an input driven with amplitude `a` is displaced by `a` times it.
#[derive(Debug, Clone, PartialEq)]
pub struct Waveform {
    /// `(omega_j, w_j)`, the first with weight 1.
    components: Vec<(f64, f64)>,
}

impl Waveform {
    /// One sinusoid of angular frequency `omega`.
    pub fn single(omega: f64) -> Waveform {
        Waveform { components: vec![(omega, 1.0)] }
    }

    /// Several superposed: `(omega_j, w_j)`; an empty list is no drive.
    pub fn new(components: Vec<(f64, f64)>) -> Waveform {
        Waveform { components }
    }

    /// The first component's angular frequency (0 for no drive).
    pub fn omega(&self) -> f64 {
        self.components.first().map_or(0.0, |c| c.0)
    }

    /// The components, `(omega_j, w_j)`.
    pub fn components(&self) -> &[(f64, f64)] {
        &self.components
    }

    /// The phase factor at step `n` of `dt`: `sum_j w_j sin((omega_j*dt)*n)`.
    /// For one component of weight 1 that is exactly the published code's
    /// `sin((omega*dt)*n)` (`0 + 1 * s` is `s` in IEEE arithmetic).
    #[inline]
    pub fn at(&self, dt: f64, n: usize) -> f64 {
        self.components.iter().fold(0.0, |acc, &(w, weight)| acc + weight * ((w * dt) * n as f64).sin())
    }
}

/// The drive's phase factor at each step `n < steps` ([`Waveform::at`]).
pub fn drive_table(waveform: &Waveform, dt: f64, steps: usize) -> std::sync::Arc<[f64]> {
    (0..steps).map(|n| waveform.at(dt, n)).collect()
}

/// What a run is about to integrate, for observers.
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// Time step.
    pub dt: f64,
    /// Steps.
    pub steps: usize,
    /// Drive frequency (the first component's).
    pub omega: f64,
    /// The drive's waveform.
    pub waveform: Waveform,
    /// The driven particles (inputs, then bias ports).
    pub driven: Vec<usize>,
    /// Output particle.
    pub output: usize,
    /// Further output particles.
    pub more_outputs: Vec<usize>,
    /// Drive direction.
    pub direction: Direction,
    /// Each lane's label (its case).
    pub labels: Vec<String>,
    /// Each lane's amplitudes of the driven particles, padded with zeros.
    pub amplitudes: Vec<Amplitudes>,
    /// The starting positions (the relaxed packing).
    pub x0: Vec<f64>,
    /// The starting positions, y.
    pub y0: Vec<f64>,
}

/// Receives every frame of a run, lane by lane, when recording.
pub trait Observer {
    /// Called once before the first step.
    fn start(&mut self, _info: &RunInfo) {}
    /// Called after the drive is applied at `step` (positions of lane `lane`).
    fn frame(&mut self, lane: usize, step: usize, x: &[f64], y: &[f64]);
    /// Whether [`Observer::frame`] is to be called at `step`; a run copies
    /// no positions out at the steps no observer wants.
    fn wants(&self, _step: usize) -> bool {
        true
    }
}

/// The result of one lane.
#[derive(Debug, Clone, Default)]
pub struct LaneResult {
    /// Output coordinate (along the drive direction) at each step. Sample n
    /// is taken, as the published code does, after the drift of step n (the
    /// free disks are then at time `(n+1) dt`) and after the inputs are set
    /// to their drive at `t_n = n dt`.
    pub output: Vec<f64>,
    /// The further outputs' coordinates ([`RunConfig::more_outputs`]), sampled
    /// like `output`.
    pub more_outputs: Vec<Vec<f64>>,
    /// Largest overlap `1 - r/D` of any contact seen, when (step) and between
    /// which disks.
    pub max_overlap: (f64, usize, [usize; 2]),
    /// Smallest wall gap `g/R` of any disk seen, when (step) and which disk.
    pub min_wall_gap: (f64, usize, usize),
}

/// The result of a run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// One per lane.
    pub lanes: Vec<LaneResult>,
    /// Neighbour-list builds.
    pub list_builds: usize,
    /// Final positions and velocities (x, y, vx, vy) of every lane.
    pub final_states: Vec<[Vec<f64>; 4]>,
}

/// One lane of a run: which system it integrates, from which packing, with
/// which input amplitudes.
#[derive(Debug, Clone, Copy)]
pub struct LaneSpec<'a> {
    /// The system (every lane of a run has the same particles, see
    /// `kernel::same_particles`).
    pub sys: &'a System,
    /// Starting positions x (at rest).
    pub x0: &'a [f64],
    /// Starting positions y.
    pub y0: &'a [f64],
    /// The driven particles' amplitudes (0: not driven in this lane).
    pub amps: Amplitudes,
    /// The lane's label (its case), for messages and observers.
    pub label: &'a str,
    /// The lane's own starting velocities (x, y) of every particle, in
    /// place of `RunConfig::initial_velocity`; with the second-order scheme
    /// its first acceleration then has the damping of those velocities, as
    /// at every later step (a lane taking up a state the period map left).
    pub v0: Option<(&'a [f64], &'a [f64])>,
}

impl LaneSpec<'_> {
    /// The same packing with neither input driven (label `00`): a lane that fills a run
    /// whose result nobody reads. It stays at its relaxed positions, so it
    /// never rebuilds its neighbour list, and as every lane's arithmetic is
    /// its own it leaves the other lanes' results unchanged.
    pub fn at_rest(self) -> Self {
        LaneSpec { amps: [0.0; MAX_DRIVEN], label: "00", v0: None, ..self }
    }
}

/// Integrate `L` lanes of one system from positions `(x0, y0)` at rest;
/// `amps[l]` holds lane l's amplitudes of the driven particles (as many
/// as `cfg.driven`; missing ones are 0).
pub fn run<const L: usize>(
    sys: &System,
    x0: &[f64],
    y0: &[f64],
    cfg: &RunConfig,
    amps: [impl AsRef<[f64]>; L],
    labels: [&str; L],
    observer: Option<&mut dyn Observer>,
) -> Result<RunResult, Error> {
    let lanes: [LaneSpec<'_>; L] =
        std::array::from_fn(|l| LaneSpec { sys, x0, y0, amps: padded(amps[l].as_ref()), label: labels[l], v0: None });
    run_lanes(lanes, cfg, observer)
}

/// Integrate `L` lanes, each of its own system and packing (for example the
/// cases of several genomes of one scene). Every lane's arithmetic is the
/// same as in a run of its system alone: a lane's result does not depend on
/// the other lanes. The observer, if any, is told lane 0's packing.
pub fn run_lanes<const L: usize>(
    lanes: [LaneSpec<'_>; L],
    cfg: &RunConfig,
    observer: Option<&mut dyn Observer>,
) -> Result<RunResult, Error> {
    let sys = lanes[0].sys;
    for (l, spec) in lanes.iter().enumerate() {
        if !crate::physics::kernel::same_particles(sys, spec.sys) || spec.x0.len() != sys.n || spec.y0.len() != sys.n {
            return Err(Error::Invalid(format!(
                "lane {l} ({}) of a run has other particles, box or effects than lane 0 ({})",
                spec.label, lanes[0].label
            )));
        }
    }
    #[cfg(target_arch = "x86_64")]
    if crate::physics::simd::avx2_fma() {
        if L == 4 {
            let lanes: [LaneSpec<'_>; 4] = std::array::from_fn(|l| lanes[l]);
            // SAFETY: the CPU supports AVX2 and FMA, checked just above.
            return unsafe { run_avx2::<4, crate::physics::simd::Avx4>(lanes, cfg, observer) };
        }
        // SAFETY: as above.
        return unsafe { run_avx2::<L, Pack<L>>(lanes, cfg, observer) };
    }
    run_impl::<L, Pack<L>>(lanes, cfg, observer)
}

/// [`run_impl`] compiled with AVX2 and FMA enabled.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_avx2<const L: usize, V: Lane<L>>(
    lanes: [LaneSpec<'_>; L],
    cfg: &RunConfig,
    observer: Option<&mut dyn Observer>,
) -> Result<RunResult, Error> {
    run_impl::<L, V>(lanes, cfg, observer)
}

/// The run, in the arithmetic `V`.
#[inline(always)]
fn run_impl<const L: usize, V: Lane<L>>(
    specs: [LaneSpec<'_>; L],
    cfg: &RunConfig,
    mut observer: Option<&mut dyn Observer>,
) -> Result<RunResult, Error> {
    let sys = specs[0].sys;
    let systems = specs.map(|s| s.sys);
    let n = sys.n;
    let dt = cfg.dt;
    let mut x: Lanes<L> = (0..n).map(|i| specs.map(|s| s.x0[i])).collect();
    let mut y: Lanes<L> = (0..n).map(|i| specs.map(|s| s.y0[i])).collect();
    let mut motion: Vec<Motion<L>> = (0..n)
        .map(|i| {
            let (mut vx, mut vy) = match &cfg.initial_velocity {
                Some((u, w)) => ([u[i]; L], [w[i]; L]),
                None => ([0.0; L], [0.0; L]),
            };
            for (l, spec) in specs.iter().enumerate() {
                if let Some((u, w)) = spec.v0 {
                    (vx[l], vy[l]) = (u[i], w[i]);
                }
            }
            Motion { vx, vy, ax: [0.0; L], ay: [0.0; L] }
        })
        .collect();
    let mut fx: Lanes<L> = vec![[0.0; L]; n];
    let mut fy: Lanes<L> = vec![[0.0; L]; n];
    let consts = LaneConstants::<L>::for_lanes(systems);
    let mut nb = Neighbors::<L>::for_lanes(systems, cfg.neighbor_list, &x, &y);
    // The first drift uses the forces of the starting configuration (zero, to the relaxation's tolerance, for a
    // relaxed packing, whose published integration starts from a = 0).
    conservative_forces::<L>(sys, &consts, &mut nb, &x, &y, &mut fx, &mut fy);
    let lane_damping = match (cfg.scheme, sys.damping()) {
        (Scheme::SecondOrder, Some(b)) => Some(b),
        _ => None,
    };
    for ((m, c), (f, g)) in motion.iter_mut().zip(&consts.particles).zip(fx.iter().zip(&fy)) {
        for l in 0..L {
            m.ax[l] = f[l] * c.inv_mass[l];
            m.ay[l] = g[l] * c.inv_mass[l];
            if let (Some(b), Some(_)) = (lane_damping, specs[l].v0) {
                // As the trapezoidal kick leaves it: `F/m - B v/m`.
                m.ax[l] = effects::damping_force(-b, m.vx[l]).mul_add(c.inv_mass[l], m.ax[l]);
                m.ay[l] = effects::damping_force(-b, m.vy[l]).mul_add(c.inv_mass[l], m.ay[l]);
            }
        }
    }
    // The step loop adds the contacts into zeroed force arrays.
    fx.fill([0.0; L]);
    fy.fill([0.0; L]);
    let mut lanes: Vec<LaneResult> = (0..L)
        .map(|_| LaneResult {
            output: Vec::with_capacity(cfg.steps),
            more_outputs: cfg.more_outputs.iter().map(|_| Vec::with_capacity(cfg.steps)).collect(),
            max_overlap: (0.0, 0, [0, 0]),
            min_wall_gap: (f64::INFINITY, 0, 0),
        })
        .collect();
    let labels = specs.map(|s| s.label);
    let amps = specs.map(|s| s.amps);
    if let Some(obs) = observer.as_deref_mut() {
        obs.start(&RunInfo {
            dt,
            steps: cfg.steps,
            omega: cfg.waveform.omega(),
            waveform: cfg.waveform.clone(),
            driven: cfg.driven.clone(),
            output: cfg.output,
            more_outputs: cfg.more_outputs.clone(),
            direction: cfg.direction,
            labels: labels.iter().map(|s| s.to_string()).collect(),
            amplitudes: amps.to_vec(),
            x0: specs[0].x0.to_vec(),
            y0: specs[0].y0.to_vec(),
        });
    }
    // The second-order scheme takes the trapezoid's excess impulse off a
    // step in which a spring engages or lets go (the paper's does not).
    let kinks = (cfg.scheme == Scheme::SecondOrder).then(|| Kinks {
        x: x.clone(),
        y: y.clone(),
        before: Vec::new(),
        after: Vec::new(),
        same_list: false,
    });
    // 1. positions (the first drift; each later one closes the previous step)
    let (dt_p, dt2h_p) = (Pack::splat(dt), Pack::splat(dt * dt / 2.0));
    for ((px, py), m) in x.iter_mut().zip(y.iter_mut()).zip(&motion) {
        *px = drift(Pack(*px), Pack(m.vx), Pack(m.ax), dt_p, dt2h_p).0;
        *py = drift(Pack(*py), Pack(m.vy), Pack(m.ay), dt_p, dt2h_p).0;
    }
    // Each driven particle's positions at rest along the drive and across
    // it, and its amplitude, in every lane.
    let (along, across) = match cfg.direction {
        Direction::X => (specs.map(|s| s.x0), specs.map(|s| s.y0)),
        Direction::Y => (specs.map(|s| s.y0), specs.map(|s| s.x0)),
    };
    let ports: Vec<Port<L>> = cfg
        .driven
        .iter()
        .enumerate()
        .map(|(k, &i)| Port {
            i,
            rest: std::array::from_fn(|l| along[l][i]),
            fixed: std::array::from_fn(|l| across[l][i]),
            amp: std::array::from_fn(|l| amps[l][k]),
        })
        .collect();
    let mut st = Steps {
        sys,
        cfg,
        ports: &ports,
        labels,
        consts: &consts,
        nb: &mut nb,
        x: &mut x,
        y: &mut y,
        motion: &mut motion,
        fx: &mut fx,
        fy: &mut fy,
        lanes: &mut lanes,
        observer,
        kinks,
    };
    // The effects and the damping rule are compile-time parameters of the
    // step loop, so that it carries no code for what the system lacks.
    crate::physics::kernel::with_effects!(sys, |WALLS, TETHER| match (cfg.scheme, sys.damping()) {
        (_, None) => st.run::<V, WALLS, TETHER, _>(Undamped),
        (Scheme::Paper, Some(b)) => st.run::<V, WALLS, TETHER, _>(Lagged(b)),
        (Scheme::SecondOrder, Some(b)) => {
            let im = consts.particles.iter().map(|c| c.inv_mass.map(|im| 1.0 / (1.0 + b * dt * 0.5 * im))).collect();
            st.run::<V, WALLS, TETHER, _>(&Trapezoidal { b, implicit: im })
        }
    })?;
    let final_states = (0..L)
        .map(|l| {
            [
                crate::physics::kernel::lane(&x, l),
                crate::physics::kernel::lane(&y, l),
                motion.iter().map(|m| m.vx[l]).collect(),
                motion.iter().map(|m| m.vy[l]).collect(),
            ]
        })
        .collect();
    Ok(RunResult { lanes, list_builds: nb.builds, final_states })
}

/// Velocity Verlet's position step `p + v dt + a dt^2/2`, as two fused
/// multiply-adds.
#[inline(always)]
fn drift<V: Real>(p: V, v: V, a: V, dt: V, dt2h: V) -> V {
    a.mul_add(dt2h, v.mul_add(dt, p))
}

/// A particle's velocity and last acceleration in every lane.
#[derive(Debug, Clone, Copy)]
struct Motion<const L: usize> {
    vx: [f64; L],
    vy: [f64; L],
    ax: [f64; L],
    ay: [f64; L],
}

/// A driven particle in every lane: its position along the drive at rest,
/// its fixed position across it, and its amplitude.
struct Port<const L: usize> {
    i: usize,
    rest: [f64; L],
    fixed: [f64; L],
    amp: [f64; L],
}

/// The state the step loop works on.
struct Steps<'a, 'o, const L: usize> {
    sys: &'a System,
    cfg: &'a RunConfig,
    /// The driven particles.
    ports: &'a [Port<L>],
    labels: [&'a str; L],
    consts: &'a LaneConstants<L>,
    nb: &'a mut Neighbors<L>,
    x: &'a mut Lanes<L>,
    y: &'a mut Lanes<L>,
    motion: &'a mut Vec<Motion<L>>,
    fx: &'a mut Lanes<L>,
    fy: &'a mut Lanes<L>,
    lanes: &'a mut Vec<LaneResult>,
    observer: Option<&'a mut (dyn Observer + 'o)>,
    /// With the second-order scheme, what finds the contacts and walls
    /// that engage or let go within a step ([`effects::crossing_excess`]).
    kinks: Option<Kinks<L>>,
}

/// The positions at the start of the step, and each listed pair's lanes in
/// contact there and at its end (see [`Neighbors::crossings`]).
struct Kinks<const L: usize> {
    x: Lanes<L>,
    y: Lanes<L>,
    before: Vec<u32>,
    after: Vec<u32>,
    /// Whether `before` is of the list in use (not rebuilt since).
    same_list: bool,
}

impl<const L: usize> Steps<'_, '_, L> {
    #[inline(always)]
    fn run<V: Lane<L>, const WALLS: bool, const TETHER: bool, K: Kick<L>>(&mut self, kick: K) -> Result<(), Error> {
        let (sys, cfg) = (self.sys, self.cfg);
        let n = sys.n;
        let b = &sys.boundary;
        let dt = cfg.dt;
        let (dt2h, half_dt) = (dt * dt / 2.0, dt / 2.0);
        let mut scratch_x = if self.observer.is_some() { vec![0.0; n] } else { Vec::new() };
        let mut scratch_y = scratch_x.clone();
        let out = cfg.output;
        let rebuild_at2 = V::splat(self.nb.rebuild_at2());
        let drive = cfg.drive_table();
        let (dt_v, dt2h_v, half_dt_v) = (V::splat(dt), V::splat(dt2h), V::splat(half_dt));
        // Whether some particle may have moved past the list's trigger (the
        // first drift is checked in full).
        let mut moved = true;
        // Whether the tether's x displacement needs its minimum image (the
        // same forces either way; skipped where it cannot change them).
        let mut tether_wrap = TETHER && !self.nb.tethers_image_free(b, self.consts);
        for (step, &s) in drive[..cfg.steps].iter().enumerate() {
            let (x, y) = (&mut *self.x, &mut *self.y);
            // 2. drive: each input's lanes written at once, so that the
            // loads of them that follow read one store.
            let (along, across) = match cfg.direction {
                Direction::X => (&mut *x, &mut *y),
                Direction::Y => (&mut *y, &mut *x),
            };
            for p in self.ports {
                along[p.i] = std::array::from_fn(|l| p.amp[l] * s + p.rest[l]);
                across[p.i] = p.fixed;
            }
            for (lane, &o) in self.lanes.iter_mut().zip(&along[out]) {
                lane.output.push(o);
            }
            for (k, &i) in cfg.more_outputs.iter().enumerate() {
                for (lane, &o) in self.lanes.iter_mut().zip(&along[i]) {
                    lane.more_outputs[k].push(o);
                }
            }
            if let Some(obs) = self.observer.as_deref_mut().filter(|o| o.wants(step)) {
                for l in 0..L {
                    for i in 0..n {
                        scratch_x[i] = x[i][l];
                        scratch_y[i] = y[i][l];
                    }
                    obs.frame(l, step, &scratch_x, &scratch_y);
                }
            }
            if step % 256 == 255 || step + 1 == cfg.steps {
                check_finite(x, y, step, &self.labels)?;
                track_extremes(sys, self.nb, x, y, step, self.lanes);
            }
            // 3. forces at the new positions: the contacts first (into `fx`,
            // `fy`, zeroed by the previous pass), then, in one pass over the
            // particles, their own forces, 4. velocities and the next step's
            // 1. positions, noting whether a list has to be rebuilt. The drive
            // moves the inputs after that pass; they are checked here.
            let rebuilt = if moved {
                self.nb.update(sys, x, y)
            } else {
                self.nb.update_checking(sys, x, y, cfg.driven.iter().copied())
            };
            if TETHER && rebuilt {
                tether_wrap = !self.nb.tethers_image_free(b, self.consts);
            }
            match self.kinks.as_mut() {
                Some(k) => {
                    if sys.effects.contains(Effect::Contact) {
                        self.nb.add_contact_forces_touching::<V, true>(x, y, self.fx, self.fy, b, &mut k.after);
                    }
                    let touching = (k.same_list && !rebuilt).then_some((&k.before[..], &k.after[..]));
                    let (motion, consts) = (&mut *self.motion, self.consts);
                    self.nb.crossings::<V>(sys, (&k.x, &k.y), (x, y), WALLS, touching, |i, l, gx, gy| {
                        let im = consts.particles[i].inv_mass[l];
                        motion[i].vx[l] -= gx * im * half_dt;
                        motion[i].vy[l] -= gy * im * half_dt;
                    });
                    k.x.copy_from_slice(x);
                    k.y.copy_from_slice(y);
                    std::mem::swap(&mut k.before, &mut k.after);
                    k.same_list = true;
                }
                None if sys.effects.contains(Effect::Contact) => {
                    self.nb.add_contact_forces_in::<V>(x, y, self.fx, self.fy, b);
                }
                None => {}
            }
            let drifts = step + 1 < cfg.steps;
            let nb = &*self.nb;
            // The largest squared move of a particle in each lane.
            let mut travel = V::splat(0.0);
            let forces = self.fx.iter_mut().zip(self.fy.iter_mut());
            let state = x.iter_mut().zip(y.iter_mut()).zip(self.motion.iter_mut());
            let fixed = self.consts.particles.iter().zip(&nb.wall_free).zip(nb.saved());
            for (i, ((((px, py), m), (f, g)), ((c, &wall_free), (sx, sy)))) in
                state.zip(forces).zip(fixed).enumerate().take(n)
            {
                let (mut qx, mut qy) = (V::load(px), V::load(py));
                // A particle the lists keep away from the walls gets no
                // wall force (it would be zero).
                let contacts = (V::load(f), V::load(g));
                let (fxi, fyi) = if WALLS && !wall_free {
                    particle_force::<L, V, true, TETHER>(b, c, qx, qy, contacts, tether_wrap)
                } else {
                    particle_force::<L, V, false, TETHER>(b, c, qx, qy, contacts, tether_wrap)
                };
                V::splat(0.0).store(f);
                V::splat(0.0).store(g);
                let inv_m = V::load(&c.inv_mass);
                let (vx, ax) = kick.apply(i, V::load(&m.vx), V::load(&m.ax), fxi, inv_m, half_dt_v);
                let (vy, ay) = kick.apply(i, V::load(&m.vy), V::load(&m.ay), fyi, inv_m, half_dt_v);
                vx.store(&mut m.vx);
                ax.store(&mut m.ax);
                vy.store(&mut m.vy);
                ay.store(&mut m.ay);
                if drifts {
                    qx = drift(qx, vx, ax, dt_v, dt2h_v);
                    qy = drift(qy, vy, ay, dt_v, dt2h_v);
                    qx.store(px);
                    qy.store(py);
                    travel = travel.max(crate::physics::kernel::travel2_since(sx, sy, qx, qy));
                }
            }
            moved = travel.at_least(rebuild_at2) != 0;
        }
        Ok(())
    }
}

/// How the velocity half-steps treat damping.
trait Kick<const L: usize>: Copy {
    /// Close particle `i`'s velocity step `v` with the force `f`; returns
    /// the new velocity and the acceleration kept for the next drift.
    fn apply<V: Lane<L>>(&self, i: usize, v: V, a: V, f: V, inv_m: V, half_dt: V) -> (V, V);
}

/// No damping: `a_new = F/m; v += (a_old + a_new) dt/2; a_old = a_new`.
#[derive(Clone, Copy)]
struct Undamped;

/// The paper's scheme: damping `-B v` from the velocity before the step is
/// added to the force, then as [`Undamped`].
#[derive(Clone, Copy)]
struct Lagged(f64);

/// Trapezoidal damping: `v_new = (v + (a_old + a_c) dt/2) / (1 + B dt/2m)`,
/// `a_old = a_c - B v_new / m` (second order); `implicit[i]` holds particle
/// i's `1 / (1 + B dt/2m)`.
#[derive(Clone)]
struct Trapezoidal<const L: usize> {
    b: f64,
    implicit: Lanes<L>,
}

impl<const L: usize> Kick<L> for Undamped {
    #[inline(always)]
    fn apply<V: Lane<L>>(&self, _: usize, v: V, a: V, f: V, inv_m: V, half_dt: V) -> (V, V) {
        let na = f * inv_m;
        ((a + na).mul_add(half_dt, v), na)
    }
}

impl<const L: usize> Kick<L> for Lagged {
    #[inline(always)]
    fn apply<V: Lane<L>>(&self, _: usize, v: V, a: V, f: V, inv_m: V, half_dt: V) -> (V, V) {
        let na = effects::add_damping_force(f, V::splat(-self.0), v) * inv_m;
        ((a + na).mul_add(half_dt, v), na)
    }
}

impl<const L: usize> Kick<L> for &Trapezoidal<L> {
    #[inline(always)]
    fn apply<V: Lane<L>>(&self, i: usize, v: V, a: V, f: V, inv_m: V, half_dt: V) -> (V, V) {
        let ac = f * inv_m;
        let v = (a + ac).mul_add(half_dt, v) * V::load(&self.implicit[i]);
        (v, effects::damping_force(V::splat(-self.b), v).mul_add(inv_m, ac))
    }
}

fn check_finite<const L: usize>(x: &Lanes<L>, y: &Lanes<L>, step: usize, labels: &[&str; L]) -> Result<(), Error> {
    for i in 0..x.len() {
        for l in 0..L {
            if !x[i][l].is_finite() || !y[i][l].is_finite() {
                return Err(Error::Numerical {
                    context: format!("case {}", labels[l]),
                    message: format!(
                        "particle {i} left the finite numbers by step {step} (x = {}, y = {}); the time step is likely too large",
                        x[i][l], y[i][l]
                    ),
                });
            }
        }
    }
    Ok(())
}

/// Sampled every 256 steps: the deepest contact overlap and the closest
/// approach to a wall, so that unphysical states can be reported.
fn track_extremes<const L: usize>(
    sys: &System,
    nb: &Neighbors<L>,
    x: &Lanes<L>,
    y: &Lanes<L>,
    step: usize,
    lanes: &mut [LaneResult],
) {
    let b = sys.boundary;
    for (l, lr) in lanes.iter_mut().enumerate() {
        for p in nb.listed(l) {
            let (i, j) = (p.i as usize, p.j as usize);
            let dx = b.wrap(x[i][l] - x[j][l]);
            let dy = y[i][l] - y[j][l];
            let ov = 1.0 - (dx * dx + dy * dy).sqrt() * p.inv_d;
            if ov > lr.max_overlap.0 {
                lr.max_overlap = (ov, step, [i, j]);
            }
        }
        if sys.effects.contains(Effect::Walls) {
            for (i, (yi, r)) in y.iter().zip(&sys.radius).enumerate() {
                let g = yi[l].min(b.ly - yi[l]) / r;
                if g < lr.min_wall_gap.0 {
                    lr.min_wall_gap = (g, step, i);
                }
            }
        }
    }
}
