//! The physics: the system a scene describes, the definition of each
//! effect, and what is computed from them (the driven dynamics, the
//! relaxation, the modes).
//!
//! [`effects`] holds each effect's energy, force and Hessian once;
//! [`system`] builds the disks and the box and sums the effects over them
//! (the energy and forces over all pairs, the reference; the Hessian over
//! the pairs a cell list finds close); the force loop (`kernel.rs`) and its
//! vector arithmetic (`simd.rs`), with the contact search's cell list
//! (`cells.rs`), run the same definitions fast for the integrator
//! ([`dynamics`]) and the relaxers ([`relax`]); [`modes`] solves the
//! Hessian's eigenproblem, by the band solver of [`band`] for its
//! frequencies; [`shooting`] finds the driven packing's periodic orbits,
//! and [`eigenvalues`] the spectral radius that says whether one is
//! stable; [`share`] lets evaluations that go on side by side share their
//! runs of lanes.

pub mod band;
pub(crate) mod cells;
pub mod dynamics;
pub mod effects;
pub mod eigenvalues;
pub(crate) mod kernel;
pub mod modes;
pub mod relax;
pub mod share;
pub mod shooting;
pub(crate) mod simd;
pub mod system;

#[cfg(test)]
mod tests;
