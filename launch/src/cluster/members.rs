//! The cluster's members: each role started as a process of this binary (or as a thread,
//! in-process), its end reported as an [`Event::Ended`], and the `processes` file that lists
//! the live ones.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use anyhow::Context;
use armarl_protocol::RunConfig;
use armarl_protocol::disposition::Disposition;
use armarl_protocol::ids::RunId;
use armarl_protocol::run_dir::RunDir;
use armarl_protocol::transport::{Local, Shutdown};
use tokio::sync::mpsc;

use super::{ClusterPlan, Event, role_args};
use crate::hosts::Hosts;
use crate::roles::{Role, RoleEnd, run_role};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Standing {
    /// Part of the cluster.
    Current,
    /// Started by `armarl swap`, not yet taking over; `answered` once the tool was told.
    Candidate { request: u64, answered: bool },
    /// Replaced by a swap: its clean exit is expected.
    Retiring,
}

pub(super) enum Handle {
    Process { pid: u32, log: PathBuf },
    Thread,
}

pub(super) struct Member {
    pub(super) role: Role,
    pub(super) handle: Handle,
    pub(super) standing: Standing,
    pub(super) ended: bool,
}

/// The members of one cluster and what starts more of them.
pub(super) struct Cluster {
    plan_dir: PathBuf,
    pub(super) config: RunConfig,
    config_path: PathBuf,
    run: RunId,
    resume_epoch: Option<u64>,
    pub(super) in_process: bool,
    /// Across hosts: where each role runs.
    hosts: Option<Hosts>,
    pub(super) tx: mpsc::UnboundedSender<Event>,
    shutdown: Shutdown,
    pub(super) members: Vec<Member>,
    pub(super) threads: Vec<std::thread::JoinHandle<()>>,
    /// The instance number the next replacement of each agent gets.
    pub(super) next_instance: Vec<u32>,
}

impl Cluster {
    /// No member yet: [`Cluster::start`] starts each.
    pub(super) fn new(
        plan: &ClusterPlan<'_>,
        tx: mpsc::UnboundedSender<Event>,
        shutdown: Shutdown,
    ) -> Self {
        Self {
            plan_dir: plan.dir.to_path_buf(),
            config: plan.config.clone(),
            config_path: plan.config_path.to_path_buf(),
            run: plan.run,
            resume_epoch: plan.resume_epoch,
            in_process: plan.in_process,
            hosts: plan.hosts.map(|(h, _)| h.clone()),
            tx,
            shutdown,
            members: Vec::new(),
            threads: Vec::new(),
            next_instance: vec![1; plan.config.uav_count()],
        }
    }

    pub(super) fn start(&mut self, role: Role, standing: Standing) -> anyhow::Result<()> {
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
                        run_role::<Local>(&role, &c, run, Some(&out), resume, shutdown, None)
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
        let mut exe = std::env::current_exe().context("finding the armarl binary")?;
        // Across hosts: the host's command prefix, its armarl, and the flags of its link.
        let (prefix, link) = match &self.hosts {
            Some(hosts) => {
                let host = hosts.host_of(role);
                if let Some(a) = &host.armarl {
                    exe = a.clone();
                }
                (host.command.clone(), hosts.link_args(host).to_args())
            }
            None => (Vec::new(), Vec::new()),
        };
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
        let mut cmd = match prefix.split_first() {
            Some((program, rest)) => {
                let mut cmd = tokio::process::Command::new(program);
                cmd.args(rest).arg(&exe);
                cmd
            }
            None => tokio::process::Command::new(&exe),
        };
        cmd.args(role_args(
            role,
            self.run,
            &self.config_path,
            &self.plan_dir,
            self.resume_epoch,
        ))
        .args(link)
        .stdin(std::process::Stdio::null())
        .stdout(file)
        .stderr(err)
        .env(
            "RUST_LOG",
            std::env::var("RUST_LOG").unwrap_or_else(|_| crate::DEFAULT_LOG.into()),
        )
        .process_group(0)
        .kill_on_drop(true);
        // SAFETY: between fork and exec only async-signal-safe calls (`parent_death`). The
        // role gets SIGTERM when the launcher dies, however it dies, and exits from its
        // WaitSet; if the launcher died before, it exits at once.
        unsafe { cmd.pre_exec(crate::housekeeping::parent_death(libc::SIGTERM)) };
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

    pub(super) fn log_tail(&self, member: usize) -> String {
        match &self.members[member].handle {
            Handle::Process { log, .. } => crate::ui::last_lines(log, 15),
            Handle::Thread => String::new(),
        }
    }

    pub(super) fn stop_all(&self) {
        self.shutdown.request();
        for m in &self.members {
            if let (Handle::Process { pid, .. }, false) = (&m.handle, m.ended) {
                // SIGTERM: the role's WaitSet returns, its ports are dropped, it exits.
                unsafe { libc::kill(*pid as i32, libc::SIGTERM) };
            }
        }
    }

    pub(super) fn kill_all(&self) {
        for m in &self.members {
            if let (Handle::Process { pid, .. }, false) = (&m.handle, m.ended) {
                unsafe { libc::kill(*pid as i32, libc::SIGKILL) };
            }
        }
    }

    /// `<run dir>/processes`: every live member's role, instance and pid (tests and
    /// people find whom to look at, or kill, there).
    pub(super) fn write_processes(&self) {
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
pub(super) fn install_thread_logging(dir: &Path) -> anyhow::Result<()> {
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
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(crate::DEFAULT_LOG)),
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
