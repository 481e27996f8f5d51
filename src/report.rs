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
