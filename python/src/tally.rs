//! An evaluation's tallies added up over episodes, and the figures `references.csv` and
//! `final_eval.csv` give for them: the same `Totals`, `FinalEvaluation` and
//! `ReferenceTable` the launcher writes a run's files with.

use armarl_bs_coordinator::episode::{FinalEvaluation, Totals, eval_ids, final_ids};
use armarl_bs_coordinator::references::{ReferenceTable, reference_rows};
use armarl_protocol::ids::EpisodeId;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::env::WorldCore;

/// Tallies of the episodes played so far (`armarl._core.Tally`).
#[pyclass(module = "armarl._core")]
#[derive(Clone, Default)]
pub struct Tally {
    totals: Totals,
}

impl From<Totals> for Tally {
    fn from(totals: Totals) -> Self {
        Self { totals }
    }
}

/// One row of `references.csv` as a dict.
fn row<'py>(py: Python<'py>, e: &FinalEvaluation, score: f64) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("episodes", e.episodes)?;
    d.set_item("slots", e.slots)?;
    d.set_item("mean_error_m", e.mean_error_m)?;
    d.set_item("mse_m2", e.mse_m2)?;
    d.set_item("error_median_m", e.diagnostics.error_median_m)?;
    d.set_item("error_p95_m", e.diagnostics.error_p95_m)?;
    d.set_item("error_p99_m", e.error_p99_m)?;
    d.set_item("deadline_miss_rate", e.deadline_miss_rate)?;
    d.set_item("violations_per_episode", e.violations_per_episode)?;
    d.set_item("score", score)?;
    Ok(d)
}

#[pymethods]
impl Tally {
    #[new]
    fn py_new() -> Self {
        Self::default()
    }

    /// The tallies of the last episode `world` played to its end.
    #[staticmethod]
    fn last_episode_of(world: &WorldCore) -> PyResult<Self> {
        world.finished.clone().map(Self::from).ok_or_else(|| {
            pyo3::exceptions::PyRuntimeError::new_err("no episode has been played to its end")
        })
    }

    /// Adds another tally's episodes, as the BS adds an epoch's.
    fn add(&mut self, other: &Tally) {
        self.totals.add(&other.totals);
    }

    #[getter]
    fn episodes(&self) -> u64 {
        self.totals.episodes
    }

    #[getter]
    fn slots(&self) -> u64 {
        self.totals.slots
    }

    #[getter]
    fn mean_error_m(&self) -> f64 {
        self.totals.mean_error_m()
    }

    #[getter]
    fn mse_m2(&self) -> f64 {
        self.totals.mse_m2()
    }

    #[getter]
    fn mean_reward(&self) -> f64 {
        self.totals.mean_reward()
    }

    /// `final_eval.csv`'s text for these episodes (its header and one row).
    fn final_eval_csv(&self) -> String {
        FinalEvaluation::of(&self.totals).csv()
    }

    /// These episodes as the first row of `references.csv`, named `name`, beside the
    /// reference policies' rows `references` (of the same episodes), each with its score.
    /// Returns `(rows, csv)`: a dict of rows by policy name (this one first) and the text
    /// `references.csv` would hold.
    fn table<'py>(
        &self,
        py: Python<'py>,
        references: &References,
        name: String,
    ) -> PyResult<(Bound<'py, PyDict>, String)> {
        let run = FinalEvaluation::of(&self.totals);
        let table = ReferenceTable::beside(name, run, references.rows.clone());
        let rows = PyDict::new(py);
        for (n, e) in &table.rows {
            rows.set_item(n, row(py, e, table.score(e.mse_m2))?)?;
        }
        Ok((rows, table.csv()))
    }
}

/// Every reference policy played on one stream of a config's episodes
/// (`armarl._core.References`): the rows a [`Tally`]'s table sets beside it. Playing them
/// takes seconds (the oracle plans every slot), so the package keeps them per config.
#[pyclass(module = "armarl._core", frozen)]
pub struct References {
    rows: Vec<(String, FinalEvaluation)>,
}

#[pymethods]
impl References {
    /// The references of `world`'s config on its `stream` episodes: `final` (the final
    /// evaluation's) or `eval` (the per-epoch evaluation's).
    #[new]
    fn py_new(py: Python<'_>, world: &WorldCore, stream: &str) -> PyResult<Self> {
        let c = world.config.clone();
        let ids: Vec<EpisodeId> = match stream {
            "final" => final_ids(&c).collect(),
            "eval" => eval_ids(&c).collect(),
            other => {
                return Err(PyValueError::new_err(format!(
                    "the references are played on the \"final\" or the \"eval\" episodes, not {other:?}"
                )));
            }
        };
        let rows = py
            .detach(move || reference_rows(&c, &ids))
            .map_err(|e| crate::ConfigError::new_err(e.to_string()))?;
        Ok(Self { rows })
    }
}
