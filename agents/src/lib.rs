//! One controlled UAV of armarl: how it chooses its actions and learns. (The policies that
//! need no learning, which an agent process can also play, are `armarl_sim_world::policy`.)
//!
//! Modules:
//! - [`network`]: the local Q network (GRU, or MLP for `no_rnn`) with its explicit backward
//!   through time.
//! - [`memory`]: the agent's own episode memory, keyed by episode id.
//! - [`agent`]: ε-greedy acting with the hidden state carried, and the agent's half of an
//!   update.
//! - [`role`]: the `agent` process: acting in lockstep and its half of every update.

// Numeric kernels index several parallel arrays with one counter; iterator chains would hide
// the formula.
#![allow(clippy::needless_range_loop)]

pub mod agent;
pub mod memory;
pub mod network;
pub mod role;

pub use agent::{Agent, AgentConfig, AgentError, AgentTensors};
