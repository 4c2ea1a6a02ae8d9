//! `armarl train`: resolves the config, creates (or, resuming, reopens) the run folder, runs
//! the cluster (as processes, or as threads of this process with `--in-process`), starts
//! it again from the last finished epoch's checkpoints when a process dies — within each
//! process's restart policy — and writes the results: `comm.csv`, the error plot and a
//! summary. Because every role is deterministic and lockstep, an epoch run again gives the
//! same numbers: a run that survived kills ends with the metrics of one that had none.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use armarl_agents::role::{AgentKind, checkpoint_kind, checkpoint_path};
use armarl_bs_coordinator::role::{checkpoint_path as bs_checkpoint_path, latest_epoch};
use armarl_nn::checkpoint::{Checkpoint, epoch_dir};
use armarl_protocol::RunConfig;
use armarl_protocol::config::RestartPolicy;
use armarl_protocol::config::schema::{Reading, Record, Written, this_armarl};
use armarl_protocol::ids::RunId;
use armarl_protocol::run_dir::{self, RunDir};

use crate::cluster::{ClusterEnd, ClusterPlan, run_cluster};
use crate::comm::write_comm_csv;
use crate::fit::resume_refusal;
use crate::housekeeping::{RunLock, remove_shared_memory, sweep_dead_runs, wait_until_gone};
use crate::roles::AgentSpec;

/// What `armarl train` was asked for.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub config: RunConfig,
    pub out: PathBuf,
    pub in_process: bool,
    /// Where each role runs, across hosts (`--hosts`).
    pub hosts: Option<crate::hosts::Hosts>,
    /// Print one line per epoch instead of a progress bar.
    pub quiet: bool,
    /// Continue the run in `out` (its config, its checkpoints) instead of starting one:
    /// how its `config.toml` was read (who wrote it, in which schema), from the read that
    /// gave `config`.
    pub resume: Option<Reading>,
    /// Start a fresh run even in a folder that holds one (its results are replaced).
    pub force: bool,
    /// Fault injection (tests): agent `.0`'s forward tensors of update `.1` carry a NaN.
    pub poison: Option<(usize, u64)>,
    /// Fault injection (tests): agent `.0` panics when asked for update `.1`.
    pub panic: Option<(usize, u64)>,
}

impl TrainOptions {
    pub fn new(config: RunConfig, out: PathBuf) -> Self {
        Self {
            config,
            out,
            in_process: false,
            hosts: None,
            quiet: false,
            resume: None,
            force: false,
            poison: None,
            panic: None,
        }
    }
}

/// What a finished run left behind.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    pub run_dir: PathBuf,
    /// The final evaluation's MSE.
    pub final_mse_m2: f64,
    /// `(MSE_straight − MSE) / (MSE_straight − MSE_oracle)` on the same episodes.
    pub score: f64,
    /// `summary.txt`'s text, which `armarl train` also prints: the score first.
    pub summary: String,
    /// Clusters started again after a process died.
    pub restarts: u32,
}

/// The faults a test injects into agents: (agent, update) each.
#[derive(Debug, Clone, Copy)]
struct Faults {
    poison: Option<(usize, u64)>,
    panic: Option<(usize, u64)>,
}

/// The agents a cluster starts with: each index's kind as its checkpoint of `epoch` says
/// (a swap may have changed it), or the scheme's kind for a fresh start.
fn agent_specs(
    c: &RunConfig,
    dir: &Path,
    epoch: Option<u64>,
    known: &[AgentSpec],
    faults: Faults,
) -> anyhow::Result<Vec<AgentSpec>> {
    let default = AgentKind::for_algo(c.learning.algo);
    (0..c.uav_count())
        .map(|index| {
            let kind = match epoch {
                Some(e) => {
                    let path = checkpoint_path(&RunDir::new(dir).checkpoints(), e, index);
                    checkpoint_kind(&path).with_context(|| {
                        format!("reading the kind of agent {index} from its checkpoint")
                    })?
                }
                None => default,
            };
            let mut spec = known
                .get(index)
                .filter(|k| k.kind == kind)
                .cloned()
                .unwrap_or_else(|| AgentSpec::new(index, kind));
            spec.poison_update = faults.poison.filter(|p| p.0 == index).map(|p| p.1);
            spec.panic_update = faults.panic.filter(|p| p.0 == index).map(|p| p.1);
            Ok(spec)
        })
        .collect()
}

/// A run stopped by SIGINT or SIGTERM before it was done; `main` exits with
/// [`crate::STOPPED_EXIT`].
#[derive(Debug, thiserror::Error)]
#[error(
    "interrupted; the run folder {} holds the epochs that finished (`armarl train --resume {}` continues it)",
    dir.display(),
    dir.display()
)]
pub struct Interrupted {
    pub dir: PathBuf,
}

/// Runs a whole training run; returns when it is done, failed beyond its restart policy,
/// or was interrupted.
pub fn train(options: TrainOptions) -> anyhow::Result<TrainOutcome> {
    let c = &options.config;
    let dir = &options.out;
    let files = RunDir::new(dir);
    check_run_dir(&options)?;
    let _lock = RunLock::acquire(dir)?;
    let swept = sweep_dead_runs();
    if !swept.is_empty() {
        tracing::info!(runs = swept.len(), "removed shared memory of dead runs");
    }
    let mut resume_epoch = start_or_resume(&options)?;
    // Across hosts, the launcher listens for the roles' links for the whole run: a
    // restarted cluster's roles connect to the same endpoint.
    let relay = options
        .hosts
        .as_ref()
        .map(|h| armarl_protocol::transport::Relay::open(&h.listener()))
        .transpose()
        .context("opening the launcher's end of the cross-host link")?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let faults = Faults {
        poison: options.poison,
        panic: options.panic,
    };
    let mut agents = agent_specs(c, dir, resume_epoch, &[], faults)?;
    let mut restarts = Restarts::default();
    loop {
        let run = RunId::fresh();
        let run_id_path = files.run_id();
        std::fs::write(&run_id_path, format!("{run}\n"))
            .with_context(|| format!("writing {}", run_id_path.display()))?;
        let end = runtime.block_on(run_cluster(ClusterPlan {
            config: c,
            config_path: &files.config(),
            dir,
            run,
            in_process: options.in_process,
            hosts: options.hosts.as_ref().zip(relay.as_ref()),
            quiet: options.quiet,
            resume_epoch,
            agents: &mut agents,
        }));
        remove_shared_memory(run);
        match end? {
            ClusterEnd::Done => break,
            ClusterEnd::Interrupted => return Err(Interrupted { dir: dir.clone() }.into()),
            ClusterEnd::Failed {
                role,
                why,
                restartable,
            } => {
                let wait = restarts.admit(c, dir, &role, &why, restartable)?;
                resume_epoch = usable_epoch(c, dir)?;
                let from = resume_epoch.map_or("from the start".into(), |e| {
                    format!("after epoch {e}'s checkpoints")
                });
                let first_line = why.lines().next().unwrap_or("");
                let line = format!(
                    "restart {}: {first_line}; the cluster starts again {from} in {:.1} s",
                    restarts.total,
                    wait.as_secs_f64()
                );
                eprintln!("{line}");
                crate::ui::append_event(dir, &line);
                std::thread::sleep(wait);
                agents = agent_specs(c, dir, resume_epoch, &agents, faults)?;
            }
        }
    }
    finish(&options, restarts.total)
}

/// Refuses an `--out` that holds a run unless the user asked to resume or replace it, and
/// a `--resume` of a folder that holds none; creates the folder for a new run.
fn check_run_dir(options: &TrainOptions) -> anyhow::Result<()> {
    let dir = &options.out;
    let files = RunDir::new(dir);
    if options.resume.is_some() {
        if !files.config().exists() {
            bail!(
                "{} is not a run folder: it has no config.toml",
                dir.display()
            );
        }
        // A folder whose logs were removed (or copied without them) resumes all the same.
        return std::fs::create_dir_all(files.logs())
            .with_context(|| format!("creating {}", files.logs().display()));
    }
    let found = run_files(dir);
    if !found.is_empty() && !options.force {
        bail!(
            "{} already holds a run ({}): `armarl train --resume {}` continues it; \
             pass --force to start a new run there, replacing its results, or choose \
             another --out",
            dir.display(),
            found.join(", "),
            dir.display()
        );
    }
    std::fs::create_dir_all(files.logs())
        .with_context(|| format!("creating the run folder {}", dir.display()))
}

/// Resuming: waits for the dead launcher's roles to go, removes their shared memory and
/// returns the last usable epoch. A new run: writes its config and clears what an earlier
/// run in the folder left to resume from.
fn start_or_resume(options: &TrainOptions) -> anyhow::Result<Option<u64>> {
    let (c, dir) = (&options.config, &options.out);
    let files = RunDir::new(dir);
    let Some(reading) = &options.resume else {
        let config_path = files.config();
        std::fs::write(&config_path, c.to_recorded_toml())
            .with_context(|| format!("writing {}", config_path.display()))?;
        // A fresh run: nothing of an earlier one in this folder may be resumed from.
        let _ = std::fs::remove_file(files.latest());
        let _ = std::fs::remove_dir_all(files.comm_counts());
        let _ = std::fs::remove_file(files.events());
        return Ok(None);
    };
    if let Some(old) = std::fs::read_to_string(files.run_id())
        .ok()
        .and_then(|s| RunId::parse(s.trim()))
    {
        // The dead launcher's roles stop on their parent-death signal.
        wait_until_gone(old, Duration::from_secs(20))?;
        remove_shared_memory(old);
    }
    let ours = reading.written == Written::Recorded(Record::current());
    let resume_epoch = match usable_epoch(c, dir) {
        // Checkpoints another armarl wrote may be whole and still not open here.
        Err(e) if !ours => return Err(resume_refusal(dir, reading, &format!("{e:#}"))),
        other => other?,
    };
    if let Some(epoch) = resume_epoch
        && let Err(m) = crate::fit::epoch_fits(c, dir, epoch)
    {
        let why = format!("the checkpoints of epoch {epoch} do not load here: {m}");
        return Err(resume_refusal(dir, reading, &why));
    }
    let mut line = format!(
        "resumed after {} by {}",
        resume_epoch.map_or("no finished epoch".into(), |e| format!("epoch {e}")),
        this_armarl()
    );
    if !ours {
        line.push_str(&format!(
            "; its config.toml was written by {}, read in config schema {}",
            reading.describe(),
            reading.schema
        ));
        if !reading.earlier.is_empty() {
            line.push_str(&format!(
                " (keys it lacks at their earlier values: {})",
                reading.earlier_text()
            ));
        }
        eprintln!("{line}");
    }
    crate::ui::append_event(dir, &line);
    Ok(resume_epoch)
}

/// The clusters started again so far, per failing role.
#[derive(Default)]
struct Restarts {
    of: std::collections::BTreeMap<String, u32>,
    total: u32,
}

impl Restarts {
    /// How long to wait before starting the cluster again after `role` failed, within its
    /// restart policy; the run's error when it is not started again.
    fn admit(
        &mut self,
        c: &RunConfig,
        dir: &Path,
        role: &str,
        why: &str,
        restartable: bool,
    ) -> anyhow::Result<Duration> {
        let policy = restart_policy(c, role);
        let n = self.of.get(role).copied().unwrap_or(0);
        let backoff = policy.and_then(|p| p.backoff(n));
        let Some(wait) = backoff.filter(|_| restartable) else {
            let reason = if !restartable {
                "it failed on its input, so starting it again would fail again".into()
            } else {
                match policy {
                    Some(p) if n >= p.max_restarts && p.max_restarts > 0 => {
                        format!("it was restarted {n} times already (max_restarts)")
                    }
                    _ => format!("{role}'s restart policy is never"),
                }
            };
            crate::ui::append_event(dir, &format!("{role} failed; not restarted: {reason}"));
            bail!("the run failed: {why}\n(not restarted: {reason})");
        };
        self.of.insert(role.to_string(), n + 1);
        self.total += 1;
        Ok(wait)
    }
}

/// What in `dir` says it holds a run: its config, metrics or checkpoints.
fn run_files(dir: &Path) -> Vec<String> {
    [run_dir::CONFIG, run_dir::METRICS, run_dir::CHECKPOINTS]
        .into_iter()
        .filter(|f| dir.join(f).exists())
        .map(str::to_string)
        .collect()
}

/// The files a cluster loads to continue after `epoch`: every agent's and, when it
/// learns, the BS's.
fn epoch_files(c: &RunConfig, dir: &Path, epoch: u64) -> Vec<PathBuf> {
    let checkpoints = RunDir::new(dir).checkpoints();
    let mut files: Vec<PathBuf> = (0..c.uav_count())
        .map(|k| checkpoint_path(&checkpoints, epoch, k))
        .collect();
    // A reference policy has no BS learner to save.
    if c.learning.algo.learns() {
        files.push(bs_checkpoint_path(&checkpoints, epoch));
    }
    files
}

/// Checks every checkpoint of `epoch` (present, and its checksum right); the first
/// problem found, naming the file.
fn check_epoch(c: &RunConfig, dir: &Path, epoch: u64) -> Result<(), String> {
    for path in epoch_files(c, dir, epoch) {
        if !path.exists() {
            return Err(format!("{} is missing", path.display()));
        }
        Checkpoint::open(&path).map_err(|e| format!("{:#}", anyhow::Error::new(e)))?;
    }
    Ok(())
}

/// The epoch a cluster continues after: the newest kept epoch (`checkpoints/latest`, then
/// the one before it) whose checkpoints are all intact, saying in `events.log` why a newer
/// one was passed over. None for a run without a finished epoch. When every kept epoch is
/// damaged the run cannot continue: an error that says what to do, and nothing deleted.
fn usable_epoch(c: &RunConfig, dir: &Path) -> anyhow::Result<Option<u64>> {
    let Some(latest) = latest_epoch(dir)? else {
        return Ok(None);
    };
    let checkpoints = RunDir::new(dir).checkpoints();
    // The BS keeps the last two epochs (`latest` and the one before).
    let kept: Vec<u64> = [Some(latest), latest.checked_sub(1)]
        .into_iter()
        .flatten()
        .collect();
    let mut damaged = Vec::new();
    for epoch in kept {
        let folder = epoch_dir(&checkpoints, epoch);
        if !folder.is_dir() {
            // The epoch before the latest is gone only if it never was (epoch 0) or was
            // removed by hand; the latest's folder must be there.
            if epoch == latest {
                damaged.push(format!("{} does not exist", folder.display()));
            }
            continue;
        }
        match check_epoch(c, dir, epoch) {
            Ok(()) => {
                if !damaged.is_empty() {
                    let line = format!(
                        "the checkpoints of epoch {latest} are damaged ({}); continuing after epoch {epoch} instead",
                        damaged.join("; ")
                    );
                    tracing::warn!("{line}");
                    eprintln!("{line}");
                    crate::ui::append_event(dir, &line);
                }
                return Ok(Some(epoch));
            }
            Err(why) => damaged.push(why),
        }
    }
    let what = damaged.join("\n  ");
    crate::ui::append_event(
        dir,
        &format!(
            "no kept epoch's checkpoints are intact; the run cannot continue: {}",
            what.replace("\n  ", "; ")
        ),
    );
    bail!(
        "no kept epoch of {} has intact checkpoints, so the run cannot continue:\n  {what}\n\
         Nothing was deleted. Restore the checkpoints folder from a copy and run \
         `armarl train --resume {}` again, or start the run afresh: \
         `armarl train --config {} --out NEW_DIR` (or `--out {} --force` to replace it)",
        dir.display(),
        dir.display(),
        RunDir::new(dir).config().display(),
        dir.display()
    )
}

/// The restart policy of a role by its name.
fn restart_policy<'c>(c: &'c RunConfig, role: &str) -> Option<&'c RestartPolicy> {
    let r = &c.cluster.restart;
    match role {
        "bs" => Some(&r.bs),
        "world" => Some(&r.world),
        _ if role.starts_with("agent-") => Some(&r.agents),
        _ => None,
    }
}

/// The results of a finished run: comm.csv, the references, the plots, the summary.
fn finish(options: &TrainOptions, restarts: u32) -> anyhow::Result<TrainOutcome> {
    let c = &options.config;
    let dir = &options.out;
    let files = RunDir::new(dir);
    let errors = crate::plot::read_errors(dir)?;
    let last_epoch_error_m = errors
        .last()
        .map(|&(_, e)| e)
        .with_context(|| format!("{} has no epoch row", files.metrics().display()))?;
    write_comm_csv(dir, c).context("writing comm.csv")?;
    let (table, lines) = evaluate_references(c, dir, options.quiet, true)?;
    let lines = lines.expect("asked for the plot's lines");
    crate::plot::plot_errors(dir, &errors, &lines).context("plotting the error per epoch")?;
    crate::plot::plot_decomposition(dir).context("plotting the error's decomposition")?;
    // The traffic report is derived from the run's files: one that cannot be made is said
    // so in the summary, and the run keeps its results.
    let comm = crate::comm::CommReport::of_run(dir)
        .and_then(|r| crate::comm::figure::plot(dir, &r).map(|()| r.text()))
        .unwrap_or_else(|e| {
            tracing::warn!("the traffic report: {e:#}");
            format!("communication per update: not reported ({e:#})\n")
        });
    armarl_nn::checkpoint::write_atomic(&files.references(), table.csv().as_bytes())
        .context("writing references.csv")?;
    let run = *table.run();
    let score = table.score(run.mse_m2);
    let summary = format!(
        "{}\
         last epoch's evaluation mean error: {last_epoch_error_m:.3} m ({} episodes)\n\
         clusters restarted after a process died: {restarts}\n\
         {comm}",
        summary_head(c, &table),
        c.epochs.eval_episodes,
    );
    std::fs::write(files.summary(), &summary).context("writing summary.txt")?;
    Ok(TrainOutcome {
        run_dir: dir.clone(),
        final_mse_m2: run.mse_m2,
        score,
        summary,
        restarts,
    })
}

/// The head of `summary.txt`: the score, the final evaluation, and the table of the
/// reference policies on the same episodes.
pub(crate) fn summary_head(c: &RunConfig, table: &crate::references::ReferenceTable) -> String {
    use crate::references::TABLE_HEADER;
    let run = table.run();
    format!(
        "score: {:.3} (0 = straight flight with each UAV's best port, 1 = the oracle)\n\
         final evaluation ({} episodes, the greedy policy): mean error {:.3} m, MSE {:.2} m², median {:.3} m, p95 {:.3} m\n\
         {TABLE_HEADER}\n{}",
        table.score(run.mse_m2),
        c.epochs.final_episodes,
        run.mean_error_m,
        run.mse_m2,
        run.diagnostics.error_median_m,
        run.diagnostics.error_p95_m,
        table.text(),
    )
}

/// The error plot's reference lines, `(label, mean error)`.
pub(crate) type PlotLines = Vec<(&'static str, f64)>;

/// The reference policies on the run's final episodes (its table) and, with `plot`, on the
/// per-epoch evaluation episodes (the error plot's lines), with a progress bar of their
/// episodes.
pub(crate) fn evaluate_references(
    c: &RunConfig,
    dir: &Path,
    quiet: bool,
    plot: bool,
) -> anyhow::Result<(crate::references::ReferenceTable, Option<PlotLines>)> {
    use crate::references::{PLOT_LINES, ReferenceTable, plot_lines, read_final_evaluation};
    use crate::ui::Field;
    use armarl_bs_coordinator::episode::Reference;
    let (finals, evals) = (c.epochs.final_episodes, c.epochs.eval_episodes);
    let total = Reference::ALL.len() * finals + usize::from(plot) * PLOT_LINES.len() * evals;
    let bar = crate::ui::progress_bar(total as u64, quiet);
    if bar.is_hidden() && !quiet {
        eprintln!("evaluating the reference policies on the {finals} final episodes");
    }
    let draw = |r: Reference, what: &str| {
        let left = indicatif::HumanDuration(bar.eta());
        crate::ui::show(
            &bar,
            &[
                Field::keep(format!("{}/{total} reference episodes", bar.position())),
                Field::droppable(2, format!("{left} left")),
                Field::droppable(1, format!("{} on the {what} episodes", r.name())),
            ],
        );
    };
    let tick = |r: Reference, what: &str| {
        bar.inc(1);
        draw(r, what);
    };
    draw(Reference::ALL[0], "final");
    let table =
        ReferenceTable::evaluate_with(c, read_final_evaluation(dir)?, &mut |r| tick(r, "final"))
            .context("evaluating the reference policies on the final episodes")?;
    let lines = if plot {
        Some(plot_lines(c, &mut |r| tick(r, "evaluation"))?)
    } else {
        None
    };
    bar.finish_and_clear();
    Ok((table, lines))
}
