//! One controlled UAV of armarl: how it chooses its actions. The local Q network, its
//! episode memory and its update half join this crate with the learner.
//!
//! Modules:
//! - [`policy`]: the uniformly random policy, the reference every learned scheme is
//!   measured against.

pub mod policy;
