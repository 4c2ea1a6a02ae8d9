//! A finished run beside the reference policies: its final evaluation read back, and the
//! reference lines of its error plot. The table itself is
//! `armarl_bs_coordinator::references`.

use std::path::Path;

use anyhow::Context;
use armarl_bs_coordinator::episode::{FinalEvaluation, Reference, eval_ids, reference_totals_with};
use armarl_protocol::RunConfig;
use armarl_protocol::run_dir::RunDir;

pub use armarl_bs_coordinator::references::{ReferenceTable, TABLE_HEADER};

/// The run's final evaluation, from its `final_eval.csv`.
pub fn read_final_evaluation(dir: &Path) -> anyhow::Result<FinalEvaluation> {
    let path = RunDir::new(dir).final_eval();
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    FinalEvaluation::parse(&text)
        .with_context(|| format!("{} is not a final evaluation's table", path.display()))
}

/// The policies of [`plot_lines`], with their labels.
pub const PLOT_LINES: [(Reference, &str); 4] = [
    (Reference::Random, "random policy"),
    (Reference::Straight, "straight"),
    (Reference::Heuristic, "heuristic"),
    (Reference::Oracle, "oracle"),
];

/// The reference lines of the run's error plot: random, straight, heuristic and oracle on
/// the per-epoch evaluation episodes, `(label, mean error)`; `played` is called with the
/// policy after each episode.
pub fn plot_lines(
    c: &RunConfig,
    played: &mut dyn FnMut(Reference),
) -> anyhow::Result<Vec<(&'static str, f64)>> {
    let mut lines = Vec::new();
    for (r, label) in PLOT_LINES {
        let t = reference_totals_with(c, r, eval_ids(c), &mut || played(r))
            .with_context(|| format!("evaluating the {} policy", r.name()))?;
        lines.push((label, t.mean_error_m()));
    }
    Ok(lines)
}
