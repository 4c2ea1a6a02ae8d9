//! `armarl._core`: the Rust half of the Python package `armarl` (the PettingZoo
//! environment of `python/armarl/`). Everything a step computes runs here, in the library
//! code the cluster runs: the world (`armarl-sim-world`), the BS's estimator, reward and
//! tallies (`armarl-bs-coordinator`), the reference policies and a trained run's agents
//! (`armarl-agents`).
//!
//! Modules:
//! - [`config`]: a run config from `None`, a TOML file's path or a dict.
//! - [`env`]: the world of one run, stepped a slot at a time.
//! - [`policy`]: the reference policies and a trained run's agents, acting on observations.
//! - [`tally`]: an evaluation's tallies and the figures of `references.csv`.

use pyo3::prelude::*;

pub mod config;
pub mod env;
pub mod policy;
pub mod tally;

pyo3::create_exception!(
    _core,
    ConfigError,
    pyo3::exceptions::PyValueError,
    "A run config that armarl refuses: a key it does not know or a value out of its range \
     (the message names the key)."
);

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ConfigError", m.py().get_type::<ConfigError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<env::WorldCore>()?;
    m.add_class::<tally::Tally>()?;
    m.add_class::<tally::References>()?;
    m.add_class::<policy::ReferencePolicy>()?;
    m.add_class::<policy::RunPolicy>()?;
    Ok(())
}
