//! The `armarl` commands.

use std::path::PathBuf;

use anyhow::Context;
use armarl_protocol::RunConfig;
use armarl_protocol::config::Preset;
use clap::{Parser, Subcommand, ValueEnum};

use crate::model_report::model_report;
use crate::roles::{Role, RoleEnd, run_role};
use armarl_agents::role::AgentKind;
use armarl_protocol::PROTOCOL_VERSION;
use armarl_protocol::config::Algo;
use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{Ipc, Shutdown};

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
    /// Train a scheme on a cluster: a world, one process per UAV and a BS, over iceoryx2.
    Train {
        /// Run config (TOML); without it, the default preset.
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// The scheme: ar | vd | iql | no_transformer | no_rnn | no_fas | heuristic.
        #[arg(long, value_name = "A")]
        algo: Option<String>,
        /// Number of epochs (overrides `epochs.count`).
        #[arg(long, value_name = "E")]
        epochs: Option<usize>,
        /// Training seed (overrides `seeds.seed`).
        #[arg(long, value_name = "S")]
        seed: Option<u64>,
        /// Run folder; default `runs/<algo>-seed<S>-<time>`.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Run every role as a thread of this process (iceoryx2's local services).
        #[arg(long)]
        in_process: bool,
        /// One line per epoch instead of a progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// (Started by `armarl train`.) The world role.
    #[command(hide = true)]
    World(RoleArgs),
    /// (Started by `armarl train`.) One agent role.
    #[command(hide = true)]
    Agent {
        #[arg(long)]
        index: usize,
        /// gru | mlp | heuristic
        #[arg(long)]
        kind: String,
        /// The protocol version said in the hello (tests of the BS's refusal only).
        #[arg(long)]
        hello_version: Option<u32>,
        #[command(flatten)]
        role: RoleArgs,
    },
    /// (Started by `armarl train`.) The BS role.
    #[command(hide = true)]
    Bs(RoleArgs),
}

/// What every role process is started with.
#[derive(Debug, clap::Args)]
pub struct RoleArgs {
    /// The run's id (16 hex digits): names its services and shared memory.
    #[arg(long)]
    pub run_id: String,
    /// The resolved run config the launcher wrote.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// The run folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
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
        Command::Train {
            config,
            algo,
            epochs,
            seed,
            out,
            in_process,
            quiet,
        } => {
            let mut c = load_config(config.as_ref())?;
            if let Some(a) = algo {
                c.learning.algo = parse_algo(&a)?;
            }
            if let Some(e) = epochs {
                c.epochs.count = e;
            }
            if let Some(s) = seed {
                c.seeds.seed = s;
            }
            if let Err(v) = c.validate() {
                let lines: Vec<String> = v.iter().map(|x| format!("  {x}")).collect();
                anyhow::bail!("the config is not valid:\n{}", lines.join("\n"));
            }
            let out = out.unwrap_or_else(|| default_run_dir(&c));
            let outcome = crate::train::train(crate::train::TrainOptions {
                config: c,
                out,
                in_process,
                quiet,
            })?;
            println!(
                "final evaluation: mean error {:.3} m; the random policy on the same episodes: {:.3} m ({:.3}×)",
                outcome.final_error_m,
                outcome.random_error_m,
                outcome.final_error_m / outcome.random_error_m
            );
            println!(
                "results in {}: metrics.csv, comm.csv, timing.csv, error_per_epoch.png/.svg, checkpoints/, logs/",
                outcome.run_dir.display()
            );
        }
        Command::World(args) => return run_role_process(Role::World, &args),
        Command::Bs(args) => return run_role_process(Role::Bs, &args),
        Command::Agent {
            index,
            kind,
            hello_version,
            role,
        } => {
            let kind = AgentKind::parse(&kind).with_context(|| {
                format!("--kind {kind}: not an agent kind (gru | mlp | heuristic)")
            })?;
            return run_role_process(
                Role::Agent {
                    index,
                    kind,
                    hello_version: hello_version.unwrap_or(PROTOCOL_VERSION),
                },
                &role,
            );
        }
    }
    Ok(())
}

fn parse_algo(s: &str) -> anyhow::Result<Algo> {
    toml::Value::String(s.to_string())
        .try_into::<Algo>()
        .map_err(|_| anyhow::anyhow!("--algo {s}: not a scheme ({})", Algo::NAMES))
}

fn default_run_dir(c: &RunConfig) -> PathBuf {
    let algo = toml::Value::try_from(c.learning.algo)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_else(|| "run".into());
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    PathBuf::from("runs").join(format!("{algo}-seed{}-{secs}", c.seeds.seed))
}

/// A role process: tracing to stderr (the launcher sends it to the role's log), the role's
/// library code over inter-process services.
fn run_role_process(role: Role, args: &RoleArgs) -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_ansi(false)
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    let run = RunId::parse(&args.run_id)
        .with_context(|| format!("--run-id {}: not 16 hex digits", args.run_id))?;
    let c = RunConfig::load(&args.config)
        .with_context(|| format!("loading {}", args.config.display()))?;
    let end = run_role::<Ipc>(&role, &c, run, Some(&args.out), Shutdown::new())?;
    if end == RoleEnd::Stopped {
        tracing::info!("{} stopped before the run was done", role.name());
        std::process::exit(crate::STOPPED_EXIT);
    }
    Ok(())
}
