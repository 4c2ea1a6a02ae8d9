//! What both tracking filters do around their motion models: the slot's order of work, the
//! gate, the loss and the reset, and the start from the least squares. [`Track`] drives a
//! [`RangeFilter`] — [`crate::tracker`]'s constant-velocity EKF or [`crate::imm`]'s
//! interacting multiple models — through one slot:
//!
//! 1. predict (from the second slot on);
//! 2. while tracking, fuse the usable reports one at a time, the smallest σ first, each
//!    through the filter's gate (a normalised innovation `ν²/S` above `gate_sigma²` drops
//!    it), then let the filter close the slot;
//! 3. the target is lost when the trace of the position covariance exceeds
//!    `reset_trace_m2` or after `reset_gated_slots` consecutive slots in which every report
//!    that arrived was gated; and, with `fix_gate_sigma` > 0, when the least squares of a
//!    slot's own ≥ 3 usable reports (started from the passive UAVs' centroid, not from the
//!    filter) lies farther from the filter's position than `fix_gate_sigma` standard
//!    deviations of their difference, `d² = δᵀ(P_filter + P_fix)⁻¹δ` — a filter that runs
//!    away while some reports still pass its gate, which the two rules above miss;
//! 4. until the first slot with ≥ 3 reports, and while lost, the filter only predicts; that
//!    slot starts it again from the least squares of its reports (position and its
//!    covariance `(JᵀWJ)⁻¹`, velocity 0 with the target's speed as its standard deviation
//!    per axis).

use armarl_protocol::config::START_STD_M;
use armarl_sim_world::Vec3;
use nalgebra::Matrix3;

use crate::least_squares::{MIN_REPORTS, Measurement, RangeReport, SolveOptions, solve};

/// A tracking filter's motion model and report update, as [`Track`] drives it.
pub trait RangeFilter {
    /// Starts from a guess at `position`, `START_STD_M` per axis, velocity 0 with standard
    /// deviation `speed` per axis.
    fn start_at(&mut self, position: Vec3, speed: f64) {
        let var = START_STD_M.powi(2);
        self.start_from_fix(position, Matrix3::from_diagonal_element(var), speed);
    }
    /// Starts from a position fix with covariance `position_cov`, velocity 0 with standard
    /// deviation `speed` per axis.
    fn start_from_fix(&mut self, position: Vec3, position_cov: Matrix3<f64>, speed: f64);
    /// Predicts one slot ahead.
    fn predict(&mut self);
    /// Fuses one report unless the gate of `gate_sigma` drops it; whether it was fused.
    fn update(&mut self, active: Vec3, report: &RangeReport, gate_sigma: f64) -> bool;
    /// Closes a slot whose reports were offered to [`Self::update`].
    fn finish_slot(&mut self) {}
    fn position(&self) -> Vec3;
    fn position_covariance(&self) -> Matrix3<f64>;
}

/// The gate, the loss and the reset, and the start: what [`Track`] needs beyond the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gating {
    /// The target's speed (m/s): the velocity's standard deviation per axis at a start.
    pub speed_mps: f64,
    /// Gate on the normalised innovation, in standard deviations.
    pub gate_sigma: f64,
    /// Lost when the position covariance's trace exceeds this (m²).
    pub reset_trace_m2: f64,
    /// Lost after this many consecutive all-gated slots.
    pub reset_gated_slots: usize,
    /// Lost when the slot's own fix is this many standard deviations away (0: off).
    pub fix_gate_sigma: f64,
    pub solve: SolveOptions,
}

/// What a tracking filter did in one slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackStep {
    /// Not yet initialised, or lost with fewer than 3 reports: predicted only.
    Predicted,
    /// (Re-)initialised from the least squares of this slot's reports.
    Initialised,
    /// Predicted and updated with `fused` reports; `gated` were dropped.
    Updated { fused: usize, gated: usize },
}

/// A tracking filter `F` through its slots.
#[derive(Debug, Clone, PartialEq)]
pub struct Track<F> {
    pub(crate) filter: F,
    gating: Gating,
    initialised: bool,
    lost: bool,
    /// Whether a slot has been estimated (the first one needs no prediction).
    started: bool,
    all_gated_run: usize,
    /// Reports dropped by the gate since the start.
    pub gated_total: u64,
    /// Times the target was lost since the start.
    pub resets: u64,
    order: Vec<usize>,
    scratch: Vec<Measurement>,
}

fn usable(r: &RangeReport) -> bool {
    r.position.iter().all(|x| x.is_finite())
        && r.range_m.is_finite()
        && r.sigma_m > 0.0
        && r.sigma_m.is_finite()
}

impl<F: RangeFilter> Track<F> {
    /// `filter` through its slots, its first prediction starting at `initial` (the passive
    /// UAVs' centroid).
    pub fn with_filter(filter: F, gating: Gating, initial: Vec3) -> Self {
        let mut t = Self {
            filter,
            gating,
            initialised: false,
            lost: false,
            started: false,
            all_gated_run: 0,
            gated_total: 0,
            resets: 0,
            order: Vec::new(),
            scratch: Vec::new(),
        };
        t.reset(initial);
        t
    }

    /// Starts a new episode from `initial`.
    pub fn reset(&mut self, initial: Vec3) {
        self.filter.start_at(initial, self.gating.speed_mps);
        self.initialised = false;
        self.lost = false;
        self.started = false;
        self.all_gated_run = 0;
        self.gated_total = 0;
        self.resets = 0;
    }

    pub fn filter(&self) -> &F {
        &self.filter
    }

    pub fn position(&self) -> Vec3 {
        self.filter.position()
    }

    pub fn position_covariance(&self) -> Matrix3<f64> {
        self.filter.position_covariance()
    }

    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    pub fn is_lost(&self) -> bool {
        self.lost
    }

    /// The least squares of `reports` started at `start`: the position and its covariance
    /// `(JᵀWJ)⁻¹` (`START_STD_M²` per axis where the geometry gives none).
    fn fix(
        &mut self,
        active: Vec3,
        reports: &[RangeReport],
        start: Vec3,
    ) -> Option<(Vec3, Matrix3<f64>)> {
        self.scratch.clear();
        self.scratch.extend(reports.iter().map(|r| Measurement {
            position: r.position,
            range_m: r.range_m,
            weight: 1.0 / r.sigma_m.powi(2),
        }));
        let s = solve(active, &self.scratch, start, &self.gating.solve)
            .ok()
            .filter(|s| s.position.iter().all(|x| x.is_finite()))?;
        let u = s.position;
        let g0 = (u - active) / (u - active).norm().max(1e-9);
        let mut info = Matrix3::zeros();
        for m in &self.scratch {
            let row = (u - m.position) / (u - m.position).norm().max(1e-9) + g0;
            info += m.weight * row * row.transpose();
        }
        let pos_cov = info
            .try_inverse()
            .filter(|c| c.iter().all(|x| x.is_finite()) && c.trace() > 0.0)
            .unwrap_or_else(|| Matrix3::identity() * START_STD_M.powi(2));
        Some((u, pos_cov))
    }

    /// This slot's own fix (≥ 3 usable `reports`, the least squares started from their
    /// UAVs' centroid) when it disagrees with the filter by more than `fix_gate_sigma`
    /// standard deviations of their difference; `None` when it agrees, or with the rule off.
    fn disagreeing_fix(
        &mut self,
        active: Vec3,
        reports: &[RangeReport],
    ) -> Option<(Vec3, Matrix3<f64>)> {
        let k = self.gating.fix_gate_sigma;
        let good: Vec<RangeReport> = reports.iter().copied().filter(usable).collect();
        if k <= 0.0 || good.len() < MIN_REPORTS {
            return None;
        }
        let centroid = good.iter().fold(Vec3::zeros(), |a, r| a + r.position) / good.len() as f64;
        let (u, pos_cov) = self.fix(active, &good, centroid)?;
        let delta = u - self.position();
        let inv = (pos_cov + self.position_covariance()).try_inverse()?;
        ((delta.transpose() * inv * delta)[(0, 0)] > k * k).then_some((u, pos_cov))
    }

    /// Re-initialises from the least squares of `reports`, started at the current estimate.
    fn initialise(&mut self, active: Vec3, reports: &[RangeReport]) -> bool {
        let Some((u, pos_cov)) = self.fix(active, reports, self.position()) else {
            return false;
        };
        self.filter
            .start_from_fix(u, pos_cov, self.gating.speed_mps);
        self.initialised = true;
        self.lost = false;
        self.all_gated_run = 0;
        true
    }

    /// Estimates slot t's target position from the reports that arrived.
    pub fn step(&mut self, active: Vec3, reports: &[RangeReport]) -> TrackStep {
        if self.started {
            self.filter.predict();
        }
        self.started = true;
        let mut step = TrackStep::Predicted;
        if self.initialised && !self.lost {
            self.order.clear();
            self.order
                .extend((0..reports.len()).filter(|&i| usable(&reports[i])));
            self.order
                .sort_by(|&a, &b| reports[a].sigma_m.total_cmp(&reports[b].sigma_m));
            let (mut fused, mut gated) = (0, 0);
            for i in 0..self.order.len() {
                let r = &reports[self.order[i]];
                if self.filter.update(active, r, self.gating.gate_sigma) {
                    fused += 1;
                } else {
                    gated += 1;
                }
            }
            self.filter.finish_slot();
            self.gated_total += gated as u64;
            if gated > 0 && fused == 0 {
                self.all_gated_run += 1;
            } else if fused > 0 {
                self.all_gated_run = 0;
            }
            let trace = self.position_covariance().trace();
            if trace > self.gating.reset_trace_m2
                || trace.is_nan()
                || self.all_gated_run >= self.gating.reset_gated_slots
            {
                self.lost = true;
                self.resets += 1;
            } else if let Some((u, pos_cov)) = self.disagreeing_fix(active, reports) {
                // Lost, and started again from the fix that found it so.
                self.resets += 1;
                self.filter
                    .start_from_fix(u, pos_cov, self.gating.speed_mps);
                self.all_gated_run = 0;
                return TrackStep::Initialised;
            }
            step = TrackStep::Updated { fused, gated };
        }
        if (!self.initialised || self.lost)
            && reports.iter().filter(|r| usable(r)).count() >= MIN_REPORTS
        {
            let good: Vec<RangeReport> = reports.iter().copied().filter(usable).collect();
            if self.initialise(active, &good) {
                step = TrackStep::Initialised;
            }
        }
        step
    }
}
