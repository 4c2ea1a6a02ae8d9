"""A trained BenchMARL policy scores the same through ``armarl.evaluate`` as inside TorchRL.

    /work/venv-peers/bin/python experiments/peers/test_policy.py [--algo qmix] [--model gru]

Trains a tiny experiment (1 000 frames, 20 optimizer steps: not a result), then plays its
greedy policy on the first 10 final episodes two ways and asserts the same MSE:
1. ``armarl.evaluate(BenchmarlPolicy(experiment))`` (the path ``run.py`` scores with:
   the obs dict padded per slot, the GRU's hidden state carried by ``BenchmarlPolicy``);
2. a TorchRL rollout of ``experiment.policy`` (deterministic) on ``ArmarlTorchEnv`` with
   BenchMARL's own RNN transforms (``InitTracker`` + hidden-state primer), the episodes
   tallied as ``armarl.evaluate`` tallies them.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
torch.set_num_threads(1)

import armarl  # noqa: E402
from armarl import _core  # noqa: E402
from benchmarl.algorithms import IppoConfig, IqlConfig, MappoConfig, QmixConfig, VdnConfig  # noqa: E402
from benchmarl.experiment import Experiment, ExperimentConfig  # noqa: E402
from benchmarl.models import GruConfig, MlpConfig  # noqa: E402
from benchmarl.utils import _add_rnn_transforms  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp  # noqa: E402

from armarl_benchmarl import GROUP, ArmarlTorchEnv, BenchmarlPolicy, make_task  # noqa: E402

EPISODES = 10


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--algo", default="qmix")
    p.add_argument("--model", default="gru")
    a = p.parse_args()
    algo = {"qmix": QmixConfig, "vdn": VdnConfig, "iql": IqlConfig, "mappo": MappoConfig, "ippo": IppoConfig}[a.algo]
    cfg = ExperimentConfig.get_from_yaml()
    cfg.max_n_frames = 1000
    cfg.on_policy_collected_frames_per_batch = cfg.off_policy_collected_frames_per_batch = 1000
    cfg.off_policy_n_optimizer_steps = cfg.on_policy_n_minibatch_iters = 20
    cfg.loggers, cfg.render, cfg.evaluation = [], False, False
    cfg.save_folder = tempfile.mkdtemp(prefix="peers-test-")
    model = (GruConfig if a.model == "gru" else MlpConfig).get_from_yaml()
    exp = Experiment(task=make_task(), algorithm_config=algo.get_from_yaml(), model_config=model, seed=3, config=cfg)
    exp.run()

    config = {"epochs": {"final_episodes": EPISODES}}
    ev = armarl.evaluate(BenchmarlPolicy(exp), config=config, seed=3)

    base = ArmarlTorchEnv(num_envs=1, config=config, stream="final")
    base.schedule = [list(range(EPISODES))]
    env = _add_rnn_transforms(lambda: base, exp.group_map, exp.model_config)() if exp.model_config.is_rnn else base
    tally = armarl.Tally()
    td = env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for e in range(EPISODES):
            while True:
                td = exp.policy(td)
                td = env.step(td)
                done = bool(td.get(("next", "done")).item())
                td = step_mdp(td, keep_other=True, exclude_action=False)
                if done:
                    break
            tally.add(base.worlds[0].last_episode())
            if e + 1 < EPISODES:
                td = env.reset()
    rows, _ = tally.table(_core.References(base.worlds[0].core, "final"), "torchrl")
    mse = rows["torchrl"]["mse_m2"]
    ok = mse == ev.mse_m2
    print(f"{a.algo}/{a.model}: armarl.evaluate MSE {ev.mse_m2:.6f} m², TorchRL rollout MSE {mse:.6f} m²")
    print(f"{int(ok)} passed, {int(not ok)} failed")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
