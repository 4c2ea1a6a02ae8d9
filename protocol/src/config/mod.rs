//! The run config: one TOML schema for every parameter of the system model, two presets,
//! and the single place where a file is resolved and validated.
//!
//! A file names a `preset` (`"default"`, the system model's defaults, or `"paper"`, the
//! paper's literal choices) and overrides any subset of its keys. Loading merges the file's
//! tables over the preset, deserialises the result with unknown keys refused, and then
//! checks every value against its allowed range. Every error names the key.

// `!(x > y)` is deliberate here: it also refuses NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::path::Path;

mod presets;
mod text;
mod validate;

use serde::{Deserialize, Serialize};

pub use crate::codes::Precision;

pub use text::ADDED_AT_DEFAULT;
pub use validate::{Bound, LIMITS, Limit, Violation};

/// A position in metres, `[x, y, z]`.
pub type Point = [f64; 3];

/// Which preset a config starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The system model's defaults (MODEL.md).
    #[default]
    Default,
    /// The paper's literal choices where the system model departs from them.
    Paper,
}

impl Preset {
    pub const NAMES: &'static str = "\"default\" | \"paper\"";

    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "default" => Some(Self::Default),
            "paper" => Some(Self::Paper),
            _ => None,
        }
    }
}

/// The complete, resolved run config. Every process of a run receives the same one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The preset the file started from (informational once resolved).
    pub preset: Preset,
    pub geometry: Geometry,
    pub motion: Motion,
    pub target: Target,
    pub sensing: Sensing,
    pub report: ReportLink,
    pub fas: Fas,
    pub constraints: Constraints,
    pub reward: Reward,
    pub estimator: Estimator,
    pub planner: Planner,
    pub learning: Learning,
    pub epochs: Epochs,
    pub seeds: Seeds,
    pub cluster: Cluster,
    /// Last, so that a config at its defaults hashes as one written before it existed
    /// ([`RunConfig::to_hash_text`]).
    pub wire: Wire,
}

/// How the training split's tensors and gradients travel between the agents and the BS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wire {
    /// `f32` (exact, the default), `bf16` or `int8` for Q, χ and their gradients
    /// (`protocol::wire::precision`).
    pub precision: Precision,
}

/// Start positions, the BS and the world box (m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    /// The active UAV (`k = 0`), which transmits the measuring signal.
    pub active_start: Point,
    /// The passive UAVs (`k = 1..`), each with a fluid antenna. At least 3.
    pub passive_start: Vec<Point>,
    pub bs: Point,
    pub target_start: Point,
    /// Every start (UAVs and target) is perturbed per episode, uniformly by up to this
    /// many metres along each axis.
    pub init_jitter_m: f64,
    pub box_min: Point,
    pub box_max: Point,
}

/// Time and controlled-UAV motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motion {
    pub slot_s: f64,
    pub episode_slots: usize,
    pub uav_speed_mps: f64,
    /// Heading changes an action may make in one slot (degrees).
    pub heading_changes_deg: Vec<f64>,
    /// Absolute climb angles an action may choose (degrees).
    pub climb_angles_deg: Vec<f64>,
}

/// The shape a target flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Trajectory {
    /// Horizontal arc of constant radius.
    CLine,
    /// Helix of constant radius and climb rate.
    UniformCircle,
    /// Constant altitude, heading swinging sinusoidally.
    SLine,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    pub trajectory: Trajectory,
    /// Total speed (m/s).
    pub speed_mps: f64,
    /// Probability per slot of a random ±90° turn (half left, half right).
    pub uncertainty: f64,
    pub turn_deg: f64,
    pub c_line_radius_m: f64,
    pub circle_radius_m: f64,
    pub circle_climb_mps: f64,
    pub s_line_amplitude_deg: f64,
    pub s_line_period_s: f64,
}

/// How a passive UAV's ranging error grows with the sensing SNR.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ranging {
    /// Cramér–Rao bound of time-of-arrival ranging: `σ = c / (2π B_rms √(2γ))`.
    Crlb,
    /// The paper's Prop. 1: `σ² = 1/γ`.
    Paper,
}

/// The sensing link active → target → passive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensing {
    pub ranging: Ranging,
    pub active_power_w: f64,
    pub rcs_m2: f64,
    pub noise_dbm: f64,
    pub carrier_hz: f64,
    /// Matched-filter processing gain applied to the sensing SNR (linear).
    pub processing_gain: f64,
    pub radar_bandwidth_hz: f64,
    /// The constant `B` of the paper's Prop. 1 (`e = B σ`); used only by that formula.
    pub prop1_b: f64,
}

/// The report link passive UAV → BS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportLink {
    pub carrier_hz: f64,
    pub path_loss_exponent: f64,
    pub ref_distance_m: f64,
    pub shadowing_std_db: f64,
    /// Decorrelation distance of the AR(1) shadowing; 0 draws it afresh every slot.
    pub shadowing_corr_m: f64,
    /// Number of paths `I`; path 1 is line of sight.
    pub paths: usize,
    pub passive_power_w: f64,
    pub noise_dbm: f64,
    pub payload_bits: f64,
    pub bandwidth_hz: f64,
    pub deadline_s: f64,
}

/// What an agent knows of its report channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Csi {
    /// Measured gain of every port (dB).
    Ports,
    /// Per-path complex gains and the large-scale loss.
    Paths,
    /// Angles of departure only (the paper's state).
    Aod,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fas {
    /// Number of ports `N`.
    pub ports: usize,
    /// Antenna length in wavelengths `S`.
    pub size_wavelengths: f64,
    pub csi: Csi,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Constraints {
    pub l_min_m: f64,
    pub l_max_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PenaltyMode {
    /// `R = −ξ/ξ_scale − penalty · violations`.
    Add,
    /// `R = −ξ/ξ_scale` without violation, else `−penalty` (the paper).
    Replace,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reward {
    pub penalty_mode: PenaltyMode,
    pub xi_scale_m: f64,
    pub penalty: f64,
    /// The error term saturates at this many metres (reward clipping); 0 leaves it
    /// unbounded. A slot whose estimate was extrapolated over several missed reports can be
    /// hundreds of metres off; unclipped, such slots dominate the TD loss.
    pub xi_clip_m: f64,
    /// A reward term from the slot's geometry, `P_t` = the predicted MSE `Tr((WᵀΣ⁻¹W)⁻¹)`
    /// at the true target (free of fading; capped at [`SHAPING_CAP_M2`]), in units of
    /// `shaping_scale_m2` (see [`Shaping`]).
    pub shaping: Shaping,
    /// The unit of the geometry term (m²): `P_t = shaping_scale_m2` counts as 1.
    pub shaping_scale_m2: f64,
}

/// The geometry term of the reward ([`Reward::shaping`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shaping {
    /// No geometry term.
    None,
    /// Potential-based: `γ·Φ_t − Φ_{t−1}` with `Φ_t = −P_t/scale`, `Φ_{−1} = 0`, `Φ = 0`
    /// after the last slot. The optimal policy is unchanged (Ng, Harada & Russell 1999),
    /// and so is every action's advantage.
    Potential,
    /// `−P_t/scale` added to the slot's reward: what the geometry allows, without the
    /// fading that decides which reports arrive — a dense, low-noise signal for the
    /// movement; the objective now weighs the geometry beside the error.
    Geometry,
    /// `−P_t/scale` added as with `geometry`, but `P_t` is the predicted MSE of the
    /// reports that ARRIVED, and the oracle planner's lost-slot cost (1000 m²) when fewer
    /// than three did: the figure the oracle minimises. It sees the ports as well as the
    /// movement — a report drowned in another UAV's interference raises it — and still not
    /// the ranging noise. A lost slot, where the BS can only extrapolate, is what sets the
    /// MSE (one such slot in a hundred carries about half of it), and an error clipped at
    /// `xi_clip_m` sees it as a few ordinary slots.
    Delivered,
}

/// The predicted MSE above which the shaping potential no longer grows (m²): a degenerate
/// geometry's prediction is unbounded.
pub const SHAPING_CAP_M2: f64 = 1e4;

/// How the BS positions the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorMethod {
    /// Per-slot weighted least squares from ≥ 3 reports, constant-velocity extrapolation
    /// below (the paper's).
    Ls,
    /// An extended Kalman filter over position and velocity that fuses however many
    /// reports arrived, each weighted by the σ its UAV reported, with gating and resets.
    Tracker,
}

impl EstimatorMethod {
    pub const NAMES: &'static str = "ls | tracker";
}

/// The BS's positioning: the least-squares solver (used by both methods: the tracker
/// initialises and resets from it) and the tracker's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Estimator {
    pub method: EstimatorMethod,
    pub max_iterations: usize,
    /// Stop when a step moves the estimate less than this (m).
    pub tolerance_m: f64,
    /// Tracker: standard deviation of the target's acceleration per axis, the white-noise
    /// acceleration of its constant-velocity motion model (m/s²).
    pub process_noise_mps2: f64,
    /// Tracker: a report whose innovation exceeds this many of its standard deviations
    /// (χ² with 1 degree of freedom above `gate_sigma²`) is dropped as an outlier.
    pub gate_sigma: f64,
    /// Tracker: the target is lost when the trace of the position covariance exceeds this
    /// (m²); it is re-initialised from the least squares at the next slot with ≥ 3 reports.
    pub reset_trace_m2: f64,
    /// Tracker: the target is also lost after this many consecutive slots in which every
    /// report that arrived was gated.
    pub reset_gated_slots: usize,
}

/// The oracle planner of the `oracle` and `oracle_independent` reference policies: each
/// slot it scores every UAV's movements held over `horizon_slots` slots by the expected
/// predicted MSE over `samples` channel draws, in `sweeps` sweeps of coordinate descent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Planner {
    pub horizon_slots: usize,
    pub sweeps: usize,
    pub samples: usize,
}

/// The training scheme, or a reference policy that learns nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    Ar,
    Vd,
    Iql,
    NoTransformer,
    NoRnn,
    NoFas,
    /// Formation around the BS's estimate, each UAV its own best port (MODEL.md).
    Heuristic,
    /// The same formation, each passive UAV on the port nearest a fixed received level
    /// (`armarl_sim_world::policy::LEVEL_RULE_DB`).
    HeuristicLevel,
    /// Every UAV holds its initial heading, flies level and takes its own best port.
    Straight,
    /// The planner of [`Planner`] given the truth, all UAVs and ports jointly.
    Oracle,
    /// The same planner, each UAV for itself with the others holding their course.
    OracleIndependent,
}

impl Algo {
    /// Every scheme and reference policy, in [`Self::NAMES`] order.
    pub const ALL: [Algo; 11] = [
        Self::Ar,
        Self::Vd,
        Self::Iql,
        Self::NoTransformer,
        Self::NoRnn,
        Self::NoFas,
        Self::Heuristic,
        Self::HeuristicLevel,
        Self::Straight,
        Self::Oracle,
        Self::OracleIndependent,
    ];

    pub const NAMES: &'static str = "ar | vd | iql | no_transformer | no_rnn | no_fas | heuristic | heuristic_level | straight | oracle | oracle_independent";

    /// Whether the scheme trains networks (the reference policies do not).
    pub fn learns(self) -> bool {
        !matches!(
            self,
            Self::Heuristic
                | Self::HeuristicLevel
                | Self::Straight
                | Self::Oracle
                | Self::OracleIndependent
        )
    }

    /// Whether the world plans every UAV's action from the truth (the oracles).
    pub fn is_oracle(self) -> bool {
        matches!(self, Self::Oracle | Self::OracleIndependent)
    }

    /// The name in the config and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ar => "ar",
            Self::Vd => "vd",
            Self::Iql => "iql",
            Self::NoTransformer => "no_transformer",
            Self::NoRnn => "no_rnn",
            Self::NoFas => "no_fas",
            Self::Heuristic => "heuristic",
            Self::HeuristicLevel => "heuristic_level",
            Self::Straight => "straight",
            Self::Oracle => "oracle",
            Self::OracleIndependent => "oracle_independent",
        }
    }
}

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

/// How the processes of a training cluster wait for each other.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cluster {
    /// How long the BS waits for every role's hello, and a role for the BS's answer (s).
    pub hello_timeout_s: f64,
    /// How long any role waits for a peer's next message before it fails the run (s).
    pub peer_timeout_s: f64,
    /// What the launcher does when a process of the cluster dies.
    pub restart: Restarts,
}

/// The restart policy of each kind of process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Restarts {
    pub bs: RestartPolicy,
    pub world: RestartPolicy,
    /// Each agent's own count.
    pub agents: RestartPolicy,
}

/// When a process dies (killed, crashed, timed out), the launcher stops the epoch, starts
/// the cluster again from the last finished epoch's checkpoints and runs the epoch again —
/// at most `max_restarts` times for that process over the run, after waiting `backoff_s`,
/// doubled on each further restart. A process that fails on its input (a refused hello, a
/// bad config or checkpoint) is never restarted: it would fail again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestartPolicy {
    pub policy: Restart,
    pub max_restarts: u32,
    pub backoff_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    Never,
    OnFailure,
}

impl RestartPolicy {
    /// The default: restarted up to 3 times, after 0.5 s, 1 s, 2 s.
    pub const ON_FAILURE: Self = Self {
        policy: Restart::OnFailure,
        max_restarts: 3,
        backoff_s: 0.5,
    };

    /// The wait before restart number `n` (from 0), or None when no restart is allowed.
    pub fn backoff(&self, n: u32) -> Option<std::time::Duration> {
        (self.policy == Restart::OnFailure && n < self.max_restarts).then(|| {
            std::time::Duration::from_secs_f64(self.backoff_s * 2f64.powi(n.min(30) as i32))
        })
    }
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

impl RunConfig {
    /// Reads, resolves and validates a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigLoadError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigLoadError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// Resolves a TOML text over its preset and validates the result.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigLoadError> {
        let user: toml::Table =
            toml::from_str(text).map_err(|e| ConfigLoadError::Syntax(e.to_string()))?;
        Self::from_table(user)
    }

    /// Resolves a table of keys (a TOML file's, or one built in memory, as the Python
    /// package builds it from a dict) over its preset and validates the result, exactly as
    /// [`Self::from_toml_str`] does with the table of a text.
    pub fn from_table(user: toml::Table) -> Result<Self, ConfigLoadError> {
        let preset = match user.get("preset") {
            None => Preset::Default,
            Some(toml::Value::String(s)) => {
                Preset::from_name(s).ok_or_else(|| ConfigLoadError::Key {
                    key: "preset".into(),
                    message: format!("unknown preset {s:?}, allowed: {}", Preset::NAMES),
                })?
            }
            Some(other) => {
                return Err(ConfigLoadError::Key {
                    key: "preset".into(),
                    message: format!(
                        "expected a string ({}), found a {}",
                        Preset::NAMES,
                        other.type_str()
                    ),
                });
            }
        };
        let mut merged = toml::Table::try_from(Self::preset(preset))
            .map_err(|e| ConfigLoadError::Syntax(format!("preset does not serialise: {e}")))?;
        merge_tables(&mut merged, user);
        let merged = toml::Value::Table(merged);
        let config: Self = deserialize_at(merged.clone()).map_err(|(key, message)| {
            let message = explain_enum(&merged, &key, message);
            ConfigLoadError::Key {
                key: if key == "." {
                    "(top level)".into()
                } else {
                    key
                },
                message,
            }
        })?;
        config.validate().map_err(ConfigLoadError::Invalid)?;
        Ok(config)
    }

    /// Number of controlled UAVs (one active plus the passive ones).
    pub fn uav_count(&self) -> usize {
        1 + self.geometry.passive_start.len()
    }
}

/// Deserialises a merged config; an error comes with the path of the key it is about.
fn deserialize_at(v: toml::Value) -> Result<RunConfig, (String, String)> {
    serde_path_to_error::deserialize(v).map_err(|e| {
        let key = e.path().to_string();
        // The toml reader adds "in `key`" on a line of its own; the key is named already.
        let context = format!("in `{key}`");
        let message = e
            .inner()
            .to_string()
            .lines()
            .filter(|l| l.trim() != context)
            .collect::<Vec<_>>()
            .join(" ");
        (key, message.trim().to_string())
    })
}

/// The toml reader reports a number or a boolean given for a name (`algo = 3`) as "invalid
/// type: unit variant, expected string only", which names neither the value nor the names
/// allowed. This says both: the names are those the reader lists when the key holds a
/// string that is no name.
fn explain_enum(merged: &toml::Value, key: &str, message: String) -> String {
    if !message.contains("unit variant") {
        return message;
    }
    let mut probe = merged.clone();
    let Some(slot) = node_mut(&mut probe, key).filter(|v| !v.is_str()) else {
        return message;
    };
    let found = std::mem::replace(slot, toml::Value::String("\u{1}".into()));
    let names = match deserialize_at(probe) {
        Err((k, m)) if k == key => m
            .split_once("expected ")
            .map(|(_, names)| names.to_string()),
        _ => None,
    };
    match names {
        Some(names) => format!(
            "expected a name, {names}; found the {} {found}",
            found.type_str()
        ),
        None => format!(
            "expected a name (a string); found the {} {found}",
            found.type_str()
        ),
    }
}

/// The steps of a key path as serde_path_to_error writes it: `a.b`, `a.b[2]`, `a[0].b`.
fn steps(path: &str) -> Vec<Result<&str, usize>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (name, mut rest) = part.split_once('[').map_or((part, ""), |(n, r)| (n, r));
        if !name.is_empty() {
            out.push(Ok(name));
        }
        while let Some((index, after)) = rest.split_once(']') {
            match index.parse() {
                Ok(i) => out.push(Err(i)),
                Err(_) => return Vec::new(),
            }
            rest = after.strip_prefix('[').unwrap_or(after);
        }
    }
    out
}

fn node_mut<'a>(v: &'a mut toml::Value, path: &str) -> Option<&'a mut toml::Value> {
    steps(path).into_iter().try_fold(v, |v, step| match step {
        Ok(name) => v.get_mut(name),
        Err(i) => v.get_mut(i),
    })
}

/// Recursively lays `over`'s keys onto `base`: tables merge, every other value replaces.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// Why a config could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigLoadError {
    #[error("cannot read config file {path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("config is not valid TOML: {0}")]
    Syntax(String),
    #[error("config key `{key}`: {message}")]
    Key { key: String, message: String },
    #[error("config has {} invalid value(s):\n  {}", .0.len(), .0.iter().map(|v| v.to_string()).collect::<Vec<_>>().join("\n  "))]
    Invalid(Vec<Violation>),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restart_backoff_doubles_up_to_the_limit_and_never_means_never() {
        let p = RestartPolicy {
            policy: Restart::OnFailure,
            max_restarts: 3,
            backoff_s: 0.5,
        };
        let waits: Vec<Option<f64>> = (0..4)
            .map(|n| p.backoff(n).map(|d| d.as_secs_f64()))
            .collect();
        assert_eq!(waits, [Some(0.5), Some(1.0), Some(2.0), None]);
        let never = RestartPolicy {
            policy: Restart::Never,
            ..p
        };
        assert_eq!(never.backoff(0), None);
        let text = "preset = \"default\"\n[cluster.restart.world]\npolicy = \"never\"\nmax_restarts = 0\nbackoff_s = 0.0\n";
        let c = RunConfig::from_toml_str(text).unwrap();
        assert_eq!(c.cluster.restart.world.policy, Restart::Never);
        assert_eq!(c.cluster.restart.bs, RestartPolicy::ON_FAILURE);
        let (key, _) =
            key_error("preset = \"default\"\n[cluster.restart.bs]\npolicy = \"always\"\n");
        assert_eq!(key, "cluster.restart.bs.policy");
    }

    fn key_error(text: &str) -> (String, String) {
        match RunConfig::from_toml_str(text) {
            Err(ConfigLoadError::Key { key, message }) => (key, message),
            other => panic!("expected a key error, got {other:?}"),
        }
    }

    fn violations(text: &str) -> Vec<Violation> {
        match RunConfig::from_toml_str(text) {
            Err(ConfigLoadError::Invalid(v)) => v,
            other => panic!("expected invalid values, got {other:?}"),
        }
    }

    #[test]
    fn empty_file_is_the_default_preset() {
        assert_eq!(
            RunConfig::from_toml_str("").unwrap(),
            RunConfig::default_preset()
        );
    }

    #[test]
    fn both_presets_are_valid() {
        RunConfig::default_preset().validate().unwrap();
        RunConfig::paper_preset().validate().unwrap();
    }

    #[test]
    fn paper_preset_holds_the_papers_literal_choices() {
        let c = RunConfig::from_toml_str("preset = \"paper\"").unwrap();
        assert_eq!(c.sensing.ranging, Ranging::Paper);
        assert_eq!(c.fas.csi, Csi::Aod);
        assert_eq!(c.reward.penalty, 1e6);
        assert_eq!(c.reward.xi_scale_m, 1.0);
        assert_eq!(c.reward.penalty_mode, PenaltyMode::Replace);
        assert_eq!(c.sensing.processing_gain, 1.0);
    }

    #[test]
    fn file_overrides_only_the_keys_it_names() {
        let c = RunConfig::from_toml_str("preset = \"paper\"\n[fas]\nports = 8\n").unwrap();
        assert_eq!(c.fas.ports, 8);
        assert_eq!(
            c.fas.csi,
            Csi::Aod,
            "untouched key keeps the preset's value"
        );
        assert_eq!(c.sensing.ranging, Ranging::Paper);
    }

    #[test]
    fn round_trips_through_toml() {
        let c = RunConfig::paper_preset();
        assert_eq!(RunConfig::from_toml_str(&c.to_toml_string()).unwrap(), c);
    }

    #[test]
    fn unknown_key_is_named() {
        let (key, message) = key_error("[fas]\nportz = 3\n");
        assert_eq!(key, "fas.portz");
        assert!(message.contains("portz"), "{message}");
        let (key, message) = key_error("colour = 3\n");
        assert!(message.contains("colour"), "{key}: {message}");
    }

    #[test]
    fn wrong_type_is_named() {
        let (key, message) = key_error("[sensing]\nactive_power_w = \"five\"\n");
        assert_eq!(key, "sensing.active_power_w");
        assert!(message.contains("invalid type"), "{message}");
        let (key, _) = key_error("[learning]\nalgo = \"qmix\"\n");
        assert_eq!(key, "learning.algo");
    }

    #[test]
    fn a_number_given_for_a_name_shows_the_value_and_the_names() {
        let (key, message) = key_error("[learning]\nalgo = 3\n");
        assert_eq!(key, "learning.algo");
        assert!(message.contains("found the integer 3"), "{message}");
        assert!(
            message.contains("`ar`") && message.contains("`heuristic`"),
            "{message}"
        );
        assert!(!message.contains("unit variant"), "{message}");
        let (key, message) = key_error("[cluster.restart.world]\npolicy = true\n");
        assert_eq!(key, "cluster.restart.world.policy");
        assert!(message.contains("`on-failure`"), "{message}");
        assert!(message.contains("found the boolean true"), "{message}");
    }

    #[test]
    fn the_reward_geometry_term_and_the_frozen_movement_are_checked_by_name() {
        let (key, message) = key_error("[reward]\nshaping = \"potentials\"\n");
        assert_eq!(key, "reward.shaping");
        assert!(message.contains("`geometry`"), "{message}");
        let v = violations("[reward]\nshaping_scale_m2 = 0.0\n");
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].key, "reward.shaping_scale_m2");
        let (key, message) = key_error("[learning]\nmovement = \"frozen\"\n");
        assert_eq!(key, "learning.movement");
        assert!(message.contains("`straight`"), "{message}");
        let c = RunConfig::from_toml_str("[learning]\nmovement = \"straight\"\n").unwrap();
        assert_eq!(c.learning.movement, MovementMode::Straight);
        let c = RunConfig::from_toml_str("[reward]\nshaping = \"delivered\"\n").unwrap();
        assert_eq!(c.reward.shaping, Shaping::Delivered);
        let v = violations("[learning]\nport_level_start_weight = -1.0\n");
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].key, "learning.port_level_start_weight");
        let v = violations("[learning]\nport_level_start_db = nan\n");
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].key, "learning.port_level_start_db");
        // The paper's reward and state: no geometry term, no estimate.
        let p = RunConfig::paper_preset();
        assert_eq!(p.reward.shaping, Shaping::None);
        assert!(!p.learning.observe_estimate);
        assert!(!p.learning.port_level);
    }

    #[test]
    fn a_limit_set_by_another_key_names_that_key() {
        let text = "[motion]\nepisode_slots = 5\n[learning]\nhistory_slots = 8\n";
        let Err(ConfigLoadError::Invalid(v)) = RunConfig::from_toml_str(text) else {
            panic!("history_slots above episode_slots was accepted");
        };
        let shown: Vec<String> = v.iter().map(ToString::to_string).collect();
        assert!(
            shown
                .iter()
                .any(|s| s.contains("learning.history_slots = 8")
                    && s.contains("motion.episode_slots = 5")),
            "{shown:?}"
        );
    }

    #[test]
    fn bad_preset_is_named() {
        let (key, message) = key_error("preset = \"fancy\"");
        assert_eq!(key, "preset");
        assert!(message.contains("fancy") && message.contains("paper"));
    }

    #[test]
    fn out_of_range_values_name_key_and_range() {
        let v = violations("[fas]\nports = 1\n");
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].key, "fas.ports");
        assert_eq!(v[0].allowed, "2 to 1024");

        let v = violations("[sensing]\nactive_power_w = -5.0\n");
        assert_eq!(v[0].key, "sensing.active_power_w");
        assert!(v[0].allowed.contains("> 0"));

        let v = violations("[constraints]\nl_min_m = 1000.0\nl_max_m = 1000.0\n");
        assert_eq!(v[0].key, "constraints.l_max_m");
        assert!(v[0].allowed.contains("l_min_m"));

        let v = violations("[target]\nuncertainty = 1.5\n");
        assert_eq!(v[0].key, "target.uncertainty");

        let v = violations("[geometry]\npassive_start = [[1.0, 1.0, 100.0], [2.0, 2.0, 100.0]]\n");
        assert_eq!(v[0].key, "geometry.passive_start");

        let v = violations("[geometry]\nactive_start = [300.0, 300.0, 5.0]\n");
        assert_eq!(v[0].key, "geometry.active_start[2]");
    }

    #[test]
    fn all_problems_are_reported_together() {
        let v = violations("[fas]\nports = 0\n[report]\nbandwidth_hz = 0.0\n");
        let keys: Vec<_> = v.iter().map(|v| v.key.as_str()).collect();
        assert_eq!(keys, ["report.bandwidth_hz", "fas.ports"]);
        let text = ConfigLoadError::Invalid(v).to_string();
        assert!(text.contains("report.bandwidth_hz") && text.contains("fas.ports"));
    }

    #[test]
    fn nan_is_refused() {
        let v = violations("[sensing]\nrcs_m2 = nan\n");
        assert_eq!(v[0].key, "sensing.rcs_m2");
    }

    #[test]
    fn helix_faster_than_its_climb_rate_is_required() {
        let v = violations("[target]\ntrajectory = \"uniform_circle\"\nspeed_mps = 0.4\n");
        assert_eq!(v[0].key, "target.speed_mps");
    }

    #[test]
    fn a_planner_without_a_horizon_or_samples_and_no_final_evaluation_are_refused() {
        let v =
            violations("[planner]\nhorizon_slots = 0\nsamples = 0\n[epochs]\nfinal_episodes = 0\n");
        let keys: Vec<_> = v.iter().map(|v| v.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "planner.horizon_slots",
                "planner.samples",
                "epochs.final_episodes"
            ]
        );
        let text = ConfigLoadError::Invalid(v).to_string();
        assert!(
            text.contains("planner.horizon_slots = 0 is out of range (allowed: 1 to 100)"),
            "{text}"
        );
    }

    #[test]
    fn the_reference_policies_are_schemes_that_do_not_learn() {
        let c = RunConfig::from_toml_str("[learning]\nalgo = \"oracle_independent\"\n").unwrap();
        assert_eq!(c.learning.algo, Algo::OracleIndependent);
        let names: Vec<&str> = Algo::ALL.iter().map(|a| a.name()).collect();
        assert_eq!(names.join(" | "), Algo::NAMES);
        for a in Algo::ALL {
            let named: Algo = toml::Value::String(a.name().into()).try_into().unwrap();
            assert_eq!(named, a);
            let reference = matches!(
                a,
                Algo::Heuristic
                    | Algo::HeuristicLevel
                    | Algo::Straight
                    | Algo::Oracle
                    | Algo::OracleIndependent
            );
            assert_eq!(a.learns(), !reference, "{a:?}");
            assert_eq!(
                a.is_oracle(),
                matches!(a, Algo::Oracle | Algo::OracleIndependent),
                "{a:?}"
            );
        }
    }
}
