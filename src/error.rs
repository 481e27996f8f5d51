//! Typed library errors. Every message names what was wrong and where.

use thiserror::Error;

/// Everything that can go wrong in the library.
#[derive(Debug, Error)]
pub enum Error {
    /// A scene file or preset is malformed or has an invalid value.
    #[error("scene {origin}: {message}")]
    Scene {
        /// File path or "preset NAME".
        origin: String,
        /// The key at fault, dotted as in the TOML, where one is (not for
        /// a file that does not parse or does not exist).
        key: Option<String>,
        /// What is wrong, naming the key and the value.
        message: String,
    },
    /// A genome does not fit the scene.
    #[error("genome {genome:?}: {message}")]
    Genome {
        /// The genome as given.
        genome: String,
        /// What is wrong.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The simulation left the finite numbers or became unstable.
    #[error("numerical failure in {context}: {message}")]
    Numerical {
        /// Where (e.g. "case 11").
        context: String,
        /// What happened, with the step and the values.
        message: String,
    },
    /// The time step is beyond the stability limit of the integrator.
    #[error("time step {dt:.6e} exceeds the stability limit 2/w_max = {limit:.6e} (w_max = {w_max:.6}); use a smaller `integration.dt` or dt = \"auto\"")]
    UnstableStep {
        /// The requested time step.
        dt: f64,
        /// The stability limit.
        limit: f64,
        /// The largest eigenfrequency.
        w_max: f64,
    },
    /// Invalid input that is not a scene or genome (a flag value, say).
    #[error("{0}")]
    Invalid(String),
}

/// Shorthand.
pub type Result<T> = std::result::Result<T, Error>;
