//! The BS's files in the run folder: `metrics.csv` and `timing.csv` (cut back to the
//! finished epochs on resume), `final_eval.csv`, and the checkpoint folders with
//! `checkpoints/latest`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use armarl_nn::checkpoint::{epoch_dir, write_atomic};
use armarl_protocol::run_dir::{self, RunDir};

use super::BsRoleError;
use crate::episode::{Diagnostics, FinalEvaluation, Totals};

/// One epoch's row of `metrics.csv`: only values the seed determines.
#[derive(Debug, Clone, PartialEq)]
pub struct EpochMetrics {
    pub epoch: u64,
    pub train_episodes: u64,
    pub updates: u64,
    pub mean_error_m: f64,
    pub mse_m2: f64,
    pub rmse_m: f64,
    pub mean_reward: f64,
    /// Mean loss of the epoch's updates (NaN if there was none).
    pub loss: f64,
    pub epsilon: f64,
    /// Share of the evaluation's reports that missed the deadline.
    pub deadline_miss_rate: f64,
    /// Constraint violations per evaluation episode.
    pub violations_per_episode: f64,
    /// Mean error over the epoch's training episodes (exploring).
    pub train_mean_error_m: f64,
    /// Update rounds skipped so far because a value was not finite (nobody stepped).
    pub skipped_updates: u64,
    /// Where the evaluation's error came from.
    pub diagnostics: Diagnostics,
}

/// `metrics.csv`'s header: the run's figures, then [`Diagnostics::HEADER`].
pub fn metrics_header() -> String {
    format!(
        "epoch,train_episodes,updates,mean_error_m,mse_m2,rmse_m,mean_reward,loss,epsilon,deadline_miss_rate,violations_per_episode,train_mean_error_m,skipped_updates,{}",
        Diagnostics::HEADER
    )
}

impl EpochMetrics {
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.epoch,
            self.train_episodes,
            self.updates,
            self.mean_error_m,
            self.mse_m2,
            self.rmse_m,
            self.mean_reward,
            self.loss,
            self.epsilon,
            self.deadline_miss_rate,
            self.violations_per_episode,
            self.train_mean_error_m,
            self.skipped_updates,
            self.diagnostics.csv()
        )
    }
}

/// `timing.csv`: wall-clock figures (not determined by the seed). `update_s` is the BS's
/// whole round of the epoch's updates; within it `wait_agents_s` (the agents' forward
/// halves and the wire) and `bs_compute_s`; the agents' backward halves overlap the next
/// episode. `agent_*_s` are the slowest agent's.
pub const TIMING_HEADER: &str = "epoch,elapsed_s,acting_s,update_s,bs_compute_s,wait_agents_s,agent_forward_s,agent_backward_s,updates,slots,updates_per_s,slots_per_s";

pub(super) struct Files {
    metrics: BufWriter<File>,
    timing: BufWriter<File>,
    metrics_path: PathBuf,
    timing_path: PathBuf,
    pub(super) checkpoints: PathBuf,
    dir: PathBuf,
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> BsRoleError + '_ {
    move |source| BsRoleError::Io {
        path: path.display().to_string(),
        source,
    }
}

impl Files {
    /// Fresh files, or (resuming after `epoch`) the existing ones cut back to the rows of
    /// epochs up to `epoch`: rows of an epoch that is to run again go.
    pub(super) fn open(dir: &Path, resume: Option<u64>) -> Result<Self, BsRoleError> {
        let metrics_path = dir.join(run_dir::METRICS);
        let timing_path = dir.join(run_dir::TIMING);
        let metrics = table(&metrics_path, &metrics_header(), resume)?;
        let timing = table(&timing_path, TIMING_HEADER, resume)?;
        Ok(Self {
            metrics,
            timing,
            metrics_path,
            timing_path,
            checkpoints: dir.join(run_dir::CHECKPOINTS),
            dir: dir.to_path_buf(),
        })
    }

    pub(super) fn row(&mut self, m: &EpochMetrics, timing: &str) -> Result<(), BsRoleError> {
        writeln!(self.metrics, "{}", m.csv_row()).map_err(io_err(&self.metrics_path))?;
        self.metrics.flush().map_err(io_err(&self.metrics_path))?;
        // On disk before the epoch counts as done (`checkpoints/latest`).
        self.metrics
            .get_ref()
            .sync_data()
            .map_err(io_err(&self.metrics_path))?;
        writeln!(self.timing, "{timing}").map_err(io_err(&self.timing_path))?;
        self.timing.flush().map_err(io_err(&self.timing_path))?;
        Ok(())
    }

    /// Writes `final_eval.csv`, the final evaluation's row.
    pub(super) fn final_eval(&self, totals: &Totals) -> Result<(), BsRoleError> {
        let path = self.dir.join(run_dir::FINAL_EVAL);
        write_atomic(&path, FinalEvaluation::of(totals).csv().as_bytes()).map_err(io_err(&path))
    }
}

/// Opens a CSV table for appending: created with `header`, or, resuming after `epoch`,
/// rewritten (atomically) with the rows whose first field is at most `epoch`. A table an
/// earlier armarl wrote, whose header is the start of today's (columns are only ever added
/// at the end), gets today's header and `NaN` in the added columns of its rows: the
/// earlier armarl did not measure them.
fn table(path: &Path, header: &str, resume: Option<u64>) -> Result<BufWriter<File>, BsRoleError> {
    let mut text = format!("{header}\n");
    if let Some(epoch) = resume {
        let old = std::fs::read_to_string(path).map_err(io_err(path))?;
        let mut lines = old.lines();
        let old_header = lines.next().unwrap_or("");
        let added = if old_header == header {
            0
        } else if header
            .strip_prefix(old_header)
            .is_some_and(|rest| !old_header.is_empty() && rest.starts_with(','))
        {
            header.split(',').count() - old_header.split(',').count()
        } else {
            return Err(BsRoleError::Resume {
                path: path.display().to_string(),
                why: format!("its header is not `{header}` nor the start of it"),
            });
        };
        let padding = ",NaN".repeat(added);
        for line in lines {
            let e = line.split(',').next().and_then(|f| f.parse::<u64>().ok());
            match e {
                Some(e) if e <= epoch => {
                    text.push_str(line);
                    text.push_str(&padding);
                    text.push('\n');
                }
                Some(_) => {}
                None => {
                    return Err(BsRoleError::Resume {
                        path: path.display().to_string(),
                        why: format!("line `{line}` does not start with an epoch"),
                    });
                }
            }
        }
    }
    write_atomic(path, text.as_bytes()).map_err(io_err(path))?;
    let f = std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .map_err(io_err(path))?;
    Ok(BufWriter::new(f))
}

/// The file the BS's checkpoint of `epoch` goes in.
pub fn checkpoint_path(dir: &Path, epoch: u64) -> PathBuf {
    epoch_dir(dir, epoch).join("bs.safetensors")
}

/// Marks `epoch` done: `checkpoints/latest` names it (written atomically), and the
/// checkpoints of two epochs back are removed.
pub(super) fn finish_epoch(checkpoints: &Path, epoch: u64) -> Result<(), BsRoleError> {
    std::fs::create_dir_all(checkpoints).map_err(io_err(checkpoints))?;
    let latest = checkpoints.join(run_dir::LATEST);
    write_atomic(&latest, format!("{epoch}\n").as_bytes()).map_err(io_err(&latest))?;
    if epoch >= 2 {
        let old = epoch_dir(checkpoints, epoch - 2);
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(io_err(&old))?;
        }
    }
    Ok(())
}

/// The last finished epoch of a run folder's checkpoints (`checkpoints/latest`), if any.
pub fn latest_epoch(run_dir: &Path) -> Result<Option<u64>, BsRoleError> {
    let path = RunDir::new(run_dir).latest();
    match std::fs::read_to_string(&path) {
        Ok(text) => text
            .trim()
            .parse()
            .map(Some)
            .map_err(|_| BsRoleError::Resume {
                path: path.display().to_string(),
                why: format!("`{}` is not an epoch number", text.trim()),
            }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(BsRoleError::Io {
            path: path.display().to_string(),
            source,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resumed(old: &str, header: &str, epoch: u64) -> Result<String, BsRoleError> {
        let dir = std::env::temp_dir().join(format!(
            "armarl-files-{}-{}",
            std::process::id(),
            old.len() * 31 + header.len()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("metrics.csv");
        std::fs::write(&path, old).unwrap();
        let got =
            table(&path, header, Some(epoch)).map(|_| std::fs::read_to_string(&path).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
        got
    }

    #[test]
    fn a_resumed_table_keeps_its_finished_rows_and_an_earlier_armarls_gets_the_added_columns_as_nan()
     {
        assert_eq!(
            resumed("epoch,a\n0,1\n1,2\n2,3\n", "epoch,a", 1).unwrap(),
            "epoch,a\n0,1\n1,2\n"
        );
        assert_eq!(
            resumed("epoch,a\n0,1\n1,2\n", "epoch,a,b,c", 1).unwrap(),
            "epoch,a,b,c\n0,1,NaN,NaN\n1,2,NaN,NaN\n"
        );
        // Another table, or a header that is not the start of today's at a column's end.
        for old in ["epoch,b\n0,1\n", "epoch,ab\n0,1\n", "\n0,1\n"] {
            let e = resumed(old, "epoch,a,b", 0).unwrap_err().to_string();
            assert!(e.contains("its header is not `epoch,a,b`"), "{e}");
        }
    }
}
