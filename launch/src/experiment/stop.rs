//! Stopping an experiment on SIGINT or SIGTERM, without losing what it trained.
//!
//! After the signal no run starts; every running `armarl train` is sent SIGINT, stops its
//! cluster and keeps its finished epochs in the work folder, where the same command
//! continues it; the reference evaluations stop before their next one. The handlers are
//! installed whatever the signals' disposition was: a job started in the background by a
//! script inherits SIGINT ignored, and SIGTERM alone would end the experiment and leave its
//! clusters training, orphaned.

use std::process::{Child, Command};
use std::sync::Mutex;

use anyhow::Context;

/// The signal that asked to stop, and the `armarl train` processes to pass it on to.
#[derive(Debug, Default)]
pub struct Stop {
    state: Mutex<State>,
}

#[derive(Debug, Default)]
struct State {
    asked: Option<&'static str>,
    running: Vec<u32>,
}

impl Stop {
    /// The signal that asked to stop, if one did.
    pub fn asked(&self) -> Option<&'static str> {
        self.state
            .lock()
            .map_or(Some("a poisoned lock"), |s| s.asked)
    }

    /// Records the stop and interrupts every running cluster.
    pub fn ask(&self, signal: &'static str) {
        let Ok(mut s) = self.state.lock() else { return };
        if s.asked.is_some() {
            return;
        }
        s.asked = Some(signal);
        eprintln!(
            "{signal}: no new run starts; the {} running run(s) stop and keep their finished epochs (the same command continues them)",
            s.running.len()
        );
        for &pid in &s.running {
            // SAFETY: `pid` is a child not yet reaped (`wait` forgets it first), so the
            // number names no other process.
            unsafe { libc::kill(pid as i32, libc::SIGINT) };
        }
    }

    /// Starts `cmd` unless a stop was asked (then `None`); its pid is kept until [`Self::wait`].
    pub fn spawn(&self, cmd: &mut Command) -> anyhow::Result<Option<Child>> {
        let mut s = self
            .state
            .lock()
            .map_err(|_| anyhow::anyhow!("the stop's lock is poisoned"))?;
        if s.asked.is_some() {
            return Ok(None);
        }
        let child = cmd.spawn().context("starting armarl train")?;
        s.running.push(child.id());
        Ok(Some(child))
    }

    /// Waits for a child of [`Self::spawn`] and forgets its pid before reaping it, so that
    /// [`Self::ask`] never signals a pid the kernel has given to another process.
    pub fn wait(&self, mut child: Child) -> std::io::Result<std::process::ExitStatus> {
        let pid = child.id();
        loop {
            // SAFETY: a zeroed `siginfo_t` is a valid out-parameter; WNOWAIT leaves the
            // child a zombie, its pid still its own, until `child.wait` reaps it below.
            let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
            let r =
                unsafe { libc::waitid(libc::P_PID, pid, &mut info, libc::WEXITED | libc::WNOWAIT) };
            if r == 0 || std::io::Error::last_os_error().kind() != std::io::ErrorKind::Interrupted {
                break;
            }
        }
        if let Ok(mut s) = self.state.lock() {
            s.running.retain(|&p| p != pid);
        }
        child.wait()
    }
}

/// Passes SIGINT and SIGTERM to a [`Stop`] until dropped.
pub struct Watcher {
    done: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Watcher {
    /// Installs the handlers (before it returns) and watches on a thread of its own.
    pub fn start(stop: std::sync::Arc<Stop>) -> anyhow::Result<Self> {
        use tokio::signal::unix::{SignalKind, signal};
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .build()
            .context("starting the signal watcher's runtime")?;
        let (mut int, mut term) = runtime.block_on(async {
            anyhow::Ok((
                signal(SignalKind::interrupt()).context("watching SIGINT")?,
                signal(SignalKind::terminate()).context("watching SIGTERM")?,
            ))
        })?;
        let (done, mut ended) = tokio::sync::oneshot::channel();
        let thread = std::thread::Builder::new()
            .name("signals".into())
            .spawn(move || {
                runtime.block_on(async {
                    loop {
                        let signal = tokio::select! {
                            _ = int.recv() => "SIGINT",
                            _ = term.recv() => "SIGTERM",
                            _ = &mut ended => return,
                        };
                        stop.ask(signal);
                    }
                })
            })
            .context("starting the signal watcher")?;
        Ok(Self {
            done: Some(done),
            thread: Some(thread),
        })
    }
}

impl Drop for Watcher {
    fn drop(&mut self) {
        if let Some(done) = self.done.take() {
            let _ = done.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
