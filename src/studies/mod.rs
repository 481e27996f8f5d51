//! Studies built on the library: the paper's five experiments, what
//! accuracy costs in time, the benchmarks, and the figures of a run folder
//! redrawn from its files.

pub mod accuracy;
pub mod bench;
pub mod figures;
pub mod paper;
