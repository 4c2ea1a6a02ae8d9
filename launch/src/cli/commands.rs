//! What each `armarl` command does with its parsed options.

use std::path::PathBuf;

use anyhow::Context;
use armarl_protocol::RunConfig;
use armarl_protocol::config::{Algo, Preset};
use armarl_protocol::disposition::Disposition;
use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{Ipc, Local, Relay, Shutdown};

use super::args::{Cli, Command, ExperimentArgs, PresetArg, RoleArgs, TrainArgs};
use crate::model_report::model_report;
use crate::roles::{Role, RoleEnd, parse_kind, run_role};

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
            print!("{}", config.to_recorded_display());
        }
        Command::CommReport {
            run_dir,
            json,
            figure,
        } => {
            let report = crate::comm::CommReport::of_run(&run_dir)
                .with_context(|| format!("reporting the traffic of {}", run_dir.display()))?;
            if figure {
                crate::comm::figure::plot(&run_dir, &report).context("plotting the traffic")?;
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.text());
            }
        }
        Command::Rescore { run_dir, quiet } => {
            let rescored = crate::rescore::rescore(&run_dir, quiet)
                .with_context(|| format!("rescoring {}", run_dir.display()))?;
            print!("{}", rescored.text(&run_dir));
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
    let (c, out, resume) = train_config(&args)?;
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
    let hosts = args
        .hosts
        .as_deref()
        .map(|p| crate::hosts::Hosts::load(p, c.uav_count()))
        .transpose()?;
    let outcome = match crate::train::train(crate::train::TrainOptions {
        in_process: args.in_process,
        hosts,
        quiet: args.quiet,
        resume,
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
    print_outcome(&outcome);
    Ok(Exit::Success)
}

/// The config and the run folder of `armarl train`: a resumed run's own (with how its file
/// was read), or the file (or the default) with the command line's overrides.
fn train_config(
    args: &TrainArgs,
) -> anyhow::Result<(
    RunConfig,
    PathBuf,
    Option<armarl_protocol::config::schema::Reading>,
)> {
    if let Some(dir) = &args.resume {
        let path = armarl_protocol::run_dir::RunDir::new(dir).config();
        let (c, reading) = RunConfig::read_file(&path).with_context(|| {
            format!(
                "loading {} (is {} a run folder?)",
                path.display(),
                dir.display()
            )
        })?;
        return Ok((c, dir.clone(), Some(reading)));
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
    Ok((c, out, None))
}

/// What `armarl train` prints at the end of a run: `summary.txt`'s text, then where the
/// run's files are.
fn print_outcome(outcome: &crate::train::TrainOutcome) {
    print!("{}", outcome.summary);
    println!(
        "the run's files are in {}: summary.txt (the text above), final_eval.csv, references.csv, metrics.csv, comm.csv, timing.csv, error_per_epoch.png/.svg, error_decomposition.png/.svg, comm_per_update.png/.svg, checkpoints/, logs/",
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
