//! The `armarl` commands.

use std::path::PathBuf;

use anyhow::Context;
use armarl_protocol::RunConfig;
use armarl_protocol::config::Preset;
use clap::{Parser, Subcommand, ValueEnum};

use crate::model_report::model_report;

#[derive(Debug, Parser)]
#[command(
    name = "armarl",
    version,
    about = "AR-MARL: transformer-coordinated multi-agent RL for FAS-enabled 3D UAV positioning"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the system model's key numbers at the config's initial geometry.
    ModelReport {
        /// Run config (TOML); without it, the default preset.
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Print a config resolved over its preset (validated), as TOML.
    Config {
        /// Run config (TOML) to resolve.
        #[arg(long, value_name = "FILE", conflicts_with = "preset")]
        config: Option<PathBuf>,
        /// Print this preset instead.
        #[arg(long, value_enum)]
        preset: Option<PresetArg>,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PresetArg {
    Default,
    Paper,
}

/// Loads `--config FILE` or the default preset.
pub fn load_config(path: Option<&PathBuf>) -> anyhow::Result<RunConfig> {
    match path {
        Some(p) => RunConfig::load(p).with_context(|| format!("loading {}", p.display())),
        None => Ok(RunConfig::default_preset()),
    }
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::ModelReport { config, json } => {
            let config = load_config(config.as_ref())?;
            let report = model_report(&config).context("computing the model report")?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.to_text());
            }
        }
        Command::Config { config, preset } => {
            let config = match preset {
                Some(PresetArg::Default) => RunConfig::preset(Preset::Default),
                Some(PresetArg::Paper) => RunConfig::preset(Preset::Paper),
                None => load_config(config.as_ref())?,
            };
            print!("{}", config.to_toml_string());
        }
    }
    Ok(())
}
