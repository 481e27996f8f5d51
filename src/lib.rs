//! grainlogic: evolve acoustic logic gates in simulated granular metamaterials.
//!
//! The library holds everything; the `grainlogic` binary only parses
//! arguments and prints. The modules follow the data's way through the
//! tool (see `docs/architecture.md`): a [`scene`] describes a material and
//! an experiment; [`physics`] simulates it; [`evaluate`] turns runs into
//! gains and a fitness; [`search`] looks for good genomes; [`recording`]
//! archives evaluations as MCAP and analyses them offline; [`viewer`] shows
//! them in Rerun; [`output`] draws and tabulates; [`studies`] are the
//! paper's experiments, the accuracy study and the benchmarks.
//! `docs/model.md` states the physics and numerics the code implements.

#![warn(missing_docs)]

pub mod cluster;
pub mod error;
pub mod evaluate;
pub mod io;
pub mod output;
pub mod physics;
pub mod recording;
pub mod scene;
pub mod search;
pub mod studies;
pub mod viewer;

pub use error::{Error, Result};
pub use evaluate::{Evaluation, Evaluator, Options};
pub use scene::genome::Genome;
pub use scene::{LoadedScene, Scene};

/// The tool's version, as recorded in results and recordings.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
