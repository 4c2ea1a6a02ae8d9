//! One controlled UAV of armarl: how it chooses its actions and learns.
//!
//! Modules:
//! - [`network`]: the local Q network (GRU, or MLP for `no_rnn`) with its explicit backward
//!   through time.
//! - [`memory`]: the agent's own episode memory, keyed by episode id.
//! - [`agent`]: ε-greedy acting with the hidden state carried, and the agent's half of an
//!   update.
//! - [`policy`]: the policies that need no learning: the uniformly random reference and
//!   the formation heuristic every learned scheme must beat.
//! - [`role`]: the `agent` process: acting in lockstep and its half of every update.

// Numeric kernels index several parallel arrays with one counter; iterator chains would hide
// the formula.
#![allow(clippy::needless_range_loop)]

pub mod agent;
pub mod memory;
pub mod network;
pub mod policy;
pub mod role;

pub use agent::{Agent, AgentConfig, AgentError, AgentTensors};
