//! The physics of the armarl system model (MODEL.md): what the `world` process simulates.
//!
//! Modules:
//! - [`units`]: constants and dB conversions.
//! - [`streams`]: the seeded, portable random streams of an episode (the contract's,
//!   re-exported from `armarl_protocol::contract`).
//! - [`motion`]: controlled-UAV motion: how an action of the contract's action set moves a
//!   UAV.
//! - [`trajectory`]: the target's trajectory shapes, speed and random turns.
//! - [`sensing`]: the sensing SNR and both ranging-error models.
//! - [`link`]: the report link: path loss, shadowing, paths, fading, FAS ports, SINR, latency.
//! - [`constraints`]: the distance, box and deadline constraints.
//! - [`geometry`]: the bistatic Jacobian and the predicted MSE `Tr((WᵀΣ⁻¹W)⁻¹)` of a slot.
//! - [`floor`]: the floor of any estimator, the posterior Cramér–Rao bound of the target's
//!   position given the reports delivered so far.
//! - [`observe`]: each agent's normalised local observation, written in the contract's
//!   layout.
//! - [`planner`]: the oracle planner (the reachable floor of the world) and the `straight`
//!   reference policy's choice.
//! - [`policy`]: the reference policies that act on an agent's own observation: uniformly
//!   random, straight flight with the best ports, the formation heuristic. An agent process
//!   plays them, and the BS's in-memory episode driver plays them for the reference numbers.
//! - [`world`]: one episode, slot by slot.
//! - [`role`]: the `world` process: episodes in lockstep with the agents and the BS.

pub mod constraints;
pub mod floor;
pub mod geometry;
pub mod link;
pub mod motion;
pub mod observe;
pub mod planner;
pub mod policy;
pub mod role;
pub mod sensing;
pub use armarl_protocol::contract::streams;
pub mod trajectory;
pub mod units;
pub mod world;

pub use motion::Vec3;

/// Index of the largest value, the first of equal ones (0 for an empty slice). Every
/// argmax of the project — strongest port, greedy action — is this one.
pub fn argmax<T: PartialOrd>(v: &[T]) -> usize {
    let mut best = 0;
    for (i, x) in v.iter().enumerate() {
        if *x > v[best] {
            best = i;
        }
    }
    best
}
pub use world::{Report, SlotGeometry, SlotOutcome, StepError, World, WorldParams, WorldState};
