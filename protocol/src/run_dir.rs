//! The run folder (`armarl train --out DIR`): every file a run writes, named here once.
//!
//! ```text
//! DIR/
//!   config.toml          the resolved config (what `--resume` reads back)
//!   run_id               the cluster's id: names its shared memory
//!   metrics.csv          the BS: one row per epoch
//!   timing.csv           the BS: wall-clock per epoch (never in the metrics)
//!   final_eval.csv       the BS: the final evaluation
//!   references.csv       the launcher: the reference policies on the final episodes
//!   comm.csv             the launcher: messages and bytes per service, from comm/
//!   comm/                each role's own counts
//!   summary.txt          the launcher: what a person reads first
//!   events.log           restarts, swaps, resumes
//!   processes            the processes of the cluster now (pid, role, instance)
//!   error_per_epoch.{png,svg}, error_decomposition.{png,svg}, comm_per_update.{png,svg}
//!   logs/<role>.log      each role's log; logs/cluster.log the launcher's
//!   checkpoints/latest   the newest complete epoch; checkpoints/epoch-NNNN/ its files
//! ```

use std::path::{Path, PathBuf};

pub const CONFIG: &str = "config.toml";
pub const RUN_ID: &str = "run_id";
pub const METRICS: &str = "metrics.csv";
pub const TIMING: &str = "timing.csv";
pub const FINAL_EVAL: &str = "final_eval.csv";
pub const REFERENCES: &str = "references.csv";
pub const COMM: &str = "comm.csv";
pub const COMM_COUNTS: &str = "comm";
pub const SUMMARY: &str = "summary.txt";
pub const EVENTS: &str = "events.log";
pub const PROCESSES: &str = "processes";
pub const LOGS: &str = "logs";
pub const CHECKPOINTS: &str = "checkpoints";
/// In [`CHECKPOINTS`]: the newest complete epoch.
pub const LATEST: &str = "latest";
/// Figure stems (`.png` and `.svg` are written).
pub const ERROR_PER_EPOCH: &str = "error_per_epoch";
pub const ERROR_DECOMPOSITION: &str = "error_decomposition";
pub const COMM_PER_UPDATE: &str = "comm_per_update";

/// What `armarl experiment` keeps of a finished run: its small results, no checkpoints.
pub const KEPT: [&str; 5] = [CONFIG, METRICS, COMM, SUMMARY, FINAL_EVAL];

/// A run folder's paths.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir(PathBuf);

impl RunDir {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self(root.into())
    }

    pub fn root(&self) -> &Path {
        &self.0
    }

    /// A file directly in the folder (one of this module's names).
    pub fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    pub fn config(&self) -> PathBuf {
        self.file(CONFIG)
    }

    pub fn run_id(&self) -> PathBuf {
        self.file(RUN_ID)
    }

    pub fn metrics(&self) -> PathBuf {
        self.file(METRICS)
    }

    pub fn timing(&self) -> PathBuf {
        self.file(TIMING)
    }

    pub fn final_eval(&self) -> PathBuf {
        self.file(FINAL_EVAL)
    }

    pub fn references(&self) -> PathBuf {
        self.file(REFERENCES)
    }

    pub fn comm(&self) -> PathBuf {
        self.file(COMM)
    }

    pub fn comm_counts(&self) -> PathBuf {
        self.file(COMM_COUNTS)
    }

    pub fn summary(&self) -> PathBuf {
        self.file(SUMMARY)
    }

    pub fn events(&self) -> PathBuf {
        self.file(EVENTS)
    }

    pub fn processes(&self) -> PathBuf {
        self.file(PROCESSES)
    }

    pub fn logs(&self) -> PathBuf {
        self.file(LOGS)
    }

    /// `logs/<role>.log`.
    pub fn role_log(&self, role: &str) -> PathBuf {
        self.logs().join(format!("{role}.log"))
    }

    pub fn checkpoints(&self) -> PathBuf {
        self.file(CHECKPOINTS)
    }

    /// `checkpoints/latest`.
    pub fn latest(&self) -> PathBuf {
        self.checkpoints().join(LATEST)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_path_is_under_the_root_and_the_kept_files_are_plain_files() {
        let d = RunDir::new("/r");
        assert_eq!(d.metrics(), Path::new("/r/metrics.csv"));
        assert_eq!(d.latest(), Path::new("/r/checkpoints/latest"));
        assert_eq!(d.role_log("agent-3"), Path::new("/r/logs/agent-3.log"));
        for f in KEPT {
            assert!(!f.contains('/') && f.contains('.'), "{f}");
        }
    }
}
