//! One cluster of a run: the BS, the world and the agents started as processes of this
//! binary (or as threads, in-process), supervised until the BS says the run is done, a
//! member fails, or the user interrupts. Agents are swapped in on request (`armarl swap`).
//! A failed cluster is stopped whole; [`crate::train`] decides whether to start another.
//!
//! - [`members`]: starting a role (process or thread), its end as an [`Event::Ended`];
//! - [`listener`]: the thread that turns the BS's progress and the swap requests into
//!   [`Event`]s and sends the tool its answers;
//! - [`replacements`]: a swap, from the request to the answer;
//! - here: the loop that handles each [`Event`] until every member has ended.

mod listener;
mod members;
mod replacements;

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use armarl_protocol::RunConfig;
use armarl_protocol::codes::{ProgressWhat, SwapOutcome};
use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{Ipc, Local, Relay, Shutdown};
use armarl_protocol::wire::bs_to_launcher::Progress;
use indicatif::{HumanDuration, ProgressBar};
use tokio::sync::mpsc;

use crate::hosts::Hosts;
use crate::roles::{AgentSpec, Role, RoleEnd};
use crate::ui::Field;
use members::{Cluster, Standing};
use replacements::{Answer, REFUSAL_GRACE, SwapAsk, reply};

/// What starts one cluster.
pub struct ClusterPlan<'a> {
    pub config: &'a RunConfig,
    pub config_path: &'a Path,
    pub dir: &'a Path,
    pub run: RunId,
    pub in_process: bool,
    /// Across hosts: where each role runs, and the launcher's end of the link.
    pub hosts: Option<(&'a Hosts, &'a Arc<Relay>)>,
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
        let relay = plan.hosts.map(|(_, r)| r.clone());
        std::thread::Builder::new()
            .name("launcher".into())
            .spawn(move || {
                let r = if in_process || relay.is_some() {
                    listener::listen::<Local>(run, &shutdown, &tx, &ready_tx, &answers_rx, relay)
                } else {
                    listener::listen::<Ipc>(run, &shutdown, &tx, &ready_tx, &answers_rx, None)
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

    let mut cluster = Cluster::new(&plan, tx, shutdown.clone());
    if plan.in_process {
        members::install_thread_logging(plan.dir)?;
    }
    for role in roles(plan.agents) {
        cluster.start(role, Standing::Current)?;
    }
    cluster.write_processes();

    let mut watch = Watch::new(&plan, answers_tx);
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    while !cluster.members.iter().all(|m| m.ended) {
        tokio::select! {
            _ = &mut ctrl_c, if !watch.stopping => {
                watch.interrupted = true;
                crate::ui::say(&watch.bar, "interrupted: stopping every role".into());
                watch.stop(&cluster);
            }
            event = rx.recv() => {
                let Some(event) = event else { break };
                match event {
                    Event::Progress(what, p) => watch.progress(&mut cluster, plan.agents, what, p),
                    Event::Swap(ask) => watch.swap(&mut cluster, &ask),
                    Event::ListenerFailed(e) => {
                        watch.fail(&cluster, "launcher".into(), format!("its listener failed: {e}"), true);
                    }
                    Event::Ended { member, result } => watch.ended(&mut cluster, member, result),
                    Event::Unanswered { member, why } => {
                        if let Some(line) = cluster.replacement_failed(member, &why, &watch.answers) {
                            watch.log(line);
                        }
                    }
                }
            }
            _ = tokio::time::sleep(Duration::from_secs(10)), if watch.stopping => {
                // Grace period over: whatever still runs is killed.
                cluster.kill_all();
            }
        }
    }
    watch.bar.finish_and_clear();
    for member in 0..cluster.members.len() {
        // The cluster ended before the grace of these replacements was over.
        cluster.replacement_failed(member, "the cluster ended first", &watch.answers);
    }
    shutdown.request();
    let _ = listener.join();
    for t in cluster.threads.drain(..) {
        let _ = t.join();
    }
    Ok(watch.end())
}

/// The first failure of a cluster.
struct Failure {
    role: String,
    why: String,
    restartable: bool,
}

/// What the cluster is doing, as the progress line says it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Started; not every role has said hello yet.
    Hello,
    /// Training epoch `epoch` (from 0), at `updates_per_s` so far.
    Training { epoch: u64, updates_per_s: f64 },
    /// The last epoch is done: the BS plays the final evaluation's episodes.
    FinalEvaluation,
}

/// What the loop knows of a running cluster, and its handler for each [`Event`].
struct Watch<'a> {
    dir: &'a Path,
    quiet: bool,
    epochs: usize,
    /// The epoch this cluster starts at (after a resume's checkpoints, or 0).
    first_epoch: u64,
    final_episodes: usize,
    bar: ProgressBar,
    phase: Phase,
    started: Instant,
    last_error: f64,
    last_eps: f64,
    done: bool,
    failure: Option<Failure>,
    interrupted: bool,
    /// Every member was asked to stop.
    stopping: bool,
    answers: std::sync::mpsc::Sender<Answer>,
}

impl<'a> Watch<'a> {
    fn new(plan: &ClusterPlan<'a>, answers: std::sync::mpsc::Sender<Answer>) -> Self {
        let c = plan.config;
        let done_epochs = plan.resume_epoch.map_or(0, |e| e + 1);
        let total = (c.epochs.count * c.epochs.train_episodes) as u64;
        let bar = crate::ui::progress_bar(total, plan.quiet);
        bar.set_position(done_epochs * c.epochs.train_episodes as u64);
        let watch = Self {
            dir: plan.dir,
            quiet: plan.quiet,
            epochs: c.epochs.count,
            first_epoch: done_epochs,
            final_episodes: c.epochs.final_episodes,
            bar,
            phase: Phase::Hello,
            started: Instant::now(),
            last_error: f64::NAN,
            last_eps: 1.0,
            done: false,
            failure: None,
            interrupted: false,
            stopping: false,
            answers,
        };
        watch.redraw();
        watch
    }

    /// The progress line's fields for the phase, fitted to the terminal: the episodes
    /// always; then, as the width allows, the epoch, the last evaluation's error, the time
    /// left, ε and the update rate (dropped in the reverse order).
    fn redraw(&self) {
        let episodes = format!(
            "{}/{} episodes",
            self.bar.position(),
            self.bar.length().unwrap_or(0)
        );
        let mut fields = vec![Field::keep(episodes)];
        match self.phase {
            Phase::Hello => fields.push(Field::droppable(1, "waiting for every hello")),
            Phase::Training {
                epoch,
                updates_per_s,
            } => {
                let left = HumanDuration(self.bar.eta());
                fields.push(Field::droppable(3, format!("{left} left")));
                fields.push(Field::droppable(
                    1,
                    format!("epoch {}/{}", epoch + 1, self.epochs),
                ));
                if self.last_error.is_finite() {
                    let error = format!("eval error {:.2} m", self.last_error);
                    fields.push(Field::droppable(2, error));
                }
                fields.push(Field::droppable(4, format!("ε {:.3}", self.last_eps)));
                fields.push(Field::droppable(5, format!("{updates_per_s:.1} updates/s")));
            }
            Phase::FinalEvaluation => fields.push(Field::droppable(
                1,
                format!(
                    "final evaluation: the greedy policy on {} episodes",
                    self.final_episodes
                ),
            )),
        }
        crate::ui::show(&self.bar, &fields);
    }

    /// Says `line` above the bar and appends its first line to `events.log`.
    fn log(&self, line: String) {
        crate::ui::append_event(self.dir, line.lines().next().unwrap_or(""));
        crate::ui::say(&self.bar, line);
    }

    /// Asks every member to stop, once.
    fn stop(&mut self, cluster: &Cluster) {
        if !self.stopping {
            self.stopping = true;
            cluster.stop_all();
        }
    }

    /// Keeps the first failure and stops the cluster.
    fn fail(&mut self, cluster: &Cluster, role: String, why: String, restartable: bool) {
        self.failure.get_or_insert(Failure {
            role,
            why,
            restartable,
        });
        self.stop(cluster);
    }

    fn progress(
        &mut self,
        cluster: &mut Cluster,
        agents: &mut [AgentSpec],
        what: ProgressWhat,
        p: Progress,
    ) {
        match what {
            ProgressWhat::Ready => {
                self.phase = if self.first_epoch >= self.epochs as u64 {
                    Phase::FinalEvaluation
                } else {
                    Phase::Training {
                        epoch: self.first_epoch,
                        updates_per_s: 0.0,
                    }
                };
                self.redraw();
            }
            ProgressWhat::Episode => {
                self.bar.set_position(p.episodes);
                self.phase = Phase::Training {
                    epoch: p.epoch,
                    updates_per_s: p.updates as f64 / self.started.elapsed().as_secs_f64(),
                };
                self.redraw();
            }
            ProgressWhat::Epoch => {
                self.last_error = p.mean_error;
                self.last_eps = p.epsilon;
                if p.epoch + 1 >= self.epochs as u64 {
                    self.phase = Phase::FinalEvaluation;
                }
                self.redraw();
                if self.quiet {
                    eprintln!(
                        "epoch {}/{}: eval mean error {:.3} m, ε {:.3}, {} updates ({} skipped), {:.0} s",
                        p.epoch + 1,
                        self.epochs,
                        p.mean_error,
                        p.epsilon,
                        p.updates,
                        p.skipped,
                        self.started.elapsed().as_secs_f64()
                    );
                }
            }
            ProgressWhat::Done => {
                self.done = true;
                if let Some(len) = self.bar.length() {
                    self.bar.set_position(len);
                }
            }
            ProgressWhat::Swapped => {
                let line = cluster.swapped(p, agents, &self.answers);
                self.log(line);
            }
            ProgressWhat::SwapRefused => {
                let line = cluster.swap_refused(p, &self.answers);
                self.log(line);
            }
        }
    }

    fn swap(&mut self, cluster: &mut Cluster, ask: &SwapAsk) {
        let answer = if self.stopping {
            Err("the cluster is stopping".to_string())
        } else {
            cluster.start_swap(ask)
        };
        match answer {
            Ok(line) => self.log(line),
            Err(why) => {
                crate::ui::append_event(
                    self.dir,
                    &format!("swap of agent {} rejected: {why}", ask.agent),
                );
                crate::ui::say(
                    &self.bar,
                    format!("swap of agent {} not started: {why}", ask.agent),
                );
                let _ = self.answers.send(Answer {
                    header: reply(ask, SwapOutcome::Rejected),
                    text: why,
                });
            }
        }
        cluster.write_processes();
    }

    fn ended(
        &mut self,
        cluster: &mut Cluster,
        member: usize,
        result: Result<RoleEnd, (String, bool)>,
    ) {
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
            (Standing::Current, Ok(RoleEnd::Stopped)) if self.stopping => {}
            (Standing::Current, Ok(RoleEnd::Stopped)) => {
                let why = format!("{name} was stopped from outside the launcher");
                self.fail(cluster, name, why, true);
            }
            (Standing::Current, Err((e, fatal))) => {
                let tail = cluster.log_tail(member);
                let why = format!("{name} {e}\n--- last lines of {name}'s log ---\n{tail}");
                self.fail(cluster, name, why, !fatal);
            }
        }
        cluster.write_processes();
    }

    fn end(self) -> ClusterEnd {
        if let Some(f) = self.failure {
            ClusterEnd::Failed {
                role: f.role,
                why: f.why,
                restartable: f.restartable,
            }
        } else if self.interrupted {
            ClusterEnd::Interrupted
        } else if !self.done {
            ClusterEnd::Failed {
                role: "bs".into(),
                why: "every role exited but the BS never said the run was done".into(),
                restartable: true,
            }
        } else {
            ClusterEnd::Done
        }
    }
}
