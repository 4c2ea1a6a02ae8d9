"""The BenchMARL adapter changes nothing the env sees: a check, not part of the project's tests.

    /work/venv-peers/bin/python experiments/peers/test_roundtrip.py

1. TorchRL's ``check_env_specs`` on the batched adapter env.
2. Each reference policy (``straight``, ``heuristic``, ``random``) played through the
   adapter's observation/action translation (pad + role flag → back; mask index → back)
   inside ``armarl.evaluate`` gives the same ``Evaluation`` (MSE, median, p95, misses, the
   final_eval CSV) as played on the raw env.
3. The same policies driving the TorchRL env itself (``ArmarlTorchEnv`` on the ``final``
   stream, the policy reading only the tensordict's padded observations and writing the
   group's action tensor) give, episode by episode, the same MSE as ``armarl.evaluate``
   (scored with the tally ``armarl.evaluate`` uses).
Exit code 0 and ``N passed, 0 failed`` when everything matches.
"""

from __future__ import annotations

import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import armarl  # noqa: E402
from armarl import _core  # noqa: E402
from torchrl.envs.utils import check_env_specs, step_mdp  # noqa: E402

from armarl_benchmarl import (  # noqa: E402
    GROUP,
    ArmarlTorchEnv,
    Layout,
    decode_actions,
    decode_observations,
    encode_actions,
    encode_observations,
)

torch.set_num_threads(1)
LAYOUT = Layout(None)
RESULTS = []


def check(name, ok, detail=""):
    RESULTS.append(ok)
    print(f"{'ok  ' if ok else 'FAIL'} {name} {detail}")


class Translated:
    """A policy seen through the adapter: padded obs in, group action indices out."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name

    def begin(self, env):
        self.inner.begin(env)

    def __call__(self, obs):
        padded = encode_observations(LAYOUT, obs)
        back = decode_observations(LAYOUT, padded)
        assert all(np.array_equal(back[a], np.asarray(obs[a], np.float32)) for a in obs)
        idx = encode_actions(LAYOUT, self.inner(back))
        for k in range(LAYOUT.n_agents):
            assert LAYOUT.mask[k, idx[k]], (k, idx[k])
        return decode_actions(LAYOUT, idx)


def same_eval(a, b):
    keys = ("mse_m2", "mean_error_m", "error_median_m", "error_p95_m", "error_p99_m", "deadline_miss_rate", "score")
    return all(getattr(a, k) == getattr(b, k) for k in keys) and a.final_eval_csv == b.final_eval_csv


def play_through_torch_env(name: str, episodes: int):
    """Plays the reference ``name`` on final episodes 0..episodes-1 through the TorchRL env."""
    env = ArmarlTorchEnv(num_envs=1, stream="final")
    env.schedule = [list(range(episodes))]
    world = env.worlds[0]
    policy = armarl.reference_policy(name)
    tally = armarl.Tally()
    td = env.reset()
    for _ in range(episodes):
        policy.begin(world)
        while True:
            obs = decode_observations(LAYOUT, td.get((GROUP, "observation"))[0].numpy())
            # the mask the env publishes is the adapter's
            assert torch.equal(td.get((GROUP, "action_mask"))[0], torch.as_tensor(LAYOUT.mask))
            idx = encode_actions(LAYOUT, policy(obs))
            td.set((GROUP, "action"), torch.as_tensor(idx).unsqueeze(0))
            td = env.step(td)
            done = bool(td.get(("next", "done")).item())
            td = step_mdp(td)
            if done:
                break
        tally.add(world.last_episode())
        if len(env.schedule[0]):
            td = env.reset()
    rows, _ = tally.table(_core.References(world.core, "final"), name + "_via_torchrl")
    return rows[name + "_via_torchrl"]


def main():
    env = ArmarlTorchEnv(num_envs=3, seed=11)
    check_env_specs(env)
    check("check_env_specs", True)

    # training copies play disjoint consecutive episodes of the training stream
    env = ArmarlTorchEnv(num_envs=3, seed=11)
    env.reset()
    td = env.reset()  # a second reset before any step replays the same episodes
    raw = armarl.parallel_env(seed=11)
    o0, _ = raw.reset(seed=11)
    o1, _ = raw.reset()
    o2, _ = raw.reset()
    got = [decode_observations(LAYOUT, td.get((GROUP, "observation"))[j].numpy()) for j in range(3)]
    check(
        "train copies = episodes 0,1,2 of seed 11",
        all(np.array_equal(got[j][a], o[a]) for j, o in enumerate((o0, o1, o2)) for a in o),
    )

    for name in ("straight", "heuristic", "random"):
        base = armarl.evaluate(armarl.reference_policy(name))
        via = armarl.evaluate(Translated(armarl.reference_policy(name)))
        check(
            f"evaluate {name} through the translation",
            same_eval(base, via),
            f"(MSE {base.mse_m2:.6f} vs {via.mse_m2:.6f} m²)",
        )
        row = play_through_torch_env(name, base.episodes)
        check(
            f"{name} driving the TorchRL env on the final stream",
            row["mse_m2"] == base.mse_m2 and row["error_p95_m"] == base.error_p95_m,
            f"(MSE {row['mse_m2']:.6f} vs {base.mse_m2:.6f} m²)",
        )

    # a masked index is refused, not folded
    try:
        decode_actions(LAYOUT, [25, 0, 0, 0, 0])
        check("masked index refused", False)
    except ValueError:
        check("masked index refused", True)

    passed = sum(RESULTS)
    failed = len(RESULTS) - passed
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
