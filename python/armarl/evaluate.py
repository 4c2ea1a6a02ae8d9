"""Scoring any policy exactly as ``armarl train`` scores a run: on the config's final
evaluation episodes (``epochs.final_episodes``, a stream of their own, the same for every
scheme and seed of a config), beside the reference policies on the same episodes."""

from __future__ import annotations

import collections
import dataclasses
from typing import Any, Optional

from . import _core
from .env import ArmarlEnv


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """What ``references.csv`` says of a policy, and of each reference beside it.

    ``score`` is ``(MSE_straight − MSE) / (MSE_straight − MSE_oracle)``: 0 is straight
    flight with each UAV's best port, 1 the oracle planner."""

    name: str
    episodes: int
    slots: int
    mean_error_m: float
    mse_m2: float
    error_median_m: float
    error_p95_m: float
    error_p99_m: float
    deadline_miss_rate: float
    violations_per_episode: float
    score: float
    #: Every row of ``references.csv`` by policy name, this policy's first.
    references: dict
    #: The text ``references.csv`` and ``final_eval.csv`` would hold for this policy.
    references_csv: str
    final_eval_csv: str

    def __str__(self) -> str:
        lines = [
            f"{'policy':<22}{'mean (m)':>10}{'MSE (m²)':>11}{'median (m)':>12}"
            f"{'p95 (m)':>9}{'misses':>9}{'score':>8}"
        ]
        for name, r in self.references.items():
            lines.append(
                f"{name:<22}{r['mean_error_m']:>10.3f}{r['mse_m2']:>11.2f}"
                f"{r['error_median_m']:>12.3f}{r['error_p95_m']:>9.3f}"
                f"{100 * r['deadline_miss_rate']:>7.2f} %{r['score']:>8.3f}"
            )
        return "\n".join(lines)


#: The reference rows already played, by config and stream (they take seconds: the
#: oracle plans every slot); the oldest is dropped past a few.
_REFERENCES: "collections.OrderedDict[tuple[str, str], _core.References]" = collections.OrderedDict()
_KEEP = 8


def _references(env: ArmarlEnv, stream: str):
    key = (env.core.config_toml(), stream)
    refs = _REFERENCES.get(key)
    if refs is None:
        refs = _core.References(env.core, stream)
        _REFERENCES[key] = refs
        while len(_REFERENCES) > _KEEP:
            _REFERENCES.popitem(last=False)
    else:
        _REFERENCES.move_to_end(key)
    return refs


def _episodes(env: ArmarlEnv, stream: str) -> int:
    if stream == "final":
        return env.core.final_episodes
    if stream == "eval":
        return env.core.eval_episodes
    raise ValueError(f"stream {stream!r} is not \"final\" or \"eval\"")


def score(tally, config: Any = None, seed: Optional[int] = None, name: str = "policy", stream: str = "final") -> Evaluation:
    """A ``Tally`` of a stream's episodes (all of them, played in your own loop and added
    with ``tally.add(env.last_episode())``) beside the reference policies on the same
    episodes, as ``evaluate`` returns it."""
    return _score(tally, ArmarlEnv(config, seed), name, stream)


def _score(tally, env: ArmarlEnv, name: str, stream: str) -> Evaluation:
    want = _episodes(env, stream)
    if tally.episodes != want:
        raise ValueError(
            f"the tally holds {tally.episodes} episodes; the {stream} stream of this config has {want}"
        )
    rows, csv = tally.table(_references(env, stream), name)
    own = rows[name]
    return Evaluation(
        name=name,
        episodes=own["episodes"],
        slots=own["slots"],
        mean_error_m=own["mean_error_m"],
        mse_m2=own["mse_m2"],
        error_median_m=own["error_median_m"],
        error_p95_m=own["error_p95_m"],
        error_p99_m=own["error_p99_m"],
        deadline_miss_rate=own["deadline_miss_rate"],
        violations_per_episode=own["violations_per_episode"],
        score=own["score"],
        references=dict(rows),
        references_csv=csv,
        final_eval_csv=tally.final_eval_csv(),
    )


def evaluate(
    policy,
    config: Any = None,
    seed: Optional[int] = None,
    name: Optional[str] = None,
    stream: str = "final",
    progress: bool = False,
) -> Evaluation:
    """Plays ``policy`` on the final evaluation episodes of ``config`` and scores it.

    ``config`` as for ``armarl.parallel_env``; when it is ``None`` and the policy is a
    trained run's (it has ``armarl_config``), that run's. ``seed`` sets ``seeds.seed``:
    the final episodes do not depend on it, but the references do a little (the oracle's
    planner samples channels and the random policy draws from the run seed), so score a
    run's policy with the run's seed, as its own ``references.csv`` does. ``stream="eval"``
    plays the per-epoch evaluation episodes instead (for tuning and learning curves,
    leaving the final episodes for the reported score). The references of a config and
    stream are played once per process and kept.
    """
    if config is None:
        config = getattr(policy, "armarl_config", None)
    env = ArmarlEnv(config, seed)
    if name is None:
        name = (
            getattr(policy, "name", None)
            or getattr(policy, "__name__", None)
            or type(policy).__name__
        )
    begin = getattr(policy, "begin", None)
    tally = _core.Tally()
    episodes = _episodes(env, stream)
    for i in range(episodes):
        obs, _ = env.reset(options={"stream": stream, "episode": i})
        if begin is not None:
            begin(env)
        while env.agents:
            obs, _, _, _, _ = env.step(policy(obs))
        tally.add(env.last_episode())
        if progress:
            print(f"\r{name}: episode {i + 1}/{episodes}", end="", flush=True)
    if progress:
        print(f"\r{name}: {episodes} episodes played; the reference policies on the same episodes …", flush=True)
    return _score(tally, env, name, stream)
