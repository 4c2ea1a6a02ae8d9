//! The base station of armarl: it positions the target from the reports that arrived and
//! turns the error into the shared reward; and it learns the coordinator and the mixer
//! that couple the agents, returning each agent's gradients.
//!
//! Modules:
//! - [`episode`]: one episode's estimates, errors, rewards and tallies.
//! - [`imm`]: the interacting-multiple-model tracker (constant velocity and coordinated
//!   turn) for manoeuvring targets.
//! - [`learner`]: the coordinator, the mixers, the weighted TD loss and the BS's update.
//! - [`least_squares`]: the weighted Gauss–Newton/LM solver and the reports it solves from.
//! - [`positioning`]: the per-slot estimator with its constant-velocity fallback, the run's
//!   estimator (it or the tracker), and Theorem 1 / Proposition 1.
//! - [`references`]: a scheme beside the reference policies on the final episodes, scored.
//! - [`reward`]: the shared reward of a slot.
//! - [`tallies`]: an evaluation's tallies, its error diagnostics, the final evaluation's row
//!   and the score.
//! - [`range_update`]: the bistatic-range EKF update both tracking filters make.
//! - [`track`]: the tracking filters' slot: gate, loss, reset, the start from the least
//!   squares.
//! - [`tracker`]: the tracking BS, an EKF over the target's position and velocity.
//! - [`streams`]: the BS's inputs of recorded episodes as a CSV file, and its reader.
//! - [`role`]: the `bs` process: admission, the schedule, updates, metrics and checkpoints.

// Numeric kernels index several parallel arrays with one counter; iterator chains would hide
// the formula.
#![allow(clippy::needless_range_loop)]

pub mod episode;
pub mod imm;
pub mod learner;
pub mod least_squares;
pub mod positioning;
pub mod range_update;
pub mod references;
pub mod reward;
pub mod role;
pub mod streams;
pub mod tallies;
pub mod track;
pub mod tracker;
