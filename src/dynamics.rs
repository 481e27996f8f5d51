//! Driven dynamics: velocity Verlet with prescribed input displacements.
//!
//! Up to four input cases are advanced together as lanes of one run (see
//! [`crate::kernel`]). The time loop is compiled twice, once for the
//! portable baseline and once with AVX2 enabled, and the faster one is chosen
//! at run time; both perform the same IEEE operations in the same order, so
//! they give identical results.

use crate::error::Error;
use crate::kernel::{conservative_forces, particle_force, LaneConstants, Lanes, Neighbors};
use crate::scene::{Direction, NeighborList, Scheme};
use crate::system::System;

/// What a run integrates.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// Time step.
    pub dt: f64,
    /// Number of steps.
    pub steps: usize,
    /// Integration scheme.
    pub scheme: Scheme,
    /// Contact search.
    pub neighbor_list: NeighborList,
    /// Drive angular frequency.
    pub omega: f64,
    /// The two input particles.
    pub inputs: [usize; 2],
    /// The output particle.
    pub output: usize,
    /// Drive and read-out direction.
    pub direction: Direction,
    /// Initial velocities (x, y) of every particle; `None` starts at rest.
    pub initial_velocity: Option<(Vec<f64>, Vec<f64>)>,
}

/// What a run is about to integrate, for observers.
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// Time step.
    pub dt: f64,
    /// Steps.
    pub steps: usize,
    /// Drive frequency.
    pub omega: f64,
    /// Input particles.
    pub inputs: [usize; 2],
    /// Output particle.
    pub output: usize,
    /// Drive direction.
    pub direction: Direction,
    /// Each lane's label (its case).
    pub labels: Vec<String>,
    /// Each lane's input amplitudes.
    pub amplitudes: Vec<[f64; 2]>,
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
    /// Final positions and velocities, lane 0 (for tests and diagnostics).
    pub final_state: [Vec<f64>; 4],
}

/// The drive displacement of an input with amplitude `a` at step `n`, exactly
/// as the published code computes it: `a * sin((omega*dt)*n)`.
#[inline(always)]
pub fn drive_offset(a: f64, omega: f64, dt: f64, n: usize) -> f64 {
    a * ((omega * dt) * n as f64).sin()
}

/// Integrate `L` lanes from positions `(x0, y0)` at rest; `amps[l]` holds
/// lane l's amplitudes of the two inputs.
pub fn run<const L: usize>(
    sys: &System,
    x0: &[f64],
    y0: &[f64],
    cfg: &RunConfig,
    amps: [[f64; 2]; L],
    labels: [&str; L],
    observer: Option<&mut dyn Observer>,
) -> Result<RunResult, Error> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { run_avx2::<L>(sys, x0, y0, cfg, amps, labels, observer) };
        }
    }
    run_impl::<L>(sys, x0, y0, cfg, amps, labels, observer)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn run_avx2<const L: usize>(
    sys: &System,
    x0: &[f64],
    y0: &[f64],
    cfg: &RunConfig,
    amps: [[f64; 2]; L],
    labels: [&str; L],
    observer: Option<&mut dyn Observer>,
) -> Result<RunResult, Error> {
    run_impl::<L>(sys, x0, y0, cfg, amps, labels, observer)
}

#[inline(always)]
fn run_impl<const L: usize>(
    sys: &System,
    x0: &[f64],
    y0: &[f64],
    cfg: &RunConfig,
    amps: [[f64; 2]; L],
    labels: [&str; L],
    mut observer: Option<&mut dyn Observer>,
) -> Result<RunResult, Error> {
    let n = sys.n;
    let dt = cfg.dt;
    let dt2h = dt * dt / 2.0;
    let half_dt = dt / 2.0;
    let mut x: Lanes<L> = crate::kernel::to_lanes(x0);
    let mut y: Lanes<L> = crate::kernel::to_lanes(y0);
    let (mut vx, mut vy): (Lanes<L>, Lanes<L>) = match &cfg.initial_velocity {
        Some((u, w)) => (crate::kernel::to_lanes(u), crate::kernel::to_lanes(w)),
        None => (vec![[0.0; L]; n], vec![[0.0; L]; n]),
    };
    let mut ax: Lanes<L> = vec![[0.0; L]; n];
    let mut ay: Lanes<L> = vec![[0.0; L]; n];
    let mut fx: Lanes<L> = vec![[0.0; L]; n];
    let mut fy: Lanes<L> = vec![[0.0; L]; n];
    let consts = LaneConstants::<L>::new(sys);
    let inv_m = &consts.inv_mass;
    let damping = sys.effects.damping;
    // Second-order scheme: v_new = (v + dt/2 (a_old + a_c)) / (1 + B dt / 2m).
    let implicit: Lanes<L> = match (cfg.scheme, damping) {
        (Scheme::SecondOrder, Some(b)) => inv_m.iter().map(|im| im.map(|im| 1.0 / (1.0 + b * dt * 0.5 * im))).collect(),
        _ => vec![[1.0; L]; n],
    };
    let mut nb = Neighbors::<L>::new(sys, cfg.neighbor_list, &x, &y);
    // The first drift uses the forces of the starting configuration (zero, to the relaxation's tolerance, for a
    // relaxed packing, whose published integration starts from a = 0).
    conservative_forces::<L>(sys, &consts, &mut nb, &x, &y, &mut fx, &mut fy);
    for i in 0..n {
        for l in 0..L {
            ax[i][l] = fx[i][l] * inv_m[i][l];
            ay[i][l] = fy[i][l] * inv_m[i][l];
        }
    }
    let [in1, in2] = cfg.inputs;
    let (base1, base2) = match cfg.direction {
        Direction::X => (x0[in1], x0[in2]),
        Direction::Y => (y0[in1], y0[in2]),
    };
    let (fix1, fix2) = match cfg.direction {
        Direction::X => (y0[in1], y0[in2]),
        Direction::Y => (x0[in1], x0[in2]),
    };
    let mut lanes: Vec<LaneResult> = (0..L)
        .map(|_| LaneResult {
            output: Vec::with_capacity(cfg.steps),
            max_overlap: (0.0, 0, [0, 0]),
            min_wall_gap: (f64::INFINITY, 0, 0),
        })
        .collect();
    if let Some(obs) = observer.as_deref_mut() {
        obs.start(&RunInfo {
            dt,
            steps: cfg.steps,
            omega: cfg.omega,
            inputs: cfg.inputs,
            output: cfg.output,
            direction: cfg.direction,
            labels: labels.iter().map(|s| s.to_string()).collect(),
            amplitudes: amps.to_vec(),
            x0: x0.to_vec(),
            y0: y0.to_vec(),
        });
    }
    let mut scratch_x = if observer.is_some() { vec![0.0; n] } else { Vec::new() };
    let mut scratch_y = scratch_x.clone();
    let out = cfg.output;
    // 1. positions (the first drift; each later one closes the previous step)
    drift(x.as_flattened_mut(), vx.as_flattened(), ax.as_flattened(), dt, dt2h);
    drift(y.as_flattened_mut(), vy.as_flattened(), ay.as_flattened(), dt, dt2h);
    let scheme = match (cfg.scheme, damping) {
        (_, None) => Kick::Undamped,
        (Scheme::Paper, Some(b)) => Kick::Lagged(b),
        (Scheme::SecondOrder, Some(b)) => Kick::Trapezoidal(b),
    };
    for step in 0..cfg.steps {
        // 2. drive
        let s = ((cfg.omega * dt) * step as f64).sin();
        for l in 0..L {
            let (d1, d2) = (amps[l][0] * s + base1, amps[l][1] * s + base2);
            match cfg.direction {
                Direction::X => {
                    x[in1][l] = d1;
                    y[in1][l] = fix1;
                    x[in2][l] = d2;
                    y[in2][l] = fix2;
                }
                Direction::Y => {
                    y[in1][l] = d1;
                    x[in1][l] = fix1;
                    y[in2][l] = d2;
                    x[in2][l] = fix2;
                }
            }
            let o = match cfg.direction {
                Direction::X => x[out][l],
                Direction::Y => y[out][l],
            };
            lanes[l].output.push(o);
        }
        if let Some(obs) = observer.as_deref_mut().filter(|o| o.wants(step)) {
            for l in 0..L {
                for i in 0..n {
                    scratch_x[i] = x[i][l];
                    scratch_y[i] = y[i][l];
                }
                obs.frame(l, step, &scratch_x, &scratch_y);
            }
        }
        if step % 256 == 255 || step + 1 == cfg.steps {
            check_finite(&x, &y, step, &labels)?;
            track_extremes(sys, &nb, &x, &y, step, &mut lanes);
        }
        // 3. forces at the new positions, 4. velocities, and the next step's
        // 1. positions, in one pass over the particles.
        nb.update(sys, &x, &y);
        if sys.effects.contact {
            nb.pair_pass(&x, &y, &sys.boundary);
        }
        let last = step + 1 == cfg.steps;
        for i in 0..n {
            // Work on register copies: the lane arrays live in separate
            // vectors the compiler cannot prove apart.
            let (fxi, fyi) = particle_force(sys, &consts, &nb, i, &x[i], &y[i]);
            let (im, c) = (inv_m[i], implicit[i]);
            let (mut v, mut a) = (vx[i], ax[i]);
            scheme.apply(&mut v, &mut a, fxi, &im, &c, half_dt);
            let (mut w, mut b) = (vy[i], ay[i]);
            scheme.apply(&mut w, &mut b, fyi, &im, &c, half_dt);
            (vx[i], ax[i], vy[i], ay[i]) = (v, a, w, b);
            if !last {
                let (mut px, mut py) = (x[i], y[i]);
                for l in 0..L {
                    px[l] = px[l] + v[l] * dt + a[l] * dt2h;
                    py[l] = py[l] + w[l] * dt + b[l] * dt2h;
                }
                (x[i], y[i]) = (px, py);
            }
        }
    }
    let final_state = [
        crate::kernel::lane(&x, 0),
        crate::kernel::lane(&y, 0),
        crate::kernel::lane(&vx, 0),
        crate::kernel::lane(&vy, 0),
    ];
    Ok(RunResult { lanes, list_builds: nb.builds, final_state })
}

/// `p += v dt + a dt^2/2`.
#[inline(always)]
fn drift(p: &mut [f64], v: &[f64], a: &[f64], dt: f64, dt2h: f64) {
    let (v, a) = (&v[..p.len()], &a[..p.len()]);
    for k in 0..p.len() {
        p[k] = p[k] + v[k] * dt + a[k] * dt2h;
    }
}

/// How the velocity half-steps treat damping.
#[derive(Clone, Copy)]
enum Kick {
    /// No damping: `a_new = F/m; v += (a_old + a_new) dt/2; a_old = a_new`.
    Undamped,
    /// The paper's scheme: damping `-B v` from the velocity before the step
    /// is added to the force, then as `Undamped`.
    Lagged(f64),
    /// Trapezoidal damping: `v_new = (v + (a_old + a_c) dt/2) / (1 + B dt/2m)`,
    /// `a_old = a_c - B v_new / m` (second order).
    Trapezoidal(f64),
}

impl Kick {
    #[inline(always)]
    fn apply<const L: usize>(
        self,
        v: &mut [f64; L],
        a: &mut [f64; L],
        f: [f64; L],
        inv_m: &[f64; L],
        implicit: &[f64; L],
        half_dt: f64,
    ) {
        match self {
            Kick::Undamped => {
                for l in 0..L {
                    let na = f[l] * inv_m[l];
                    v[l] += (a[l] + na) * half_dt;
                    a[l] = na;
                }
            }
            Kick::Lagged(b) => {
                for l in 0..L {
                    let na = (f[l] - b * v[l]) * inv_m[l];
                    v[l] += (a[l] + na) * half_dt;
                    a[l] = na;
                }
            }
            Kick::Trapezoidal(b) => {
                for l in 0..L {
                    let ac = f[l] * inv_m[l];
                    v[l] = (v[l] + (a[l] + ac) * half_dt) * implicit[l];
                    a[l] = ac - b * v[l] * inv_m[l];
                }
            }
        }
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
        for p in &nb.pairs {
            let (i, j) = (p.i as usize, p.j as usize);
            let dx = b.wrap(x[i][l] - x[j][l]);
            let dy = y[i][l] - y[j][l];
            let ov = 1.0 - (dx * dx + dy * dy).sqrt() * p.inv_d;
            if ov > lr.max_overlap.0 {
                lr.max_overlap = (ov, step, [i, j]);
            }
        }
        if sys.effects.walls {
            for (i, (yi, r)) in y.iter().zip(&sys.radius).enumerate() {
                let g = yi[l].min(b.ly - yi[l]) / r;
                if g < lr.min_wall_gap.0 {
                    lr.min_wall_gap = (g, step, i);
                }
            }
        }
    }
}
