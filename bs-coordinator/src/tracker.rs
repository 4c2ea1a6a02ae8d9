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
//!   its report. Reports are fused one at a time (scalar updates, Joseph form:
//!   [`crate::range_update`], the IMM's update too), each relinearised at the state the
//!   previous ones left; the smallest σ goes first.
//! - Gating, loss, reset and the start from the least squares are [`crate::track`]'s,
//!   shared with the IMM:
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

use crate::least_squares::{RangeReport, SolveOptions};
use crate::range_update::Innovation;
pub use crate::track::{Gating, TrackStep};
use crate::track::{RangeFilter, Track};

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
    /// Lost when the slot's own fix is this many standard deviations away (0: off).
    pub fix_gate_sigma: f64,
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
            fix_gate_sigma: e.fix_gate_sigma,
            solve: SolveOptions::from(e),
        }
    }

    /// The gate, loss and reset ([`crate::track`]).
    pub fn gating(&self) -> Gating {
        Gating {
            speed_mps: self.speed_mps,
            gate_sigma: self.gate_sigma,
            reset_trace_m2: self.reset_trace_m2,
            reset_gated_slots: self.reset_gated_slots,
            fix_gate_sigma: self.fix_gate_sigma,
            solve: self.solve,
        }
    }
}

/// The constant-velocity EKF over `[u, v]`.
#[derive(Debug, Clone, PartialEq)]
pub struct CvFilter {
    slot_s: f64,
    process_noise_mps2: f64,
    x: Vector6<f64>,
    p: Matrix6<f64>,
}

/// The tracker: the constant-velocity EKF through its slots.
pub type Tracker = Track<CvFilter>;

impl Track<CvFilter> {
    /// A tracker whose first prediction starts at `initial` (the passive UAVs' centroid).
    pub fn new(params: TrackerParams, initial: Vec3) -> Self {
        let filter = CvFilter {
            slot_s: params.slot_s,
            process_noise_mps2: params.process_noise_mps2,
            x: Vector6::zeros(),
            p: Matrix6::zeros(),
        };
        Self::with_filter(filter, params.gating(), initial)
    }

    pub fn velocity(&self) -> Vec3 {
        self.filter.x.fixed_rows::<3>(3).into_owned()
    }

    /// The full state covariance (position first, then velocity).
    pub fn covariance(&self) -> Matrix6<f64> {
        self.filter.p
    }
}

impl RangeFilter for CvFilter {
    fn start_from_fix(&mut self, position: Vec3, position_cov: Matrix3<f64>, speed: f64) {
        let vv = speed.powi(2).max(1e-6);
        self.x = Vector6::zeros();
        self.x.fixed_rows_mut::<3>(0).copy_from(&position);
        self.p = Matrix6::zeros();
        self.p.fixed_view_mut::<3, 3>(0, 0).copy_from(&position_cov);
        for i in 3..6 {
            self.p[(i, i)] = vv;
        }
    }

    fn predict(&mut self) {
        let dt = self.slot_s;
        let q2 = self.process_noise_mps2.powi(2);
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

    fn update(&mut self, active: Vec3, r: &RangeReport, gate_sigma: f64) -> bool {
        let inn = Innovation::of(&self.x, &self.p, active, r);
        !inn.gated(gate_sigma) && inn.apply(&mut self.x, &mut self.p)
    }

    fn position(&self) -> Vec3 {
        self.x.fixed_rows::<3>(0).into_owned()
    }

    fn position_covariance(&self) -> Matrix3<f64> {
        self.p.fixed_view::<3, 3>(0, 0).into_owned()
    }
}
