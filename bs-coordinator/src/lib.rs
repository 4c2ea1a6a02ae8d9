//! The base station of armarl: it positions the target from the reports that arrived and
//! turns the error into the shared reward. (The coordinator, mixer and their updates join
//! this crate with the learner.)
//!
//! Modules:
//! - [`positioning`]: the weighted Gauss–Newton/LM solver, the per-slot estimator with its
//!   constant-velocity fallback, and Theorem 1 / Proposition 1.
//! - [`reward`]: the shared reward of a slot.

pub mod positioning;
pub mod reward;
