//! BS → launcher: progress of the run.

use iceoryx2::prelude::ZeroCopySend;

use super::Stamp;

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::Progress")]
pub struct Progress {
    pub stamp: Stamp,
    pub what: u32,
    pub agent: u32,
    pub epoch: u64,
    pub episodes: u64,
    pub updates: u64,
    pub mean_error: f64,
    pub epsilon: f64,
    pub skipped: u64,
    pub reason: u32,
    pub _pad: u32,
    pub expected: u64,
    pub got: u64,
}

plain!(Progress);
