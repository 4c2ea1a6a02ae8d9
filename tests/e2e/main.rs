//! End-to-end tests: the real `armarl` binary, started as a user would.

mod config_errors;
#[cfg(feature = "zenoh")]
mod cross_host;
mod damage;
mod experiment;
mod faults;
mod model_report;
mod old_runs;
mod readme;
mod rescore;
mod soak;
mod train;
