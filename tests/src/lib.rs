//! Support for the end-to-end tests: builds the `armarl` binary once per test run and gives
//! every test its own temporary folder.
//!
//! The tests themselves are in `e2e/`, one module per command; [`markdown`] reads the
//! documentation for the README's checks (`e2e/readme.rs`).

pub mod markdown;
#[cfg(feature = "zenoh")]
pub mod netns;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use std::time::{SystemTime, UNIX_EPOCH};

/// The workspace root (the parent of this crate).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Path of the `armarl` binary, built (once) with the same profile as the tests.
pub fn armarl_bin() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.current_dir(workspace_root()).args([
            "build",
            "--quiet",
            "-p",
            "armarl-launch",
            "--bin",
            "armarl",
            "--message-format=json",
        ]);
        if !cfg!(debug_assertions) {
            cmd.arg("--release");
        }
        if cfg!(feature = "zenoh") {
            cmd.args(["--features", "zenoh"]);
        }
        let out = cmd.output().expect("cargo can be started");
        assert!(
            out.status.success(),
            "building armarl failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter_map(|v| v.get("executable")?.as_str().map(PathBuf::from))
            .next_back()
            .expect("cargo reported the armarl executable")
    })
}

/// Runs `armarl` with `args`.
pub fn armarl(args: &[&str]) -> Output {
    Command::new(armarl_bin())
        .args(args)
        .output()
        .expect("armarl can be started")
}

/// A fresh temporary folder, removed when dropped — or, when `ARMARL_TEST_KEEP` names a
/// folder on the same file system, moved there as `NAME` (`NAME.2` … if taken), so that a
/// failed test's run folders can be read and two checkouts' outputs compared file by file.
pub struct TempDir {
    dir: PathBuf,
    /// The test's name for it: what `ARMARL_TEST_KEEP` keeps it as.
    name: String,
}

impl TempDir {
    pub fn new(name: &str) -> Self {
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let dir =
            std::env::temp_dir().join(format!("armarl-test-{name}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir can be created");
        Self {
            dir,
            name: name.to_string(),
        }
    }

    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// Writes `text` to `name` inside the folder and returns its path.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.dir.join(name);
        std::fs::write(&p, text).expect("temp file can be written");
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if let Some(keep) = std::env::var_os("ARMARL_TEST_KEEP") {
            let keep = PathBuf::from(keep);
            let name = &self.name;
            let _ = std::fs::create_dir_all(&keep);
            let free = (1..)
                .map(|i| match i {
                    1 => keep.join(name),
                    _ => keep.join(format!("{name}.{i}")),
                })
                .find(|p| !p.exists());
            if let Some(to) = free
                && std::fs::rename(&self.dir, &to).is_ok()
            {
                return;
            }
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A small training config, as the TOML a test passes to `armarl train --config`: the
/// default preset with short episodes, three headings, small networks and few episodes.
#[derive(Debug, Clone)]
pub struct SmallConfig {
    pub ports: usize,
    pub slots: usize,
    pub hidden: usize,
    pub batch: usize,
    pub epochs: usize,
    pub train: usize,
    pub eval: usize,
    pub peer_timeout_s: f64,
    /// When set, every role is restarted on failure (`max_restarts` times) after this
    /// backoff.
    pub restart_backoff_s: Option<f64>,
    /// Restarts allowed per process when `restart_backoff_s` is set.
    pub max_restarts: u32,
}

impl Default for SmallConfig {
    fn default() -> Self {
        Self {
            ports: 4,
            slots: 10,
            hidden: 16,
            batch: 4,
            epochs: 2,
            train: 6,
            eval: 3,
            peer_timeout_s: 15.0,
            restart_backoff_s: None,
            max_restarts: 3,
        }
    }
}

impl SmallConfig {
    pub fn toml(&self) -> String {
        let Self {
            ports,
            slots,
            hidden,
            batch,
            epochs,
            train,
            eval,
            peer_timeout_s,
            restart_backoff_s,
            max_restarts,
        } = self;
        let mut t = format!(
            r#"preset = "default"
[motion]
episode_slots = {slots}
heading_changes_deg = [-30.0, 0.0, 30.0]
climb_angles_deg = [0.0]
[fas]
ports = {ports}
[learning]
hidden = {hidden}
coordinator_dim = 16
mixer_embed = 8
batch_episodes = {batch}
[epochs]
count = {epochs}
train_episodes = {train}
eval_episodes = {eval}
final_episodes = {eval}
[cluster]
hello_timeout_s = 15.0
peer_timeout_s = {peer_timeout_s:?}
"#
        );
        if let Some(backoff) = restart_backoff_s {
            for role in ["bs", "world", "agents"] {
                t.push_str(&format!(
                    "[cluster.restart.{role}]\npolicy = \"on-failure\"\nmax_restarts = {max_restarts}\nbackoff_s = {backoff:?}\n"
                ));
            }
        }
        t
    }
}

/// Files of the run `run_id`'s prefix `armarl_<run id>_` in the places iceoryx2 writes to
/// (`/dev/shm` and `/tmp/iceoryx2`, searched through).
pub fn shared_memory_files(run_id: &str) -> Vec<PathBuf> {
    fn walk(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, prefix, found);
            } else if e.file_name().to_string_lossy().starts_with(prefix) {
                found.push(p);
            }
        }
    }
    let prefix = format!("armarl_{run_id}_");
    let mut found = Vec::new();
    for d in ["/dev/shm", "/tmp/iceoryx2"] {
        walk(Path::new(d), &prefix, &mut found);
    }
    found
}
