//! The `armarl` commands.

use std::path::PathBuf;

use anyhow::Context;
use armarl_protocol::RunConfig;
use armarl_protocol::config::Preset;
use armarl_protocol::disposition::Disposition;
use clap::{Parser, Subcommand, ValueEnum};

pub use crate::link::LinkArgs;
use crate::model_report::model_report;
use crate::roles::{AgentSpec, Role, RoleEnd, parse_kind, run_role};
use armarl_protocol::config::Algo;
use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{Ipc, Local, Relay, Shutdown};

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
    /// under three rate models against the episode, and where the wall time went. Draws
    /// `comm_per_update.png` and `.svg` into the run folder.
    CommReport {
        /// The run folder of a finished run.
        run_dir: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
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
    /// --connect (the README's "Across hosts").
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

/// Loads `--config FILE` or the default preset.
pub fn load_config(path: Option<&PathBuf>) -> anyhow::Result<RunConfig> {
    match path {
        Some(p) => RunConfig::load(p).with_context(|| format!("loading {}", p.display())),
        None => Ok(RunConfig::default_preset()),
    }
}

/// How a command ended, for `main` to turn into the process's exit code: library code never
/// exits the process itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    Success,
    /// A role process, or an experiment, stopped by a signal before it was done
    /// ([`crate::STOPPED_EXIT`]).
    Stopped,
    /// A role process that failed on its input, already reported on stderr and in its log
    /// ([`crate::FATAL_EXIT`]): the launcher does not restart it.
    Fatal,
}

impl Exit {
    pub fn code(self) -> u8 {
        match self {
            Exit::Success => 0,
            Exit::Stopped => crate::STOPPED_EXIT as u8,
            Exit::Fatal => crate::FATAL_EXIT as u8,
        }
    }
}

pub fn run(cli: Cli) -> anyhow::Result<Exit> {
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
            print!("{}", config.to_toml_display());
        }
        Command::CommReport { run_dir, json } => {
            let report = crate::comm::CommReport::of_run(&run_dir)
                .with_context(|| format!("reporting the traffic of {}", run_dir.display()))?;
            crate::comm::figure::plot(&run_dir, &report).context("plotting the traffic")?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.text());
            }
        }
        Command::Train(args) => return train(args),
        Command::Experiment(args) => return experiment(args),
        Command::Swap {
            run_dir,
            agent,
            kind,
            checkpoint,
            config,
            timeout,
            link,
        } => {
            let kind = kind
                .map(|k| parse_kind(&k).map_err(|e| anyhow::anyhow!("--kind {k}: {e}")))
                .transpose()?;
            if !(timeout.is_finite() && timeout > 0.0) {
                anyhow::bail!("--timeout {timeout}: not a positive number of seconds");
            }
            let outcome = crate::swap::swap(&crate::swap::SwapAsk {
                run_dir,
                agent,
                kind,
                checkpoint,
                config,
                timeout: std::time::Duration::from_secs_f64(timeout),
                link: link.spec()?,
            })?;
            println!("{}", outcome.text);
            if !outcome.swapped {
                anyhow::bail!("agent {agent} was not swapped");
            }
        }
        Command::World(args) => return run_role_process(Role::World, &args),
        Command::Bs(args) => return run_role_process(Role::Bs, &args),
        Command::Agent { agent, role } => {
            return run_role_process(Role::Agent(agent), &role);
        }
    }
    Ok(Exit::Success)
}

/// `armarl train`: one run, or the resumption of one.
fn train(args: TrainArgs) -> anyhow::Result<Exit> {
    let (c, out) = train_config(&args)?;
    if let Err(v) = c.validate() {
        let lines: Vec<String> = v.iter().map(|x| format!("  {x}")).collect();
        anyhow::bail!("the config is not valid:\n{}", lines.join("\n"));
    }
    let poison = args
        .poison
        .as_deref()
        .map(|s| parse_fault("--poison", s))
        .transpose()?;
    let panic = args
        .panic
        .as_deref()
        .map(|s| parse_fault("--panic", s))
        .transpose()?;
    let episodes = c.epochs.final_episodes;
    let hosts = args
        .hosts
        .as_deref()
        .map(|p| crate::hosts::Hosts::load(p, c.uav_count()))
        .transpose()?;
    let outcome = match crate::train::train(crate::train::TrainOptions {
        in_process: args.in_process,
        hosts,
        quiet: args.quiet,
        resume: args.resume.is_some(),
        force: args.force,
        poison,
        panic,
        ..crate::train::TrainOptions::new(c, out)
    }) {
        Err(e) if e.is::<crate::train::Interrupted>() => {
            eprintln!("{e}");
            return Ok(Exit::Stopped);
        }
        outcome => outcome?,
    };
    print_outcome(&outcome, episodes);
    Ok(Exit::Success)
}

/// The config and the run folder of `armarl train`: a resumed run's own, or the file (or
/// the default) with the command line's overrides.
fn train_config(args: &TrainArgs) -> anyhow::Result<(RunConfig, PathBuf)> {
    if let Some(dir) = &args.resume {
        let path = armarl_protocol::run_dir::RunDir::new(dir).config();
        let c = RunConfig::load(&path).with_context(|| {
            format!(
                "loading {} (is {} a run folder?)",
                path.display(),
                dir.display()
            )
        })?;
        return Ok((c, dir.clone()));
    }
    let mut c = load_config(args.config.as_ref())?;
    if let Some(a) = &args.algo {
        c.learning.algo = parse_algo(a)?;
    }
    if let Some(e) = args.epochs {
        c.epochs.count = e;
    }
    if let Some(s) = args.seed {
        c.seeds.seed = s;
    }
    let out = args.out.clone().unwrap_or_else(|| default_run_dir(&c));
    Ok((c, out))
}

/// What `armarl train` prints at the end of a run.
fn print_outcome(outcome: &crate::train::TrainOutcome, episodes: usize) {
    println!(
        "final evaluation ({} episodes): mean error {:.3} m, MSE {:.2} m², score {:.3}; the random policy on the same episodes: {:.3} m ({:.3}×)",
        episodes,
        outcome.final_error_m,
        outcome.final_mse_m2,
        outcome.score,
        outcome.random_error_m,
        outcome.final_error_m / outcome.random_error_m
    );
    println!("{}", outcome.table.trim_end());
    if outcome.restarts > 0 {
        let times = if outcome.restarts == 1 {
            "once"
        } else {
            "times"
        };
        let n = if outcome.restarts == 1 {
            String::new()
        } else {
            format!("{} ", outcome.restarts)
        };
        println!("the cluster was started again {n}{times} after a process died (events.log)");
    }
    println!(
        "results in {}: summary.txt, final_eval.csv, references.csv, metrics.csv, comm.csv, timing.csv, error_per_epoch.png/.svg, error_decomposition.png/.svg, comm_per_update.png/.svg, checkpoints/, logs/",
        outcome.run_dir.display()
    );
}

/// `armarl experiment`: a figure's every run, then its aggregate, figure and claims.
fn experiment(args: ExperimentArgs) -> anyhow::Result<Exit> {
    let ExperimentArgs {
        name,
        seeds,
        epochs,
        jobs,
        results,
        work,
    } = args;
    let spec_path = if name.ends_with(".toml") || name.contains('/') {
        PathBuf::from(&name)
    } else {
        PathBuf::from("experiments").join(format!("{name}.toml"))
    };
    let outcome = crate::experiment::run(&crate::experiment::ExperimentOptions {
        spec_path,
        results,
        work: work.clone(),
        seeds,
        epochs,
        jobs,
    })?;
    if let Some(stopped) = &outcome.stopped {
        let interrupted = if stopped.interrupted.is_empty() {
            String::new()
        } else {
            format!(
                "; {} interrupted, their finished epochs kept under {}:\n  {}",
                stopped.interrupted.len(),
                work.display(),
                stopped.interrupted.join("\n  ")
            )
        };
        eprintln!(
            "{name}: stopped by {}: {} runs trained and kept, {} reused, {} not started{interrupted}\nno table was made; the same command continues the sweep",
            stopped.signal, outcome.ran, outcome.reused, stopped.not_started
        );
    } else {
        println!(
            "{}: {} runs trained, {} reused; {} and the figure are in {}",
            name,
            outcome.ran,
            outcome.reused,
            outcome.tables,
            outcome.dir.display()
        );
    }
    if !outcome.failed.is_empty() {
        anyhow::bail!(
            "{} runs failed (the others are kept; run the command again to retry them):\n{}",
            outcome.failed.len(),
            outcome.failed.join("\n")
        );
    }
    Ok(if outcome.stopped.is_some() {
        Exit::Stopped
    } else {
        Exit::Success
    })
}

/// A fault-injection flag's `AGENT:UPDATE`.
fn parse_fault(flag: &str, s: &str) -> anyhow::Result<(usize, u64)> {
    let (k, u) = s
        .split_once(':')
        .with_context(|| format!("{flag} {s}: not AGENT:UPDATE"))?;
    Ok((
        k.parse()
            .with_context(|| format!("{flag} {s}: agent {k}"))?,
        u.parse()
            .with_context(|| format!("{flag} {s}: update {u}"))?,
    ))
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
fn run_role_process(role: Role, args: &RoleArgs) -> anyhow::Result<Exit> {
    tracing_subscriber::fmt()
        .with_ansi(false)
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(crate::DEFAULT_LOG)),
        )
        .init();
    let fatal = |e: anyhow::Error| {
        tracing::error!("{e:#}");
        eprintln!("error: {e:#}");
        Ok(Exit::Fatal)
    };
    let Some(run) = RunId::parse(&args.run_id) else {
        return fatal(anyhow::anyhow!(
            "--run-id {}: not 16 hex digits",
            args.run_id
        ));
    };
    let c = match RunConfig::load(&args.config) {
        Ok(c) => c,
        Err(e) => {
            return fatal(
                anyhow::Error::from(e).context(format!("loading {}", args.config.display())),
            );
        }
    };
    let relay = match args.link.spec() {
        Ok(Some(spec)) => match Relay::open(&spec) {
            Ok(r) => Some(r),
            Err(e) => {
                let d = e.disposition();
                let e = anyhow::Error::from(e).context(format!("{} failed", role.name()));
                return if d == Disposition::Fatal {
                    fatal(e)
                } else {
                    Err(e)
                };
            }
        },
        Ok(None) => None,
        Err(e) => return fatal(e),
    };
    let (out, resume) = (Some(args.out.as_path()), args.resume_epoch);
    let ran = match &relay {
        // Across hosts: the process's own in-process services, carried by the relay.
        Some(r) => run_role::<Local>(&role, &c, run, out, resume, Shutdown::new(), Some(r)),
        None => run_role::<Ipc>(&role, &c, run, out, resume, Shutdown::new(), None),
    };
    let end = match ran {
        Ok(end) => end,
        Err(f) if f.disposition == Disposition::Fatal => return fatal(f.error),
        Err(f) => return Err(f.error),
    };
    if end == RoleEnd::Stopped {
        tracing::info!("{} stopped before the run was done", role.name());
        return Ok(Exit::Stopped);
    }
    Ok(Exit::Success)
}
