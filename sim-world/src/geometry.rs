//! What a slot's geometry allows the BS: the bistatic Jacobian `W` (eq. W) and the
//! predicted positioning MSE of Theorem 1, generalised to unequal ranging errors,
//! `Tr((Wᵀ Σ⁻¹ W)⁻¹)` with `Σ = diag(σ_k²)`.
//!
//! The world computes it at the true target position for the per-slot diagnostics, the
//! oracle planner to choose where to fly, and the BS's error analysis (Theorem 1 is the
//! equal-σ case).

use nalgebra::Matrix3;

use crate::Vec3;

/// The row `(u−q_k)/d_k + (u−q_0)/d_0` of W for a passive UAV at `passive` (eq. W).
pub fn jacobian_row(active: Vec3, passive: Vec3, target: Vec3) -> Vec3 {
    let to_active = target - active;
    let to_k = target - passive;
    to_k / to_k.norm() + to_active / to_active.norm()
}

/// `Σ_k w_k W_kᵀ W_k` over the passive UAVs `(position, weight)`.
pub fn information(
    active: Vec3,
    passives: impl IntoIterator<Item = (Vec3, f64)>,
    target: Vec3,
) -> Matrix3<f64> {
    let mut m = Matrix3::zeros();
    for (q, w) in passives {
        let row = jacobian_row(active, q, target);
        m += w * row * row.transpose();
    }
    m
}

/// The trace of the inverse of an information matrix; `None` when it is singular (fewer
/// than three independent rows) or not finite.
pub fn trace_of_inverse(information: &Matrix3<f64>) -> Option<f64> {
    let inv = information.try_inverse()?;
    let t = inv.trace();
    (t.is_finite() && t > 0.0).then_some(t)
}

/// `Tr((WᵀW)⁻¹)`, the GDOP of the bistatic solution; `None` for a degenerate geometry.
pub fn gdop_trace(active: Vec3, passives: &[Vec3], target: Vec3) -> Option<f64> {
    trace_of_inverse(&information(
        active,
        passives.iter().map(|q| (*q, 1.0)),
        target,
    ))
}

/// `Tr((Wᵀ Σ⁻¹ W)⁻¹)` (m²): the MSE of the efficient estimator from the reports of the
/// passive UAVs `(position, σ_k)` at `target`. `None` with fewer than three independent
/// reports or a non-positive σ.
pub fn predicted_mse(
    active: Vec3,
    reports: impl IntoIterator<Item = (Vec3, f64)>,
    target: Vec3,
) -> Option<f64> {
    let mut bad = false;
    let mut count = 0;
    let info = information(
        active,
        reports.into_iter().map(|(q, s)| {
            bad |= !(s > 0.0 && s.is_finite());
            count += 1;
            (q, 1.0 / (s * s))
        }),
        target,
    );
    // Two rows give a rank-2 matrix that rounding can leave invertible, with a trace of
    // 1e16 m² or more: count them rather than trust the inverse.
    if bad || count < 3 {
        return None;
    }
    trace_of_inverse(&info)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn symmetric() -> (Vec3, [Vec3; 4], Vec3) {
        // Active below the target, passives on the ±x, ±y axes: rows −e_x+e_z, e_x+e_z,
        // −e_y+e_z, e_y+e_z, so WᵀW = diag(2, 2, 4).
        (
            Vec3::new(0.0, 0.0, -100.0),
            [
                Vec3::new(10.0, 0.0, 0.0),
                Vec3::new(-10.0, 0.0, 0.0),
                Vec3::new(0.0, 10.0, 0.0),
                Vec3::new(0.0, -10.0, 0.0),
            ],
            Vec3::zeros(),
        )
    }

    #[test]
    fn equal_sigmas_give_theorem_1() {
        let (a, p, t) = symmetric();
        let gdop = gdop_trace(a, &p, t).unwrap();
        assert!((gdop - 1.25).abs() < 1e-12, "{gdop}");
        let mse = predicted_mse(a, p.iter().map(|q| (*q, 3.0)), t).unwrap();
        assert!((mse - 9.0 * 1.25).abs() < 1e-9, "{mse}");
    }

    #[test]
    fn unequal_sigmas_by_hand() {
        // σ = 1 on the ±x pair, 2 on the ±y pair: WᵀΣ⁻¹W = diag(2, 2/4, 2 + 2/4), whose
        // inverse's trace is 1/2 + 2 + 1/2.5.
        let (a, p, t) = symmetric();
        let s = [1.0, 1.0, 2.0, 2.0];
        let mse = predicted_mse(a, p.iter().zip(s).map(|(q, s)| (*q, s)), t).unwrap();
        assert!((mse - (0.5 + 2.0 + 0.4)).abs() < 1e-9, "{mse}");
        // A worse report can only raise the floor.
        let worse = predicted_mse(
            a,
            p.iter().zip([1.0, 1.0, 2.0, 4.0]).map(|(q, s)| (*q, s)),
            t,
        );
        assert!(worse.unwrap() > mse);
    }

    #[test]
    fn too_few_or_bad_reports_have_no_prediction() {
        let (a, p, t) = symmetric();
        assert_eq!(predicted_mse(a, p[..2].iter().map(|q| (*q, 1.0)), t), None);
        // Two rows in general position: rounding leaves WᵀW invertible, yet no prediction.
        let (q0, q1) = (Vec3::new(301.3, 17.9, -40.2), Vec3::new(-77.7, 123.4, 55.5));
        let u = Vec3::new(12.3, 45.6, 78.9);
        assert_eq!(predicted_mse(a, [(q0, 2.0), (q1, 3.0)], u), None);
        assert_eq!(
            predicted_mse(
                a,
                p.iter().zip([1.0, 0.0, 1.0, 1.0]).map(|(q, s)| (*q, s)),
                t
            ),
            None
        );
    }
}
