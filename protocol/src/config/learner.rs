//! The learners' tables: the networks, their update and what crosses the wire for it, and
//! the run's epochs and seeds.

use serde::{Deserialize, Serialize};

use super::algo::Algo;

/// How a passive agent's Q network scores its joint (movement, port) actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QHead {
    /// One output per joint action `a = m·N + n` (the paper's).
    Joint,
    /// `Q(m, n) = Q_move(m) + Q_port(n)`: one output per movement and one per port.
    Factorised,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Learning {
    pub algo: Algo,
    /// The passive agents' Q head (the action on the wire is the joint index either way).
    pub q_head: QHead,
    /// With the factorised head and `fas.csi = "ports"`: score every port with weights
    /// shared by all ports, `Q_port(n) = v(χ) + α·g_n` from its own observed gain `g_n`,
    /// instead of one output per port.
    pub shared_port_scorer: bool,
    /// With the shared port scorer: the port's score also holds a learned preference for a
    /// received level, `+ c(χ)·ℓ_n + β·ℓ_n²` with `ℓ_n` the port's absolute gain, so that a
    /// UAV can give up power it does not need instead of always taking its strongest port
    /// and drowning the weaker UAVs' reports (all four report in one band).
    pub port_level: bool,
    /// With `port_level`: the received level (dB) the level term starts out preferring,
    /// and how strongly (`β` starts at `−port_level_start_weight`; 0 starts neutral, at the
    /// strongest port). Every UAV on its strongest port and every UAV near one level are
    /// both stable: one UAV that leaves either alone makes the MSE worse (issue #9's note),
    /// so learners that start at the strongest port stay there.
    pub port_level_start_db: f64,
    pub port_level_start_weight: f64,
    /// Every agent's observation (active and passive) ends with the BS's latest estimate
    /// of the target relative to the UAV, `(û − q)/box size` (3 values), which the BS
    /// broadcasts after each slot. The paper's state has nothing of the target.
    pub observe_estimate: bool,
    /// `learned`: each agent learns its movement with its port; `straight`: every UAV
    /// flies straight and level (the movement `straight` flies) and learns only its port —
    /// the learner with its movement frozen, the control that shows whether a learned
    /// movement adds anything.
    pub movement: MovementMode,
    /// Width of the local Q network's hidden layer and GRU state (= χ size).
    pub hidden: usize,
    pub coordinator_heads: usize,
    pub coordinator_dim: usize,
    /// Slots of χ history the coordinator attends over (`T_H`).
    pub history_slots: usize,
    pub mixer_embed: usize,
    /// Weight of a TD error with `Q_G − Q^T ≥ 0` (eq. loss_updated).
    pub delta: f64,
    pub gamma: f64,
    pub batch_episodes: usize,
    pub buffer_episodes: usize,
    pub lr: f64,
    pub grad_clip: f64,
    pub target_sync_updates: usize,
    pub eps_start: f64,
    pub eps_end: f64,
    pub eps_anneal_steps: u64,
    /// An update round after every `update_every`-th training episode (1: after each):
    /// fewer rounds, fewer tensors and gradients on the wire.
    pub update_every: usize,
    /// Where the BS's update gets each agent's `Q_k` and `χ_k`: `exact`, from the agent's
    /// forward pass over the batch at update time (the current networks: the gradient is
    /// exact); `acting`, from the values the agent sent once at the end of each training
    /// episode (the paper's Step 1), kept by the BS with its replay: fewer bytes, stale
    /// values.
    pub split: Split,
}

/// Where an update's `Q_k` and `χ_k` come from (see [`Learning::split`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    Exact,
    Acting,
}

/// Whether the learners choose their movement (see [`Learning::movement`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MovementMode {
    Learned,
    Straight,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Epochs {
    pub count: usize,
    pub train_episodes: usize,
    pub eval_episodes: usize,
    /// Greedy evaluation episodes after the last epoch, on a stream of their own: the
    /// run's final figures (`final_eval.csv`, `summary.txt`, experiments' final values).
    pub final_episodes: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Seeds {
    /// Seeds training episodes, networks and exploration.
    pub seed: u64,
    /// Seeds the evaluation episodes, the same at every epoch.
    pub eval_seed: u64,
}
