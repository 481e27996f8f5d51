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
    /// A file that cannot be read as a grainlogic recording.
    #[error("{path}: {problem}")]
    Recording {
        /// The file.
        path: String,
        /// What is wrong with it.
        problem: RecordingProblem,
    },
    /// Invalid input that is not a scene or genome (a flag value, say).
    #[error("{0}")]
    Invalid(String),
}

/// Shorthand.
pub type Result<T> = std::result::Result<T, Error>;

/// What is wrong with a file read as a recording.
#[derive(Debug, Error)]
pub enum RecordingProblem {
    /// The file does not start with the MCAP magic.
    #[error("not an MCAP file (no MCAP magic at the start)")]
    NotMcap,
    /// A valid MCAP file that is not a grainlogic recording.
    #[error("not a grainlogic recording ({0})")]
    Foreign(String),
    /// The file ends before its footer.
    #[error("truncated: the file ends after {messages} intact messages, before its footer")]
    Truncated {
        /// Messages read before the end.
        messages: usize,
    },
    /// The mcap crate found the file damaged (a bad CRC, a record that does
    /// not parse, a size beyond the limits).
    #[error("corrupt after {messages} intact messages: {cause}")]
    Corrupt {
        /// Messages read before the damage.
        messages: usize,
        /// The mcap crate's error.
        #[source]
        cause: Box<mcap::McapError>,
    },
    /// A message whose bytes are not the message its topic carries.
    #[error("message {message} on {topic} does not decode: {cause}")]
    Undecodable {
        /// Its place among the messages read (from 1).
        message: usize,
        /// Its topic.
        topic: String,
        /// The protobuf error.
        #[source]
        cause: prost::DecodeError,
    },
    /// A complete file without the message that closes an evaluation.
    #[error("incomplete: no {0} message")]
    Incomplete(&'static str),
    /// Written by a later version with a schema this build does not know.
    #[error("written with schema version {found} by grainlogic {tool}; this build reads up to {supported}")]
    NewerSchema {
        /// The file's schema version.
        found: u32,
        /// The version of grainlogic that wrote it.
        tool: String,
        /// The newest schema version this build reads.
        supported: u32,
    },
    /// Records that do not make a recording (a message on an unknown
    /// channel, say).
    #[error("{0}")]
    Invalid(String),
}
