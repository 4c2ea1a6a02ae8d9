//! The run config: one TOML schema for every parameter of the system model, two presets,
//! and the single place where a file is resolved and validated.
//!
//! A file names a `preset` (`"default"`, the system model's defaults, or `"paper"`, the
//! paper's literal choices) and overrides any subset of its keys. Loading merges the file's
//! tables over the preset, deserialises the result with unknown keys refused, and then
//! checks every value against its allowed range. Every error names the key.

// `!(x > y)` is deliberate here: it also refuses NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod algo;
mod bs;
mod cluster;
mod error;
mod learner;
mod load;
mod presets;
pub mod schema;
mod text;
mod validate;
mod world;

use serde::{Deserialize, Serialize};

pub use crate::codes::Precision;

pub use algo::Algo;
pub use bs::{
    Estimator, EstimatorMethod, IMM_MODELS, Imm, PenaltyMode, Reward, SHAPING_CAP_M2, START_STD_M,
    Shaping,
};
pub use cluster::{Cluster, Restart, RestartPolicy, Restarts, Wire};
pub use error::ConfigLoadError;
pub use learner::{Epochs, Learning, MovementMode, QHead, Seeds, Split};
pub use text::ADDED_AT_DEFAULT;
pub use validate::{Bound, LIMITS, Limit, Violation};
pub use world::{
    Constraints, Csi, Fas, Geometry, Motion, Planner, Point, Ranging, ReportLink, Sensing, Target,
    Trajectory,
};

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

impl RunConfig {
    /// Number of controlled UAVs (one active plus the passive ones).
    pub fn uav_count(&self) -> usize {
        1 + self.geometry.passive_start.len()
    }
}
