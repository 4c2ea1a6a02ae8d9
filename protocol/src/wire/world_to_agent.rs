//! World → agent k: its own observation of slot `slot`.

use iceoryx2::prelude::ZeroCopySend;

use super::Stamp;

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::Observation")]
pub struct Observation {
    pub stamp: Stamp,
    pub episode: u64,
    pub slot: u32,
    /// 1 on the episode's last slot.
    pub last: u32,
    /// The oracle planner's action for this agent ([`NO_ADVICE`] unless the run's
    /// `learning.algo` is an oracle: only the world knows the truth it plans from).
    pub advice: u64,
}

/// [`Observation::advice`] when the world does not plan.
pub const NO_ADVICE: u64 = u64::MAX;

plain!(Observation);
