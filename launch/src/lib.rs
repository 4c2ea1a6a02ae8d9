//! The armarl command line's library: everything the `armarl` binary does, callable from
//! tests.
//!
//! Modules:
//! - [`model_report`]: the system model's key numbers at the initial geometry.
//! - [`cli`]: argument parsing and the commands.

pub mod cli;
pub mod model_report;
