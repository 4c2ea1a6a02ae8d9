//! The interacting-multiple-model tracker (`estimator.method = "imm"`; Blom & Bar-Shalom
//! 1988): a bank of filters over the same state `[u, v, ω]`, one per motion model of
//! [`models`] — nearly constant velocity and the coordinated turn — that exchange their
//! estimates each slot by the models' Markov switching probabilities
//! (`estimator.imm.transition`).
//!
//! One slot, with `p_ij` the switching probabilities and `μ_i` the models' probabilities:
//! 1. mixing: `c_j = Σ_i p_ij μ_i`, `μ_{i|j} = p_ij μ_i / c_j`; model j starts from
//!    `x_0j = Σ_i μ_{i|j} x_i`, `P_0j = Σ_i μ_{i|j} (P_i + (x_i − x_0j)(x_i − x_0j)ᵀ)`;
//! 2. each model predicts from its mixed start;
//! 3. each report goes through every model's bistatic-range update
//!    ([`crate::range_update`], the tracker's), the smallest σ first. The gate is the
//!    tracker's, applied to the bank: a report is dropped when every model's normalised
//!    innovation exceeds `gate_sigma²` — an outlier under every hypothesis; a report one
//!    model explains is evidence for it, so it is fused in all of them and each model's
//!    likelihood `Λ_j` gains `N(ν_j; 0, S_j)`;
//! 4. `μ_j ∝ c_j Λ_j`; the estimate is the mixture's mean `Σ_j μ_j x_j`, its covariance
//!    `Σ_j μ_j (P_j + (x_j − x)(x_j − x)ᵀ)`.
//!
//! Loss, reset and the start from the least squares are the tracker's ([`crate::track`]):
//! at a start every model takes the fix, velocity 0 with the target's speed as its
//! standard deviation per axis, turn rate 0 with `turn_rate_start_dps`, and the models'
//! probabilities `estimator.imm.start`.

pub mod models;

use armarl_protocol::RunConfig;
use armarl_protocol::config::IMM_MODELS;
use armarl_sim_world::Vec3;
use nalgebra::Matrix3;

use crate::least_squares::RangeReport;
use crate::range_update::Innovation;
use crate::track::{RangeFilter, Track};
use crate::tracker::TrackerParams;
use models::{Cov, Model, OMEGA, State};

/// Number of models.
pub const MODELS: usize = IMM_MODELS.len();
/// The coordinated-turn model's index.
pub const TURN: usize = 1;

/// The bank of filters and the models' probabilities.
#[derive(Debug, Clone, PartialEq)]
pub struct ImmFilter {
    models: [Model; MODELS],
    transition: [[f64; MODELS]; MODELS],
    start: [f64; MODELS],
    slot_s: f64,
    /// The turn rate's variance at a start (rad²/s²).
    turn_rate_var: f64,
    x: [State; MODELS],
    p: [Cov; MODELS],
    /// The models' probabilities: predicted after [`RangeFilter::predict`], updated after
    /// [`RangeFilter::finish_slot`].
    mu: [f64; MODELS],
    /// This slot's log-likelihood of each model's fused reports.
    log_likelihood: [f64; MODELS],
    /// The mixture's mean and covariance.
    mean: State,
    cov: Cov,
}

/// The IMM tracker: the bank through its slots.
pub type Imm = Track<ImmFilter>;

impl Track<ImmFilter> {
    /// The IMM of the run `c`, its first prediction starting at `initial`.
    pub fn from_config(c: &RunConfig, initial: Vec3) -> Self {
        let params = TrackerParams::from_config(c);
        let imm = &c.estimator.imm;
        // The config was validated: one row per model, each of one entry per model.
        let matrix =
            |rows: &[Vec<f64>]| std::array::from_fn(|i| std::array::from_fn(|j| rows[i][j]));
        let filter = ImmFilter {
            models: [
                Model::Cv {
                    noise_mps2: imm.cv_noise_mps2,
                },
                Model::Ct {
                    noise_mps2: imm.ct_noise_mps2,
                    turn_noise_radps2: imm.turn_noise_dps2.to_radians(),
                },
            ],
            transition: matrix(&imm.transition),
            start: std::array::from_fn(|j| imm.start[j]),
            slot_s: params.slot_s,
            turn_rate_var: imm.turn_rate_start_dps.to_radians().powi(2),
            x: [State::zeros(); MODELS],
            p: [Cov::zeros(); MODELS],
            mu: [0.0; MODELS],
            log_likelihood: [0.0; MODELS],
            mean: State::zeros(),
            cov: Cov::zeros(),
        };
        Self::with_filter(filter, params.gating(), initial)
    }

    /// The models' probabilities of the last slot, in [`IMM_MODELS`] order.
    pub fn mode_probabilities(&self) -> [f64; MODELS] {
        self.filter.mu
    }

    /// The estimated turn rate (rad/s, counter-clockwise): the mixture's.
    pub fn turn_rate(&self) -> f64 {
        self.filter.mean[OMEGA]
    }
}

impl ImmFilter {
    /// The mixture's mean and covariance from the models' states and probabilities.
    fn combine(&mut self) {
        let mut mean = State::zeros();
        for j in 0..MODELS {
            mean += self.mu[j] * self.x[j];
        }
        let mut cov = Cov::zeros();
        for j in 0..MODELS {
            let d = self.x[j] - mean;
            cov += self.mu[j] * (self.p[j] + d * d.transpose());
        }
        (self.mean, self.cov) = (mean, cov);
    }
}

impl RangeFilter for ImmFilter {
    fn start_from_fix(&mut self, position: Vec3, position_cov: Matrix3<f64>, speed: f64) {
        let vv = speed.powi(2).max(1e-6);
        let mut x = State::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&position);
        let mut p = Cov::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(&position_cov);
        for i in 3..6 {
            p[(i, i)] = vv;
        }
        p[(OMEGA, OMEGA)] = self.turn_rate_var;
        self.x = [x; MODELS];
        self.p = [p; MODELS];
        self.mu = self.start;
        self.log_likelihood = [0.0; MODELS];
        self.combine();
    }

    fn predict(&mut self) {
        let mut c = [0.0; MODELS];
        for j in 0..MODELS {
            c[j] = (0..MODELS)
                .map(|i| self.transition[i][j] * self.mu[i])
                .sum();
        }
        let mut next_x = self.x;
        let mut next_p = self.p;
        for j in 0..MODELS {
            // A model no other can switch into keeps its own estimate.
            let weight = |i: usize| {
                if c[j] > 0.0 {
                    self.transition[i][j] * self.mu[i] / c[j]
                } else if i == j {
                    1.0
                } else {
                    0.0
                }
            };
            let mut x0 = State::zeros();
            for i in 0..MODELS {
                x0 += weight(i) * self.x[i];
            }
            let mut p0 = Cov::zeros();
            for i in 0..MODELS {
                let d = self.x[i] - x0;
                p0 += weight(i) * (self.p[i] + d * d.transpose());
            }
            (next_x[j], next_p[j]) = self.models[j].predict(&x0, &p0, self.slot_s);
        }
        (self.x, self.p) = (next_x, next_p);
        self.mu = c;
        self.log_likelihood = [0.0; MODELS];
        self.combine();
    }

    fn update(&mut self, active: Vec3, r: &RangeReport, gate_sigma: f64) -> bool {
        let innovations: [Innovation<{ models::DIM }>; MODELS] =
            std::array::from_fn(|j| Innovation::of(&self.x[j], &self.p[j], active, r));
        if innovations.iter().all(|inn| inn.gated(gate_sigma)) {
            return false;
        }
        let mut fused = false;
        for j in 0..MODELS {
            let ll = innovations[j].log_likelihood();
            if ll.is_finite() && innovations[j].apply(&mut self.x[j], &mut self.p[j]) {
                self.log_likelihood[j] += ll;
                fused = true;
            } else {
                // A model whose update failed cannot explain the report.
                self.log_likelihood[j] = f64::NEG_INFINITY;
            }
        }
        fused
    }

    fn finish_slot(&mut self) {
        let best = self
            .log_likelihood
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        if best.is_finite() {
            let mut mu = [0.0; MODELS];
            for j in 0..MODELS {
                mu[j] = self.mu[j] * (self.log_likelihood[j] - best).exp();
            }
            let total: f64 = mu.iter().sum();
            if total > 0.0 && total.is_finite() {
                self.mu = mu.map(|m| m / total);
            }
        }
        self.log_likelihood = [0.0; MODELS];
        self.combine();
    }

    fn position(&self) -> Vec3 {
        self.mean.fixed_rows::<3>(0).into_owned()
    }

    fn position_covariance(&self) -> Matrix3<f64> {
        self.cov.fixed_view::<3, 3>(0, 0).into_owned()
    }
}
