//! The bistatic-range update both tracking filters make ([`crate::tracker`]'s and each model
//! of [`crate::imm`]'s): one delivered report `m̂_k = ‖u−q_0‖ + ‖u−q_k‖ + e_k`,
//! `e_k ~ N(0, σ_k²)`, fused into a Gaussian state whose first three components are the
//! target's position, as a scalar extended-Kalman update in Joseph form, linearised at the
//! state it is fused into.
//!
//! The update is split in two so that a filter can decide in between: [`Innovation::of`]
//! linearises and gives the innovation `ν` and its variance `S = HPHᵀ + σ²` (the normalised
//! innovation `ν²/S` is what a gate tests, `N(ν; 0, S)` a model's likelihood), and
//! [`Innovation::apply`] fuses it.

use armarl_sim_world::Vec3;
use nalgebra::{SMatrix, SVector};

use crate::least_squares::RangeReport;

/// One report linearised at a state of `N` components (position first).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation<const N: usize> {
    /// The measurement row `∂m/∂x`: `(u−q_0)/d_0 + (u−q_k)/d_k` on the position, 0 elsewhere.
    h: SVector<f64, N>,
    /// `P Hᵀ`.
    ph: SVector<f64, N>,
    /// The innovation's variance `H P Hᵀ + σ²` (m²).
    pub variance: f64,
    /// `ν = m̂ − (‖u−q_0‖ + ‖u−q_k‖)` (m).
    pub nu: f64,
    /// The report's own variance `σ²` (m²).
    noise: f64,
}

impl<const N: usize> Innovation<N> {
    /// The report `r` (made with the active UAV at `active`) at the state `(x, p)`.
    pub fn of(x: &SVector<f64, N>, p: &SMatrix<f64, N, N>, active: Vec3, r: &RangeReport) -> Self {
        let u = Vec3::new(x[0], x[1], x[2]);
        let to0 = u - active;
        let tok = u - r.position;
        let (d0, dk) = (to0.norm().max(1e-9), tok.norm().max(1e-9));
        let row = to0 / d0 + tok / dk;
        let mut h = SVector::<f64, N>::zeros();
        h[0] = row.x;
        h[1] = row.y;
        h[2] = row.z;
        let ph = p * h;
        let noise = r.sigma_m * r.sigma_m;
        Self {
            h,
            ph,
            variance: h.dot(&ph) + noise,
            nu: r.range_m - (d0 + dk),
            noise,
        }
    }

    /// The normalised innovation `ν²/S` (χ² with one degree of freedom when the state's
    /// covariance is right).
    pub fn nis(&self) -> f64 {
        self.nu * self.nu / self.variance
    }

    /// Whether a gate of `gate_sigma` standard deviations drops the report (a NaN is
    /// dropped too).
    pub fn gated(&self, gate_sigma: f64) -> bool {
        let nis = self.nis();
        nis > gate_sigma.powi(2) || nis.is_nan()
    }

    /// `ln N(ν; 0, S)`: the report's log-likelihood under the state it was linearised at.
    pub fn log_likelihood(&self) -> f64 {
        -0.5 * ((std::f64::consts::TAU * self.variance).ln() + self.nis())
    }

    /// Fuses the report into `(x, p)` (Joseph form); false, leaving them as they were, when
    /// the result is not finite.
    pub fn apply(&self, x: &mut SVector<f64, N>, p: &mut SMatrix<f64, N, N>) -> bool {
        let k = self.ph / self.variance;
        let x_new = *x + k * self.nu;
        let ikh = SMatrix::<f64, N, N>::identity() - k * self.h.transpose();
        let p_new = ikh * *p * ikh.transpose() + k * k.transpose() * self.noise;
        if !(x_new.iter().chain(p_new.iter()).all(|v| v.is_finite())) {
            return false;
        }
        (*x, *p) = (x_new, p_new);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix6, Vector6};

    #[test]
    fn a_report_at_the_truth_with_no_noise_pulls_the_estimate_along_its_row_only() {
        let active = Vec3::new(0.0, 0.0, 0.0);
        let q = Vec3::new(100.0, 0.0, 0.0);
        let truth = Vec3::new(50.0, 50.0, 0.0);
        let r = RangeReport {
            position: q,
            range_m: (truth - active).norm() + (truth - q).norm(),
            sigma_m: 1.0,
        };
        // Off by 1 m along y, where the row (0, 2·sin45°, 0) measures it.
        let mut x = Vector6::new(50.0, 49.0, 0.0, 0.0, 0.0, 0.0);
        let mut p = Matrix6::identity() * 100.0;
        let inn = Innovation::of(&x, &p, active, &r);
        assert!(inn.nu > 1.0 && inn.nu < 1.5, "{}", inn.nu);
        // S = HPHᵀ + σ² with |H|² just under 2 here.
        assert!(
            inn.variance > 191.0 && inn.variance < 201.0,
            "{}",
            inn.variance
        );
        assert!(!inn.gated(4.0) && inn.gated(0.01));
        assert!(inn.apply(&mut x, &mut p));
        assert!(
            (x[1] - 50.0).abs() < 0.05 && x[0] == 50.0 && x[3] == 0.0,
            "{x}"
        );
        assert!(p[(1, 1)] < 1.0 && p[(0, 0)] == 100.0);
        let ll = inn.log_likelihood();
        let by_hand = -0.5 * ((std::f64::consts::TAU * inn.variance).ln() + inn.nis());
        assert_eq!(ll, by_hand);
    }
}
