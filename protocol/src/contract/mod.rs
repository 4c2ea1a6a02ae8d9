//! The world↔agent contract: what an action index means ([`actions`]), how an
//! observation is laid out ([`observation`]), and how every random stream is seeded
//! ([`streams`]). The world and each agent build their side on it; neither needs the
//! other's code for it.

pub mod actions;
pub mod observation;
pub mod streams;

/// A 3-vector of metres (positions) or of anything else in the world's frame.
pub type Vec3 = nalgebra::Vector3<f64>;
