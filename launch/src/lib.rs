//! The armarl command line's library: everything the `armarl` binary does, callable from
//! tests.
//!
//! Modules:
//! - [`cli`]: argument parsing and the commands.
//! - [`model_report`]: the system model's key numbers at the initial geometry.
//! - [`roles`]: one entry point per role, for role processes and in-process threads alike.
//! - [`train`]: `armarl train`: start, supervise and collect a training cluster.
//! - [`comm`]: `comm.csv` from every role's send counts.
//! - [`plot`]: the error-per-epoch plot (PNG and SVG).

pub mod cli;
pub mod comm;
pub mod model_report;
pub mod plot;
pub mod roles;
pub mod train;

/// Exit code of a role process stopped by a signal before the run was done.
pub const STOPPED_EXIT: i32 = 130;
