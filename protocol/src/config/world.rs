//! The world's tables: where everything starts, how the UAVs and the target move, the
//! sensing, the report link, the fluid antennas, the constraints, and the oracle planner's
//! search.

use serde::{Deserialize, Serialize};

/// A position in metres, `[x, y, z]`.
pub type Point = [f64; 3];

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
