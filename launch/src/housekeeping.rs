//! What keeps runs from stepping on each other: one launcher per run folder (a lock the
//! kernel drops when the launcher dies, however it dies), and the removal of shared memory
//! left by runs whose processes are all gone.

use std::collections::BTreeSet;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{Ipc, census, nodes};

/// For `pre_exec`: the child gets `signal` when the thread that started it ends, however
/// the process ends; if the starter was gone before the child could ask, the child exits at
/// once with [`crate::STOPPED_EXIT`]. It makes only async-signal-safe calls (prctl, getppid,
/// _exit), as the code between fork and exec must.
pub fn parent_death(signal: i32) -> impl FnMut() -> std::io::Result<()> + Send + Sync + 'static {
    let parent = std::process::id() as i32;
    move || {
        // SAFETY: async-signal-safe calls with plain integer arguments.
        unsafe {
            libc::prctl(libc::PR_SET_PDEATHSIG, signal);
            if libc::getppid() != parent {
                libc::_exit(crate::STOPPED_EXIT);
            }
        }
        Ok(())
    }
}

/// An exclusive `flock` on `<run dir>/.lock`, held while the launcher lives.
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
    pub path: PathBuf,
}

impl RunLock {
    /// Takes the lock, or says which process holds it.
    pub fn acquire(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join(".lock");
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?;
        // SAFETY: flock on a descriptor this function owns; no memory is shared.
        let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if rc != 0 {
            let holder = std::fs::read_to_string(&path).unwrap_or_default();
            bail!(
                "another launcher is running the run in {} (pid {}); wait for it or stop it first",
                dir.display(),
                holder.trim()
            );
        }
        file.set_len(0).ok();
        std::fs::write(&path, format!("{}\n", std::process::id()))
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(Self { _file: file, path })
    }
}

/// Removes every shared-memory and iceoryx2 file of the run (the prefix's management file
/// stays behind even after a clean exit).
pub fn remove_shared_memory(run: RunId) {
    let prefix = run.shm_prefix();
    for dir in SHM_DIRS {
        remove_prefixed(Path::new(dir), &prefix);
    }
}

const SHM_DIRS: [&str; 2] = ["/dev/shm", "/tmp/iceoryx2"];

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

/// Every run id that has files in shared memory.
fn runs_in_shared_memory() -> BTreeSet<RunId> {
    let mut runs = BTreeSet::new();
    for dir in SHM_DIRS {
        collect_runs(Path::new(dir), &mut runs);
    }
    runs
}

fn collect_runs(dir: &Path, runs: &mut BTreeSet<RunId>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        if path.is_dir() {
            collect_runs(&path, runs);
            continue;
        }
        let name = e.file_name();
        let name = name.to_string_lossy();
        if let Some(id) = name
            .strip_prefix("armarl_")
            .and_then(|rest| rest.get(..16))
            .and_then(RunId::parse)
            && name.as_bytes().get(23) == Some(&b'_')
        {
            runs.insert(id);
        }
    }
}

/// Removes the shared memory of every run none of whose processes lives (killed clusters,
/// a launcher that died). Returns the runs removed.
pub fn sweep_dead_runs() -> Vec<RunId> {
    let mut removed = Vec::new();
    for run in runs_in_shared_memory() {
        // Listed without removing the dead nodes: a run still alive keeps them for its
        // BS's watch, which notices a killed peer by them.
        match nodes::<Ipc>(run) {
            Ok(c) if c.alive.is_empty() => {
                remove_shared_memory(run);
                tracing::info!(
                    run = %run,
                    dead_nodes = c.dead.len(),
                    "removed the shared memory of a dead run"
                );
                removed.push(run);
            }
            _ => {}
        }
    }
    removed
}

/// Waits until no process of `run` lives (a dead launcher's roles stopping on their
/// parent-death signal); fails naming them after `timeout`.
pub fn wait_until_gone(run: RunId, timeout: Duration) -> anyhow::Result<()> {
    let start = Instant::now();
    loop {
        let alive = census::<Ipc>(run).map(|c| c.alive).unwrap_or_default();
        if alive.is_empty() {
            return Ok(());
        }
        if start.elapsed() >= timeout {
            bail!(
                "processes of the earlier cluster of this run still live: {}",
                alive.join(", ")
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_launcher_is_refused_the_run_folder() {
        let dir = std::env::temp_dir().join(format!("armarl-lock-{}", RunId::fresh()));
        std::fs::create_dir_all(&dir).unwrap();
        let first = RunLock::acquire(&dir).unwrap();
        let e = RunLock::acquire(&dir).unwrap_err().to_string();
        assert!(e.contains("another launcher"), "{e}");
        assert!(e.contains(&std::process::id().to_string()), "{e}");
        drop(first);
        RunLock::acquire(&dir).expect("free once the first is gone");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
