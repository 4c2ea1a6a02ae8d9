//! World → BS: what the BS learns of one slot.

use iceoryx2::prelude::ZeroCopySend;

use super::Stamp;

/// One delivered report, an element of [`SlotReports`]' payload.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::Report")]
pub struct Report {
    /// The reporting agent's index.
    pub agent: u32,
    pub _pad: u32,
    /// The measured bistatic range (m).
    pub range_m: f64,
    /// The reporting UAV's position.
    pub position: [f64; 3],
    /// The ranging standard deviation (m) the UAV derived from its own echo SNR.
    pub sigma_m: f64,
}

/// Payload: `delivered` [`Report`]s.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("armarl::SlotReports")]
pub struct SlotReports {
    pub stamp: Stamp,
    pub episode: u64,
    pub slot: u32,
    pub what: u32,
    pub delivered: u32,
    /// Reports that missed their deadline.
    pub missed: u32,
    /// Constraint violations at t+1 (training signal).
    pub violations: u32,
    pub done: u32,
    pub active: [f64; 3],
    /// The target's true position (training and evaluation only; never to agents).
    pub truth: [f64; 3],
    /// Diagnostics the world computes at the truth (metrics only, never to agents): the
    /// predicted MSE `Tr((WᵀΣ⁻¹W)⁻¹)` of all the slot's reports (m², −1 when the
    /// geometry has none), and the distances active → target, passive → target and
    /// passive → BS (m, the passive UAVs' means).
    pub predicted_mse_m2: f64,
    pub active_to_target_m: f64,
    pub passive_to_target_m: f64,
    pub passive_to_bs_m: f64,
    /// The passive UAVs' mean spectral efficiency on their report links at this slot's
    /// SINRs (bit/s/Hz): Shannon's bound and the practical uplink's (metrics only).
    pub shannon_bps_hz: f64,
    pub cellular_bps_hz: f64,
    /// The floor of any estimator at this slot (metrics only): the posterior Cramér–Rao
    /// bound of the target's position given the reports delivered so far (m²).
    pub floor_mse_m2: f64,
}

plain!(SlotReports, Report);
