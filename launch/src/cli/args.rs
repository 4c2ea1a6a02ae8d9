//! The command line as clap parses it: the commands and the options of each.

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};

use crate::link::LinkArgs;
use crate::roles::AgentSpec;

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
    Train(TrainArgs),
    /// Regenerate one of the paper's figures: every run of `experiments/NAME.toml` as a
    /// training cluster (skipping runs whose results are already in `results/`), then the
    /// seeds aggregated with 95% intervals, the figure (PNG, SVG) and the paper's claims.
    Experiment(ExperimentArgs),
    /// What a finished run's traffic costs per update: bytes per service, agent and
    /// direction, which services a real deployment has, the air time on the UAV–BS link
    /// under three rate models against the episode, and where the wall time went. Writes
    /// nothing into the run folder unless asked to (`--figure`).
    CommReport {
        /// The run folder of a finished run.
        run_dir: PathBuf,
        /// Print JSON instead of a table (and nothing else on stdout).
        #[arg(long)]
        json: bool,
        /// Also draw `comm_per_update.png` and `.svg` into the run folder (`armarl train`
        /// draws them at the end of a run), replacing any there.
        #[arg(long)]
        figure: bool,
    },
    /// Evaluate a finished run's reference policies again with this armarl, when a
    /// reference has changed since the run was made: rewrites references.csv and the head
    /// of summary.txt (the score and the table), keeps the run's own final evaluation, and
    /// prints what moved.
    Rescore {
        /// The run folder of a finished run.
        run_dir: PathBuf,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Replace one agent of a running multi-process run at its next epoch boundary: the new
    /// process joins and takes over the UAV's memory; the old one is stopped after.
    Swap {
        /// The run folder of the running run.
        run_dir: PathBuf,
        /// Which agent (0 is the active radar UAV).
        #[arg(long, value_name = "K")]
        agent: usize,
        /// The new agent's kind: gru | mlp | heuristic | straight | oracle.
        #[arg(long, value_name = "KIND")]
        kind: Option<String>,
        /// Start the new agent from this checkpoint's networks (its kind, unless --kind).
        #[arg(long, value_name = "FILE")]
        checkpoint: Option<PathBuf>,
        /// The new agent's own config (default: the run's).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Seconds to wait for the swap (it happens at the next epoch boundary).
        #[arg(long, value_name = "S", default_value_t = 600.0)]
        timeout: f64,
        /// A run started with `--hosts`: reach its launcher with --connect and
        /// --credentials (its `listen` endpoint and credentials file).
        #[command(flatten)]
        link: LinkArgs,
    },
    /// The world role: started by `armarl train`, or by hand on its host with --listen or
    /// --connect (docs/guide/hosts.md).
    World(RoleArgs),
    /// One agent role: started by `armarl train`, or by hand on its host with --connect.
    Agent {
        #[command(flatten)]
        agent: AgentSpec,
        #[command(flatten)]
        role: RoleArgs,
    },
    /// The BS role: started by `armarl train`, or by hand on its host with --listen or
    /// --connect.
    Bs(RoleArgs),
}

/// `armarl train`'s options.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Run config (TOML); without it, the default preset.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The scheme: ar | vd | iql | no_transformer | no_rnn | no_fas, or a reference policy: heuristic | heuristic_level | straight | oracle | oracle_independent.
    #[arg(long, value_name = "A")]
    pub algo: Option<String>,
    /// Number of epochs (overrides `epochs.count`).
    #[arg(long, value_name = "E")]
    pub epochs: Option<usize>,
    /// Training seed (overrides `seeds.seed`).
    #[arg(long, value_name = "S")]
    pub seed: Option<u64>,
    /// Run folder; default `runs/<algo>-seed<S>-<time>`. A folder that already holds a
    /// run is refused (see --resume) unless --force is given.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Start a new run in an --out folder that already holds one, replacing its results.
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// Run every role as a thread of this process (iceoryx2's local services).
    #[arg(long, conflicts_with = "hosts")]
    pub in_process: bool,
    /// Run the roles on the hosts this file places them on, across hosts over Zenoh
    /// (built with the `zenoh` feature): the launcher listens, every role connects
    /// (`armarl::hosts` documents the file).
    #[arg(long, value_name = "FILE")]
    pub hosts: Option<PathBuf>,
    /// One line per epoch instead of a progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Continue the run in this folder from its last finished epoch (its launcher
    /// died or was interrupted); the folder's config is used.
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["config", "algo", "epochs", "seed", "out"])]
    pub resume: Option<PathBuf>,
    /// Fault injection for tests: `K:U` puts a NaN in agent K's tensors of update U.
    #[arg(long, value_name = "K:U", hide = true)]
    pub poison: Option<String>,
    /// Fault injection for tests: `K:U` makes agent K panic when asked for update U.
    #[arg(long, value_name = "K:U", hide = true)]
    pub panic: Option<String>,
}

/// `armarl experiment`'s options.
#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    /// The experiment: `experiments/NAME.toml`, or a spec file's path.
    pub name: String,
    /// Number of seeds (from the spec's first_seed; overrides the spec's count).
    #[arg(long, value_name = "K")]
    pub seeds: Option<u64>,
    /// Epochs per run (overrides the config's; another config, so other runs).
    #[arg(long, value_name = "E")]
    pub epochs: Option<usize>,
    /// Clusters run at once.
    #[arg(long, value_name = "J", default_value_t = 1)]
    pub jobs: usize,
    /// Where results are kept, one folder per experiment.
    #[arg(long, value_name = "DIR", default_value = "results")]
    pub results: PathBuf,
    /// Where runs train before their small results are kept.
    #[arg(long, value_name = "DIR", default_value = "runs/experiments")]
    pub work: PathBuf,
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
    /// Continue after this epoch's checkpoints.
    #[arg(long, value_name = "E")]
    pub resume_epoch: Option<u64>,
    #[command(flatten)]
    pub link: LinkArgs,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PresetArg {
    Default,
    Paper,
}
