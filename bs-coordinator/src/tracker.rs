//! The tracking BS: an extended Kalman filter over the target's position and velocity.
//!
//! - State `x = [u, v]` (m, m/s), six components.
//! - Motion: constant velocity with white-noise acceleration of standard deviation `q`
//!   per axis (`estimator.process_noise_mps2`), piecewise constant over a slot `Δt`:
//!   `F = [[I, Δt I], [0, I]]`, `Q = q² [[Δt⁴/4 I, Δt³/2 I], [Δt³/2 I, Δt² I]]`. The
//!   dynamics are linear, so only the measurement is linearised; an EKF rather than a
//!   UKF because the bistatic range `‖u−q_0‖ + ‖u−q_k‖` is smooth on the scale of the
//!   position uncertainty (hundreds of metres of range against metres of error, so the
//!   second-order term `σ_u²/d` is a few mm) and the EKF costs a fraction of the sigma-point
//!   filter's 13 evaluations per report.
//! - Measurement: each delivered report `m̂_k = ‖u−q_0‖ + ‖u−q_k‖ + e_k`, `e_k ~ N(0, σ_k²)`,
//!   with `σ_k` the ranging std the passive UAV derived from its own echo SNR and sent in
//!   its report. Reports are fused one at a time (scalar updates, Joseph form), each
//!   relinearised at the state the previous ones left; the smallest σ goes first.
//! - Gating: a report whose normalised innovation `ν²/S` exceeds `gate_sigma²` (χ², 1 dof)
//!   is dropped and counted.
//! - Loss and reset: the target is lost when the trace of the position covariance exceeds
//!   `reset_trace_m2` or after `reset_gated_slots` consecutive slots in which every report
//!   that arrived was gated. A lost target is re-initialised from the least-squares solve at
//!   the next slot with ≥ 3 reports; until then the filter only predicts.
//! - Initialisation: until the first slot with ≥ 3 reports the filter predicts from the
//!   starting guess (the passive UAVs' centroid) with a large covariance; that slot sets the
//!   position to the least-squares solution, its covariance to `(JᵀWJ)⁻¹`, the velocity to 0
//!   with variance `speed²` per axis.

use armarl_protocol::RunConfig;
use armarl_sim_world::Vec3;
use nalgebra::{Matrix3, Matrix6, Vector6};

use crate::least_squares::{MIN_REPORTS, Measurement, RangeReport, SolveOptions, solve};

/// Position standard deviation (m, per axis) of the starting guess.
const START_STD_M: f64 = 500.0;

/// The tracker's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerParams {
    /// Slot length `Δt` (s).
    pub slot_s: f64,
    /// The target's speed (m/s): the initial velocity's standard deviation per axis.
    pub speed_mps: f64,
    /// White-noise acceleration std per axis (m/s²).
    pub process_noise_mps2: f64,
    /// Gate on the normalised innovation, in standard deviations.
    pub gate_sigma: f64,
    /// Lost when the position covariance's trace exceeds this (m²).
    pub reset_trace_m2: f64,
    /// Lost after this many consecutive all-gated slots.
    pub reset_gated_slots: usize,
    pub solve: SolveOptions,
}

impl TrackerParams {
    pub fn from_config(c: &RunConfig) -> Self {
        let e = &c.estimator;
        Self {
            slot_s: c.motion.slot_s,
            speed_mps: c.target.speed_mps,
            process_noise_mps2: e.process_noise_mps2,
            gate_sigma: e.gate_sigma,
            reset_trace_m2: e.reset_trace_m2,
            reset_gated_slots: e.reset_gated_slots,
            solve: SolveOptions::from(e),
        }
    }
}

/// What the tracker did in one slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackStep {
    /// Not yet initialised, or lost with fewer than 3 reports: predicted only.
    Predicted,
    /// (Re-)initialised from the least squares of this slot's reports.
    Initialised,
    /// Predicted and updated with `fused` reports; `gated` were dropped.
    Updated { fused: usize, gated: usize },
}

/// The EKF over `[u, v]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracker {
    params: TrackerParams,
    x: Vector6<f64>,
    p: Matrix6<f64>,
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

impl Tracker {
    /// A tracker whose first prediction starts at `initial` (the passive UAVs' centroid).
    pub fn new(params: TrackerParams, initial: Vec3) -> Self {
        let mut t = Self {
            params,
            x: Vector6::zeros(),
            p: Matrix6::zeros(),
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
        self.x = Vector6::zeros();
        self.x.fixed_rows_mut::<3>(0).copy_from(&initial);
        let vv = self.params.speed_mps.powi(2).max(1e-6);
        self.p = Matrix6::from_diagonal(&Vector6::new(
            START_STD_M.powi(2),
            START_STD_M.powi(2),
            START_STD_M.powi(2),
            vv,
            vv,
            vv,
        ));
        self.initialised = false;
        self.lost = false;
        self.started = false;
        self.all_gated_run = 0;
        self.gated_total = 0;
        self.resets = 0;
    }

    pub fn position(&self) -> Vec3 {
        self.x.fixed_rows::<3>(0).into_owned()
    }

    pub fn velocity(&self) -> Vec3 {
        self.x.fixed_rows::<3>(3).into_owned()
    }

    /// The full state covariance (position first, then velocity).
    pub fn covariance(&self) -> Matrix6<f64> {
        self.p
    }

    pub fn position_covariance(&self) -> Matrix3<f64> {
        self.p.fixed_view::<3, 3>(0, 0).into_owned()
    }

    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    pub fn is_lost(&self) -> bool {
        self.lost
    }

    fn predict(&mut self) {
        let dt = self.params.slot_s;
        let q2 = self.params.process_noise_mps2.powi(2);
        let mut f = Matrix6::identity();
        let mut q = Matrix6::zeros();
        for i in 0..3 {
            f[(i, i + 3)] = dt;
            q[(i, i)] = q2 * dt.powi(4) / 4.0;
            q[(i, i + 3)] = q2 * dt.powi(3) / 2.0;
            q[(i + 3, i)] = q2 * dt.powi(3) / 2.0;
            q[(i + 3, i + 3)] = q2 * dt * dt;
        }
        self.x = f * self.x;
        self.p = f * self.p * f.transpose() + q;
    }

    /// Re-initialises from the least squares of `reports`, started at the current estimate.
    fn initialise(&mut self, active: Vec3, reports: &[RangeReport]) -> bool {
        self.scratch.clear();
        self.scratch.extend(reports.iter().map(|r| Measurement {
            position: r.position,
            range_m: r.range_m,
            weight: 1.0 / r.sigma_m.powi(2),
        }));
        let Some(s) = solve(active, &self.scratch, self.position(), &self.params.solve)
            .ok()
            .filter(|s| s.position.iter().all(|x| x.is_finite()))
        else {
            return false;
        };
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
        let vv = self.params.speed_mps.powi(2).max(1e-6);
        self.x = Vector6::zeros();
        self.x.fixed_rows_mut::<3>(0).copy_from(&u);
        self.p = Matrix6::zeros();
        self.p.fixed_view_mut::<3, 3>(0, 0).copy_from(&pos_cov);
        for i in 3..6 {
            self.p[(i, i)] = vv;
        }
        self.initialised = true;
        self.lost = false;
        self.all_gated_run = 0;
        true
    }

    /// One scalar EKF update; returns false when the report was gated.
    fn update(&mut self, active: Vec3, r: &RangeReport) -> bool {
        let u = self.position();
        let to0 = u - active;
        let tok = u - r.position;
        let (d0, dk) = (to0.norm().max(1e-9), tok.norm().max(1e-9));
        let row = to0 / d0 + tok / dk;
        let h = Vector6::new(row.x, row.y, row.z, 0.0, 0.0, 0.0);
        let ph = self.p * h;
        let var = r.sigma_m * r.sigma_m;
        let s = h.dot(&ph) + var;
        let nu = r.range_m - (d0 + dk);
        let nis = nu * nu / s;
        if nis > self.params.gate_sigma.powi(2) || nis.is_nan() {
            return false;
        }
        let k = ph / s;
        let x = self.x + k * nu;
        let ikh = Matrix6::identity() - k * h.transpose();
        let p = ikh * self.p * ikh.transpose() + k * k.transpose() * var;
        if !(x.iter().chain(p.iter()).all(|v| v.is_finite())) {
            return false;
        }
        (self.x, self.p) = (x, p);
        true
    }

    /// Estimates slot t's target position from the reports that arrived.
    pub fn step(&mut self, active: Vec3, reports: &[RangeReport]) -> TrackStep {
        if self.started {
            self.predict();
        }
        self.started = true;
        let usable = |r: &RangeReport| {
            r.position.iter().all(|x| x.is_finite())
                && r.range_m.is_finite()
                && r.sigma_m > 0.0
                && r.sigma_m.is_finite()
        };
        let mut step = TrackStep::Predicted;
        if self.initialised && !self.lost {
            self.order.clear();
            self.order
                .extend((0..reports.len()).filter(|&i| usable(&reports[i])));
            self.order
                .sort_by(|&a, &b| reports[a].sigma_m.total_cmp(&reports[b].sigma_m));
            let (mut fused, mut gated) = (0, 0);
            for i in 0..self.order.len() {
                if self.update(active, &reports[self.order[i]]) {
                    fused += 1;
                } else {
                    gated += 1;
                }
            }
            self.gated_total += gated as u64;
            if gated > 0 && fused == 0 {
                self.all_gated_run += 1;
            } else if fused > 0 {
                self.all_gated_run = 0;
            }
            let trace = self.position_covariance().trace();
            if trace > self.params.reset_trace_m2
                || trace.is_nan()
                || self.all_gated_run >= self.params.reset_gated_slots
            {
                self.lost = true;
                self.resets += 1;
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
