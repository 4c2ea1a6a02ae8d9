//! The IMM's motion models over one state `x = [u, v, ω]`: position (m), velocity (m/s)
//! and the horizontal turn rate ω (rad/s, counter-clockwise seen from above).
//!
//! - **Nearly constant velocity** (`cv`): `u' = u + Δt v`, `v' = v`, with white-noise
//!   acceleration of standard deviation `q_cv` per axis, piecewise constant over the slot
//!   (the tracker's `Q`); it turns at no rate, so `ω' = 0` exactly. Mixed into the turn
//!   model, it stands for "no turn": a turn model that takes over from it starts at ω = 0
//!   plus the spread of the models' estimates.
//! - **Coordinated turn** (`ct`): the horizontal velocity turns at the rate ω, the
//!   vertical one is constant, and ω is a random walk:
//!   `u'_xy = u_xy + [[s/ω, −(1−c)/ω], [(1−c)/ω, s/ω]] v_xy`,
//!   `v'_xy = [[c, −s], [s, c]] v_xy` with `s = sin ωΔt`, `c = cos ωΔt`;
//!   `u'_z = u_z + Δt v_z`, `v'_z = v_z`; `ω' = ω + Δt w_ω`. White-noise acceleration
//!   `q_ct` per axis as for cv, and `std(w_ω) = q_ω`. Its dynamics are nonlinear in ω, so
//!   the covariance is propagated with their Jacobian at the estimate (EKF); below
//!   |ωΔt| = 1e-4 the terms `s/ω`, `(1−c)/ω` and their derivatives are taken from their
//!   Taylor series, where they are exact to rounding.

use nalgebra::{SMatrix, SVector};

/// The IMM's state size.
pub const DIM: usize = 7;
/// The turn rate's index in the state.
pub const OMEGA: usize = 6;

pub type State = SVector<f64, DIM>;
pub type Cov = SMatrix<f64, DIM, DIM>;

/// One of the IMM's motion models.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Model {
    /// Nearly constant velocity, white-noise acceleration std per axis (m/s²).
    Cv { noise_mps2: f64 },
    /// Coordinated turn: white-noise acceleration std per axis (m/s²) and the turn rate's
    /// noise, std of its change per second per second (rad/s²).
    Ct {
        noise_mps2: f64,
        turn_noise_radps2: f64,
    },
}

/// The white-noise acceleration's covariance on `[u, v]` per axis over `dt`.
fn acceleration_noise(q: &mut Cov, noise: f64, dt: f64) {
    let q2 = noise.powi(2);
    for i in 0..3 {
        q[(i, i)] = q2 * dt.powi(4) / 4.0;
        q[(i, i + 3)] = q2 * dt.powi(3) / 2.0;
        q[(i + 3, i)] = q2 * dt.powi(3) / 2.0;
        q[(i + 3, i + 3)] = q2 * dt * dt;
    }
}

/// `(s/ω, (1−c)/ω)` of a turn at rate `w` over `dt`, and their derivatives in ω.
fn turn_terms(w: f64, dt: f64) -> (f64, f64, f64, f64) {
    let th = w * dt;
    if th.abs() < 1e-4 {
        let a = dt * (1.0 - th * th / 6.0);
        let b = dt * (th / 2.0 - th.powi(3) / 24.0);
        let da = -w * dt.powi(3) / 3.0;
        let db = dt * dt / 2.0 - w * w * dt.powi(4) / 8.0;
        (a, b, da, db)
    } else {
        let (s, c) = th.sin_cos();
        let a = s / w;
        let b = (1.0 - c) / w;
        let da = dt * c / w - s / (w * w);
        let db = dt * s / w - (1.0 - c) / (w * w);
        (a, b, da, db)
    }
}

impl Model {
    /// `(x, p)` predicted one slot of `dt` ahead.
    pub fn predict(&self, x: &State, p: &Cov, dt: f64) -> (State, Cov) {
        let (next, f, q) = self.transition(x, dt);
        (next, f * p * f.transpose() + q)
    }

    /// The state one slot of `dt` after `x`, the Jacobian `F` of that step at `x`, and the
    /// process noise `Q`.
    fn transition(&self, x: &State, dt: f64) -> (State, Cov, Cov) {
        let mut f = Cov::identity();
        let mut q = Cov::zeros();
        let mut next = *x;
        match *self {
            Model::Cv { noise_mps2 } => {
                for i in 0..3 {
                    f[(i, i + 3)] = dt;
                    next[i] = x[i] + dt * x[i + 3];
                }
                f[(OMEGA, OMEGA)] = 0.0;
                next[OMEGA] = 0.0;
                acceleration_noise(&mut q, noise_mps2, dt);
            }
            Model::Ct {
                noise_mps2,
                turn_noise_radps2,
            } => {
                let w = x[OMEGA];
                let (vx, vy) = (x[3], x[4]);
                let (a, b, da, db) = turn_terms(w, dt);
                let (s, c) = (w * dt).sin_cos();
                next[0] = x[0] + a * vx - b * vy;
                next[1] = x[1] + b * vx + a * vy;
                next[2] = x[2] + dt * x[5];
                next[3] = c * vx - s * vy;
                next[4] = s * vx + c * vy;
                f[(0, 3)] = a;
                f[(0, 4)] = -b;
                f[(1, 3)] = b;
                f[(1, 4)] = a;
                f[(2, 5)] = dt;
                f[(3, 3)] = c;
                f[(3, 4)] = -s;
                f[(4, 3)] = s;
                f[(4, 4)] = c;
                f[(0, OMEGA)] = da * vx - db * vy;
                f[(1, OMEGA)] = db * vx + da * vy;
                f[(3, OMEGA)] = -dt * (s * vx + c * vy);
                f[(4, OMEGA)] = dt * (c * vx - s * vy);
                acceleration_noise(&mut q, noise_mps2, dt);
                q[(OMEGA, OMEGA)] = (turn_noise_radps2 * dt).powi(2);
            }
        }
        (next, f, q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(u: [f64; 3], v: [f64; 3], w: f64) -> State {
        State::from_column_slice(&[u[0], u[1], u[2], v[0], v[1], v[2], w])
    }

    #[test]
    fn the_turn_model_flies_a_circle_and_the_velocity_model_a_line() {
        // 5 m/s on a 300 m radius, counter-clockwise from heading +x: after a quarter turn
        // the target is at (R, R) from the start, heading +y.
        let (r, v) = (300.0, 5.0);
        let w = v / r;
        let ct = Model::Ct {
            noise_mps2: 0.1,
            turn_noise_radps2: 0.01,
        };
        let mut x = state([0.0, 0.0, 100.0], [v, 0.0, 0.0], w);
        let p = Cov::identity();
        let quarter = std::f64::consts::FRAC_PI_2 / w;
        let steps = 100;
        for _ in 0..steps {
            x = ct.predict(&x, &p, quarter / steps as f64).0;
        }
        assert!((x[0] - r).abs() < 1e-9 && (x[1] - r).abs() < 1e-9, "{x}");
        assert!((x[2] - 100.0).abs() < 1e-12 && x[3].abs() < 1e-12 && (x[4] - v).abs() < 1e-12);
        let cv = Model::Cv { noise_mps2: 0.1 };
        let y = cv
            .predict(&state([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], w), &p, 2.0)
            .0;
        assert_eq!(y, state([9.0, 12.0, 15.0], [4.0, 5.0, 6.0], 0.0));
    }

    #[test]
    fn the_turn_models_jacobian_matches_its_finite_differences_on_both_sides_of_the_series() {
        let ct = Model::Ct {
            noise_mps2: 0.0,
            turn_noise_radps2: 0.0,
        };
        for w in [0.3, 0.02, 3e-5, 0.0, -0.2] {
            let x = state([10.0, -20.0, 30.0], [4.0, -3.0, 0.5], w);
            let f = ct.transition(&x, 1.0).1;
            for j in 0..DIM {
                let h = 1e-6;
                let (mut xp, mut xm) = (x, x);
                xp[j] += h;
                xm[j] -= h;
                let diff = (ct.transition(&xp, 1.0).0 - ct.transition(&xm, 1.0).0) / (2.0 * h);
                for i in 0..DIM {
                    assert!(
                        (f[(i, j)] - diff[i]).abs() < 1e-6,
                        "ω {w}: ∂x{i}/∂x{j} = {} by the Jacobian, {} by differences",
                        f[(i, j)],
                        diff[i]
                    );
                }
            }
        }
    }
}
