//! One cluster of a run: the BS, the world and the agents started as processes of this
//! binary (or as threads, in-process), supervised until the BS says the run is done, a
//! member fails, or the user interrupts. Agents are swapped in on request (`armarl swap`).
//! A failed cluster is stopped whole; [`crate::train`] decides whether to start another.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use armarl_agents::role::{AgentKind, checkpoint_kind};
use armarl_protocol::RunConfig;
use armarl_protocol::codes::{Kind, ProgressWhat, Refusal, SwapOutcome};
use armarl_protocol::disposition::Disposition;
use armarl_protocol::ids::RunId;
use armarl_protocol::run_dir::RunDir;
use armarl_protocol::transport::{
    Ipc, Local, Shutdown, Transport, TransportError, Wire, attach, wait_for,
};
use armarl_protocol::wire::bs_to_launcher::Progress;
use armarl_protocol::wire::swap::{MAX_TEXT, SwapReply, SwapRequest};
use armarl_protocol::wire::{Sender, Stamp, WireError, names, validate};
use indicatif::{ProgressBar, ProgressStyle};
use tokio::sync::mpsc;

use crate::roles::{AgentSpec, Role, RoleEnd, run_role};

/// What starts one cluster.
pub struct ClusterPlan<'a> {
    pub config: &'a RunConfig,
    pub config_path: &'a Path,
    pub dir: &'a Path,
    pub run: RunId,
    pub in_process: bool,
    pub quiet: bool,
    /// Continue after this epoch's checkpoints.
    pub resume_epoch: Option<u64>,
    /// The agents to start; swaps done in this cluster are written back.
    pub agents: &'a mut Vec<AgentSpec>,
}

/// How a cluster ended.
#[derive(Debug, Clone, PartialEq)]
pub enum ClusterEnd {
    Done,
    Interrupted,
    Failed {
        /// The member that failed first (`bs`, `world`, `agent-K`).
        role: String,
        why: String,
        /// False when it failed on its input: starting it again would fail again.
        restartable: bool,
    },
}

/// A swap request read from the wire.
#[derive(Debug, Clone)]
struct SwapAsk {
    request: u64,
    agent: u32,
    kind: u32,
    checkpoint: Option<PathBuf>,
    config: Option<PathBuf>,
}

/// An answer to `armarl swap`.
#[derive(Debug, Clone)]
struct Answer {
    header: SwapReply,
    text: String,
}

enum Event {
    Progress(ProgressWhat, Progress),
    Swap(SwapAsk),
    Ended {
        member: usize,
        result: Result<RoleEnd, (String, bool)>,
    },
    ListenerFailed(String),
    /// A replacement that ended unanswered has had [`REFUSAL_GRACE`] for the BS's refusal
    /// to arrive; if none did, the tool is told it failed.
    Unanswered {
        member: usize,
        why: String,
    },
}

/// How long an answer to `armarl swap` waits, after its replacement ended unanswered, for
/// the BS's word on it. The BS tells the launcher of a refusal before it tells the
/// replacement, but the two arrive by different roads (the progress service, the process's
/// exit), so the exit can be seen first.
const REFUSAL_GRACE: Duration = Duration::from_secs(3);

#[derive(Debug, Clone, Copy, PartialEq)]
enum Standing {
    /// Part of the cluster.
    Current,
    /// Started by `armarl swap`, not yet taking over; `answered` once the tool was told.
    Candidate { request: u64, answered: bool },
    /// Replaced by a swap: its clean exit is expected.
    Retiring,
}

enum Handle {
    Process { pid: u32, log: PathBuf },
    Thread,
}

struct Member {
    role: Role,
    handle: Handle,
    standing: Standing,
    ended: bool,
}

/// The cluster's members in start order: the BS, the world, then the agents.
fn roles(agents: &[AgentSpec]) -> Vec<Role> {
    let mut roles = vec![Role::Bs, Role::World];
    roles.extend(agents.iter().cloned().map(Role::Agent));
    roles
}

/// The arguments that start `role` as a process of this binary.
pub fn role_args(
    role: &Role,
    run: RunId,
    config: &Path,
    out: &Path,
    resume_epoch: Option<u64>,
) -> Vec<String> {
    let mut config = config.display().to_string();
    let mut args = match role {
        Role::World => vec!["world".to_string()],
        Role::Bs => vec!["bs".to_string()],
        Role::Agent(a) => {
            if let Some(c) = &a.config {
                config = c.display().to_string();
            }
            std::iter::once("agent".to_string())
                .chain(a.to_args())
                .collect()
        }
    };
    args.extend([
        "--run-id".into(),
        run.to_string(),
        "--config".into(),
        config,
        "--out".into(),
        out.display().to_string(),
    ]);
    if let Some(e) = resume_epoch {
        args.extend(["--resume-epoch".into(), e.to_string()]);
    }
    args
}

/// Runs one cluster to its end.
pub async fn run_cluster(plan: ClusterPlan<'_>) -> anyhow::Result<ClusterEnd> {
    let c = plan.config;
    let dir = plan.dir;
    let run = plan.run;
    let (tx, mut rx) = mpsc::unbounded_channel::<Event>();
    let (answers_tx, answers_rx) = std::sync::mpsc::channel::<Answer>();
    let shutdown = Shutdown::new();

    // The launcher's listener exists before any member starts, so no READY is missed.
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let listener = {
        let tx = tx.clone();
        let shutdown = shutdown.clone();
        let in_process = plan.in_process;
        std::thread::Builder::new()
            .name("launcher".into())
            .spawn(move || {
                let r = if in_process {
                    listen::<Local>(run, &shutdown, &tx, &ready_tx, &answers_rx)
                } else {
                    listen::<Ipc>(run, &shutdown, &tx, &ready_tx, &answers_rx)
                };
                if let Err(e) = r {
                    let _ = tx.send(Event::ListenerFailed(format!("{e:#}")));
                }
            })
            .context("starting the launcher's listener thread")?
    };
    ready_rx
        .recv_timeout(Duration::from_secs(30))
        .context("the launcher's listener did not start")?;

    let mut cluster = Cluster {
        plan_dir: dir.to_path_buf(),
        config: c.clone(),
        config_path: plan.config_path.to_path_buf(),
        run,
        resume_epoch: plan.resume_epoch,
        in_process: plan.in_process,
        tx: tx.clone(),
        shutdown: shutdown.clone(),
        members: Vec::new(),
        threads: Vec::new(),
        next_instance: vec![1; c.uav_count()],
    };
    if plan.in_process {
        install_thread_logging(dir)?;
    }
    for role in roles(plan.agents) {
        cluster.start(role, Standing::Current)?;
    }
    cluster.write_processes();

    let done_epochs = plan.resume_epoch.map_or(0, |e| e + 1);
    let total = (c.epochs.count * c.epochs.train_episodes) as u64;
    let bar = if plan.quiet {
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
    bar.set_position(done_epochs * c.epochs.train_episodes as u64);
    bar.set_message("waiting for every hello");
    let started = Instant::now();
    let mut last_error = f64::NAN;
    let mut last_eps = 1.0;
    let mut done = false;
    let mut failure: Option<(String, String, bool)> = None;
    let mut interrupted = false;
    let mut stopping = false;
    let say = crate::ui::say;
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    loop {
        if cluster.members.iter().all(|m| m.ended) {
            break;
        }
        tokio::select! {
            _ = &mut ctrl_c, if !stopping => {
                interrupted = true;
                stopping = true;
                say(&bar, "interrupted: stopping every role".into());
                cluster.stop_all();
            }
            event = rx.recv() => {
                let Some(event) = event else { break };
                match event {
                    Event::Progress(what, p) => match what {
                        ProgressWhat::Ready => bar.set_message("training"),
                        ProgressWhat::Episode => {
                            bar.set_position(p.episodes);
                            let rate = p.updates as f64 / started.elapsed().as_secs_f64();
                            bar.set_message(format!(
                                "epoch {} | eval error {last_error:.2} m | ε {last_eps:.3} | {rate:.1} updates/s",
                                p.epoch + 1
                            ));
                        }
                        ProgressWhat::Epoch => {
                            last_error = p.mean_error;
                            last_eps = p.epsilon;
                            if plan.quiet {
                                eprintln!(
                                    "epoch {}/{}: eval mean error {:.3} m, ε {:.3}, {} updates ({} skipped), {:.0} s",
                                    p.epoch + 1,
                                    c.epochs.count,
                                    p.mean_error,
                                    p.epsilon,
                                    p.updates,
                                    p.skipped,
                                    started.elapsed().as_secs_f64()
                                );
                            }
                        }
                        ProgressWhat::Done => {
                            done = true;
                            bar.set_position(total);
                        }
                        ProgressWhat::Swapped => {
                            let line = cluster.swapped(p, plan.agents, &answers_tx);
                            crate::ui::append_event(dir, &line);
                            say(&bar, line);
                        }
                        ProgressWhat::SwapRefused => {
                            let line = cluster.swap_refused(p, &answers_tx);
                            crate::ui::append_event(dir, &line);
                            say(&bar, line);
                        }
                    },
                    Event::Swap(ask) => {
                        let answer = if stopping {
                            Err("the cluster is stopping".to_string())
                        } else {
                            cluster.start_swap(&ask)
                        };
                        match answer {
                            Ok(line) => {
                                crate::ui::append_event(dir, &line);
                                say(&bar, line);
                            }
                            Err(why) => {
                                crate::ui::append_event(dir, &format!("swap of agent {} rejected: {why}", ask.agent));
                                say(&bar, format!("swap of agent {} not started: {why}", ask.agent));
                                let _ = answers_tx.send(Answer {
                                    header: reply(&ask, SwapOutcome::Rejected),
                                    text: why,
                                });
                            }
                        }
                        cluster.write_processes();
                    }
                    Event::Unanswered { member, why } => {
                        if let Some(line) = cluster.replacement_failed(member, &why, &answers_tx) {
                            crate::ui::append_event(dir, line.lines().next().unwrap_or(""));
                            say(&bar, line);
                        }
                    }
                    Event::ListenerFailed(e) => {
                        failure.get_or_insert(("launcher".into(), format!("its listener failed: {e}"), true));
                    }
                    Event::Ended { member, result } => {
                        let m = &mut cluster.members[member];
                        m.ended = true;
                        let name = m.role.name();
                        match (m.standing, result) {
                            (Standing::Candidate { answered, .. }, result) => {
                                if !answered {
                                    let why = match result {
                                        Ok(_) => "it exited before taking over".to_string(),
                                        Err((e, _)) => format!("{e}\n{}", cluster.log_tail(member)),
                                    };
                                    let tx = cluster.tx.clone();
                                    tokio::spawn(async move {
                                        tokio::time::sleep(REFUSAL_GRACE).await;
                                        let _ = tx.send(Event::Unanswered { member, why });
                                    });
                                }
                            }
                            (Standing::Retiring, Ok(_)) => {}
                            (Standing::Retiring, Err((e, _))) => {
                                tracing::warn!("{name}, replaced, ended badly: {e}");
                            }
                            (Standing::Current, Ok(RoleEnd::Finished)) => {}
                            (Standing::Current, Ok(RoleEnd::Stopped)) if stopping => {}
                            (Standing::Current, Ok(RoleEnd::Stopped)) => {
                                failure.get_or_insert((name.clone(), format!("{name} was stopped from outside the launcher"), true));
                            }
                            (Standing::Current, Err((e, fatal))) => {
                                let tail = cluster.log_tail(member);
                                failure.get_or_insert((name.clone(), format!("{name} {e}\n--- last lines of {name}'s log ---\n{tail}"), !fatal));
                            }
                        }
                        if failure.is_some() && !stopping {
                            stopping = true;
                            cluster.stop_all();
                        }
                        cluster.write_processes();
                    }
                }
            }
            _ = tokio::time::sleep(Duration::from_secs(10)), if stopping => {
                // Grace period over: whatever still runs is killed.
                cluster.kill_all();
            }
        }
    }
    bar.finish_and_clear();
    for member in 0..cluster.members.len() {
        // The cluster ended before the grace of these replacements was over.
        cluster.replacement_failed(member, "the cluster ended first", &answers_tx);
    }
    shutdown.request();
    let _ = listener.join();
    for t in cluster.threads.drain(..) {
        let _ = t.join();
    }
    if let Some((role, why, restartable)) = failure {
        return Ok(ClusterEnd::Failed {
            role,
            why,
            restartable,
        });
    }
    if interrupted {
        return Ok(ClusterEnd::Interrupted);
    }
    if !done {
        return Ok(ClusterEnd::Failed {
            role: "bs".into(),
            why: "every role exited but the BS never said the run was done".into(),
            restartable: true,
        });
    }
    Ok(ClusterEnd::Done)
}

fn reply(ask: &SwapAsk, outcome: SwapOutcome) -> SwapReply {
    SwapReply {
        request: ask.request,
        agent: ask.agent,
        outcome: outcome.code(),
        ..SwapReply::default()
    }
}

struct Cluster {
    plan_dir: PathBuf,
    config: RunConfig,
    config_path: PathBuf,
    run: RunId,
    resume_epoch: Option<u64>,
    in_process: bool,
    tx: mpsc::UnboundedSender<Event>,
    shutdown: Shutdown,
    members: Vec<Member>,
    threads: Vec<std::thread::JoinHandle<()>>,
    /// The instance number the next replacement of each agent gets.
    next_instance: Vec<u32>,
}

impl Cluster {
    fn start(&mut self, role: Role, standing: Standing) -> anyhow::Result<()> {
        let member = self.members.len();
        let handle = if self.in_process {
            let run = self.run;
            let (role, c, tx, shutdown, out, resume) = (
                role.clone(),
                self.config.clone(),
                self.tx.clone(),
                self.shutdown.clone(),
                self.plan_dir.clone(),
                self.resume_epoch,
            );
            let t = std::thread::Builder::new()
                .name(role.name())
                .spawn(move || {
                    // A panicking role ends like a crashed process: its end is reported
                    // (with the panic's message) so that the cluster stops at once
                    // instead of its peers waiting for it.
                    let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        run_role::<Local>(&role, &c, run, Some(&out), resume, shutdown)
                    }));
                    let result = match ran {
                        Ok(r) => r.map_err(|f| {
                            tracing::error!("{:#}", f.error);
                            (
                                format!("{:#}", f.error),
                                f.disposition == Disposition::Fatal,
                            )
                        }),
                        Err(payload) => {
                            let why = format!("panicked: {}", panic_message(payload.as_ref()));
                            tracing::error!("{} {why}", role.name());
                            Err((why, false))
                        }
                    };
                    let _ = tx.send(Event::Ended { member, result });
                })
                .context("starting a role thread")?;
            self.threads.push(t);
            Handle::Thread
        } else {
            self.spawn_process(&role, member)?
        };
        self.members.push(Member {
            role,
            handle,
            standing,
            ended: false,
        });
        Ok(())
    }

    fn spawn_process(&self, role: &Role, member: usize) -> anyhow::Result<Handle> {
        let exe = std::env::current_exe().context("finding the armarl binary")?;
        let name = match role {
            Role::Agent(a) if a.instance > 0 => format!("{}.{}", role.name(), a.instance),
            _ => role.name(),
        };
        let log = RunDir::new(&self.plan_dir).role_log(&name);
        // Appended to: a restarted cluster's log follows the one before it.
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .with_context(|| format!("opening {}", log.display()))?;
        let err = file.try_clone()?;
        let mut cmd = tokio::process::Command::new(&exe);
        cmd.args(role_args(
            role,
            self.run,
            &self.config_path,
            &self.plan_dir,
            self.resume_epoch,
        ))
        .stdin(std::process::Stdio::null())
        .stdout(file)
        .stderr(err)
        .env(
            "RUST_LOG",
            std::env::var("RUST_LOG").unwrap_or_else(|_| "info".into()),
        )
        .process_group(0)
        .kill_on_drop(true);
        let parent = std::process::id() as i32;
        // SAFETY: between fork and exec only async-signal-safe calls (prctl, getppid,
        // _exit). The role gets SIGTERM when the launcher dies, however it dies, and
        // exits from its WaitSet; if the launcher died before the prctl, it exits at once.
        unsafe {
            cmd.pre_exec(move || {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                if libc::getppid() != parent {
                    libc::_exit(crate::STOPPED_EXIT);
                }
                Ok(())
            });
        }
        let mut child = cmd
            .spawn()
            .with_context(|| format!("starting {}", role.name()))?;
        let pid = child.id().unwrap_or(0);
        let tx = self.tx.clone();
        tokio::spawn(async move {
            let result = match child.wait().await {
                Ok(s) if s.success() => Ok(RoleEnd::Finished),
                Ok(s) if s.code() == Some(crate::STOPPED_EXIT) => Ok(RoleEnd::Stopped),
                Ok(s) => Err((
                    format!("exited with {s}"),
                    s.code() == Some(crate::FATAL_EXIT),
                )),
                Err(e) => Err((format!("could not be waited for: {e}"), false)),
            };
            let _ = tx.send(Event::Ended { member, result });
        });
        Ok(Handle::Process { pid, log })
    }

    fn log_tail(&self, member: usize) -> String {
        match &self.members[member].handle {
            Handle::Process { log, .. } => crate::ui::last_lines(log, 15),
            Handle::Thread => String::new(),
        }
    }

    fn stop_all(&self) {
        self.shutdown.request();
        for m in &self.members {
            if let (Handle::Process { pid, .. }, false) = (&m.handle, m.ended) {
                // SIGTERM: the role's WaitSet returns, its ports are dropped, it exits.
                unsafe { libc::kill(*pid as i32, libc::SIGTERM) };
            }
        }
    }

    fn kill_all(&self) {
        for m in &self.members {
            if let (Handle::Process { pid, .. }, false) = (&m.handle, m.ended) {
                unsafe { libc::kill(*pid as i32, libc::SIGKILL) };
            }
        }
    }

    /// `<run dir>/processes`: every live member's role, instance and pid (tests and
    /// people find whom to look at, or kill, there).
    fn write_processes(&self) {
        let mut text = format!("# run {}\nrole,instance,pid,standing\n", self.run);
        for m in &self.members {
            if m.ended {
                continue;
            }
            if let Handle::Process { pid, .. } = m.handle {
                let instance = match &m.role {
                    Role::Agent(a) => a.instance,
                    _ => 0,
                };
                let standing = match m.standing {
                    Standing::Current => "running",
                    Standing::Candidate { .. } => "replacement",
                    Standing::Retiring => "replaced",
                };
                text.push_str(&format!("{},{instance},{pid},{standing}\n", m.role.name()));
            }
        }
        // Best effort: the file is for people and `armarl swap`, not for recovery.
        let _ = armarl_nn::checkpoint::write_atomic(
            &RunDir::new(&self.plan_dir).processes(),
            text.as_bytes(),
        );
    }

    /// Starts the replacement a swap asks for; it says hello itself and the BS answers.
    fn start_swap(&mut self, ask: &SwapAsk) -> Result<String, String> {
        if self.in_process {
            return Err("swapping needs a multi-process run (this one is --in-process)".into());
        }
        let k = self.config.uav_count();
        let index = ask.agent as usize;
        if index >= k {
            return Err(format!(
                "agent {index} is not one of this run's agents (0..{k})"
            ));
        }
        if self.candidate(ask.agent).is_some() {
            return Err(format!("a replacement of agent {index} is already waiting"));
        }
        let kind = match (ask.kind, &ask.checkpoint) {
            (0, Some(file)) => {
                checkpoint_kind(file).map_err(|e| format!("{:#}", anyhow::Error::new(e)))?
            }
            (0, None) => return Err("neither a kind nor a checkpoint was given".into()),
            (code, _) => Kind::try_from(code)
                .ok()
                .and_then(AgentKind::from_wire)
                .ok_or_else(|| {
                    let known: Vec<String> = AgentKind::ALL
                        .iter()
                        .map(|k| format!("{} {}", k.name(), k.code()))
                        .collect();
                    format!(
                        "agent kind code {code} is not an agent's ({})",
                        known.join(", ")
                    )
                })?,
        };
        let instance = self.next_instance[index];
        self.next_instance[index] += 1;
        let spec = AgentSpec {
            instance,
            replace: true,
            networks: ask.checkpoint.clone(),
            config: ask.config.clone(),
            ..AgentSpec::new(index, kind)
        };
        self.start(
            Role::Agent(spec),
            Standing::Candidate {
                request: ask.request,
                answered: false,
            },
        )
        .map_err(|e| format!("{e:#}"))?;
        Ok(format!(
            "swap: a {} agent {index} (instance {instance}) is starting; it takes over at the next epoch boundary",
            kind.name()
        ))
    }

    /// The running replacement of `agent`.
    fn candidate(&self, agent: u32) -> Option<usize> {
        self.members.iter().position(|m| {
            !m.ended
                && matches!(m.standing, Standing::Candidate { .. })
                && matches!(&m.role, Role::Agent(a) if a.index == agent as usize)
        })
    }

    /// The replacement of `agent` whose tool has not been answered, running or ended.
    fn unanswered(&self, agent: u32) -> Option<usize> {
        self.members.iter().position(|m| {
            matches!(
                m.standing,
                Standing::Candidate {
                    answered: false,
                    ..
                }
            ) && matches!(&m.role, Role::Agent(a) if a.index == agent as usize)
        })
    }

    /// Tells the tool that started replacement `member` that it failed, unless the tool was
    /// answered already; the line to log, if it was told.
    fn replacement_failed(
        &mut self,
        member: usize,
        why: &str,
        answers: &std::sync::mpsc::Sender<Answer>,
    ) -> Option<String> {
        let m = &mut self.members[member];
        let Standing::Candidate {
            request,
            answered: false,
        } = m.standing
        else {
            return None;
        };
        m.standing = Standing::Candidate {
            request,
            answered: true,
        };
        let _ = answers.send(Answer {
            header: SwapReply {
                request,
                outcome: SwapOutcome::Failed.code(),
                ..SwapReply::default()
            },
            text: why.to_string(),
        });
        Some(format!(
            "swap: the replacement of {} failed: {why}",
            m.role.name()
        ))
    }

    /// The BS says the replacement of `p.agent` took over.
    fn swapped(
        &mut self,
        p: Progress,
        agents: &mut [AgentSpec],
        answers: &std::sync::mpsc::Sender<Answer>,
    ) -> String {
        let index = p.agent as usize;
        let Some(new) = self.candidate(p.agent) else {
            return format!("the BS swapped agent {index}, but no replacement of it is known");
        };
        for m in self.members.iter_mut() {
            if m.standing == Standing::Current
                && matches!(&m.role, Role::Agent(a) if a.index == index)
            {
                m.standing = Standing::Retiring;
            }
        }
        let request = match self.members[new].standing {
            Standing::Candidate { request, .. } => request,
            _ => 0,
        };
        self.members[new].standing = Standing::Current;
        if let (Role::Agent(spec), Some(slot)) = (&self.members[new].role, agents.get_mut(index)) {
            // A later cluster starts this agent from its checkpoints, as itself.
            *slot = AgentSpec {
                replace: false,
                networks: None,
                instance: 0,
                ..spec.clone()
            };
        }
        let kind_name = Kind::describe(p.got);
        let text = format!(
            "agent {index} is now a {kind_name} agent, from epoch {} on",
            p.epoch + 1
        );
        let _ = answers.send(Answer {
            header: SwapReply {
                request,
                agent: p.agent,
                outcome: SwapOutcome::Swapped.code(),
                epoch: p.epoch,
                ..SwapReply::default()
            },
            text: text.clone(),
        });
        self.write_processes();
        format!("swap: {text}")
    }

    /// The BS refused the replacement of `p.agent`; the running agent goes on.
    fn swap_refused(&mut self, p: Progress, answers: &std::sync::mpsc::Sender<Answer>) -> String {
        let text = match Refusal::try_from(p.reason) {
            Ok(reason) => format!(
                "the BS refused the replacement of agent {}: {reason} {} where {} is expected; agent {} goes on unchanged",
                p.agent,
                reason.show(p.got),
                reason.show(p.expected),
                p.agent
            ),
            Err(e) => format!(
                "the BS refused the replacement of agent {} ({e}); agent {} goes on unchanged",
                p.agent, p.agent
            ),
        };
        let mut request = 0;
        if let Some(m) = self.unanswered(p.agent) {
            if let Standing::Candidate { request: r, .. } = self.members[m].standing {
                request = r;
                self.members[m].standing = Standing::Candidate {
                    request: r,
                    answered: true,
                };
            }
        }
        let _ = answers.send(Answer {
            header: SwapReply {
                request,
                agent: p.agent,
                outcome: SwapOutcome::Refused.code(),
                reason: p.reason,
                expected: p.expected,
                got: p.got,
                ..SwapReply::default()
            },
            text: text.clone(),
        });
        format!("swap: {text}")
    }
}

/// The launcher's ears: the BS's progress and `armarl swap`'s requests in, the answers to
/// those out.
fn listen<S: Transport>(
    run: RunId,
    shutdown: &Shutdown,
    tx: &mpsc::UnboundedSender<Event>,
    ready: &std::sync::mpsc::Sender<()>,
    answers: &std::sync::mpsc::Receiver<Answer>,
) -> anyhow::Result<()> {
    let wire = Wire::<S>::open_as(run, "launcher", shutdown.clone())?;
    let progress = wire.inbox::<u8, Progress>(&names::progress(run))?;
    let requests = wire.inbox::<u8, SwapRequest>(&names::swap_request(run))?;
    let replies =
        wire.outbox::<u8, SwapReply>(&names::swap_reply(run), MAX_TEXT, "launcher", "tool")?;
    let waitset = wire.waitset()?;
    let listeners = [progress.listener(), requests.listener()];
    let _guards = attach(&waitset, &listeners)?;
    let _ = ready.send(());
    let stamp = Stamp::new(run, Sender::Launcher);
    loop {
        let got = wait_for(
            &waitset,
            &listeners,
            &wire,
            Duration::from_secs(3600),
            || "the BS's progress".into(),
            || -> Result<Option<Event>, TransportError> {
                while let Ok(a) = answers.try_recv() {
                    let text = a.text.as_bytes();
                    let text = &text[..text.len().min(MAX_TEXT)];
                    replies.send(SwapReply { stamp, ..a.header }, &[text])?;
                }
                if let Some(s) = progress.try_recv()? {
                    let p = *s.user_header();
                    match validate::progress(progress.name(), &p, run) {
                        Ok(what) => return Ok(Some(Event::Progress(what, p))),
                        Err(e) => tracing::warn!("dropped a progress message: {e}"),
                    }
                }
                if let Some(s) = requests.try_recv()? {
                    match read_swap(requests.name(), s.user_header(), s.payload(), run) {
                        Ok(ask) => return Ok(Some(Event::Swap(ask))),
                        Err(e) => {
                            tracing::warn!("dropped a swap request: {e}");
                            let h = s.user_header();
                            replies.send(
                                SwapReply {
                                    stamp,
                                    request: h.request,
                                    agent: h.agent,
                                    outcome: SwapOutcome::Rejected.code(),
                                    ..SwapReply::default()
                                },
                                &[e.to_string().as_bytes()],
                            )?;
                        }
                    }
                }
                Ok(None)
            },
        );
        match got {
            Ok(e) => {
                let _ = tx.send(e);
            }
            Err(TransportError::Stopped) => return Ok(()),
            Err(TransportError::Timeout { .. }) => continue,
            Err(e) => return Err(e.into()),
        }
    }
}

/// A swap request, checked ([`validate::swap_request`]).
fn read_swap(
    service: &str,
    h: &SwapRequest,
    payload: &[u8],
    run: RunId,
) -> Result<SwapAsk, WireError> {
    let (checkpoint, config) = validate::swap_request(service, h, payload, run)?;
    Ok(SwapAsk {
        request: h.request,
        agent: h.agent,
        kind: h.kind,
        checkpoint: checkpoint.map(PathBuf::from),
        config: config.map(PathBuf::from),
    })
}

/// The message a panic was raised with (`panic!`'s text), if it is text.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(a panic without a message)".into())
}

/// In-process: every role thread logs to `logs/cluster.log`, each line with its thread name.
fn install_thread_logging(dir: &Path) -> anyhow::Result<()> {
    let path = RunDir::new(dir).role_log("cluster");
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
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
