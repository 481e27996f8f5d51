//! The viewer in a build without Rerun (`--no-default-features`): every
//! use says so.

use super::*;

/// Without the `rerun` feature there is no viewer.
pub struct Viewer;

impl Viewer {
    /// Always an error: this build has no Rerun support.
    pub fn open(_target: &Target, _name: &str) -> Result<Viewer, Error> {
        Err(Error::Invalid(
            "--rerun: this grainlogic was built without Rerun support (cargo build --features rerun)".into(),
        ))
    }
    /// Unreachable without a viewer.
    pub fn log_evaluation(&self, _v: &EvaluationView) -> Result<(), Error> {
        Ok(())
    }
    /// Unreachable without a viewer.
    pub fn log_packing(&self, _v: &EvaluationView) -> Result<(), Error> {
        Ok(())
    }
    /// Unreachable without a viewer.
    pub fn log_block(&self, _v: &EvaluationView, _label: &str, _b: &Block) -> Result<(), Error> {
        Ok(())
    }
    /// Unreachable without a viewer.
    pub fn log_results(&self, _v: &EvaluationView) -> Result<(), Error> {
        Ok(())
    }
    /// Unreachable without a viewer.
    pub fn log_generation(
        &self,
        _r: usize,
        _l: &crate::search::GenerationLog,
        _b: Option<&EvaluationView>,
    ) -> Result<(), Error> {
        Ok(())
    }
    /// Unreachable without a viewer.
    pub fn send_evolution_layout(&self, _replicates: usize) -> Result<(), Error> {
        Ok(())
    }
    /// Unreachable without a viewer.
    pub fn close(self) -> Result<(), Error> {
        Ok(())
    }
}
