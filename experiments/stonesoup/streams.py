"""Reads the streams file that `examples/estimators.rs --write-streams FILE` writes
(its columns: `bs-coordinator/src/streams.rs`).

An episode is the BS's inputs of its slots (`Slot`), its prior, and, apart, the truth of
each slot and armarl's estimates of it. The filters here read `Episode.slots` and
`Episode.prior*` only; the truth and armarl's estimates are for scoring.
"""

import csv
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Report:
    uav: int
    position: np.ndarray  # the passive UAV's position at the slot (m)
    range_m: float  # the measured bistatic range
    sigma_m: float  # its standard deviation


@dataclass
class Slot:
    slot: int
    time_s: float
    active: np.ndarray
    reports: list  # the delivered reports only


@dataclass
class Episode:
    trajectory: str
    speed_mps: float
    policy: str
    seed: int
    episodes: str
    episode: int
    prior: np.ndarray
    prior_position_std_m: float
    prior_velocity_std_mps: float
    slots: list = field(default_factory=list)
    # Scoring only.
    truth: list = field(default_factory=list)
    floor_mse_m2: list = field(default_factory=list)
    armarl: dict = field(default_factory=dict)  # estimator name -> list of estimates

    @property
    def key(self):
        return (self.trajectory, self.speed_mps, self.policy, self.seed, self.episodes, self.episode)


def _vec(row, prefix):
    return np.array([float(row[f"{prefix}_{a}"]) for a in "xyz"])


def read(path):
    """The file's episodes in file order; a malformed row raises ValueError naming the
    line and the column."""
    episodes = {}
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        header = reader.fieldnames or []
        if "truth_floor_mse_m2" not in header or "prior_position_std_m" not in header:
            raise ValueError(f"{path}: not a streams file (header {header[:4]}...)")
        uavs = sorted(int(h[3:-10]) for h in header if h.startswith("uav") and h.endswith("_delivered"))
        names = [h[4:-2] for h in header if h.startswith("est_") and h.endswith("_x")]
        for line, row in enumerate(reader, start=2):
            column = None
            try:
                column = "episode"
                key = (row["trajectory"], float(row["speed_mps"]), row["policy"], int(row["seed"]),
                       row["episodes"], int(row["episode"]))
                e = episodes.get(key)
                if e is None:
                    column = "prior"
                    e = episodes[key] = Episode(
                        *key, prior=_vec(row, "prior"),
                        prior_position_std_m=float(row["prior_position_std_m"]),
                        prior_velocity_std_mps=float(row["prior_velocity_std_mps"]),
                        armarl={n: [] for n in names})
                reports = []
                for k in uavs:
                    column = f"uav{k}_delivered"
                    if row[column] not in ("0", "1"):
                        raise ValueError("delivered is 0 or 1")
                    if row[column] == "1":
                        column = f"uav{k}_range_m"
                        reports.append(Report(k, _vec(row, f"uav{k}"), float(row[f"uav{k}_range_m"]),
                                              float(row[f"uav{k}_sigma_m"])))
                column = "slot"
                e.slots.append(Slot(int(row["slot"]), float(row["time_s"]), _vec(row, "active"), reports))
                column = "truth"
                e.truth.append(_vec(row, "truth"))
                e.floor_mse_m2.append(float(row["truth_floor_mse_m2"]))
                for n in names:
                    column = f"est_{n}"
                    e.armarl[n].append(_vec(row, f"est_{n}"))
            except (ValueError, KeyError, TypeError) as err:
                raise ValueError(f"{path} line {line}, column {column}: {err}") from None
    return list(episodes.values())
