//! Target positioning at the BS (§II-C, "TDOA method") and the error analysis of §IV.
//!
//! - [`solve`]: weighted Gauss–Newton with Levenberg–Marquardt damping on
//!   `min_u Σ_k w_k (‖q_0−u‖ + ‖u−q_k‖ − m̂_k)²`, Jacobian rows `(u−q_k)/d_k + (u−q_0)/d_0`
//!   ([`crate::least_squares`], re-exported here with its reports and options).
//! - [`Positioner`]: the BS's per-slot estimator: solves from the previous estimate with
//!   weights `1/σ̂_k²` from its own ranging model, and predicts at constant velocity when
//!   fewer than 3 reports arrived.
//! - [`PositionEstimator`]: the run's estimator, that least squares, the tracking filter of
//!   [`crate::tracker`] or the interacting multiple models of [`crate::imm`], chosen by
//!   `estimator.method`.
//! - [`gdop_trace`], [`theorem1_error`], [`prop1_min_error`]: Theorem 1 and Proposition 1.

use armarl_protocol::config::EstimatorMethod;
use armarl_sim_world::Vec3;
use armarl_sim_world::sensing::SensingModel;

use crate::imm::{Imm, TURN};
pub use crate::least_squares::{
    MIN_REPORTS, Measurement, RangeReport, Solution, SolveError, SolveOptions, solve,
};
use crate::track::TrackStep;
use crate::tracker::{Tracker, TrackerParams};

/// How an estimate was made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Solved from the delivered reports.
    Solved { reports: usize, iterations: usize },
    /// Predicted at constant velocity: too few reports arrived (or they could not be used).
    Extrapolated { reports: usize },
    /// The tracker (re-)initialised from the least squares of this slot's reports.
    Initialised { reports: usize },
    /// The tracker predicted and fused `fused` reports; its gate dropped `gated`.
    Tracked { fused: usize, gated: usize },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub position: Vec3,
    pub method: Method,
}

/// The BS's estimator over an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Positioner {
    sensing: SensingModel,
    options: SolveOptions,
    previous: Vec3,
    before_previous: Vec3,
    scratch: Vec<Measurement>,
}

impl Positioner {
    /// A positioner whose first estimate starts at `initial` (the passive UAVs' centroid).
    pub fn new(sensing: SensingModel, options: SolveOptions, initial: Vec3) -> Self {
        Self {
            sensing,
            options,
            previous: initial,
            before_previous: initial,
            scratch: Vec::new(),
        }
    }

    /// Starts a new episode from `initial`.
    pub fn reset(&mut self, initial: Vec3) {
        self.previous = initial;
        self.before_previous = initial;
    }

    /// The last estimate (the start point before the first one).
    pub fn previous(&self) -> Vec3 {
        self.previous
    }

    /// Estimates `û_t` from the reports that arrived this slot. The least squares weighs
    /// each by `1/σ̂_k²` from the BS's own ranging model at the previous estimate (MODEL.md),
    /// not by the σ the UAV reported.
    pub fn estimate(&mut self, active: Vec3, reports: &[RangeReport]) -> Estimate {
        let prior = self.previous;
        let d0 = (active - prior).norm();
        self.scratch.clear();
        for r in reports {
            let sigma = self.sensing.sigma(d0, (prior - r.position).norm());
            self.scratch.push(Measurement {
                position: r.position,
                range_m: r.range_m,
                weight: 1.0 / (sigma * sigma),
            });
        }
        let reports = self.scratch.len();
        let solved = if reports >= MIN_REPORTS {
            solve(active, &self.scratch, prior, &self.options)
                .ok()
                .filter(|s| s.position.iter().all(|x| x.is_finite()))
        } else {
            None
        };
        let estimate = match solved {
            Some(s) => Estimate {
                position: s.position,
                method: Method::Solved {
                    reports,
                    iterations: s.iterations,
                },
            },
            None => Estimate {
                position: prior + (prior - self.before_previous),
                method: Method::Extrapolated { reports },
            },
        };
        self.before_previous = prior;
        self.previous = estimate.position;
        estimate
    }
}

/// The BS's estimator of the run's `estimator.method`: the per-slot least squares with its
/// constant-velocity fallback, the tracking filter, or the IMM.
#[derive(Debug, Clone, PartialEq)]
pub enum PositionEstimator {
    Ls(Positioner),
    Tracker(Box<Tracker>),
    Imm(Box<Imm>),
}

impl PositionEstimator {
    /// The run's estimator, its first estimate starting at `initial`.
    pub fn new(c: &armarl_protocol::RunConfig, initial: Vec3) -> Self {
        match c.estimator.method {
            EstimatorMethod::Ls => Self::Ls(Positioner::new(
                SensingModel::new(&c.sensing),
                SolveOptions::from(&c.estimator),
                initial,
            )),
            EstimatorMethod::Tracker => Self::Tracker(Box::new(Tracker::new(
                TrackerParams::from_config(c),
                initial,
            ))),
            EstimatorMethod::Imm => Self::Imm(Box::new(Imm::from_config(c, initial))),
        }
    }

    /// The IMM's probability of its coordinated-turn model after the last slot; `None` for
    /// the other estimators.
    pub fn turn_probability(&self) -> Option<f64> {
        match self {
            Self::Imm(t) => Some(t.mode_probabilities()[TURN]),
            Self::Ls(_) | Self::Tracker(_) => None,
        }
    }

    /// Starts a new episode from `initial`.
    pub fn reset(&mut self, initial: Vec3) {
        match self {
            Self::Ls(p) => p.reset(initial),
            Self::Tracker(t) => t.reset(initial),
            Self::Imm(t) => t.reset(initial),
        }
    }

    /// The last estimate (the start point before the first one).
    pub fn previous(&self) -> Vec3 {
        match self {
            Self::Ls(p) => p.previous(),
            Self::Tracker(t) => t.position(),
            Self::Imm(t) => t.position(),
        }
    }

    /// Estimates `û_t` from the reports that arrived this slot.
    pub fn estimate(&mut self, active: Vec3, reports: &[RangeReport]) -> Estimate {
        match self {
            Self::Ls(p) => p.estimate(active, reports),
            Self::Tracker(t) => {
                let step = t.step(active, reports);
                tracked(step, reports.len(), t.position())
            }
            Self::Imm(t) => {
                let step = t.step(active, reports);
                tracked(step, reports.len(), t.position())
            }
        }
    }
}

/// A tracking filter's estimate of a slot with `reports` reports.
fn tracked(step: TrackStep, reports: usize, position: Vec3) -> Estimate {
    let method = match step {
        TrackStep::Predicted => Method::Extrapolated { reports },
        TrackStep::Initialised => Method::Initialised { reports },
        TrackStep::Updated { fused, gated } => Method::Tracked { fused, gated },
    };
    Estimate { position, method }
}

pub use armarl_sim_world::geometry::gdop_trace;

/// Theorem 1: `ξ = √(σ² Tr((WᵀW)^{-1}))` for equal ranging errors σ.
pub fn theorem1_error(sigma: f64, gdop_trace: f64) -> f64 {
    (sigma * sigma * gdop_trace).sqrt()
}

/// The floor line of the error plots (MODEL.md): Theorem 1's MSE `σ² Tr((WᵀW)⁻¹)` (m²) at
/// the geometry Prop. 1 favours — every passive UAV at `L_min` from the target (at its start
/// point, the active UAV at its own), spread for the smallest GDOP — with the simulation's
/// own ranging model, which gives every passive UAV there the same `σ`. The GDOP depends
/// only on the directions; the best spread is found by a seeded random search (pairwise
/// spacing at least `L_min`, i.e. 60° apart) refined by shrinking perturbations.
pub fn floor_mse(c: &armarl_protocol::RunConfig) -> Option<f64> {
    use rand::{Rng, SeedableRng};
    let g = &c.geometry;
    let target = Vec3::from(g.target_start);
    let active = Vec3::from(g.active_start);
    let l = c.constraints.l_min_m;
    let n = g.passive_start.len();
    let sigma = SensingModel::new(&c.sensing).sigma((target - active).norm(), l);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x0F1_0012);
    let unit = |rng: &mut rand_chacha::ChaCha8Rng| loop {
        let v = Vec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let r = v.norm();
        if r > 1e-3 && r <= 1.0 {
            return v / r;
        }
    };
    let spread_ok = |d: &[Vec3]| {
        d.iter()
            .enumerate()
            .all(|(i, a)| d[i + 1..].iter().all(|b| (a - b).norm() >= 1.0 - 1e-9))
    };
    let gdop = |d: &[Vec3]| {
        let passives: Vec<Vec3> = d.iter().map(|u| target + u * l).collect();
        gdop_trace(active, &passives, target).filter(|x| x.is_finite())
    };
    let mut best: Option<(f64, Vec<Vec3>)> = None;
    for _ in 0..4000 {
        let d: Vec<Vec3> = (0..n).map(|_| unit(&mut rng)).collect();
        if !spread_ok(&d) {
            continue;
        }
        if let Some(x) = gdop(&d)
            && best.as_ref().is_none_or(|b| x < b.0)
        {
            best = Some((x, d));
        }
    }
    let (mut value, mut dirs) = best?;
    let mut step = 0.2;
    for _ in 0..3000 {
        let k = rng.random_range(0..n);
        let mut trial = dirs.clone();
        let v = trial[k] + unit(&mut rng) * step;
        trial[k] = v / v.norm();
        if spread_ok(&trial)
            && let Some(x) = gdop(&trial)
            && x < value
        {
            value = x;
            dirs = trial;
        } else {
            step = (step * 0.998).max(1e-4);
        }
    }
    Some(sigma * sigma * value)
}

/// Proposition 1: `ξ_min = 3 d_0 L_min ρ / (2(α_0 β √p_0 + Bρ))`, in the paper's constants
/// (ρ the noise amplitude, β the reflection amplitude, B the constant of `e = Bσ`).
pub fn prop1_min_error(
    d0: f64,
    l_min: f64,
    rho: f64,
    alpha0: f64,
    beta: f64,
    p0: f64,
    b: f64,
) -> f64 {
    3.0 * d0 * l_min * rho / (2.0 * (alpha0 * beta * p0.sqrt() + b * rho))
}

#[cfg(test)]
mod tests {

    #[test]
    fn the_floor_is_below_theorem_1_at_the_start_and_grows_with_the_ranging_noise() {
        let c = RunConfig::default_preset();
        let floor = floor_mse(&c).expect("a floor");
        let g = &c.geometry;
        let (t, a) = (Vec3::from(g.target_start), Vec3::from(g.active_start));
        let passives: Vec<Vec3> = g.passive_start.iter().map(|p| Vec3::from(*p)).collect();
        let model = SensingModel::new(&c.sensing);
        let worst_sigma = passives
            .iter()
            .map(|p| model.sigma((t - a).norm(), (t - p).norm()))
            .fold(0.0, f64::max);
        let start = worst_sigma.powi(2) * gdop_trace(a, &passives, t).unwrap();
        assert!(
            floor > 0.0 && floor < start,
            "floor {floor} vs start {start}"
        );
        // Weaker sensing raises it.
        let mut weak = c.clone();
        weak.sensing.active_power_w /= 100.0;
        assert!(floor_mse(&weak).unwrap() > floor);
        assert_eq!(floor_mse(&c), Some(floor), "seeded: the same every time");
    }

    use super::*;
    use crate::least_squares::tests::{initial_geometry, opts};
    use armarl_protocol::RunConfig;

    #[test]
    fn gdop_of_the_initial_geometry() {
        // MODEL.md: Tr((WᵀW)^{-1}) ≈ 2.852 at the initial geometry.
        let (active, passives, target) = initial_geometry();
        let t = gdop_trace(active, &passives, target).unwrap();
        assert!((t - 2.852).abs() < 5e-3, "{t}");
        assert!((theorem1_error(3.0, t) - (9.0 * t).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn gdop_hand_value_on_a_symmetric_geometry() {
        // Active far along +z (g0 ≈ (0,0,-1) seen from the target... here exactly below),
        // passives on the ±x, ±y axes at the target's height: rows e_x+g0, −e_x+g0, e_y+g0,
        // −e_y+g0 with g0 = (0,0,1). WᵀW = diag(2, 2, 4) → trace of inverse = 1/2+1/2+1/4.
        let target = Vec3::new(0.0, 0.0, 0.0);
        let active = Vec3::new(0.0, 0.0, -100.0);
        let passives = [
            Vec3::new(10.0, 0.0, 0.0),
            Vec3::new(-10.0, 0.0, 0.0),
            Vec3::new(0.0, 10.0, 0.0),
            Vec3::new(0.0, -10.0, 0.0),
        ];
        // Rows: (u−q_k)/d_k = −e_x, e_x, −e_y, e_y; (u−q_0)/d_0 = +e_z.
        let t = gdop_trace(active, &passives, target).unwrap();
        assert!((t - 1.25).abs() < 1e-12, "{t}");
    }

    #[test]
    fn degenerate_geometry_has_no_gdop() {
        let target = Vec3::new(0.0, 0.0, 0.0);
        let passives = [Vec3::new(10.0, 0.0, 0.0); 4];
        assert_eq!(
            gdop_trace(Vec3::new(-10.0, 0.0, 0.0), &passives, target),
            None
        );
    }

    #[test]
    fn prop1_closed_form() {
        // 3·d0·L·ρ / (2(α0 β √p0 + Bρ)) with d0 = 400, L = 20, ρ = 1e-6, α0 = 1e-4, β = 7,
        // p0 = 4, B = 1: numerator 3·400·20·1e-6 = 0.024; denominator 2(1e-4·7·2 + 1e-6)
        // = 2·0.001401 = 0.002802 → 8.565_31.
        let x = prop1_min_error(400.0, 20.0, 1e-6, 1e-4, 7.0, 4.0, 1.0);
        assert!((x - 0.024 / 0.002802).abs() < 1e-9, "{x}");
        // Doubling the transmit power's root (p0 ×4) nearly halves the floor when Bρ is small.
        let y = prop1_min_error(400.0, 20.0, 1e-6, 1e-4, 7.0, 16.0, 0.0);
        let z = prop1_min_error(400.0, 20.0, 1e-6, 1e-4, 7.0, 4.0, 0.0);
        assert!((z / y - 2.0).abs() < 1e-12);
    }

    #[test]
    fn positioner_extrapolates_at_constant_velocity_below_three_reports() {
        let (active, passives, target) = initial_geometry();
        let c = RunConfig::default_preset();
        let mut p = Positioner::new(
            SensingModel::new(&c.sensing),
            opts(),
            target + Vec3::new(30.0, 0.0, 0.0),
        );
        let reports = |u: Vec3| {
            passives
                .iter()
                .map(move |q| RangeReport {
                    position: *q,
                    range_m: (active - u).norm() + (u - q).norm(),
                    sigma_m: 1.0,
                })
                .collect::<Vec<_>>()
        };
        let e1 = p.estimate(active, &reports(target));
        assert!(matches!(e1.method, Method::Solved { reports: 4, .. }));
        assert!((e1.position - target).norm() < 1e-6);
        let moved = target + Vec3::new(5.0, 0.0, 0.0);
        let e2 = p.estimate(active, &reports(moved));
        assert!((e2.position - moved).norm() < 1e-6);
        // Two reports: û = û_{t−1} + (û_{t−1} − û_{t−2}) = moved + (5, 0, 0).
        let e3 = p.estimate(active, &reports(moved)[..2]);
        assert_eq!(e3.method, Method::Extrapolated { reports: 2 });
        assert!((e3.position - (moved + Vec3::new(5.0, 0.0, 0.0))).norm() < 1e-6);
        // No report at the very start: the start point stays.
        p.reset(target);
        let e = p.estimate(active, &[]);
        assert_eq!(e.position, target);
    }
}
