//! Policies that run in Rust and act on the Python environment's observations: the
//! reference policies (`bs_coordinator::episode::ReferencePlayers`, the code the cluster's
//! agents and world play them with) and a trained run's agents, loaded from its
//! checkpoints and acting greedily, as in the run's final evaluation.

use std::path::PathBuf;

use armarl_agents::role::checkpoint_path;
use armarl_agents::{Agent, AgentConfig};
use armarl_bs_coordinator::episode::{Reference, ReferencePlayers};
use armarl_bs_coordinator::role::latest_epoch;
use armarl_protocol::RunConfig;
use armarl_protocol::run_dir::RunDir;
use numpy::PyReadonlyArray1;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::env::WorldCore;

fn slices<'a>(obs: &'a [PyReadonlyArray1<'_, f32>]) -> PyResult<Vec<&'a [f32]>> {
    obs.iter()
        .map(|o| {
            o.as_slice()
                .map_err(|e| PyValueError::new_err(format!("an observation: {e}")))
        })
        .collect()
}

fn check_count(obs: usize, uavs: usize) -> PyResult<()> {
    if obs != uavs {
        return Err(PyValueError::new_err(format!(
            "expected {uavs} observations (one per UAV), got {obs}"
        )));
    }
    Ok(())
}

/// A reference policy of the world `world`'s config (`armarl._core.ReferencePolicy`).
#[pyclass(module = "armarl._core")]
pub struct ReferencePolicy {
    players: ReferencePlayers,
}

#[pymethods]
impl ReferencePolicy {
    #[new]
    fn py_new(name: &str, world: &WorldCore) -> PyResult<Self> {
        let reference = Reference::from_name(name).ok_or_else(|| {
            let names: Vec<&str> = Reference::ALL.iter().map(|r| r.name()).collect();
            PyValueError::new_err(format!(
                "unknown reference policy {name:?}; the references are {}",
                names.join(", ")
            ))
        })?;
        Ok(Self {
            players: ReferencePlayers::new(&world.config, world.params(), reference),
        })
    }

    #[getter]
    fn name(&self) -> &'static str {
        self.players.reference().name()
    }

    /// Every UAV's action on its observation `obs[k]` in the world's current slot (the
    /// oracles plan from the world's truth; the others read only their observation and
    /// the BS's estimate).
    fn act(
        &mut self,
        world: &WorldCore,
        obs: Vec<PyReadonlyArray1<'_, f32>>,
    ) -> PyResult<Vec<u64>> {
        let (w, estimate) = world
            .running_world()
            .ok_or_else(|| PyRuntimeError::new_err("no episode is running: call reset() first"))?;
        check_count(obs.len(), w.params().uav_count())?;
        let obs = slices(&obs)?;
        for (k, o) in obs.iter().enumerate() {
            let want = w.observation_len(k);
            if o.len() != want {
                return Err(PyValueError::new_err(format!(
                    "the observation of agent {k} has {} values, not {want}",
                    o.len()
                )));
            }
        }
        Ok(self.players.act_on(w, &obs, estimate))
    }
}

/// A trained run's agents, each with its networks of the run's last finished epoch
/// (`armarl._core.RunPolicy`).
#[pyclass(module = "armarl._core")]
pub struct RunPolicy {
    agents: Vec<Agent<f32>>,
    config_path: PathBuf,
    epoch: u64,
}

#[pymethods]
impl RunPolicy {
    /// The agents of the run folder `run_dir` at its newest kept epoch (or `epoch`).
    #[new]
    #[pyo3(signature = (run_dir, epoch=None))]
    fn py_new(run_dir: PathBuf, epoch: Option<u64>) -> PyResult<Self> {
        let dir = RunDir::new(&run_dir);
        let config_path = dir.config();
        if !config_path.is_file() {
            return Err(PyValueError::new_err(format!(
                "{} is not a run folder: it has no config.toml",
                run_dir.display()
            )));
        }
        let c = RunConfig::load(&config_path)
            .map_err(|e| crate::ConfigError::new_err(format!("{}: {e}", config_path.display())))?;
        if !c.learning.algo.learns() {
            return Err(PyValueError::new_err(format!(
                "the run in {} is of the reference policy {:?}, which has no networks: play \
                 armarl.reference_policy({:?}) instead",
                run_dir.display(),
                c.learning.algo.name(),
                c.learning.algo.name()
            )));
        }
        let epoch = match epoch {
            Some(e) => e,
            None => latest_epoch(&run_dir)
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .ok_or_else(|| {
                    PyValueError::new_err(format!(
                        "the run in {} has no finished epoch (no {})",
                        run_dir.display(),
                        dir.latest().display()
                    ))
                })?,
        };
        let mut agents = Vec::with_capacity(c.uav_count());
        for k in 0..c.uav_count() {
            let mut a = Agent::<f32>::new(AgentConfig::from_run(&c, k));
            let file = checkpoint_path(&dir.checkpoints(), epoch, k);
            a.load_networks(&file)
                .map_err(|e| PyValueError::new_err(format!("agent {k}: {e}")))?;
            agents.push(a);
        }
        Ok(Self {
            agents,
            config_path,
            epoch,
        })
    }

    /// The run's resolved config file: the world its agents were trained in.
    #[getter]
    fn config_path(&self) -> PathBuf {
        self.config_path.clone()
    }

    /// The epoch whose networks the agents hold.
    #[getter]
    fn epoch(&self) -> u64 {
        self.epoch
    }

    /// Starts the world's episode: every agent's hidden state zero, no previous action.
    fn begin(&mut self, world: &WorldCore) -> PyResult<()> {
        let id = world
            .episode()
            .ok_or_else(|| PyRuntimeError::new_err("no episode is running: call reset() first"))?;
        for a in &mut self.agents {
            a.begin_episode(id, false);
        }
        Ok(())
    }

    /// Every agent's greedy action on its observation `obs[k]`.
    fn act(&mut self, obs: Vec<PyReadonlyArray1<'_, f32>>) -> PyResult<Vec<u64>> {
        check_count(obs.len(), self.agents.len())?;
        let obs = slices(&obs)?;
        self.agents
            .iter_mut()
            .zip(obs)
            .map(|(a, o)| a.act(o).map_err(|e| PyValueError::new_err(e.to_string())))
            .collect()
    }
}
