//! `armarl swap` → launcher, and the launcher's answer.

use iceoryx2::prelude::ZeroCopySend;

use super::Stamp;

/// Replace agent `agent` by a process of `kind`; payload (UTF-8): the checkpoint file
/// to start from (`checkpoint_len` bytes, none: fresh networks) then the config file
/// of the new agent (`config_len` bytes, none: the run's).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::SwapRequest")]
pub struct SwapRequest {
    pub stamp: Stamp,
    pub request: u64,
    pub agent: u32,
    pub kind: u32,
    pub checkpoint_len: u32,
    pub config_len: u32,
}

/// Payload (UTF-8): a human-readable account.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::SwapReply")]
pub struct SwapReply {
    pub stamp: Stamp,
    pub request: u64,
    pub agent: u32,
    pub outcome: u32,
    pub epoch: u64,
    pub reason: u32,
    pub _pad: u32,
    pub expected: u64,
    pub got: u64,
}

/// Longest payload of either message.
pub const MAX_TEXT: usize = 8192;

plain!(SwapRequest, SwapReply);
