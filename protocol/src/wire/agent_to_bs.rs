//! Agent k → BS: its half of an update's forward pass.

use iceoryx2::prelude::ZeroCopySend;

use super::Stamp;

/// Payload: `Q_k` `[B,T]`, `χ_k` `[B,T,H]`, the target value at the online argmax
/// `[B,T]`, `χ^-_k` `[B,T,H]`, each encoded at `precision` ([`crate::wire::precision`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::Tensors")]
pub struct Tensors {
    pub stamp: Stamp,
    pub update: u64,
    pub batch: u32,
    pub slots: u32,
    pub chi: u32,
    /// The payload's [`crate::codes::Precision`] code.
    pub precision: u32,
}

/// With `learning.split = "acting"`: the values agent k's networks gave one training
/// episode while it was acting, sent once when the episode ends, for the BS to keep with
/// its replay. Payload: a [`Tensors`] payload of one episode (`batch` 1), encoded at
/// `precision`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::ActingTensors")]
pub struct ActingTensors {
    pub stamp: Stamp,
    /// The episode's code ([`crate::wire::episode_code`]).
    pub episode: u64,
    pub slots: u32,
    pub chi: u32,
    /// The payload's [`crate::codes::Precision`] code.
    pub precision: u32,
    pub _pad: u32,
}

pub fn tensors_len(batch: usize, slots: usize, chi: usize) -> usize {
    2 * batch * slots * (1 + chi)
}

/// A [`Tensors`] payload's four parts, each batch-major (`b·T + t`), in payload order:
/// `Q_k` `[B,T]`, `χ_k` `[B,T,H]`, the target value at the online argmax `[B,T]`,
/// `χ^-_k` `[B,T,H]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TensorParts<'a, T> {
    pub q_taken: &'a [T],
    pub chi: &'a [T],
    pub q_target: &'a [T],
    pub chi_target: &'a [T],
}

impl<'a, T> TensorParts<'a, T> {
    /// The parts of a payload of `batch` episodes of `slots` slots with χ of `chi`
    /// values; None unless it holds exactly [`tensors_len`] values.
    pub fn split(payload: &'a [T], batch: usize, slots: usize, chi: usize) -> Option<Self> {
        if payload.len() != tensors_len(batch, slots, chi) {
            return None;
        }
        let (q, x) = (batch * slots, batch * slots * chi);
        let (q_taken, rest) = payload.split_at(q);
        let (chi, rest) = rest.split_at(x);
        let (q_target, chi_target) = rest.split_at(q);
        Some(Self {
            q_taken,
            chi,
            q_target,
            chi_target,
        })
    }

    /// The parts in payload order, for the sender.
    pub fn parts(&self) -> [&'a [T]; 4] {
        [self.q_taken, self.chi, self.q_target, self.chi_target]
    }
}

plain!(Tensors, ActingTensors);
