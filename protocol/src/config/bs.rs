//! The BS's tables: the reward and its geometry term, and how the target is positioned.

use serde::{Deserialize, Serialize};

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
    /// An interacting-multiple-model filter over a nearly-constant-velocity and a
    /// coordinated-turn model ([`Imm`]), each with the tracker's report update, gating,
    /// loss and reset.
    Imm,
}

impl EstimatorMethod {
    pub const NAMES: &'static str = "ls | tracker | imm";
}

/// The standard deviation (m, per axis) of the tracking filters' starting guess of the
/// target's position (the passive UAVs' centroid): the estimators' prior. The velocity's
/// prior is zero with the target's speed as its standard deviation per axis. (The world's
/// floor starts from the same guess with the spread the world's start has about it:
/// `sim-world`'s `floor`.)
pub const START_STD_M: f64 = 500.0;

/// The IMM's models, in the order of its matrices' rows and columns: the
/// nearly-constant-velocity model and the coordinated turn with its turn rate as a state.
pub const IMM_MODELS: [&str; 2] = ["cv", "ct"];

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
    /// The target is also lost when a slot with ≥ 3 usable reports has a least-squares fix
    /// farther from the filter's position than this many standard deviations of their
    /// difference (the Mahalanobis distance under the sum of the two position
    /// covariances): a filter that runs away while some reports still pass its gate. 0 is
    /// off (as before the key existed).
    pub fix_gate_sigma: f64,
    /// The IMM's models and switching (`method = "imm"`); its gate, loss and reset are the
    /// keys above.
    pub imm: Imm,
}

/// `[estimator.imm]`: the interacting-multiple-model filter's switching probabilities and
/// its models' noise. Matrices and lists are in [`IMM_MODELS`] order (cv, ct).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Imm {
    /// The Markov switching probabilities: `transition[i][j]` = P(model j in the next slot
    /// | model i in this one). Each row sums to 1.
    pub transition: Vec<Vec<f64>>,
    /// The models' probabilities at the start of an episode and after a reset; they sum
    /// to 1.
    pub start: Vec<f64>,
    /// The nearly-constant-velocity model's white-noise acceleration, standard deviation
    /// per axis (m/s²).
    pub cv_noise_mps2: f64,
    /// The coordinated-turn model's white-noise acceleration, standard deviation per axis
    /// (m/s²).
    pub ct_noise_mps2: f64,
    /// The coordinated-turn model's turn-rate noise: the standard deviation of the turn
    /// rate's change per second, per second (deg/s²).
    pub turn_noise_dps2: f64,
    /// The turn rate's standard deviation at a start or reset (deg/s); its mean is 0.
    pub turn_rate_start_dps: f64,
}
