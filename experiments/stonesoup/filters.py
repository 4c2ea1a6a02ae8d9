"""Stone Soup's filters driven through one episode's slots.

`Spec` names a filter and its settings; `estimates(episode, spec)` runs it on the episode's
delivered reports and returns its estimate of each slot. The truth is never read here.

- **Gaussian filters** (`kind` "ekf", "ukf"): Stone Soup's `ExtendedKalmanPredictor` +
  `ExtendedKalmanUpdater` or `UnscentedKalmanPredictor` + `UnscentedKalmanUpdater`, with the
  motion `cv` (Stone Soup's `ConstantVelocity` per axis, continuous white-noise
  acceleration of spectral density `q`) or `pwa` (armarl's piecewise-constant one,
  `bistatic.PiecewiseWhiteAcceleration`, std `q`), and `bistatic.BistaticRange` per report,
  fused one report at a time, the smallest σ first (as armarl's filters do).
- **Multiple models** (`kind` "mm"): Stone Soup's multiple-model particle filter
  (`MultiModelPredictor` + `MultiModelParticleUpdater`, systematic resampling every slot or,
  `ESSResampler` with `resample` "ess", when fewer than half the particles carry the weight), Markov switching between a constant-velocity model and a coordinated turn
  (`ConstantTurn` in the horizontal plane with the turn rate as a state, `ConstantVelocity`
  vertically). Stone Soup 1.4 — and 1.9, its newest — has no Gaussian IMM; this is the
  multiple-model filter it offers. Each slot's reports are one vector measurement.

Around the filter, as armarl's `track.rs` does (each part a setting):
- `start` "ls": until the first slot with ≥ 3 reports the filter only predicts from the
  prior; that slot starts it from the least-squares fix (`bistatic.solve`), its
  covariance `(JᵀWJ)⁻¹`, velocity 0 with the target's speed as its std per axis. "prior":
  the filter updates from the prior itself (the passive UAVs' centroid, 500 m per axis).
- `gate`: a report whose Mahalanobis distance (Stone Soup's `Mahalanobis` on the
  updater's measurement prediction, the test its `DistanceHypothesiser` makes) exceeds
  `gate` is not fused; None fuses every report. Gaussian filters only.
- `reset_trace`: Stone Soup's `CovarianceBasedDeleter` on the position covariance; a track
  it deletes — or, with `reset_gated`, one whose every report was gated in that many
  slots in a row — starts again from the least squares at the next slot with ≥ 3
  reports. None keeps the track whatever happens.
"""

import datetime
import zlib
from dataclasses import dataclass, field

import numpy as np

from stonesoup.deleter.error import CovarianceBasedDeleter
from stonesoup.measures import Mahalanobis
from stonesoup.models.transition.linear import (CombinedLinearGaussianTransitionModel,
                                                ConstantVelocity)
from stonesoup.models.transition.base import CombinedGaussianTransitionModel
from stonesoup.models.transition.nonlinear import ConstantTurn
from stonesoup.predictor.kalman import ExtendedKalmanPredictor, UnscentedKalmanPredictor
from stonesoup.predictor.particle import MultiModelPredictor
from stonesoup.resampler.particle import ESSResampler, SystematicResampler
from stonesoup.types.array import StateVectors
from stonesoup.types.detection import Detection
from stonesoup.types.hypothesis import SingleHypothesis
from stonesoup.types.prediction import Prediction
from stonesoup.types.state import GaussianState, MultiModelParticleState
from stonesoup.types.track import Track
from stonesoup.updater.kalman import ExtendedKalmanUpdater, UnscentedKalmanUpdater
from stonesoup.updater.particle import MultiModelParticleUpdater

from bistatic import START_STD_M, BistaticRange, PiecewiseWhiteAcceleration, as_vector, solve

T0 = datetime.datetime(2000, 1, 1)
# Position rows of the states: [x, vx, y, vy, z, vz] and, with the turn rate, [x, vx, y, vy, ω, z, vz].
POS6 = (0, 2, 4)
POS7 = (0, 2, 5)
MIN_REPORTS = 3


@dataclass(frozen=True)
class Spec:
    name: str
    kind: str  # "ekf", "ukf" or "mm"
    motion: str = "cv"  # Gaussian filters: "cv" (Stone Soup's) or "pwa" (armarl's)
    q: float = 1.0  # cv: spectral density (m²/s³); pwa: acceleration std (m/s²); mm: its cv model's density
    start: str = "ls"
    gate: float = None
    reset_trace: float = None
    reset_gated: int = None
    # Multiple models.
    ct_q: float = 1.0  # the turn model's acceleration density (m²/s³)
    turn_q: float = 0.1  # its turn rate's density (rad²/s³)
    stay: float = 0.9
    particles: int = 2000
    resample: str = "every"  # the particle filter's resampling: "every" slot, or "ess" below half the particles
    turn_start_dps: float = 10.0
    ukf_alpha: float = 0.5
    extra: dict = field(default_factory=dict, hash=False, compare=False)


def _transition(spec):
    if spec.motion == "pwa":
        axes = [PiecewiseWhiteAcceleration(noise_mps2=spec.q) for _ in range(3)]
    elif spec.motion == "cv":
        axes = [ConstantVelocity(spec.q) for _ in range(3)]
    else:
        raise ValueError(f"{spec.name}: motion {spec.motion!r}, cv or pwa")
    return CombinedLinearGaussianTransitionModel(axes)


def _stamp(t):
    return T0 + datetime.timedelta(seconds=t)


def _order(reports):
    return sorted(reports, key=lambda r: r.sigma_m)


class _Gaussian:
    """An EKF or a UKF in Stone Soup's terms."""

    dim, pos = 6, POS6

    def __init__(self, spec):
        model = _transition(spec)
        if spec.kind == "ekf":
            self.predictor = ExtendedKalmanPredictor(model)
            self.updater = ExtendedKalmanUpdater(measurement_model=None, use_joseph_cov=True)
        elif spec.kind == "ukf":
            self.predictor = UnscentedKalmanPredictor(model, alpha=spec.ukf_alpha)
            self.updater = UnscentedKalmanUpdater(measurement_model=None, alpha=spec.ukf_alpha)
        else:
            raise ValueError(f"{spec.name}: kind {spec.kind!r}")
        self.spec = spec
        self.measure = Mahalanobis()

    def start(self, position, pos_cov, speed, t):
        x = np.zeros(6)
        x[list(POS6)] = position
        p = np.diag([0.0, speed ** 2, 0.0, speed ** 2, 0.0, speed ** 2]).astype(float)
        p[np.ix_(POS6, POS6)] = pos_cov
        p[[1, 3, 5], [1, 3, 5]] = max(speed ** 2, 1e-6)
        self.state = GaussianState(as_vector(x), p, timestamp=t)

    def predict(self, t):
        self.state = self.predictor.predict(self.state, timestamp=t)

    def update(self, active, reports, t):
        """Fuses the reports one at a time; (fused, gated)."""
        fused = gated = 0
        for r in _order(reports):
            model = BistaticRange(ndim_state=6, mapping=POS6, noise_covar=np.array([[r.sigma_m ** 2]]),
                                  active=active, passives=np.array([r.position]))
            det = Detection(as_vector([r.range_m]), timestamp=t, measurement_model=model)
            prediction = Prediction.from_state(self.state, self.state.state_vector, self.state.covar)
            mp = self.updater.predict_measurement(prediction, measurement_model=model)
            if self.spec.gate is not None:
                d = self.measure(mp, det)
                if not np.isfinite(d) or d > self.spec.gate:
                    gated += 1
                    continue
            post = self.updater.update(SingleHypothesis(prediction, det, measurement_prediction=mp))
            if np.all(np.isfinite(post.state_vector)) and np.all(np.isfinite(post.covar)):
                self.state = post
                fused += 1
            else:
                gated += 1
        return fused, gated

    def position(self):
        return np.asarray(self.state.state_vector[list(self.pos), 0], dtype=float).ravel()

    def position_covariance(self):
        return np.asarray(self.state.covar)[np.ix_(self.pos, self.pos)]


class _MultiModel:
    """Stone Soup's multiple-model particle filter, constant velocity and coordinated turn."""

    dim, pos = 7, POS7

    def __init__(self, spec, seed):
        cv = CombinedLinearGaussianTransitionModel([ConstantVelocity(spec.q) for _ in range(3)])
        ct = CombinedGaussianTransitionModel([ConstantTurn([spec.ct_q, spec.ct_q], spec.turn_q),
                                              ConstantVelocity(spec.ct_q)])
        stay = spec.stay
        self.predictor = MultiModelPredictor(
            transition_models=[cv, ct], transition_matrix=np.array([[stay, 1 - stay], [1 - stay, stay]]),
            model_mappings=[[0, 1, 2, 3, 5, 6], [0, 1, 2, 3, 4, 5, 6]])
        self.updater = MultiModelParticleUpdater(measurement_model=None, predictor=self.predictor,
                                                 resampler=ESSResampler() if spec.resample == "ess"
                                                 else SystematicResampler())
        self.spec = spec
        self.rng_seed = seed

    def start(self, position, pos_cov, speed, t):
        n = self.spec.particles
        rng = np.random.default_rng(self.rng_seed)
        np.random.seed(self.rng_seed)  # Stone Soup's own sampling uses numpy's global stream
        x = np.zeros((7, n))
        x[list(POS7), :] = rng.multivariate_normal(position, pos_cov, size=n).T
        x[[1, 3, 6], :] = rng.normal(0.0, max(speed, 1e-3), size=(3, n))
        x[4, :] = rng.normal(0.0, np.radians(self.spec.turn_start_dps), size=n)
        self.state = MultiModelParticleState(
            StateVectors(x), log_weight=np.full(n, -np.log(n)), dynamic_model=rng.integers(0, 2, size=n),
            timestamp=t)

    def predict(self, t):
        self.state = self.predictor.predict(self.state, timestamp=t)

    def update(self, active, reports, t):
        if not reports:
            return 0, 0
        s = np.array([r.sigma_m for r in reports])
        model = BistaticRange(ndim_state=7, mapping=POS7, noise_covar=np.diag(s ** 2), active=active,
                              passives=np.array([r.position for r in reports]))
        det = Detection(as_vector([r.range_m for r in reports]), timestamp=t, measurement_model=model)
        post = self.updater.update(SingleHypothesis(self.state, det))
        if not np.all(np.isfinite(np.asarray(post.mean, dtype=float))):
            return 0, len(reports)
        self.state = post
        return len(reports), 0

    def position(self):
        return np.asarray(self.state.mean[list(POS7), 0], dtype=float).ravel()

    def position_covariance(self):
        return np.asarray(self.state.covar)[np.ix_(POS7, POS7)]


def estimates(episode, spec):
    """The filter `spec`'s estimate of each slot of `episode` (an array of slots × 3)."""
    if spec.kind == "mm":
        f = _MultiModel(spec, zlib.crc32(repr(episode.key).encode()))
        if spec.start != "ls":
            raise ValueError(f"{spec.name}: the particle filter starts from the least squares only")
    else:
        f = _Gaussian(spec)
    speed = episode.prior_velocity_std_mps
    prior_cov = np.eye(3) * episode.prior_position_std_m ** 2
    deleter = CovarianceBasedDeleter(covar_trace_thresh=spec.reset_trace, mapping=list(f.pos)) \
        if spec.reset_trace is not None else None
    # A Gaussian filter holds the prior from the start; the particle filter holds nothing
    # until its first fix, and estimates the prior's guess until then.
    has_state = spec.kind != "mm"
    if has_state:
        f.start(episode.prior, prior_cov, speed, _stamp(episode.slots[0].time_s))
    tracking = spec.start == "prior"
    started = False
    all_gated = 0
    out = []
    for s in episode.slots:
        t = _stamp(s.time_s)
        if started and has_state:
            f.predict(t)
        started = True
        if tracking:
            fused, gated = f.update(s.active, s.reports, t)
            if gated and not fused:
                all_gated += 1
            elif fused:
                all_gated = 0
            lost = not np.isfinite(np.trace(f.position_covariance()))
            if deleter is not None and deleter.check_for_deletion(Track([f.state])):
                lost = True
            if spec.reset_gated is not None and all_gated >= spec.reset_gated:
                lost = True
            if lost:
                tracking = False
        if not tracking and len(s.reports) >= MIN_REPORTS:
            current = f.position() if has_state else np.asarray(episode.prior, dtype=float)
            fix = solve(s.active, s.reports, current)
            if fix is not None:
                f.start(fix[0], fix[1], speed, t)
                has_state, tracking, all_gated = True, True, 0
        out.append(f.position() if has_state else np.asarray(episode.prior, dtype=float))
    return np.array(out)


__all__ = ["Spec", "estimates", "START_STD_M"]
