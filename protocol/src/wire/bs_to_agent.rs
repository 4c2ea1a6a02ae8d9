//! BS → agents.

use iceoryx2::prelude::ZeroCopySend;

use super::Stamp;

/// Broadcast: the BS's estimate after slot `slot` (`u32::MAX`: before the first slot).
/// Sent only when a heuristic agent has joined. Payload empty.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::Estimate")]
pub struct Estimate {
    pub stamp: Stamp,
    pub episode: u64,
    pub slot: u32,
    pub _pad: u32,
    pub position: [f64; 3],
}

/// Broadcast: run update `update` over the episodes in the payload (episode codes, u64).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::UpdateRequest")]
pub struct UpdateRequest {
    pub stamp: Stamp,
    pub update: u64,
    pub batch: u32,
    pub _pad: u32,
}

/// To agent k: `∂L/∂Q_k` `[B,T]` then `∂L/∂χ_k` `[B,T,H]`, each encoded at `precision`
/// ([`crate::wire::precision`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::Gradients")]
pub struct Gradients {
    pub stamp: Stamp,
    pub update: u64,
    pub batch: u32,
    pub slots: u32,
    pub chi: u32,
    /// 1: sync the target network after this step.
    pub sync_targets: u32,
    /// 1: a tensor, the loss or a gradient of this update was not finite; nobody
    /// steps, the payload is empty.
    pub skipped: u32,
    /// The payload's [`crate::codes::Precision`] code.
    pub precision: u32,
}

pub fn gradients_len(batch: usize, slots: usize, chi: usize) -> usize {
    batch * slots * (1 + chi)
}

/// A [`Gradients`] payload's two parts, batch-major (`b·T + t`): `∂L/∂Q_k` `[B,T]`,
/// then `∂L/∂χ_k` `[B,T,H]`. None unless it holds exactly [`gradients_len`] values.
pub fn split_gradients<T>(
    payload: &[T],
    batch: usize,
    slots: usize,
    chi: usize,
) -> Option<(&[T], &[T])> {
    (payload.len() == gradients_len(batch, slots, chi)).then(|| payload.split_at(batch * slots))
}

plain!(Estimate, UpdateRequest, Gradients);
