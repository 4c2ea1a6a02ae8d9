//! The world of one run stepped from Python: `armarl_sim_world::World` and the BS's
//! `EpisodeScore` (its estimator and reward), the same pair `bs_coordinator::episode::
//! play_joint` drives for the reference policies, one slot per `step`. Each observation is
//! written once, straight into the numpy array that Python receives, with the BS's estimate
//! in it as an agent of the cluster sees it.

use armarl_bs_coordinator::episode::{EpisodeScore, Totals};
use armarl_protocol::RunConfig;
use armarl_protocol::ids::EpisodeId;
use armarl_sim_world::observe::{Features, ObservationLayout};
use armarl_sim_world::{Vec3, World, WorldParams};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyList};

/// An observation's `(low, high)` bounds.
type Bounds<'py> = (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>);

/// One episode being played, or played to its end (its world and estimate kept for
/// `state` and `estimate`).
struct Running {
    id: EpisodeId,
    world: World,
    score: EpisodeScore,
}

/// The world of one run, stepped a slot at a time (`armarl._core.World`; the PettingZoo
/// environment `armarl.ArmarlEnv` wraps it).
#[pyclass(module = "armarl._core", name = "World")]
pub struct WorldCore {
    pub(crate) config: RunConfig,
    params: WorldParams,
    layout: ObservationLayout,
    box_min: Vec3,
    box_size: Vec3,
    running: Option<Running>,
    /// The tallies of the last episode played to its end.
    pub(crate) finished: Option<Totals>,
}

impl WorldCore {
    pub fn new(config: RunConfig) -> PyResult<Self> {
        let params =
            WorldParams::new(&config).map_err(|e| crate::ConfigError::new_err(e.to_string()))?;
        let box_min = Vec3::from(config.geometry.box_min);
        let box_size = Vec3::from(config.geometry.box_max) - box_min;
        Ok(Self {
            layout: ObservationLayout::new(&config),
            config,
            params,
            box_min,
            box_size,
            running: None,
            finished: None,
        })
    }

    /// The world of the episode being played and the BS's estimate its agents act on.
    pub fn running_world(&self) -> Option<(&World, Vec3)> {
        self.running
            .as_ref()
            .map(|r| (&r.world, r.score.estimate()))
    }

    /// The episode being played.
    pub fn episode(&self) -> Option<EpisodeId> {
        self.running.as_ref().map(|r| r.id)
    }

    /// Every agent's observation of the current slot, each written once, straight into
    /// its numpy array.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let r = self.running.as_ref().ok_or_else(no_episode)?;
        let estimate = r.score.estimate();
        let list = PyList::empty(py);
        for k in 0..self.params.uav_count() {
            let array = PyArray1::<f32>::zeros(py, r.world.observation_len(k), false);
            // SAFETY: the array was made just now, is contiguous, and no other reference
            // to it exists until it is returned.
            let out = unsafe { array.as_slice_mut() }
                .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
            self.observe(&r.world, k, estimate, out);
            list.append(array)?;
        }
        Ok(list)
    }

    /// Writes agent k's observation of `world`'s slot into `out`, with the BS's estimate
    /// `estimate` in it, as an agent of the cluster sees it.
    fn observe(&self, world: &World, k: usize, estimate: Vec3, out: &mut [f32]) {
        world.observe(k, out);
        if self.layout.estimate {
            self.layout
                .write_estimate(out, estimate, self.box_min, self.box_size);
        }
    }
}

fn no_episode() -> PyErr {
    PyRuntimeError::new_err("no episode is running: call reset() first")
}

/// The episode `kind` (`train`, `eval` or `final`) number `index`.
pub fn episode_id(kind: &str, index: u64) -> PyResult<EpisodeId> {
    match kind {
        "train" => Ok(EpisodeId::train(index)),
        "eval" if index < armarl_protocol::ids::FINAL_EVAL_FIRST => Ok(EpisodeId::eval(index)),
        "final" if index < armarl_protocol::ids::FINAL_EVAL_FIRST => {
            Ok(EpisodeId::final_eval(index))
        }
        "eval" | "final" => Err(PyValueError::new_err(format!(
            "episode index {index} of the {kind} stream is out of range (below {})",
            armarl_protocol::ids::FINAL_EVAL_FIRST
        ))),
        other => Err(PyValueError::new_err(format!(
            "unknown episode stream {other:?}: expected \"train\", \"eval\" or \"final\""
        ))),
    }
}

#[pymethods]
impl WorldCore {
    #[new]
    #[pyo3(signature = (config=None, seed=None))]
    fn py_new(config: Option<&Bound<'_, PyAny>>, seed: Option<u64>) -> PyResult<Self> {
        Self::new(crate::config::resolve(config, seed)?)
    }

    /// The same world with `seeds.seed = seed` (as `armarl train --seed` sets it).
    fn with_seed(&self, seed: u64) -> PyResult<Self> {
        let mut c = self.config.clone();
        c.seeds.seed = seed;
        Self::new(c)
    }

    /// The resolved config as the TOML text a run folder keeps.
    fn config_toml(&self) -> String {
        self.config.to_toml_string()
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.config.seeds.seed
    }

    #[getter]
    fn uav_count(&self) -> usize {
        self.params.uav_count()
    }

    #[getter]
    fn episode_slots(&self) -> usize {
        self.params.episode_slots
    }

    #[getter]
    fn final_episodes(&self) -> usize {
        self.config.epochs.final_episodes
    }

    #[getter]
    fn eval_episodes(&self) -> usize {
        self.config.epochs.eval_episodes
    }

    /// The world's box, `(box_min, box_max)` in metres: observations give positions in it
    /// as `(q − box_min)/(box_max − box_min)`.
    #[pyo3(name = "box")]
    fn world_box(&self) -> ([f64; 3], [f64; 3]) {
        (self.config.geometry.box_min, self.config.geometry.box_max)
    }

    /// The number of actions of agent k.
    fn action_count(&self, k: usize) -> PyResult<usize> {
        self.check_agent(k)?;
        Ok(self.params.actions.count(k))
    }

    /// The number of movements (heading change × climb) and FAS ports: a passive UAV's
    /// action `a` is `movement · ports + port`.
    fn action_parts(&self) -> (usize, usize) {
        (self.params.actions.movements(), self.params.actions.ports())
    }

    /// The bounds of agent k's observation, `(low, high)`, value by value.
    fn observation_bounds<'py>(&self, py: Python<'py>, k: usize) -> PyResult<Bounds<'py>> {
        self.check_agent(k)?;
        let (low, high) = self.layout.bounds(k);
        Ok((PyArray1::from_vec(py, low), PyArray1::from_vec(py, high)))
    }

    /// The length of the global state ([`Self::state`]).
    fn state_len(&self) -> usize {
        ObservationLayout::KINEMATICS * self.params.uav_count() + 4
    }

    /// Starts episode `index` of the stream `kind`; returns every agent's observation.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        kind: &str,
        index: u64,
    ) -> PyResult<Bound<'py, PyList>> {
        let id = episode_id(kind, index)?;
        let world = World::for_episode(self.params.clone(), &self.config.seeds, id);
        let score = EpisodeScore::new(&self.config, world.passive_centroid());
        self.running = Some(Running { id, world, score });
        self.observations(py)
    }

    /// Plays one slot with one action per UAV (agent k's at index k). Returns the next
    /// slot's observations (after the last slot, of the world as it stands then), the team
    /// reward, whether the episode ended, and the slot's facts. An action that does not
    /// fit changes nothing.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyList>, f64, bool, Bound<'py, PyDict>)> {
        let actions = actions
            .iter()
            .enumerate()
            .map(|(k, a)| {
                if a.is_instance_of::<PyBool>() {
                    return Err(PyTypeError::new_err(format!(
                        "the action of agent {k} is a bool, not an integer"
                    )));
                }
                a.extract::<u64>()
            })
            .collect::<PyResult<Vec<u64>>>()?;
        let r = self.running.as_mut().ok_or_else(no_episode)?;
        let out = r
            .world
            .step(&actions)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let estimate = r.score.outcome(&out);
        let reward = f64::from(*r.score.rewards.last().expect("a slot was scored"));
        let info = PyDict::new(py);
        info.set_item(pyo3::intern!(py, "slot"), out.slot)?;
        info.set_item(
            "error_m",
            r.score.totals.errors_m.last().copied().unwrap_or(f64::NAN),
        )?;
        info.set_item(
            pyo3::intern!(py, "reports_delivered"),
            out.delivered().count(),
        )?;
        info.set_item(
            pyo3::intern!(py, "deadline_misses"),
            out.violations.deadline,
        )?;
        info.set_item(pyo3::intern!(py, "violations"), out.violations.total())?;
        info.set_item(
            pyo3::intern!(py, "predicted_mse_m2"),
            out.geometry.predicted_mse_m2,
        )?;
        info.set_item(pyo3::intern!(py, "floor_mse_m2"), out.geometry.floor_mse_m2)?;
        info.set_item(
            pyo3::intern!(py, "estimate"),
            (estimate.x, estimate.y, estimate.z),
        )?;
        let done = out.done;
        // After the last slot too: a learner stores the terminal slot's next observation.
        let obs = self.observations(py)?;
        if done {
            let r = self.running.as_ref().expect("an episode is running");
            self.finished = Some(r.score.totals.clone());
        }
        Ok((obs, reward, done, info))
    }

    /// For the step benchmark (`python/bench/step.py`): plays episode `index` of `kind`
    /// with the joint actions `actions` (slot after slot, one per UAV each) in a loop of
    /// Rust alone — each slot every observation written with the BS's estimate into a
    /// buffer, the world stepped and the slot scored, what `reset` and `step` do but for
    /// Python — and returns the seconds it took. The env's own episode is not touched.
    fn time_episode_in_rust(&self, kind: &str, index: u64, actions: Vec<u64>) -> PyResult<f64> {
        let id = episode_id(kind, index)?;
        let n = self.params.uav_count();
        if actions.len() != n * self.params.episode_slots {
            return Err(PyValueError::new_err(format!(
                "expected {} actions ({} slots × {n} UAVs), got {}",
                n * self.params.episode_slots,
                self.params.episode_slots,
                actions.len()
            )));
        }
        let mut buffers: Vec<Vec<f32>> = (0..n).map(|k| vec![0.0; self.layout.len(k)]).collect();
        let start = std::time::Instant::now();
        let mut world = World::for_episode(self.params.clone(), &self.config.seeds, id);
        let mut score = EpisodeScore::new(&self.config, world.passive_centroid());
        for joint in actions.chunks(n) {
            let estimate = score.estimate();
            for (k, out) in buffers.iter_mut().enumerate() {
                self.observe(&world, k, estimate, out);
            }
            let out = world
                .step(joint)
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            score.outcome(&out);
        }
        std::hint::black_box(&buffers);
        Ok(start.elapsed().as_secs_f64())
    }

    /// Whether an episode is being played (started and not at its end).
    fn running(&self) -> bool {
        self.running.as_ref().is_some_and(|r| !r.world.is_done())
    }

    /// The episode being played, as `(stream, index)`.
    fn current_episode(&self) -> Option<(&'static str, u64)> {
        self.episode().map(|id| match id.kind {
            armarl_protocol::ids::EpisodeKind::Train => ("train", id.index),
            armarl_protocol::ids::EpisodeKind::Eval
                if id.index >= armarl_protocol::ids::FINAL_EVAL_FIRST =>
            {
                ("final", id.index - armarl_protocol::ids::FINAL_EVAL_FIRST)
            }
            armarl_protocol::ids::EpisodeKind::Eval => ("eval", id.index),
        })
    }

    /// The BS's estimate of the target that the agents act on now, `(x, y, z)` in metres.
    fn estimate(&self) -> PyResult<(f64, f64, f64)> {
        let (_, e) = self.running_world().ok_or_else(no_episode)?;
        Ok((e.x, e.y, e.z))
    }

    /// The global state for centralised training: every UAV's kinematic features as its
    /// own observation has them (position in the box, heading, climb: 6 each, UAV 0 first),
    /// the BS's estimate in the box `(û − box_min)/box_size` (3) and the slot's share of
    /// the episode `t / T` (1). The target's true position is not in it.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let r = self.running.as_ref().ok_or_else(no_episode)?;
        let k = ObservationLayout::KINEMATICS;
        let mut s = vec![0.0f32; self.state_len()];
        let uavs = &r.world.state().uavs;
        for (i, u) in uavs.iter().enumerate() {
            self.layout
                .write_kinematics(u, self.box_min, self.box_size, &mut s[i * k..]);
        }
        let at = uavs.len() * k;
        let u = (r.score.estimate() - self.box_min).component_div(&self.box_size);
        for a in 0..3 {
            s[at + a] = u[a] as f32;
        }
        s[at + 3] = (r.world.slot() as f64 / self.params.episode_slots as f64) as f32;
        Ok(PyArray1::from_vec(py, s))
    }

    /// A few lines on the slot: the UAVs, the BS's estimate and the episode.
    fn summary(&self) -> String {
        let Some(r) = &self.running else {
            return "no episode is running".into();
        };
        let s = r.world.state();
        let e = r.score.estimate();
        let mut text = format!(
            "episode {:?} {}, slot {}/{}; the BS's estimate ({:.1}, {:.1}, {:.1}) m\n",
            r.id.kind,
            r.id.index,
            r.world.slot(),
            self.params.episode_slots,
            e.x,
            e.y,
            e.z
        );
        for (k, u) in s.uavs.iter().enumerate() {
            let p = u.position;
            text.push_str(&format!(
                "  uav_{k} {:<8} at ({:.1}, {:.1}, {:.1}) m, heading {:.0}°\n",
                if k == 0 { "active" } else { "passive" },
                p.x,
                p.y,
                p.z,
                u.heading.to_degrees()
            ));
        }
        let t = &r.score.totals;
        if t.slots > 0 {
            text.push_str(&format!(
                "  so far: mean error {:.3} m over {} slots, {} of {} reports missed\n",
                t.mean_error_m(),
                t.slots,
                t.missed,
                t.reports
            ));
        }
        text
    }
}

impl WorldCore {
    fn check_agent(&self, k: usize) -> PyResult<()> {
        let n = self.params.uav_count();
        if k >= n {
            return Err(PyValueError::new_err(format!(
                "agent {k} does not exist: the world has agents 0..{n}"
            )));
        }
        Ok(())
    }

    pub(crate) fn params(&self) -> &WorldParams {
        &self.params
    }
}
