//! The armarl command line's library: everything the `armarl` binary does, callable from
//! tests.
//!
//! Modules:
//! - [`cli`]: argument parsing and the commands.
//! - [`model_report`]: the system model's key numbers at the initial geometry.
//! - [`roles`]: one entry point per role, for role processes and in-process threads alike.
//! - [`train`]: `armarl train`: a run's clusters, restarted from checkpoints when a process
//!   dies, and its results; `--resume` continues a run whose launcher died.
//! - [`cluster`]: one cluster's processes (or threads), supervised, with agent swaps.
//! - [`swap`]: `armarl swap`: asks a running launcher to replace an agent.
//! - [`housekeeping`]: the run folder's lock, and shared memory of dead runs.
//! - [`hosts`]: `armarl train --hosts FILE`: which host runs which role, and how.
//! - [`link`]: a process's flags that reach roles on other hosts.
//! - [`comm`]: `comm.csv` from every role's send counts.
//! - [`plot`]: the run's plots: the error per epoch and its decomposition (PNG and SVG).
//! - [`references`]: a finished run beside the reference policies on the same episodes.
//! - [`rescore`]: `armarl rescore`: a finished run's references evaluated again by this armarl.
//! - [`experiment`]: `armarl experiment`: a paper figure as a set of cached training runs,
//!   its aggregates, figure and measured claims.
//! - [`ui`]: lines above the progress bar, `events.log`, the tail of a role's log.

pub mod cli;
pub mod cluster;
pub mod comm;
pub mod experiment;
pub mod fit;
pub mod hosts;
pub mod housekeeping;
pub mod link;
pub mod model_report;
pub mod plot;
pub mod references;
pub mod rescore;
pub mod roles;
pub mod swap;
pub mod train;
pub mod ui;

/// The log filter when `RUST_LOG` is unset: armarl's own lines at info; Zenoh's (across
/// hosts) only when they warn, so that a role's log is its own.
pub const DEFAULT_LOG: &str = "info,zenoh=warn,zenoh_transport=warn";

/// Exit code of a role process, or an experiment, stopped by a signal before it was done.
pub const STOPPED_EXIT: i32 = 130;

/// Exit code of a role process that failed on its input (refused, a checkpoint or config
/// that does not fit): the launcher does not restart it.
pub const FATAL_EXIT: i32 = 3;
