//! Hellos and acknowledgements (world or agent → BS), and the BS's answers and commands
//! (BS → world or agent).

use iceoryx2::prelude::ZeroCopySend;

use super::Stamp;

/// A role → BS message; payload empty.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::Status")]
pub struct Status {
    pub stamp: Stamp,
    pub what: u32,
    pub kind: u32,
    /// Size of the action set the agent chooses from (the world's joint index).
    pub actions: u64,
    /// Size of the agent's embedding χ.
    pub chi: u32,
    pub obs_len: u32,
    pub epoch: u64,
    /// Training steps acted so far, and ε after them.
    pub steps: u64,
    pub epsilon: f64,
    /// With [`StatusWhat::Saved`](crate::codes::StatusWhat::Saved): wall-clock seconds this agent spent in its forward and
    /// backward halves of the epoch's updates (timing only, never in the metrics).
    pub forward_s: f64,
    pub backward_s: f64,
    /// Which process of this role speaks: the launcher numbers the processes it starts
    /// for one index, so that an agent and the one replacing it are told apart.
    pub instance: u32,
    /// A learning agent's `wire.precision` ([`crate::codes::Precision`] code; 0 for
    /// the world and the agents that exchange no tensors).
    pub precision: u32,
}

/// A BS → role message; payload empty.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::Control")]
pub struct Control {
    pub stamp: Stamp,
    pub command: u32,
    /// With [`Command::Refuse`](crate::codes::Command::Refuse): which [`Refusal`](crate::codes::Refusal) field, the value the BS expected, the value sent.
    pub reason: u32,
    pub expected: u64,
    pub got: u64,
    pub episode: u64,
    pub epoch: u64,
    /// The process addressed (its hello's `instance`); others of the role ignore it.
    pub instance: u32,
    pub _pad: u32,
}

plain!(Status, Control);
