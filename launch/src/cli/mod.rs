//! The `armarl` commands: the command line as clap parses it (`args.rs`), and what each
//! command does with it (`commands.rs`); only `main` turns the outcome into an exit code.

mod args;
mod commands;

pub use crate::link::LinkArgs;
pub use args::{Cli, Command, ExperimentArgs, PresetArg, RoleArgs, TrainArgs};
pub use commands::{Exit, load_config, run};
