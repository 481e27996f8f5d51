//! Any bytes given to the recording reader, then to the analyser and the
//! replay's view: an error or a result, never a panic, an abort or a hang,
//! and never a non-finite gain or fitness reported as a result.
//!
//!     cargo +nightly fuzz run recording fuzz/corpus/recording -- -max_total_time=60
#![no_main]

use grainlogic::recording::analyse::{analyse, AnalyseOptions};
use grainlogic::recording::Recording;
use grainlogic::viewer::EvaluationView;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    for signals_only in [true, false] {
        let Ok((rec, problem)) = Recording::from_bytes(data, Path::new("fuzz.mcap"), signals_only) else {
            continue;
        };
        if problem.is_some() {
            continue;
        }
        if let Ok(e) = analyse(&rec, AnalyseOptions::default()) {
            for (case, g) in e.gains.iter() {
                assert!(g.is_finite(), "gain {case:?} = {g} reported as a result");
            }
            assert!(e.fitness.value.is_finite(), "fitness {} reported as a result", e.fitness.value);
        }
        if !signals_only {
            let _ = EvaluationView::from_recording(rec, Default::default());
        }
    }
});
