//! Recordings: one evaluation in full as an MCAP file (chunked, zstd), with
//! protobuf messages described by `schemas/grainlogic/v1/grainlogic.proto`.
//!
//! The writer and the reader share the generated message types and the
//! topic names below, and are tested by round trips. The file is written
//! under a temporary name and renamed when complete.

pub mod analyse;
pub mod rescore;

mod guard;
mod messages;
mod reader;
mod writer;

pub use messages::{evaluation_message, in_memory, modes_message, packing_message, scene_message, Track};
pub use reader::Recording;
pub use writer::Recorder;

use crate::error::Error;
use crate::evaluate::Evaluation;
use crate::scene::genome::Genome;
use crate::Evaluator;
use std::path::Path;

/// The generated protobuf types of schema version 1.
#[allow(missing_docs)]
pub mod proto {
    include!(concat!(env!("OUT_DIR"), "/grainlogic.v1.rs"));
}

/// The encoded FileDescriptorSet of the schemas, stored in every Schema record.
pub const DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/descriptor_set.bin"));

/// The zstd level recordings are compressed with: a fast (negative) level.
/// The trajectories' mantissas hardly compress at any level (level 1 saves
/// 25%, this one 16%), while this level compresses four times faster and
/// decompresses five times faster (see `grainlogic bench recording`).
pub const DEFAULT_ZSTD_LEVEL: i32 = -5;

/// The schema version this build writes.
pub const SCHEMA_VERSION: u32 = 1;

/// Topic names.
pub mod topics {
    /// The scene.
    pub const SCENE: &str = "/scene";
    /// The relaxed packing.
    pub const PACKING: &str = "/packing";
    /// The modes.
    pub const MODES: &str = "/modes";
    /// The evaluation's results and settings.
    pub const EVALUATION: &str = "/evaluation";
    /// Drive topic of a case.
    pub fn drive(case: &str) -> String {
        format!("/case/{case}/drive")
    }
    /// Frames topic of a case.
    pub fn frames(case: &str) -> String {
        format!("/case/{case}/frames")
    }
    /// Steady solves topic of a case (estimator `steady`).
    pub fn orbit(case: &str) -> String {
        format!("/case/{case}/orbit")
    }
}

const PACKAGE: &str = "grainlogic.v1";

fn schema_name(message: &str) -> String {
    format!("{PACKAGE}.{message}")
}

/// Nanoseconds of simulated time (1 unit = 1 s).
pub fn log_time(t: f64) -> u64 {
    (t * 1e9).round().max(0.0) as u64
}

/// Evaluate `genome` once more, with modes, and record it in full at `path`.
pub fn record_design(ev: &Evaluator, genome: &Genome, path: &Path, every: usize) -> Result<Evaluation, Error> {
    let mut rec = Recorder::create(path, every, &ev.loaded, genome)?;
    let mut e = ev.evaluate(
        genome,
        crate::evaluate::Options { modes: true, keep_traces: true, observer: Some(&mut rec), ..Default::default() },
    )?;
    let traces = e.traces.take();
    rec.finish(ev, &e, traces.as_ref())?;
    Ok(e)
}
