//! Text renderings of results for people.

use crate::evaluate::Evaluation;
use std::fmt::Write;

/// A human-readable summary of an evaluation.
pub fn evaluation_text(e: &Evaluation) -> String {
    let mut s = String::new();
    let _ =
        writeln!(s, "scene     {}{}", e.scene, e.preset.as_ref().map(|p| format!(" (preset {p})")).unwrap_or_default());
    let _ = writeln!(s, "genome    {}", e.genome);
    if !e.gains.is_empty() {
        let _ = writeln!(
            s,
            "drive     omega = {}, dt = {:.6e}, {} steps per case, estimator {}",
            e.omega, e.dt, e.steps, e.estimator
        );
        for (k, g) in &e.gains {
            let _ = writeln!(s, "gain      {k} = {g:.9}");
        }
    }
    let _ = writeln!(s, "fitness   {} = {:.9}", e.fitness.name, e.fitness.value);
    if let Some(b) = &e.band_gap {
        let _ = writeln!(s, "band gap  {:.9} (from {:.6} to {:.6})", b.width, b.low, b.high);
    }
    if let Some(t) = &e.twin {
        let _ = writeln!(
            s,
            "twin      eps = {:.1e}: largest relative gain change {:.3e}, amplification {:.3e}{}",
            t.eps,
            t.max_relative_change,
            t.amplification,
            if t.chaotic { "  CHAOTIC: gains not trustworthy" } else { "  (regular)" }
        );
    }
    if let Some(a) = &e.adaptive {
        let _ = writeln!(
            s,
            "adaptive  {} steps per case: gains change by {:.2e} (relative) from the run half as long, tolerance {:.1e}{}",
            a.steps,
            a.error_estimate,
            a.tolerance,
            if a.converged { "" } else { "  NOT converged (max_steps reached)" }
        );
    }
    for (case, x) in &e.extremes {
        if x.min_wall_gap < 0.0 {
            let _ = writeln!(
                s,
                "warning   disk {} crossed a wall by step {} in case {case} (its centre {:.3} radii beyond it)",
                x.min_wall_gap_disk, x.min_wall_gap_step, -x.min_wall_gap
            );
        }
        if x.max_overlap >= 0.5 {
            let [i, j] = x.max_overlap_pair;
            let _ = writeln!(
                s,
                "warning   disks {i} and {j} overlap by {:.0}% of a diameter by step {} in case {case}",
                100.0 * x.max_overlap,
                x.max_overlap_step
            );
        }
    }
    let r = &e.relaxation;
    let _ = writeln!(
        s,
        "relaxed   {} in {} steps, residual {:.2e}{}",
        r.method,
        r.steps,
        r.residual,
        if r.converged { "" } else { " (NOT converged)" }
    );
    let w = &e.work;
    let _ = writeln!(
        s,
        "work      {} relaxation(s), {} case(s), {} eigensolve(s), {} steps in {:.2} ms",
        w.relaxations,
        w.cases,
        w.eigensolves,
        w.steps,
        e.seconds * 1e3
    );
    s
}
