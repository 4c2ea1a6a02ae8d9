//! A scheme's final evaluation beside the reference policies on the same final-evaluation
//! episodes: the rows of `references.csv` and of `summary.txt`'s table, and the score of
//! each. The launcher writes them for a run; the Python package returns them for a policy
//! played from outside.

use armarl_protocol::RunConfig;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::world::WorldConfigError;

use crate::episode::{FinalEvaluation, Reference, final_ids, reference_totals_with, score};

/// The header of the table as `summary.txt` and `armarl train` print it.
pub const TABLE_HEADER: &str = "on the same episodes:                mean (m)   MSE (m²)  median (m)  p95 (m)   misses   score  floor (m²)  MSE/floor";

/// The run's final evaluation and each reference policy's on the same episodes.
#[derive(Debug, Clone)]
pub struct ReferenceTable {
    /// `(name, figures)`: the run first, then [`Reference::ALL`] in order.
    pub rows: Vec<(String, FinalEvaluation)>,
    pub straight_mse: f64,
    pub oracle_mse: f64,
}

impl ReferenceTable {
    /// Plays every reference policy on the run's final episodes, beside the run's own
    /// figures `run` (its row named after the run's scheme).
    pub fn evaluate(c: &RunConfig, run: FinalEvaluation) -> Result<Self, WorldConfigError> {
        Self::evaluate_with(c, run, &mut |_| {})
    }

    /// [`Self::evaluate`], calling `played` with the policy after each episode it played
    /// (a progress bar's tick: [`Reference::ALL`] in order, each on every final episode).
    pub fn evaluate_with(
        c: &RunConfig,
        run: FinalEvaluation,
        played: &mut dyn FnMut(Reference),
    ) -> Result<Self, WorldConfigError> {
        let ids: Vec<EpisodeId> = final_ids(c).collect();
        Ok(Self::beside(
            format!("{} (this run)", c.learning.algo.name()),
            run,
            reference_rows_with(c, &ids, played)?,
        ))
    }

    /// [`Self::evaluate`] with the first row named `name` (a policy played from outside,
    /// such as the Python package's).
    pub fn evaluate_named(
        c: &RunConfig,
        name: String,
        run: FinalEvaluation,
    ) -> Result<Self, WorldConfigError> {
        Ok(Self::beside(
            name,
            run,
            reference_rows(c, &final_ids(c).collect::<Vec<_>>())?,
        ))
    }

    /// The table of `run`, named `name`, beside reference rows already played
    /// ([`reference_rows`] of the same episodes).
    pub fn beside(
        name: String,
        run: FinalEvaluation,
        references: Vec<(String, FinalEvaluation)>,
    ) -> Self {
        let mut rows = vec![(name, run)];
        rows.extend(references);
        let mse_of = |name: &str| {
            rows.iter()
                .find(|(n, _)| n == name)
                .map_or(f64::NAN, |(_, e)| e.mse_m2)
        };
        let (straight_mse, oracle_mse) = (
            mse_of(Reference::Straight.name()),
            mse_of(Reference::Oracle.name()),
        );
        Self {
            rows,
            straight_mse,
            oracle_mse,
        }
    }

    /// The run's own figures.
    pub fn run(&self) -> &FinalEvaluation {
        &self.rows[0].1
    }

    /// A reference policy's figures.
    pub fn of(&self, r: Reference) -> Option<&FinalEvaluation> {
        self.rows
            .iter()
            .find(|(n, _)| n == r.name())
            .map(|(_, e)| e)
    }

    /// The score of an MSE on the scale from straight flight (0) to the oracle (1).
    pub fn score(&self, mse: f64) -> f64 {
        score(mse, self.straight_mse, self.oracle_mse)
    }

    /// `references.csv`.
    pub fn csv(&self) -> String {
        let mut t = String::from(
            "policy,mean_error_m,mse_m2,error_median_m,error_p95_m,error_p99_m,deadline_miss_rate,score,floor_mse_m2,mse_over_floor\n",
        );
        for (name, e) in &self.rows {
            t.push_str(&format!(
                "{name},{},{},{},{},{},{},{},{},{}\n",
                e.mean_error_m,
                e.mse_m2,
                e.diagnostics.error_median_m,
                e.diagnostics.error_p95_m,
                e.error_p99_m,
                e.deadline_miss_rate,
                self.score(e.mse_m2),
                e.diagnostics.floor_mse_m2,
                e.diagnostics.mse_over_floor,
            ));
        }
        t
    }

    /// The rows as `summary.txt` prints them under [`TABLE_HEADER`].
    pub fn text(&self) -> String {
        self.rows
            .iter()
            .map(|(name, e)| {
                format!(
                    "  {name:<20} {:>9.3} {:>11.2} {:>9.3} {:>9.3} {:>8.2} % {:>7.3} {:>11.2} {:>10.2}\n",
                    e.mean_error_m,
                    e.mse_m2,
                    e.diagnostics.error_median_m,
                    e.diagnostics.error_p95_m,
                    100.0 * e.deadline_miss_rate,
                    self.score(e.mse_m2),
                    e.diagnostics.floor_mse_m2,
                    e.diagnostics.mse_over_floor,
                )
            })
            .collect()
    }
}

/// Every reference policy, in [`Reference::ALL`] order, played on the episodes `ids` of the
/// run `c`: the rows a [`ReferenceTable`] sets beside a scheme's.
pub fn reference_rows(
    c: &RunConfig,
    ids: &[EpisodeId],
) -> Result<Vec<(String, FinalEvaluation)>, WorldConfigError> {
    reference_rows_with(c, ids, &mut |_| {})
}

/// [`reference_rows`], calling `played` with the policy after each episode it played.
pub fn reference_rows_with(
    c: &RunConfig,
    ids: &[EpisodeId],
    played: &mut dyn FnMut(Reference),
) -> Result<Vec<(String, FinalEvaluation)>, WorldConfigError> {
    Reference::ALL
        .into_iter()
        .map(|r| {
            let t = reference_totals_with(c, r, ids.iter().copied(), &mut || played(r))?;
            Ok((r.name().to_string(), FinalEvaluation::of(&t)))
        })
        .collect()
}
