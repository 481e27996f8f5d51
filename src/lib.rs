//! grainlogic: evolve acoustic logic gates in simulated granular metamaterials.
//!
//! The library holds everything; the `grainlogic` binary only parses
//! arguments and prints. See `README.md` for the commands and
//! `src/presets/` for the scenes that reproduce the published code.

#![warn(missing_docs)]

pub mod accuracy;
pub mod analyse;
pub mod bench;
pub mod dynamics;
pub mod error;
pub mod evaluate;
pub mod figures;
pub mod fitness;
pub mod genome;
pub mod io;
pub mod kernel;
pub mod measure;
pub mod modes;
pub mod paper;
pub mod plot;
pub mod record;
pub mod relax;
pub mod report;
pub mod scene;
pub mod search;
pub mod simd;
pub mod system;
pub mod viz;

pub use error::{Error, Result};
pub use evaluate::{Evaluation, Evaluator, Options};
pub use genome::Genome;
pub use scene::{LoadedScene, Scene};

/// The tool's version, as recorded in results and recordings.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
