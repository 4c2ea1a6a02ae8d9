//! Running an experiment: the points without kept results are trained (a job per cluster,
//! resumable), each finished run's small results are kept, then the tables and the figure
//! are made.

use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, bail};
use armarl_protocol::RunConfig;
use armarl_protocol::run_dir::{KEPT, RunDir};
use indicatif::ProgressBar;

use super::spec::{Kind, Point, Spec, config_hash, points, show};
use super::stop::{Stop, Watcher};
use crate::ui::{Field, last_lines, say};

/// Whether `dir` holds every file a finished run keeps.
fn complete(dir: &Path) -> bool {
    KEPT.iter().all(|f| dir.join(f).exists())
}

/// Every finished run under `results/`, by the hash of the config it kept: the runs of
/// every experiment (`results/NAME/HASH/`) and runs kept by hand one level deeper
/// (`results/STUDY/RUN/`, e.g. `experiments/goal.sh`'s), so that a run made once with the
/// same config is never made again. A kept config is read in the schema it was written in
/// (`config::schema`: a key an older armarl did not write means what that armarl did), so
/// its hash is the hash of the run it made; a config armarl did not write whole is no
/// kept run's.
fn finished_runs(results: &Path) -> BTreeMap<String, PathBuf> {
    let mut found = BTreeMap::new();
    let subdirs = |d: &Path| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(d)
            .map(|r| {
                r.flatten()
                    .map(|e| e.path())
                    .filter(|p| p.is_dir())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    };
    for study in subdirs(results) {
        for run in subdirs(&study) {
            if !complete(&run) {
                continue;
            }
            let Ok(text) = std::fs::read_to_string(RunDir::new(&run).config()) else {
                continue;
            };
            if let Ok((config, reading)) = RunConfig::read(&text)
                && reading.by_armarl()
            {
                found.entry(config_hash(&config)).or_insert(run);
            }
        }
    }
    found
}

/// What `armarl experiment` was asked for.
#[derive(Debug, Clone)]
pub struct ExperimentOptions {
    pub spec_path: PathBuf,
    /// `results/`: one folder per experiment.
    pub results: PathBuf,
    /// Where the runs train (their checkpoints and logs; removed once kept).
    pub work: PathBuf,
    pub seeds: Option<u64>,
    pub epochs: Option<usize>,
    pub jobs: usize,
}

/// What an experiment did.
#[derive(Debug, Clone)]
pub struct ExperimentOutcome {
    pub dir: PathBuf,
    pub ran: usize,
    pub reused: usize,
    pub failed: Vec<String>,
    /// The tables it wrote, as a person reads their names.
    pub tables: &'static str,
    /// Set when a signal stopped it: then no table was written.
    pub stopped: Option<Stopped>,
}

/// What a signal left of an experiment.
#[derive(Debug, Clone)]
pub struct Stopped {
    pub signal: &'static str,
    /// The runs interrupted while training: their finished epochs stay in the work folder.
    pub interrupted: Vec<String>,
    /// The runs that did not start.
    pub not_started: usize,
}

/// Runs the missing runs of an experiment, then aggregates, plots and measures claims.
pub fn run(options: &ExperimentOptions) -> anyhow::Result<ExperimentOutcome> {
    let mut spec = Spec::load(&options.spec_path)?;
    if let Some(k) = options.seeds {
        if k == 0 {
            bail!("--seeds 0: at least one seed");
        }
        spec.seeds = k;
        spec.check()
            .with_context(|| format!("--seeds {k} with {}", options.spec_path.display()))?;
    }
    if options.jobs == 0 {
        bail!("--jobs 0: at least one job");
    }
    let name = options
        .spec_path
        .file_stem()
        .and_then(|s| s.to_str())
        .context("the spec file has no name")?
        .to_string();
    let dir = options.results.join(&name);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let points = points(&spec, options.epochs)?;
    let mut todo = Vec::new();
    let mut reused = 0;
    let finished = finished_runs(&options.results);
    for p in &points {
        let own = dir.join(&p.hash);
        let found = if complete(&own) {
            Some(&own)
        } else {
            finished.get(&p.hash)
        };
        match found {
            Some(found) if *found == own => {}
            Some(found) => {
                copy_kept(found, &own)?;
                reused += 1;
            }
            None => todo.push(p.clone()),
        }
    }
    let total = todo.len();
    let continuing = todo
        .iter()
        .filter(|p| resumable(&work_of(options, &name, p), p))
        .count();
    eprintln!(
        "{name}: {} runs, {} already done{}, {total} to run{} with {} job(s)",
        points.len(),
        points.len() - total,
        if reused > 0 {
            format!(" ({reused} found under other experiments)")
        } else {
            String::new()
        },
        if continuing > 0 {
            format!(" ({continuing} continue from their last epoch)")
        } else {
            String::new()
        },
        options.jobs
    );
    let stop = std::sync::Arc::new(Stop::default());
    let _watcher = Watcher::start(stop.clone())?;
    let ran = run_all(&spec, &name, options, &dir, todo, &stop)?;
    let mut outcome = ExperimentOutcome {
        dir,
        ran: ran.kept,
        reused,
        failed: ran.failed,
        tables: match spec.kind {
            Kind::Traffic => "growth.csv, growth.md",
            Kind::Curve | Kind::Sweep => "aggregate.csv/final.csv, claims.md",
        },
        stopped: None,
    };
    let stopped = |signal| Stopped {
        signal,
        interrupted: ran.interrupted.clone(),
        not_started: ran.not_started,
    };
    if let Some(signal) = stop.asked() {
        outcome.stopped = Some(stopped(signal));
        return Ok(outcome);
    }
    let dir = &outcome.dir;
    let made = match spec.kind {
        Kind::Traffic => super::traffic::write(&spec, &name, &points, dir),
        Kind::Curve | Kind::Sweep => {
            super::figures::aggregate(&spec, &points, dir, options.jobs, &stop)
                .and_then(|stats| super::figures::write_all(&spec, &name, dir, &stats))
        }
    };
    match (made, stop.asked()) {
        (Err(_), Some(signal)) => outcome.stopped = Some(stopped(signal)),
        (made, _) => made?,
    }
    Ok(outcome)
}

/// Where point `p` trains.
fn work_of(options: &ExperimentOptions, name: &str, p: &Point) -> PathBuf {
    options.work.join(name).join(&p.hash)
}

/// Whether `work` holds an earlier, unfinished run of `p` (stopped, or its machine lost)
/// whose config means the same and whose last checkpoints load here.
fn resumable(work: &Path, p: &Point) -> bool {
    let run = work.join("run");
    RunConfig::load(&work.join("run-config.toml")).ok().as_ref() == Some(&p.config)
        && armarl_bs_coordinator::role::latest_epoch(&run)
            .ok()
            .flatten()
            .is_some_and(|e| crate::fit::epoch_fits(&p.config, &run, e).is_ok())
}

fn copy_kept(from: &Path, to: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("creating {}", to.display()))?;
    for f in KEPT {
        std::fs::copy(from.join(f), to.join(f))
            .with_context(|| format!("copying {} to {}", from.join(f).display(), to.display()))?;
    }
    Ok(())
}

/// What [`run_all`] did with its runs.
#[derive(Default)]
struct Ran {
    kept: usize,
    failed: Vec<String>,
    interrupted: Vec<String>,
    not_started: usize,
}

/// How one run ended.
enum RunEnd {
    /// Finished, its results kept; its final mean error (m).
    Kept(f64),
    /// Stopped by a signal; its finished epochs stay in the work folder.
    Interrupted,
    /// A stop was asked before it started.
    NotStarted,
}

/// Runs `todo` with `jobs` clusters at once, until done or `stop` is asked.
fn run_all(
    spec: &Spec,
    name: &str,
    options: &ExperimentOptions,
    dir: &Path,
    todo: Vec<Point>,
    stop: &Stop,
) -> anyhow::Result<Ran> {
    let mut ran = Ran::default();
    if todo.is_empty() {
        return Ok(ran);
    }
    let exe = std::env::current_exe().context("finding the armarl binary")?;
    let bar = crate::ui::progress_bar(todo.len() as u64, false);
    // The run started last, which the progress line names.
    let latest = Mutex::new(String::new());
    let draw = |bar: &ProgressBar| {
        let what = latest.lock().map(|w| w.clone()).unwrap_or_default();
        let runs = format!("{}/{} runs", bar.position(), bar.length().unwrap_or(0));
        let left = format!("{} left", indicatif::HumanDuration(bar.eta()));
        crate::ui::show(
            bar,
            &[
                Field::keep(runs),
                Field::droppable(2, left),
                Field::droppable(1, what),
            ],
        );
    };
    draw(&bar);
    let queue = Mutex::new(std::collections::VecDeque::from(todo));
    let shared = Mutex::new(&mut ran);
    std::thread::scope(|scope| {
        for _ in 0..options.jobs {
            let (queue, shared, bar, exe) = (&queue, &shared, bar.clone(), &exe);
            let (latest, draw) = (&latest, &draw);
            scope.spawn(move || {
                loop {
                    if stop.asked().is_some() {
                        return;
                    }
                    let Some(p) = queue.lock().ok().and_then(|mut q| q.pop_front()) else {
                        return;
                    };
                    let what = describe(spec, &p);
                    if let Ok(mut latest) = latest.lock() {
                        latest.clone_from(&what);
                    }
                    draw(&bar);
                    let started = Instant::now();
                    let end = run_one(exe, name, options, dir, &p, stop);
                    let Ok(mut ran) = shared.lock() else { return };
                    match end {
                        Ok(RunEnd::Kept(final_error)) => {
                            ran.kept += 1;
                            say(
                                &bar,
                                format!(
                                    "{what}: final mean error {final_error:.3} m ({:.0} s)",
                                    started.elapsed().as_secs_f64()
                                ),
                            );
                        }
                        Ok(RunEnd::Interrupted) => {
                            say(&bar, format!("{what}: interrupted"));
                            ran.interrupted.push(what);
                        }
                        Ok(RunEnd::NotStarted) => ran.not_started += 1,
                        Err(e) => {
                            say(&bar, format!("{what}: FAILED: {e:#}"));
                            ran.failed.push(format!("{what}: {e:#}"));
                        }
                    }
                    bar.inc(1);
                    draw(&bar);
                }
            });
        }
    });
    bar.finish_and_clear();
    ran.not_started += queue.lock().map(|q| q.len()).unwrap_or(0);
    Ok(ran)
}

fn describe(spec: &Spec, p: &Point) -> String {
    let x = match (&spec.sweep, p.x) {
        (Some(s), Some(i)) => format!(", {} = {}", s.key, show(&s.values[i])),
        _ => String::new(),
    };
    format!("{}{x}, seed {}", spec.series_label(p.series), p.seed)
}

/// One `armarl train` cluster; its small results kept, its folder removed.
fn run_one(
    exe: &Path,
    name: &str,
    options: &ExperimentOptions,
    dir: &Path,
    p: &Point,
    stop: &Stop,
) -> anyhow::Result<RunEnd> {
    let work = work_of(options, name, p);
    let config = work.join("run-config.toml");
    // A run stopped earlier (a signal, a lost machine) continues from its last epoch.
    let resume = resumable(&work, p);
    let run = work.join("run");
    if !resume {
        if work.exists() {
            std::fs::remove_dir_all(&work)
                .with_context(|| format!("clearing {}", work.display()))?;
        }
        std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
        std::fs::write(&config, p.config.to_recorded_toml())?;
    }
    let log = work.join("train.log");
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log)?;
    let mut cmd = Command::new(exe);
    cmd.args(["train", "--quiet"]);
    if resume {
        cmd.arg("--resume").arg(&run);
    } else {
        cmd.arg("--config").arg(&config).arg("--out").arg(&run);
    }
    cmd.stdin(Stdio::null())
        .stdout(file.try_clone()?)
        .stderr(file);
    // SAFETY: the closure makes only async-signal-safe calls (see `parent_death`).
    unsafe { cmd.pre_exec(crate::housekeeping::parent_death(libc::SIGINT)) };
    let Some(child) = stop.spawn(&mut cmd)? else {
        return Ok(RunEnd::NotStarted);
    };
    let status = stop.wait(child).context("waiting for armarl train")?;
    if !status.success() {
        if stop.asked().is_some() {
            return Ok(RunEnd::Interrupted);
        }
        if status.code() == Some(crate::STOPPED_EXIT) {
            bail!(
                "armarl train was stopped by a signal of its own; its finished epochs stay in {}, and the same command continues it",
                work.display()
            );
        }
        bail!(
            "armarl train {status}; its output is in {}:\n{}",
            log.display(),
            last_lines(&log, 10)
        );
    }
    let own = dir.join(&p.hash);
    copy_kept(&run, &own)?;
    let errors = crate::plot::read_errors(&own)?;
    std::fs::remove_dir_all(&work).with_context(|| format!("removing {}", work.display()))?;
    Ok(RunEnd::Kept(errors.last().map(|e| e.1).unwrap_or(f64::NAN)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_kept_anywhere_under_results_is_found_by_what_its_config_meant_when_written() {
        let root = std::env::temp_dir().join(format!("armarl-finished-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let keep = |dir: &Path, config: &str| {
            std::fs::create_dir_all(dir).unwrap();
            for f in KEPT {
                std::fs::write(dir.join(f), "").unwrap();
            }
            std::fs::write(dir.join("config.toml"), config).unwrap();
        };
        let mut c = RunConfig::default_preset();
        c.seeds.seed = 11;
        let text = c.to_toml_string();
        keep(&root.join("goal-default").join("ar-s11"), &text);
        c.seeds.seed = 12;
        let twelve = c.to_toml_string();
        // The same config without a key every armarl wrote: not a config armarl wrote
        // whole, so no kept run's (it would read with today's defaults).
        let partial: String = twelve
            .lines()
            .filter(|l| !l.starts_with("gamma = "))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_ne!(partial, twelve);
        assert!(RunConfig::from_toml_str(&partial).is_ok(), "still parses");
        keep(&root.join("goal-default").join("ar-s12"), &partial);
        // Written before the level term: found as the run it made (without the term), not
        // as today's config of its seed.
        c.seeds.seed = 14;
        let level: String = c
            .to_recorded_toml()
            .lines()
            .filter(|l| !l.starts_with("port_level") && !l.starts_with("config_schema"))
            .filter(|l| !l.starts_with("armarl_version"))
            .map(|l| format!("{l}\n"))
            .collect();
        keep(&root.join("fig4").join("old-s14"), &level);
        let today = config_hash(&c);
        c.learning.port_level = false;
        let then = config_hash(&c);
        // Unfinished: no summary.
        c.seeds.seed = 13;
        let unfinished = root.join("fig").join(config_hash(&c));
        keep(&unfinished, &c.to_toml_string());
        std::fs::remove_file(unfinished.join("summary.txt")).unwrap();

        let found = finished_runs(&root);
        let eleven = config_hash(&RunConfig::from_toml_str(&text).unwrap());
        assert_eq!(
            found.get(&eleven),
            Some(&root.join("goal-default").join("ar-s11"))
        );
        assert_eq!(found.get(&then), Some(&root.join("fig4").join("old-s14")));
        assert_eq!(found.get(&today), None);
        assert_eq!(found.len(), 2, "{found:?}");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
