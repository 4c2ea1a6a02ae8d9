"""The pieces Stone Soup 1.4 does not ship for this problem.

- `BistaticRange`: the measurement model of armarl's reports (MODEL.md, "Sensing link"):
  for each passive UAV k, `m_k = ‖u − q_0‖ + ‖u − q_k‖ + e_k`, `e_k ~ N(0, σ_k²)`, with q_0
  the active UAV and u the target's position (the state's `mapping` rows). Its Jacobian row
  is `(u − q_0)/d_0 + (u − q_k)/d_k` on the position, 0 elsewhere (the EKF's H).
- `PiecewiseWhiteAcceleration`: one axis of armarl's constant-velocity model, white-noise
  acceleration piecewise constant over a slot, `Q = q² [[Δt⁴/4, Δt³/2], [Δt³/2, Δt²]]`
  (Stone Soup's `ConstantVelocity` is the continuous one, `Q = q [[Δt³/3, Δt²/2],
  [Δt²/2, Δt]]`). Only the check against armarl's tracker uses it.
- `solve`: the least-squares position fix armarl's filters start from (a Gauss–Newton /
  Levenberg–Marquardt fit weighted by 1/σ², started at the current estimate) and its
  covariance `(JᵀWJ)⁻¹`, with scipy's `least_squares`.
"""

import numpy as np
from scipy.optimize import least_squares

from stonesoup.base import Property
from stonesoup.models.base import LinearModel, TimeVariantModel
from stonesoup.models.measurement.nonlinear import NonLinearGaussianMeasurement
from stonesoup.models.transition.linear import LinearGaussianTransitionModel
from stonesoup.types.array import CovarianceMatrix, StateVector, StateVectors

START_STD_M = 500.0


class BistaticRange(NonLinearGaussianMeasurement):
    """Bistatic ranges active UAV → target → each passive UAV of `passives`."""

    active: np.ndarray = Property(doc="The active UAV's position (m)")
    passives: np.ndarray = Property(doc="The passive UAVs' positions, one row each (m)")

    @property
    def ndim_meas(self):
        return len(self.passives)

    def function(self, state, noise=False, **kwargs):
        u = np.asarray(state.state_vector[self.mapping, :], dtype=float)  # 3 × N
        d0 = np.linalg.norm(u - self.active[:, None], axis=0)
        dk = np.linalg.norm(u[None, :, :] - self.passives[:, :, None], axis=1)  # n × N
        m = StateVectors(d0[None, :] + dk)
        if isinstance(noise, bool) or noise is None:
            noise = self.rvs(num_samples=m.shape[1], **kwargs) if noise else 0
        return m + noise

    def jacobian(self, state, **kwargs):
        u = np.asarray(state.state_vector[self.mapping, 0], dtype=float).ravel()
        to0 = u - self.active
        tok = u[None, :] - self.passives
        rows = to0 / max(np.linalg.norm(to0), 1e-9) + tok / np.maximum(
            np.linalg.norm(tok, axis=1, keepdims=True), 1e-9)
        h = np.zeros((len(self.passives), self.ndim_state))
        h[:, list(self.mapping)] = rows
        return h


class PiecewiseWhiteAcceleration(LinearGaussianTransitionModel, TimeVariantModel):
    """One axis [position, velocity] at constant velocity, white-noise acceleration of
    standard deviation `noise_mps2` held over each step."""

    noise_mps2: float = Property(doc="Acceleration standard deviation (m/s²)")

    @property
    def ndim_state(self):
        return 2

    def matrix(self, time_interval, **kwargs):
        dt = time_interval.total_seconds()
        return np.array([[1.0, dt], [0.0, 1.0]])

    def covar(self, time_interval, **kwargs):
        dt = time_interval.total_seconds()
        q2 = self.noise_mps2 ** 2
        return CovarianceMatrix(q2 * np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]]))


def solve(active, reports, start, max_iterations=20):
    """The weighted least-squares fix of the reports from `start`, and its covariance; None
    when the fit fails."""
    q = np.array([r.position for r in reports])
    m = np.array([r.range_m for r in reports])
    s = np.array([r.sigma_m for r in reports])

    def residual(u):
        return (np.linalg.norm(u - active) + np.linalg.norm(u - q, axis=1) - m) / s

    try:
        fit = least_squares(residual, np.asarray(start, dtype=float), method="lm",
                            xtol=1e-12, ftol=1e-12, max_nfev=100 * max_iterations)
    except (ValueError, np.linalg.LinAlgError):
        return None
    u = fit.x
    if not np.all(np.isfinite(u)):
        return None
    g0 = (u - active) / max(np.linalg.norm(u - active), 1e-9)
    rows = (u - q) / np.maximum(np.linalg.norm(u - q, axis=1, keepdims=True), 1e-9) + g0
    info = (rows / s[:, None] ** 2).T @ rows
    try:
        cov = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        cov = None
    if cov is None or not np.all(np.isfinite(cov)) or np.trace(cov) <= 0:
        cov = np.eye(3) * START_STD_M ** 2
    return u, cov


def as_vector(x):
    return StateVector(np.asarray(x, dtype=float).reshape(-1, 1))


__all__ = ["BistaticRange", "PiecewiseWhiteAcceleration", "solve", "as_vector", "LinearModel"]
