//! The BS's least squares (§II-C, "TDOA method"): weighted Gauss–Newton with
//! Levenberg–Marquardt damping on `min_u Σ_k w_k (‖q_0−u‖ + ‖u−q_k‖ − m̂_k)²`, Jacobian rows
//! `(u−q_k)/d_k + (u−q_0)/d_0`, and the reports it solves from. Both of the BS's estimators
//! ([`crate::positioning`]'s per-slot solve and [`crate::tracker`]'s filter) start from it.

use armarl_protocol::config::Estimator;
use armarl_sim_world::Vec3;
use nalgebra::{Matrix3, Vector3};

/// Reports needed to position (three unknowns).
pub const MIN_REPORTS: usize = 3;

/// One delivered report as the BS receives it: where its UAV was, the bistatic range it
/// measured, and the ranging standard deviation the UAV derived from its own echo SNR
/// (`σ_k` of the sensing model: a passive UAV knows the SNR of the echo it received).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeReport {
    pub position: Vec3,
    pub range_m: f64,
    pub sigma_m: f64,
}

/// One report in the solver: where its UAV was, the range it measured, and its weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub position: Vec3,
    /// Bistatic range active → target → this UAV (m).
    pub range_m: f64,
    /// `w_k`, usually `1/σ̂_k²`.
    pub weight: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    pub max_iterations: usize,
    pub tolerance_m: f64,
}

impl From<&Estimator> for SolveOptions {
    fn from(e: &Estimator) -> Self {
        Self {
            max_iterations: e.max_iterations,
            tolerance_m: e.tolerance_m,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution {
    pub position: Vec3,
    pub iterations: usize,
    /// Whether the last step moved less than the tolerance.
    pub converged: bool,
    /// Weighted squared residual at the solution.
    pub cost: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    #[error("{got} report(s) arrived; positioning needs at least {MIN_REPORTS}")]
    TooFewReports { got: usize },
    #[error("report {index} is not finite or has a non-positive weight: {measurement:?}")]
    BadMeasurement {
        index: usize,
        measurement: Measurement,
    },
    #[error("the start point or the active UAV's position is not finite")]
    BadStart,
}

/// Residuals and normal equations at `u`: returns (cost, JᵀWJ, JᵀWr).
fn normal_equations(
    active: Vec3,
    meas: &[Measurement],
    u: Vec3,
) -> (f64, Matrix3<f64>, Vector3<f64>) {
    // A point exactly on a UAV has no direction; nudge the distance away from zero.
    const EPS: f64 = 1e-9;
    let to_active = u - active;
    let d0 = to_active.norm().max(EPS);
    let g0 = to_active / d0;
    let mut jtj = Matrix3::zeros();
    let mut jtr = Vector3::zeros();
    let mut cost = 0.0;
    for m in meas {
        let to_k = u - m.position;
        let dk = to_k.norm().max(EPS);
        let row = to_k / dk + g0;
        let r = d0 + dk - m.range_m;
        cost += m.weight * r * r;
        jtj += m.weight * row * row.transpose();
        jtr += m.weight * r * row;
    }
    (cost, jtj, jtr)
}

fn cost_at(active: Vec3, meas: &[Measurement], u: Vec3) -> f64 {
    let d0 = (u - active).norm();
    meas.iter()
        .map(|m| {
            let r = d0 + (u - m.position).norm() - m.range_m;
            m.weight * r * r
        })
        .sum()
}

/// Weighted Gauss–Newton / Levenberg–Marquardt from `start`.
pub fn solve(
    active: Vec3,
    meas: &[Measurement],
    start: Vec3,
    opts: &SolveOptions,
) -> Result<Solution, SolveError> {
    if meas.len() < MIN_REPORTS {
        return Err(SolveError::TooFewReports { got: meas.len() });
    }
    for (index, m) in meas.iter().enumerate() {
        let finite = m.position.iter().all(|x| x.is_finite()) && m.range_m.is_finite();
        if !(finite && m.weight > 0.0 && m.weight.is_finite()) {
            return Err(SolveError::BadMeasurement {
                index,
                measurement: *m,
            });
        }
    }
    if !start.iter().chain(active.iter()).all(|x| x.is_finite()) {
        return Err(SolveError::BadStart);
    }
    // Scale-free damping: weights may be of any magnitude.
    let mut lambda = 1e-6;
    let mut u = start;
    let (mut cost, mut jtj, mut jtr) = normal_equations(active, meas, u);
    let mut converged = false;
    let mut iterations = 0;
    while iterations < opts.max_iterations {
        iterations += 1;
        let mut accepted = None;
        while lambda < 1e12 {
            let mut a = jtj;
            for i in 0..3 {
                a[(i, i)] += lambda * jtj[(i, i)].max(1e-12 * jtj.trace().max(1e-300));
            }
            if let Some(chol) = a.cholesky() {
                let step = -chol.solve(&jtr);
                let candidate = u + step;
                let c = cost_at(active, meas, candidate);
                if c <= cost {
                    accepted = Some((candidate, step.norm(), c));
                    break;
                }
            }
            lambda *= 10.0;
        }
        let Some((next, step, _)) = accepted else {
            // No damping finds a descent: u is a minimum to machine precision.
            converged = true;
            break;
        };
        u = next;
        (cost, jtj, jtr) = normal_equations(active, meas, u);
        lambda = (lambda * 0.1).max(1e-9);
        if step < opts.tolerance_m {
            converged = true;
            break;
        }
    }
    Ok(Solution {
        position: u,
        iterations,
        converged,
        cost,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use armarl_protocol::RunConfig;
    use armarl_sim_world::geometry::gdop_trace;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    pub(crate) fn initial_geometry() -> (Vec3, Vec<Vec3>, Vec3) {
        let g = RunConfig::default_preset().geometry;
        (
            Vec3::from(g.active_start),
            g.passive_start.iter().map(|p| Vec3::from(*p)).collect(),
            Vec3::from(g.target_start),
        )
    }

    pub(crate) fn opts() -> SolveOptions {
        SolveOptions::from(&RunConfig::default_preset().estimator)
    }

    fn exact(active: Vec3, passives: &[Vec3], target: Vec3) -> Vec<Measurement> {
        let d0 = (active - target).norm();
        passives
            .iter()
            .map(|q| Measurement {
                position: *q,
                range_m: d0 + (target - q).norm(),
                weight: 1.0,
            })
            .collect()
    }

    #[test]
    fn zero_noise_returns_the_truth_from_50_m_away() {
        let (active, passives, target) = initial_geometry();
        let meas = exact(active, &passives, target);
        for dir in [
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, -1.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 1.0, -1.0).normalize(),
        ] {
            let s = solve(active, &meas, target + 50.0 * dir, &opts()).unwrap();
            assert!(
                (s.position - target).norm() < 1e-6,
                "{dir:?}: {:?}",
                s.position
            );
            assert!(s.converged);
        }
    }

    #[test]
    fn three_reports_determine_the_position() {
        let (active, passives, target) = initial_geometry();
        let meas = exact(active, &passives[..3], target);
        let s = solve(
            active,
            &meas,
            target + Vec3::new(20.0, -20.0, 10.0),
            &opts(),
        )
        .unwrap();
        assert!((s.position - target).norm() < 1e-6);
    }

    #[test]
    fn monte_carlo_mse_matches_theorem_1() {
        // σ = 3 m on all four reports, started at the truth: the LS MSE is σ²·Tr((WᵀW)^{-1}).
        let (active, passives, target) = initial_geometry();
        let gdop = gdop_trace(active, &passives, target).unwrap();
        let predicted = 9.0 * gdop;
        let clean = exact(active, &passives, target);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let trials = 20_000;
        let mut sum = 0.0;
        let mut noisy = clean.clone();
        for _ in 0..trials {
            for (n, c) in noisy.iter_mut().zip(&clean) {
                let z: f64 = StandardNormal.sample(&mut rng);
                n.range_m = c.range_m + 3.0 * z;
            }
            let s = solve(active, &noisy, target, &opts()).unwrap();
            sum += (s.position - target).norm_squared();
        }
        let mse = sum / trials as f64;
        assert!(
            (mse / predicted - 1.0).abs() < 0.05,
            "MC MSE {mse} vs σ²·GDOP {predicted}"
        );
    }

    #[test]
    fn too_few_or_bad_reports_are_refused() {
        let (active, passives, target) = initial_geometry();
        let meas = exact(active, &passives, target);
        assert_eq!(
            solve(active, &meas[..2], target, &opts()),
            Err(SolveError::TooFewReports { got: 2 })
        );
        let mut bad = meas.clone();
        bad[1].range_m = f64::NAN;
        assert!(matches!(
            solve(active, &bad, target, &opts()),
            Err(SolveError::BadMeasurement { index: 1, .. })
        ));
        let mut bad = meas;
        bad[2].weight = 0.0;
        assert!(solve(active, &bad, target, &opts()).is_err());
    }
}
