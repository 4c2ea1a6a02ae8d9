//! `armarl rescore RUN_DIR`: a finished run's reference policies evaluated again by this
//! armarl, for when a reference has changed since the run was made (issue #30 made the
//! oracle's port search start from both port rules, which moved its MSE and so every
//! score). The run's own final evaluation (`final_eval.csv`) is what it was; the
//! references and the score against them are today's. Rewrites `references.csv` and the
//! head of `summary.txt` (the score, the final evaluation and the table), keeps the rest
//! of the summary as it was, draws the error plot again where the folder has one, and
//! says what moved in `events.log` (not in a kept folder of `results/`, which has no logs).

use std::path::Path;

use anyhow::{Context, bail};
use armarl_bs_coordinator::episode::Reference;
use armarl_protocol::RunConfig;
use armarl_protocol::run_dir::RunDir;

use crate::references::read_final_evaluation;

/// The summary line that follows the head `rescore` rewrites.
const AFTER_HEAD: &str = "last epoch's evaluation mean error:";

/// What a rescore changed: the oracle's MSE and the run's score, before (when the folder
/// had a readable `references.csv`) and after.
#[derive(Debug, Clone, PartialEq)]
pub struct Rescored {
    pub before: Option<Scores>,
    pub after: Scores,
    /// Whether `summary.txt` got the new head (false: the folder has none, or one whose
    /// form this armarl does not know, which is then left as it was).
    pub summary_rewritten: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scores {
    pub oracle_mse_m2: f64,
    pub run_score: f64,
}

impl Rescored {
    /// One line per figure, as `armarl rescore` prints them.
    pub fn text(&self, dir: &Path) -> String {
        let a = self.after;
        let moved = match self.before {
            Some(b) => format!(
                "the oracle's MSE {:.2} → {:.2} m², the run's score {:.3} → {:.3}",
                b.oracle_mse_m2, a.oracle_mse_m2, b.run_score, a.run_score
            ),
            None => format!(
                "the oracle's MSE {:.2} m², the run's score {:.3} (no earlier references.csv was readable)",
                a.oracle_mse_m2, a.run_score
            ),
        };
        let summary = if self.summary_rewritten {
            "references.csv and summary.txt rewritten"
        } else {
            "references.csv rewritten; summary.txt left as it was (absent, or of a form this armarl does not know)"
        };
        format!(
            "{}: the references evaluated again by armarl {}: {moved}; {summary}\n",
            dir.display(),
            env!("CARGO_PKG_VERSION")
        )
    }
}

/// Evaluates the reference policies of the finished run in `dir` again and rewrites its
/// results (module doc).
pub fn rescore(dir: &Path, quiet: bool) -> anyhow::Result<Rescored> {
    let files = RunDir::new(dir);
    let (c, _) = RunConfig::read_file(&files.config()).with_context(|| {
        format!(
            "loading {} (is {} a run folder?)",
            files.config().display(),
            dir.display()
        )
    })?;
    if !files.final_eval().exists() {
        bail!(
            "{} has no final_eval.csv: the run has not finished, so there is nothing to score \
             (finish it with `armarl train --resume {}`)",
            dir.display(),
            dir.display()
        );
    }
    let run = read_final_evaluation(dir)?;
    let before = std::fs::read_to_string(files.references())
        .ok()
        .and_then(|t| scores_of_csv(&t));
    let plot = dir.join("error_per_epoch.png").exists();
    let (table, lines) = crate::train::evaluate_references(&c, dir, quiet, plot)?;
    armarl_nn::checkpoint::write_atomic(&files.references(), table.csv().as_bytes())
        .context("writing references.csv")?;
    if let Some(lines) = lines {
        let errors = crate::plot::read_errors(dir)?;
        crate::plot::plot_errors(dir, &errors, &lines).context("plotting the error per epoch")?;
    }
    let head = crate::train::summary_head(&c, &table);
    let summary_rewritten = match std::fs::read_to_string(files.summary()) {
        Ok(old) => match old.find(AFTER_HEAD) {
            Some(at) => {
                let text = format!("{head}{}", &old[at..]);
                armarl_nn::checkpoint::write_atomic(&files.summary(), text.as_bytes())
                    .context("writing summary.txt")?;
                true
            }
            None => false,
        },
        Err(_) => false,
    };
    let oracle = table
        .of(Reference::Oracle)
        .context("the reference table has no oracle row")?;
    let rescored = Rescored {
        before,
        after: Scores {
            oracle_mse_m2: oracle.mse_m2,
            run_score: table.score(run.mse_m2),
        },
        summary_rewritten,
    };
    // A run's own folder says it in its events; a kept one (results/, without logs) keeps
    // only its kept files.
    if files.events().exists() || dir.join("logs").is_dir() {
        crate::ui::append_event(dir, rescored.text(dir).trim_end());
    }
    Ok(rescored)
}

/// The oracle's MSE and the run's score of a `references.csv` (any armarl's: the columns
/// are found by name).
fn scores_of_csv(text: &str) -> Option<Scores> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next()?.split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let (policy, mse, score) = (col("policy")?, col("mse_m2")?, col("score")?);
    let (mut oracle, mut run) = (None, None);
    for line in lines {
        let v: Vec<&str> = line.split(',').collect();
        match v.get(policy) {
            Some(&"oracle") => oracle = v.get(mse)?.parse().ok(),
            Some(p) if p.ends_with("(this run)") => run = v.get(score)?.parse().ok(),
            _ => {}
        }
    }
    Some(Scores {
        oracle_mse_m2: oracle?,
        run_score: run?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_are_read_by_column_name_from_any_references_csv() {
        let csv = "policy,mean_error_m,mse_m2,score\n\
                   ar (this run),2.7,10.18,0.947\n\
                   straight,3.7,32.07,0\n\
                   oracle,2.5,8.94,1\n";
        assert_eq!(
            scores_of_csv(csv),
            Some(Scores {
                oracle_mse_m2: 8.94,
                run_score: 0.947
            })
        );
        let shuffled = "score,policy,mse_m2\n0.5,ar (this run),12\n1,oracle,9\n";
        assert_eq!(
            scores_of_csv(shuffled),
            Some(Scores {
                oracle_mse_m2: 9.0,
                run_score: 0.5
            })
        );
        assert_eq!(scores_of_csv("policy,mse_m2\noracle,9\n"), None);
        assert_eq!(scores_of_csv(""), None);
    }
}
