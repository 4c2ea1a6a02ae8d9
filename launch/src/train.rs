//! `armarl train`: resolves the config, creates the run folder, starts the cluster (as
//! processes, or as threads of this process with `--in-process`), supervises it, shows
//! progress, and writes the results: `comm.csv`, the error plot and a summary.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use armarl_agents::role::AgentKind;
use armarl_protocol::PROTOCOL_VERSION;
use armarl_protocol::RunConfig;
use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{
    Ipc, Local, Shutdown, Transport, TransportError, Wire, attach, wait_for,
};
use armarl_protocol::wire::bs_to_launcher::{Progress, what};
use armarl_protocol::wire::{Sender, names};
use indicatif::{ProgressBar, ProgressStyle};
use tokio::sync::mpsc;

use crate::comm::write_comm_csv;
use crate::roles::{Role, RoleEnd, run_role};

/// What `armarl train` was asked for.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub config: RunConfig,
    pub out: PathBuf,
    pub in_process: bool,
    /// Print one line per epoch instead of a progress bar.
    pub quiet: bool,
}

/// What a finished run left behind.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    pub run_dir: PathBuf,
    pub final_error_m: f64,
    pub random_error_m: f64,
}

enum Event {
    Progress(Progress),
    Ended {
        member: usize,
        result: Result<RoleEnd, String>,
    },
    ProgressFailed(String),
}

/// The cluster's members, in start order.
fn members(c: &RunConfig) -> Vec<Role> {
    let kind = AgentKind::for_algo(c.learning.algo);
    let mut roles = vec![Role::Bs, Role::World];
    roles.extend((0..c.uav_count()).map(|index| Role::Agent {
        index,
        kind,
        hello_version: PROTOCOL_VERSION,
    }));
    roles
}

/// The arguments that start `role` as a process of this binary.
pub fn role_args(role: &Role, run: RunId, config: &Path, out: &Path) -> Vec<String> {
    let mut args = match role {
        Role::World => vec!["world".to_string()],
        Role::Bs => vec!["bs".to_string()],
        Role::Agent {
            index,
            kind,
            hello_version,
        } => {
            let mut a = vec![
                "agent".to_string(),
                "--index".into(),
                index.to_string(),
                "--kind".into(),
                kind.name().into(),
            ];
            if *hello_version != PROTOCOL_VERSION {
                a.extend(["--hello-version".into(), hello_version.to_string()]);
            }
            a
        }
    };
    args.extend([
        "--run-id".into(),
        run.to_string(),
        "--config".into(),
        config.display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ]);
    args
}

/// Runs a whole training run; returns when it is done, failed or interrupted.
pub fn train(options: TrainOptions) -> anyhow::Result<TrainOutcome> {
    let c = &options.config;
    let run = RunId::fresh();
    let dir = &options.out;
    std::fs::create_dir_all(dir.join("logs"))
        .with_context(|| format!("creating the run folder {}", dir.display()))?;
    let run_id_path = dir.join("run_id");
    std::fs::write(&run_id_path, format!("{run}\n"))
        .with_context(|| format!("writing {}", run_id_path.display()))?;
    let config_path = dir.join("config.toml");
    std::fs::write(&config_path, c.to_toml_string())
        .with_context(|| format!("writing {}", config_path.display()))?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let result = runtime.block_on(supervise(&options, run, &config_path));
    remove_shared_memory(run);
    result?;
    let errors = crate::plot::read_errors(dir)?;
    let final_error_m = errors
        .last()
        .map(|&(_, e)| e)
        .with_context(|| format!("{} has no epoch row", dir.join("metrics.csv").display()))?;
    write_comm_csv(dir, c).context("writing comm.csv")?;
    let random_error_m = armarl_bs_coordinator::episode::random_policy_error(c)
        .context("evaluating the random policy")?;
    let heuristic_error_m = armarl_bs_coordinator::episode::heuristic_policy_error(c)
        .context("evaluating the heuristic")?;
    crate::plot::plot_errors(
        dir,
        &errors,
        &[
            ("random policy", random_error_m),
            ("heuristic", heuristic_error_m),
        ],
    )
    .context("plotting the error per epoch")?;
    let outcome = TrainOutcome {
        run_dir: dir.clone(),
        final_error_m,
        random_error_m,
    };
    std::fs::write(
        dir.join("summary.txt"),
        format!(
            "final evaluation mean error: {:.3} m\nrandom policy on the same episodes: {:.3} m\nratio: {:.3}\nheuristic on the same episodes: {:.3} m\n",
            final_error_m,
            random_error_m,
            final_error_m / random_error_m,
            heuristic_error_m
        ),
    )
    .context("writing summary.txt")?;
    Ok(outcome)
}

/// One member of the cluster being supervised.
enum Member {
    Process { pid: u32, log: PathBuf },
    Thread,
}

async fn supervise(options: &TrainOptions, run: RunId, config_path: &Path) -> anyhow::Result<()> {
    let c = &options.config;
    let dir = &options.out;
    let roles = members(c);
    let (tx, mut rx) = mpsc::unbounded_channel::<Event>();
    let shutdown = Shutdown::new();

    // The progress subscriber exists before any member starts, so no READY is missed.
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let progress = {
        let tx = tx.clone();
        let shutdown = shutdown.clone();
        let in_process = options.in_process;
        std::thread::Builder::new()
            .name("progress".into())
            .spawn(move || {
                let r = if in_process {
                    listen_progress::<Local>(run, &shutdown, &tx, &ready_tx)
                } else {
                    listen_progress::<Ipc>(run, &shutdown, &tx, &ready_tx)
                };
                if let Err(e) = r {
                    let _ = tx.send(Event::ProgressFailed(format!("{e:#}")));
                }
            })
            .context("starting the progress thread")?
    };
    ready_rx
        .recv_timeout(Duration::from_secs(30))
        .context("the progress subscriber did not start")?;

    let mut members = Vec::new();
    let mut threads = Vec::new();
    if options.in_process {
        install_thread_logging(dir)?;
        for (i, role) in roles.iter().enumerate() {
            let (role, c, tx, shutdown, out) = (
                role.clone(),
                c.clone(),
                tx.clone(),
                shutdown.clone(),
                dir.clone(),
            );
            let handle = std::thread::Builder::new()
                .name(role.name())
                .spawn(move || {
                    let result = run_role::<Local>(&role, &c, run, Some(&out), shutdown.clone())
                        .map_err(|e| format!("{e:#}"));
                    if let Err(e) = &result {
                        tracing::error!("{e}");
                    }
                    let _ = tx.send(Event::Ended { member: i, result });
                })
                .context("starting a role thread")?;
            threads.push(handle);
            members.push(Member::Thread);
        }
    } else {
        let exe = std::env::current_exe().context("finding the armarl binary")?;
        for (i, role) in roles.iter().enumerate() {
            let log = dir.join("logs").join(format!("{}.log", role.name()));
            let file = std::fs::File::create(&log)
                .with_context(|| format!("creating {}", log.display()))?;
            let err = file.try_clone()?;
            let mut cmd = tokio::process::Command::new(&exe);
            cmd.args(role_args(role, run, config_path, dir))
                .stdin(std::process::Stdio::null())
                .stdout(file)
                .stderr(err)
                .env(
                    "RUST_LOG",
                    std::env::var("RUST_LOG").unwrap_or_else(|_| "info".into()),
                )
                .process_group(0)
                .kill_on_drop(true);
            let mut child = cmd
                .spawn()
                .with_context(|| format!("starting {}", role.name()))?;
            let pid = child.id().unwrap_or(0);
            let tx = tx.clone();
            tokio::spawn(async move {
                let result = match child.wait().await {
                    Ok(s) if s.success() => Ok(RoleEnd::Finished),
                    Ok(s) if s.code() == Some(crate::STOPPED_EXIT) => Ok(RoleEnd::Stopped),
                    Ok(s) => Err(format!("exited with {s}")),
                    Err(e) => Err(format!("could not be waited for: {e}")),
                };
                let _ = tx.send(Event::Ended { member: i, result });
            });
            members.push(Member::Process { pid, log });
        }
    }

    let total = (c.epochs.count * c.epochs.train_episodes) as u64;
    let bar = if options.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:28}] {pos}/{len} episodes, {eta} left | {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message("waiting for every hello");
    let started = Instant::now();
    let mut last_error = f64::NAN;
    let mut last_eps = 1.0;
    let mut done = false;
    let mut ended = vec![false; members.len()];
    let mut failure: Option<String> = None;
    let mut interrupted = false;
    let mut stopping = false;
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    loop {
        if ended.iter().all(|e| *e) {
            break;
        }
        tokio::select! {
            _ = &mut ctrl_c, if !stopping => {
                interrupted = true;
                stopping = true;
                bar.println("interrupted: stopping every role");
                stop_members(&members, &shutdown);
            }
            event = rx.recv() => {
                let Some(event) = event else { break };
                match event {
                    Event::Progress(p) => match p.what {
                        what::READY => bar.set_message("training"),
                        what::EPISODE => {
                            bar.set_position(p.episodes);
                            let rate = p.updates as f64 / started.elapsed().as_secs_f64();
                            bar.set_message(format!(
                                "epoch {} | eval error {last_error:.2} m | ε {last_eps:.3} | {rate:.1} updates/s",
                                p.epoch + 1
                            ));
                        }
                        what::EPOCH => {
                            last_error = p.mean_error;
                            last_eps = p.epsilon;
                            if options.quiet {
                                eprintln!(
                                    "epoch {}/{}: eval mean error {:.3} m, ε {:.3}, {} updates, {:.0} s",
                                    p.epoch + 1,
                                    c.epochs.count,
                                    p.mean_error,
                                    p.epsilon,
                                    p.updates,
                                    started.elapsed().as_secs_f64()
                                );
                            }
                        }
                        what::DONE => {
                            done = true;
                            bar.set_position(total);
                        }
                        _ => {}
                    },
                    Event::ProgressFailed(e) => {
                        failure.get_or_insert(format!("progress: {e}"));
                    }
                    Event::Ended { member, result } => {
                        ended[member] = true;
                        let name = roles[member].name();
                        match result {
                            Ok(RoleEnd::Finished) => {}
                            Ok(RoleEnd::Stopped) if stopping => {}
                            Ok(RoleEnd::Stopped) => {
                                failure.get_or_insert(format!("{name} was stopped from outside the launcher"));
                            }
                            Err(e) => {
                                let tail = match &members[member] {
                                    Member::Process { log, .. } => last_lines(log, 15),
                                    Member::Thread => String::new(),
                                };
                                failure.get_or_insert(format!("{name} {e}\n--- last lines of {name}'s log ---\n{tail}"));
                            }
                        }
                        if failure.is_some() && !stopping {
                            stopping = true;
                            stop_members(&members, &shutdown);
                        }
                    }
                }
            }
            _ = tokio::time::sleep(Duration::from_secs(10)), if stopping => {
                // Grace period over: whatever still runs is killed.
                for (m, e) in members.iter().zip(&ended) {
                    if let (Member::Process { pid, .. }, false) = (m, e) {
                        unsafe { libc::kill(*pid as i32, libc::SIGKILL) };
                    }
                }
            }
        }
    }
    bar.finish_and_clear();
    shutdown.request();
    let _ = progress.join();
    for t in threads {
        let _ = t.join();
    }
    if let Some(f) = failure {
        bail!("the run failed: {f}");
    }
    if interrupted {
        bail!(
            "interrupted; the run folder {} holds the epochs that finished",
            dir.display()
        );
    }
    if !done {
        bail!("every role exited but the BS never said the run was done");
    }
    Ok(())
}

fn stop_members(members: &[Member], shutdown: &Shutdown) {
    shutdown.request();
    for m in members {
        if let Member::Process { pid, .. } = m {
            // SIGTERM: the role's WaitSet returns, its ports are dropped, it exits.
            unsafe { libc::kill(*pid as i32, libc::SIGTERM) };
        }
    }
}

fn listen_progress<S: Transport>(
    run: RunId,
    shutdown: &Shutdown,
    tx: &mpsc::UnboundedSender<Event>,
    ready: &std::sync::mpsc::Sender<()>,
) -> anyhow::Result<()> {
    let wire = Wire::<S>::open(run, shutdown.clone())?;
    let inbox = wire.inbox::<u8, Progress>(&names::progress(run))?;
    let waitset = wire.waitset()?;
    let _guards = attach(&waitset, &[inbox.listener()])?;
    let _ = ready.send(());
    loop {
        let got = wait_for(
            &waitset,
            &[inbox.listener()],
            shutdown,
            Duration::from_secs(3600),
            || "the BS's progress".into(),
            || {
                let Some(s) = inbox.try_recv()? else {
                    return Ok(None);
                };
                let p = *s.user_header();
                match p.stamp.check(inbox.name(), run, Sender::Bs) {
                    Ok(()) => Ok(Some(p)),
                    Err(e) => {
                        tracing::warn!("dropped a progress message: {e}");
                        Ok(None)
                    }
                }
            },
        );
        match got {
            Ok(p) => {
                let done = p.what == what::DONE;
                let _ = tx.send(Event::Progress(p));
                if done {
                    return Ok(());
                }
            }
            Err(TransportError::Stopped) => return Ok(()),
            Err(TransportError::Timeout { .. }) => continue,
            Err(e) => return Err(e.into()),
        }
    }
}

/// The last `n` lines of a log file.
pub fn last_lines(path: &Path, n: usize) -> String {
    let Ok(text) = std::fs::read_to_string(path) else {
        return format!("({} could not be read)", path.display());
    };
    let mut q = VecDeque::with_capacity(n);
    for l in text.lines() {
        if q.len() == n {
            q.pop_front();
        }
        q.push_back(l);
    }
    q.into_iter().collect::<Vec<_>>().join("\n")
}

/// In-process: every role thread logs to `logs/cluster.log`, each line with its thread name.
fn install_thread_logging(dir: &Path) -> anyhow::Result<()> {
    let path = dir.join("logs").join("cluster.log");
    let file =
        std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let writer = Arc::new(Mutex::new(file));
    let subscriber = tracing_subscriber::fmt()
        .with_ansi(false)
        .with_thread_names(true)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(move || SharedFile(writer.clone()))
        .finish();
    // A second run in one process (tests) keeps the first subscriber.
    let _ = tracing::subscriber::set_global_default(subscriber);
    Ok(())
}

struct SharedFile(Arc<Mutex<std::fs::File>>);

impl std::io::Write for SharedFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut f = self
            .0
            .lock()
            .map_err(|_| std::io::Error::other("log lock poisoned"))?;
        f.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        let mut f = self
            .0
            .lock()
            .map_err(|_| std::io::Error::other("log lock poisoned"))?;
        f.flush()
    }
}

/// Removes every shared-memory and iceoryx2 file of the run (the prefix's management file
/// stays behind even after a clean exit).
pub fn remove_shared_memory(run: RunId) {
    let prefix = run.shm_prefix();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        remove_prefixed(Path::new(dir), &prefix);
    }
}

fn remove_prefixed(dir: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name();
        let name = name.to_string_lossy();
        if path.is_dir() {
            remove_prefixed(&path, prefix);
        } else if name.starts_with(prefix) {
            let _ = std::fs::remove_file(&path);
        }
    }
}
