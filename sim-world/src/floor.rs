//! The floor of the BS's estimator: the posterior (Bayesian) Cramér–Rao bound of the
//! target's position at each slot, given the reports delivered up to and including it
//! (docs/floor.md derives it).
//!
//! The state is `x_t = [u_t, v_t]`: the position and the velocity of the step that brought
//! the target there (`v_0` its starting velocity). The world's motion law moves it exactly
//! linearly: `v_{t+1} = R_t v_t`, `u_{t+1} = u_t + Δt v_{t+1}`, `R_t` the rotation about the
//! vertical by the heading change of the step — the shape's turn and, with uncertainty, the
//! random turn the target took. So `F_t = [[I, Δt R_t], [0, R_t]]` and the motion has no
//! noise (`Q = 0`). The prior is the estimators' start — position at their starting guess
//! (the passive UAVs' centroid), velocity 0 — with the spread the world's start has about
//! it, isotropic ([`PositionFloor::for_start`]).
//!
//! Tichavský, Muravchik & Nehorai (1998)'s recursion for `x_{t+1} = F_t x_t + w_t`,
//! `w_t ~ N(0, Q)`, with the delivered reports' Fisher information `J_z` is
//! `J_{t+1} = D22 − D21 (J_t + D11)⁻¹ D12`, `D11 = FᵀQ⁻¹F`, `D12 = D21ᵀ = −FᵀQ⁻¹`,
//! `D22 = Q⁻¹ + J_z(t+1)`; by the matrix inversion lemma it is
//! `J_{t+1} = (Q + F J_t⁻¹ Fᵀ)⁻¹ + J_z(t+1)`, which stays defined at `Q = 0`. It is kept
//! here as the covariance bound `P_t = J_t⁻¹`: `P⁻ = F P Fᵀ + Q`, then each delivered report
//! adds `h hᵀ/σ²` to the information (Sherman–Morrison on `P`), `h` the bistatic-range
//! Jacobian at the true position and `σ` the report's ranging standard deviation. The floor
//! of slot t is `Tr` of `P_t`'s position block (m²).

use nalgebra::{Matrix3, Matrix6, Vector6};

use crate::Vec3;
use crate::geometry::jacobian_row;

/// One episode's bound, slot by slot.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionFloor {
    slot_s: f64,
    /// `P_t = J_t⁻¹` over `[u, v]`.
    p: Matrix6<f64>,
    /// The velocity of the target's last step (m/s).
    velocity: Vec3,
}

impl PositionFloor {
    /// The prior of an episode that the estimators start at `guess` with velocity 0, whose
    /// target starts at `start` with `start_velocity` at `speed_mps`: isotropic, with the
    /// mean square the world's start has about the estimators' — position variance
    /// `‖start − guess‖²/3` per axis, velocity `speed²/3` per axis (each at least 1e-6).
    /// The estimators' own prior is wider (`START_STD_M` = 500 m and the speed per axis);
    /// docs/floor.md measures why the floor does not take it.
    pub fn for_start(
        slot_s: f64,
        guess: Vec3,
        start: Vec3,
        speed_mps: f64,
        start_velocity: Vec3,
    ) -> Self {
        let position_std_m = ((start - guess).norm_squared() / 3.0).sqrt();
        Self::new(
            slot_s,
            position_std_m,
            speed_mps / 3f64.sqrt(),
            start_velocity,
        )
    }

    /// The prior of an episode whose target starts with `start_velocity` (m/s): position
    /// `position_std_m` per axis, velocity `velocity_std_mps` per axis (each variance at
    /// least 1e-6).
    pub fn new(
        slot_s: f64,
        position_std_m: f64,
        velocity_std_mps: f64,
        start_velocity: Vec3,
    ) -> Self {
        let (pp, vv) = (
            position_std_m.powi(2).max(1e-6),
            velocity_std_mps.powi(2).max(1e-6),
        );
        Self {
            slot_s,
            p: Matrix6::from_diagonal(&Vector6::new(pp, pp, pp, vv, vv, vv)),
            velocity: start_velocity,
        }
    }

    /// The bound's covariance over `[u, v]`.
    pub fn covariance(&self) -> &Matrix6<f64> {
        &self.p
    }

    /// The slot's delivered reports `(position, σ)`, made with the active UAV at `active`
    /// of a target at `truth`: their information is added, and the slot's floor returned
    /// (m²). A report with a σ that is not positive and finite adds nothing.
    pub fn measure(
        &mut self,
        active: Vec3,
        delivered: impl IntoIterator<Item = (Vec3, f64)>,
        truth: Vec3,
    ) -> f64 {
        for (q, sigma) in delivered {
            if !(sigma > 0.0 && sigma.is_finite()) {
                continue;
            }
            let row = jacobian_row(active, q, truth);
            let h = Vector6::new(row.x, row.y, row.z, 0.0, 0.0, 0.0);
            let ph = self.p * h;
            let s = h.dot(&ph) + sigma * sigma;
            let next = self.p - ph * ph.transpose() / s;
            if next.iter().all(|x| x.is_finite()) {
                self.p = (next + next.transpose()) * 0.5;
            }
        }
        self.position_bound()
    }

    /// `Tr` of the position block (m²).
    pub fn position_bound(&self) -> f64 {
        self.p.fixed_view::<3, 3>(0, 0).trace()
    }

    /// The target stepped from `from` to `to`: the bound is carried one slot ahead by the
    /// step's motion (the heading change from the previous step, about the vertical).
    pub fn moved(&mut self, from: Vec3, to: Vec3) {
        let v = (to - from) / self.slot_s;
        let turn = heading_change(self.velocity, v);
        let (s, c) = turn.sin_cos();
        let r = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        let f = transition(&r, self.slot_s);
        self.p = f * self.p * f.transpose();
        self.velocity = v;
    }
}

/// `F = [[I, Δt R], [0, R]]`.
pub fn transition(r: &Matrix3<f64>, slot_s: f64) -> Matrix6<f64> {
    let mut f = Matrix6::identity();
    f.fixed_view_mut::<3, 3>(0, 3).copy_from(&(r * slot_s));
    f.fixed_view_mut::<3, 3>(3, 3).copy_from(r);
    f
}

/// The horizontal heading change from velocity `a` to `b` (rad, counter-clockwise); 0 when
/// either has no horizontal part.
fn heading_change(a: Vec3, b: Vec3) -> f64 {
    let cross = a.x * b.y - a.y * b.x;
    let dot = a.x * b.x + a.y * b.y;
    if a.xy().norm() < 1e-12 || b.xy().norm() < 1e-12 {
        0.0
    } else {
        cross.atan2(dot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::predicted_mse;

    fn geometry() -> (Vec3, Vec<Vec3>, Vec3) {
        let active = Vec3::new(300.0, 300.0, 300.0);
        let passives = vec![
            Vec3::new(237.0, 890.0, 744.0),
            Vec3::new(310.0, 743.0, 891.0),
            Vec3::new(832.0, 497.0, 328.0),
            Vec3::new(548.0, 647.0, 400.0),
        ];
        (active, passives, Vec3::new(500.0, 600.0, 500.0))
    }

    #[test]
    fn the_recursion_equals_tichavskys_form_with_process_noise() {
        // J_{t+1} = D22 − D21 (J_t + D11)⁻¹ D12 for x' = F x + w, w ~ N(0, Q), against
        // P' = F P Fᵀ + Q and the reports' information added, on a turning step.
        let (active, passives, truth) = geometry();
        let mut floor = PositionFloor::new(1.0, 500.0, 5.0, Vec3::new(5.0, 0.0, 0.0));
        floor.measure(active, passives.iter().map(|q| (*q, 2.0)), truth);
        let j = floor.p.try_inverse().unwrap();
        let turn = 0.3f64;
        let r = Matrix3::new(
            turn.cos(),
            -turn.sin(),
            0.0,
            turn.sin(),
            turn.cos(),
            0.0,
            0.0,
            0.0,
            1.0,
        );
        let f = transition(&r, 1.0);
        let q = Matrix6::from_diagonal(&Vector6::new(0.3, 0.3, 0.3, 0.5, 0.5, 0.5));
        let qi = q.try_inverse().unwrap();
        let next = truth + Vec3::new(5.0 * turn.cos(), 5.0 * turn.sin(), 0.0);
        let mut jz = Matrix6::zeros();
        for q in &passives {
            let h = jacobian_row(active, *q, next);
            let h = Vector6::new(h.x, h.y, h.z, 0.0, 0.0, 0.0);
            jz += h * h.transpose() / 4.0;
        }
        let (d11, d12, d22) = (f.transpose() * qi * f, -f.transpose() * qi, qi + jz);
        let tichavsky = d22 - d12.transpose() * (j + d11).try_inverse().unwrap() * d12;
        let mut ours = floor.clone();
        ours.p = f * ours.p * f.transpose() + q;
        ours.measure(active, passives.iter().map(|q| (*q, 2.0)), next);
        let ours = ours.p.try_inverse().unwrap();
        let scale = tichavsky.norm();
        assert!(
            (ours - tichavsky).norm() < 1e-9 * scale,
            "{ours} vs {tichavsky}"
        );
    }

    #[test]
    fn the_floor_is_below_each_slots_own_bound_and_falls_as_reports_accumulate() {
        let (active, passives, start) = geometry();
        let v = Vec3::new(5.0, 0.0, 0.0);
        let mut floor = PositionFloor::new(1.0, 500.0, 5.0, v);
        let mut u = start;
        let mut last = f64::INFINITY;
        for t in 0..25 {
            let reports: Vec<(Vec3, f64)> = passives.iter().map(|q| (*q, 2.0)).collect();
            let own = predicted_mse(active, reports.iter().copied(), u).unwrap();
            let b = floor.measure(active, reports, u);
            assert!(b < own, "slot {t}: floor {b} ≥ the slot's own {own}");
            assert!(b < last, "slot {t}: {b} after {last}");
            last = b;
            let next = u + v;
            floor.moved(u, next);
            u = next;
        }
        // Four reports of σ = 2 m a slot: after 25 slots the floor is far below one slot's.
        let one = predicted_mse(active, passives.iter().map(|q| (*q, 2.0)), u).unwrap();
        assert!(last < one / 5.0, "{last} vs one slot's {one}");
        // No report: the bound only moves with the target (no process noise, nothing lost).
        let before = floor.position_bound();
        assert!(floor.measure(active, [], u) == before);
    }

    #[test]
    fn the_prior_has_the_spread_of_the_worlds_start_about_the_estimators_guess() {
        let guess = Vec3::new(100.0, 100.0, 100.0);
        let start = guess + Vec3::new(30.0, 40.0, 0.0);
        let f = PositionFloor::for_start(1.0, guess, start, 6.0, Vec3::new(6.0, 0.0, 0.0));
        let p = f.covariance();
        // E‖u₀ − guess‖² = 50² over three axes; E‖v₀‖² = 6² over three axes.
        assert!((p[(0, 0)] - 2500.0 / 3.0).abs() < 1e-9 && (p[(2, 2)] - 2500.0 / 3.0).abs() < 1e-9);
        assert!((p[(4, 4)] - 12.0).abs() < 1e-9 && p[(0, 1)] == 0.0);
        assert!((f.position_bound() - 2500.0).abs() < 1e-9);
        // A guess at the truth leaves (almost) nothing to find.
        assert!(
            PositionFloor::for_start(1.0, guess, guess, 6.0, Vec3::zeros()).position_bound() < 1e-5
        );
    }

    #[test]
    fn a_step_turns_the_velocity_by_the_heading_change() {
        assert!(
            (heading_change(Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 2.0, 0.5))
                - std::f64::consts::FRAC_PI_2)
                .abs()
                < 1e-15
        );
        assert!(
            (heading_change(Vec3::new(0.0, 1.0, 0.0), Vec3::new(1.0, 0.0, 0.0))
                + std::f64::consts::FRAC_PI_2)
                .abs()
                < 1e-15
        );
        assert_eq!(
            heading_change(Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0)),
            0.0
        );
        // The transition carries a known velocity exactly: the mean of x' = F x.
        let r = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let x = Vector6::new(1.0, 2.0, 3.0, 5.0, 0.0, 0.5);
        let y = transition(&r, 2.0) * x;
        assert_eq!(y, Vector6::new(1.0, 12.0, 4.0, 0.0, 5.0, 0.5));
    }
}
