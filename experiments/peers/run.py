"""Train one BenchMARL algorithm on armarl's world and score it with ``armarl.evaluate``.

    /work/venv-peers/bin/python experiments/peers/run.py --algo qmix --seed 11 --budget 30000 \
        --out results/peers/qmix-gru/s11-b30000

- ``--algo``: qmix | vdn | iql | mappo | ippo, with BenchMARL's default config for it
  (``benchmarl/conf/algorithm/<algo>.yaml``) and BenchMARL's default experiment config
  (``conf/experiment/base_experiment.yaml``), on CPU; only ``max_n_frames`` (= ``--budget``),
  the loggers (csv only: no wandb), rendering (off: the env has none) and the save folder
  are changed.
- ``--model``: ``gru`` (default: BenchMARL's GRU layer, ``conf/model/layers/gru.yaml``, for
  the actor and, in MAPPO/IPPO, the critic) or ``mlp`` (``conf/model/layers/mlp.yaml``).
- ``--budget``: environment steps (frames; one frame = one slot of the 5-agent env;
  25 frames = one training episode). 30 000 = the 1200 training episodes of ``armarl train``.
- ``--seed``: BenchMARL's seed and ``seeds.seed`` of the training stream (the copies of the
  env play training episodes 0, 1, 2, … of that seed, as ``armarl train --seed`` does).
- ``--curve-every`` (frames, a multiple of the collection batch; default one batch) and
  ``--curve-episodes`` (default 20): the learning curve, the greedy policy played through
  ``armarl.evaluate`` on the first ``--curve-episodes`` final-evaluation episodes
  (``epochs.final_episodes`` reduced), after each such training iteration. 0 turns it off.
- Smoke-test overrides only (they leave BenchMARL's defaults): ``--frames-per-batch``,
  ``--optimizer-steps`` (off-policy optimizer steps / on-policy minibatch iterations per
  batch), ``--n-envs``.

Writes ``<out>/result.json`` (score, MSE, mean, median, p95, p99, misses, wall times, the
learning curve, the configs used), ``<out>/references.csv``, ``<out>/final_eval.csv``,
``<out>/policy.pt`` (the trained policy's state dict) and BenchMARL's own csv logs under
``<out>/benchmarl/``, then refreshes ``summary.csv`` beside ``<out>``'s parent folders
(``results/peers/summary.csv``). A run whose ``result.json`` exists is skipped.

A checkpoint is written after every collection iteration (BenchMARL's, under
``<out>/benchmarl/<exp>/checkpoints/``, with what a continuation needs beside it: each env
copy's place in its stream of training episodes, the optimizers, the random generator, the
curve so far). The same command on an interrupted run's ``--out`` goes on from its newest
checkpoint (``result.json`` lists the frames it resumed at), and ends with the numbers the
uninterrupted run would have (``experiments/peers/test_resume.py``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import glob
import importlib.metadata as md
import json
import os
import platform
import shutil
import sys
import time
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

ALGOS = ("qmix", "vdn", "iql", "mappo", "ippo")
EPISODE_FRAMES = 25


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--algo", required=True, choices=ALGOS)
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--budget", type=int, default=30000, help="environment frames (slots)")
    p.add_argument("--out", required=True)
    p.add_argument("--model", default="gru", choices=("gru", "mlp"))
    p.add_argument("--config", default=None, help="armarl config (TOML path); default preset if absent")
    p.add_argument("--curve-every", type=int, default=None, help="frames between curve points (default: one batch)")
    p.add_argument("--curve-episodes", type=int, default=20, help="final episodes per curve point; 0 = no curve")
    p.add_argument("--frames-per-batch", type=int, default=None, help="SMOKE ONLY: override the collection batch")
    p.add_argument("--optimizer-steps", type=int, default=None, help="SMOKE ONLY: override optimizer steps per batch")
    p.add_argument("--n-envs", type=int, default=None, help="SMOKE ONLY: override envs per worker")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument(
        "--exit-after-frames",
        type=int,
        default=None,
        help="TEST ONLY: end the process abruptly once more frames than this are collected (a kill)",
    )
    return p.parse_args(argv)


def versions():
    out = {"python": platform.python_version()}
    for pkg in ("benchmarl", "torchrl", "tensordict", "torch", "armarl", "numpy", "pettingzoo"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    return out


def jsonable(d):
    out = {}
    for k, v in d.items():
        if isinstance(v, (str, int, float, bool)) or v is None:
            out[k] = v
        elif isinstance(v, (list, tuple)):
            out[k] = [x if isinstance(x, (str, int, float, bool)) or x is None else repr(x) for x in v]
        elif isinstance(v, dict):
            out[k] = jsonable(v)
        else:
            out[k] = repr(v)
    return out


def eval_row(ev):
    return {
        "score": ev.score,
        "mse_m2": ev.mse_m2,
        "mean_error_m": ev.mean_error_m,
        "error_median_m": ev.error_median_m,
        "error_p95_m": ev.error_p95_m,
        "error_p99_m": ev.error_p99_m,
        "deadline_miss_rate": ev.deadline_miss_rate,
        "violations_per_episode": ev.violations_per_episode,
        "episodes": ev.episodes,
    }


def _callback_base():
    from benchmarl.experiment import Callback

    return Callback


class CurveCallback(_callback_base()):
    """The learning curve: after each training iteration (every ``curve_every`` frames), the
    greedy policy through ``armarl.evaluate`` on the first ``--curve-episodes`` final
    episodes, and BenchMARL's mean return of the collected batch."""

    def __init__(self, args, armarl_config, curve_config, curve_every, curve, timers, t_start):
        super().__init__()
        self.args, self.armarl_config, self.curve_config = args, armarl_config, curve_config
        self.curve_every, self.curve, self.timers, self.t_start = curve_every, curve, timers, t_start
        self.frames = 0
        self.resumed_at_frames = []

    def __getstate__(self):
        # BenchMARL pickles its callbacks into config.pkl: keep the settings, not the experiment
        return {"args": self.args, "curve_every": self.curve_every, "curve_config": self.curve_config}

    def on_batch_collected(self, batch_td):
        self.frames += batch_td.numel()
        if self.args.exit_after_frames is not None and self.frames > self.args.exit_after_frames:
            print(f"exiting abruptly at {self.frames} frames (--exit-after-frames)", flush=True)
            os._exit(75)

    def on_train_end(self, training_td, group):
        import armarl

        from armarl_benchmarl import BenchmarlPolicy

        exp = self.experiment
        point = {
            "frames": self.frames,
            "episodes": self.frames // EPISODE_FRAMES,
            "wall_s": time.time() - self.t_start,
            "benchmarl_train_mean_return": float(exp.mean_return),
        }
        if self.args.curve_episodes and self.frames % self.curve_every == 0:
            t0 = time.time()
            ev = armarl.evaluate(BenchmarlPolicy(exp, self.armarl_config), config=self.curve_config, seed=self.args.seed)
            self.timers["curve_s"] += time.time() - t0
            point.update({f"curve_{k}": v for k, v in eval_row(ev).items()})
        self.curve.append(point)
        print(f"[curve] {json.dumps(point)}", flush=True)

    # -- resuming an interrupted run -------------------------------------------------
    # BenchMARL's checkpoint holds the losses (networks and target networks), the replay
    # buffer and the collector's counters. What a continuation needs beside them to go on
    # as the uninterrupted run would: where each env copy is in its stream of training
    # episodes, the optimizers' moments, the random generators, and this run's own
    # bookkeeping (the curve so far, the frame count, the wall time spent).
    def on_state_dict(self, state_dict):
        import torch

        exp = self.experiment
        state_dict["armarl_run"] = {
            "curve": json.dumps(self.curve),
            "frames": self.frames,
            "timers": dict(self.timers),
            "elapsed_s": time.time() - self.t_start,
            "resumed_at_frames": list(self.resumed_at_frames),
            "streams": train_env(exp).stream_state(),
            "optimizers": {
                g: {name: opt.state_dict() for name, opt in opts.items()} for g, opts in exp.optimizers.items()
            },
            "rng": rng_state(),
            # the filled part of each replay buffer (BenchMARL's own checkpoint would save the
            # whole preallocated storage: a million frames, tens of GB with the action masks)
            "buffers": {g: filled_part(rb) for g, rb in exp.replay_buffers.items()},
        }

    def on_load_state_dict(self, state_dict):
        import torch

        exp = self.experiment
        run = state_dict["armarl_run"]
        self.curve[:] = json.loads(run["curve"])
        self.frames = int(run["frames"])
        self.timers.update(run["timers"])
        self.t_start = time.time() - float(run["elapsed_s"])
        self.resumed_at_frames[:] = list(run["resumed_at_frames"]) + [self.frames]
        train_env(exp).load_stream_state(run["streams"])
        # the collector reset its env copies when it was built, before this load: reset
        # them again, into the episodes the checkpoint had them in
        exp.collector.reset()
        for g, opts in run["optimizers"].items():
            for name, opt_state in opts.items():
                exp.optimizers[g][name].load_state_dict(opt_state)
        for g, part in run["buffers"].items():
            if part is not None:
                from tensordict import TensorDict

                exp.replay_buffers[g].extend(TensorDict(part["data"], batch_size=part["batch_size"]))
        # BenchMARL's run() seeds every generator afresh: the saved states replace that seeding
        self.rng_to_restore = run["rng"]


def rng_state():
    """torch's, numpy's and Python's generators, in plain values (a checkpoint loads with
    ``weights_only``)."""
    import random

    import numpy as np
    import torch

    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": json.dumps([name, keys.tolist(), int(pos), int(has_gauss), float(cached)]),
        "python": json.dumps(random.getstate()),
    }


def set_rng_state(state):
    import random

    import numpy as np
    import torch

    torch.set_rng_state(state["torch"])
    name, keys, pos, has_gauss, cached = json.loads(state["numpy"])
    np.random.set_state((name, np.array(keys, dtype=np.uint32), pos, has_gauss, cached))
    version, internal, gauss = json.loads(state["python"])
    random.setstate((version, tuple(internal), gauss))


def run_experiment(experiment, callback):
    """``experiment.run()``; a resumed run's first seeding (BenchMARL's ``run`` seeds every
    generator with the experiment's seed) puts back the generators' saved states instead."""
    import benchmarl.experiment.experiment as bm_experiment

    saved = getattr(callback, "rng_to_restore", None)
    if saved is None:
        experiment.run()
        return
    original = bm_experiment.seed_everything

    def restore_once(seed):
        bm_experiment.seed_everything = original
        set_rng_state(saved)

    bm_experiment.seed_everything = restore_once
    try:
        experiment.run()
    finally:
        bm_experiment.seed_everything = original


def filled_part(replay_buffer):
    """What a replay buffer holds, as plain tensors (a checkpoint loads with
    ``weights_only``); ``None`` when empty."""
    n = len(replay_buffer)
    if n == 0:
        return None
    td = replay_buffer[:n].clone()  # a view would save the whole preallocated storage
    return {"data": td.to_dict(), "batch_size": list(td.batch_size)}


def train_env(experiment):
    """The ``ArmarlTorchEnv`` under the collector's transforms."""
    from armarl_benchmarl import ArmarlTorchEnv

    env = experiment.collector.env
    while not isinstance(env, ArmarlTorchEnv):
        env = env.base_env
    return env


def latest_checkpoint(bm_dir):
    """The newest BenchMARL checkpoint under ``bm_dir`` (``<exp>/checkpoints/checkpoint_<frames>.pt``)."""
    found = []
    for path in glob.glob(os.path.join(bm_dir, "*", "checkpoints", "checkpoint_*.pt")):
        stem = os.path.basename(path)[len("checkpoint_") : -len(".pt")]
        if stem.isdigit():
            found.append((int(stem), path))
    for _, path in sorted(found, reverse=True):
        # A run killed while writing its newest checkpoint leaves it cut short: torch's
        # zip format writes its central directory last, so a cut file has none (checked
        # here without reading the file's 1 GB, which BenchMARL then loads).
        try:
            zipfile.ZipFile(path).close()
            return path
        except (zipfile.BadZipFile, OSError) as e:
            print(f"passing over the unreadable checkpoint {path}: {e}", flush=True)
    return None


def main(argv=None):
    args = parse_args(argv)
    out = os.path.abspath(args.out)
    result_path = os.path.join(out, "result.json")
    if os.path.exists(result_path):
        print(f"skip: {result_path} exists")
        return 0
    os.makedirs(out, exist_ok=True)

    import torch

    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(1)

    import armarl
    from benchmarl.algorithms import IppoConfig, IqlConfig, MappoConfig, QmixConfig, VdnConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import GruConfig, MlpConfig

    from armarl_benchmarl import BenchmarlPolicy, make_task

    algo_cfg = {"qmix": QmixConfig, "vdn": VdnConfig, "iql": IqlConfig, "mappo": MappoConfig, "ippo": IppoConfig}[
        args.algo
    ].get_from_yaml()
    model_cfg = (GruConfig if args.model == "gru" else MlpConfig).get_from_yaml()

    exp_cfg = ExperimentConfig.get_from_yaml()
    defaults = dataclasses.asdict(exp_cfg)
    exp_cfg.max_n_frames = args.budget
    exp_cfg.sampling_device = exp_cfg.train_device = exp_cfg.buffer_device = "cpu"
    exp_cfg.loggers = ["csv"]
    exp_cfg.render = False
    bm_dir = os.path.join(out, "benchmarl")
    restore = latest_checkpoint(bm_dir) if os.path.exists(bm_dir) else None
    if restore is not None:  # an interrupted run: go on from its last checkpoint
        print(f"resuming from {restore}", flush=True)
        exp_cfg.restore_file = restore
    elif os.path.exists(bm_dir):  # interrupted before its first checkpoint: start again
        shutil.rmtree(bm_dir)
    os.makedirs(bm_dir, exist_ok=True)
    exp_cfg.save_folder = bm_dir
    smoke = {}
    if args.frames_per_batch is not None:
        exp_cfg.on_policy_collected_frames_per_batch = exp_cfg.off_policy_collected_frames_per_batch = args.frames_per_batch
        smoke["frames_per_batch"] = args.frames_per_batch
    if args.optimizer_steps is not None:
        exp_cfg.off_policy_n_optimizer_steps = exp_cfg.on_policy_n_minibatch_iters = args.optimizer_steps
        smoke["optimizer_steps"] = args.optimizer_steps
    if args.n_envs is not None:
        exp_cfg.on_policy_n_envs_per_worker = exp_cfg.off_policy_n_envs_per_worker = args.n_envs
        smoke["n_envs"] = args.n_envs
    on_policy = algo_cfg.on_policy()
    batch = exp_cfg.collected_frames_per_batch(on_policy)
    curve_every = args.curve_every or batch
    # a checkpoint after every collection iteration (the two newest kept), so that a run
    # killed with the machine resumes where it was: bookkeeping, not a learning setting
    exp_cfg.checkpoint_interval = batch
    per_copy = batch // exp_cfg.n_envs_per_worker(on_policy)
    if batch % exp_cfg.n_envs_per_worker(on_policy) or per_copy % EPISODE_FRAMES:
        raise SystemExit(
            f"a collection batch of {batch} frames over {exp_cfg.n_envs_per_worker(on_policy)} env copies "
            f"is not whole episodes of {EPISODE_FRAMES} slots per copy: checkpoints fall between episodes"
        )
    exp_cfg.keep_checkpoints_num = 2
    exp_cfg.exclude_buffer_from_checkpoint = True  # the callback saves the filled part
    if curve_every % batch:
        raise SystemExit(f"--curve-every {curve_every} is not a multiple of the collection batch {batch}")
    changed = {
        k: [defaults[k], v]
        for k, v in dataclasses.asdict(exp_cfg).items()
        if defaults[k] != v and k != "restore_file"
    }

    armarl_config = os.path.abspath(args.config) if args.config else None
    curve_config = {"epochs": {"final_episodes": args.curve_episodes}}
    if armarl_config is not None and args.curve_episodes:
        # a TOML config path cannot be merged with a dict here: the curve uses the file as is
        curve_config = armarl_config
    task = make_task(armarl_config)

    curve = []
    timers = {"curve_s": 0.0}
    t_start = time.time()

    callback = CurveCallback(args, armarl_config, curve_config, curve_every, curve, timers, t_start)
    experiment = Experiment(
        task=task,
        algorithm_config=algo_cfg,
        model_config=model_cfg,
        seed=args.seed,
        config=exp_cfg,
        callbacks=[callback],
    )
    t_setup = time.time() - t_start
    t_start = callback.t_start  # a resumed run counts the wall time spent before
    run_experiment(experiment, callback)
    t_run = time.time() - t_start

    t0 = time.time()
    policy = BenchmarlPolicy(experiment, armarl_config, name=f"{args.algo}_{args.model}")
    ev = armarl.evaluate(policy, config=armarl_config, seed=args.seed)
    t_final = time.time() - t0
    print(ev)

    torch.save(experiment.policy.state_dict(), os.path.join(out, "policy.pt"))
    with open(os.path.join(out, "references.csv"), "w") as f:
        f.write(ev.references_csv)
    with open(os.path.join(out, "final_eval.csv"), "w") as f:
        f.write(ev.final_eval_csv)

    frames = experiment.total_frames
    train_s = t_run - timers["curve_s"]
    result = {
        "algo": args.algo,
        "model": args.model,
        "seed": args.seed,
        "budget_frames": args.budget,
        "frames": frames,
        "training_episodes": frames // EPISODE_FRAMES,
        "smoke_overrides": smoke,
        "resumed_at_frames": callback.resumed_at_frames,
        **eval_row(ev),
        "references": ev.references,
        "wall_s_total": time.time() - t_start,
        "wall_s_setup": t_setup,
        "wall_s_train": train_s,
        "wall_s_curve_evals": timers["curve_s"],
        "wall_s_final_eval": t_final,
        "wall_s_per_training_episode": train_s / max(1, frames // EPISODE_FRAMES),
        "curve_source": (
            f"armarl.evaluate of the greedy policy on the first {args.curve_episodes} final-evaluation "
            f"episodes (epochs.final_episodes = {args.curve_episodes}) every {curve_every} frames; "
            "benchmarl_train_mean_return = BenchMARL's mean episode return of the collected batch"
        ),
        "curve": curve,
        "armarl_config": armarl_config,
        "benchmarl_experiment_config_changed": changed,
        "benchmarl_experiment_config": jsonable(dataclasses.asdict(exp_cfg)),
        "benchmarl_algorithm_config": jsonable(dataclasses.asdict(algo_cfg)),
        "benchmarl_model_config": jsonable(dataclasses.asdict(model_cfg)),
        "torch_threads": args.threads,
        "versions": versions(),
        "command": " ".join([os.path.basename(sys.executable), "experiments/peers/run.py"] + (argv or sys.argv[1:])),
    }
    tmp = result_path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(result, f, indent=1)
    os.replace(tmp, result_path)
    print(
        f"{args.algo}/{args.model} seed {args.seed} {frames} frames: score {ev.score:.3f}, MSE {ev.mse_m2:.2f} m², "
        f"{result['wall_s_per_training_episode']:.3f} s per training episode -> {result_path}"
    )
    summarize(out)
    # the checkpoints only serve a continuation (about 40 kB a frame): the run is whole now
    for ckpt_dir in glob.glob(os.path.join(bm_dir, "*", "checkpoints")):
        shutil.rmtree(ckpt_dir)
        print(f"removed the finished run's checkpoints {ckpt_dir}")
    return 0


def summarize(out):
    """``summary.csv`` in the nearest ancestor named ``peers`` (else ``out``'s parent)."""
    root = os.path.dirname(out)
    probe = out
    while probe != os.path.dirname(probe):
        if os.path.basename(probe) == "peers":
            root = probe
            break
        probe = os.path.dirname(probe)
    rows = []
    for path in sorted(glob.glob(os.path.join(root, "**", "result.json"), recursive=True)):
        with open(path) as f:
            r = json.load(f)
        rows.append(
            {
                "run": os.path.relpath(os.path.dirname(path), root),
                "algo": r["algo"],
                "model": r["model"],
                "seed": r["seed"],
                "frames": r["frames"],
                "smoke": bool(r["smoke_overrides"]),
                "score": f"{r['score']:.4f}",
                "mse_m2": f"{r['mse_m2']:.3f}",
                "mean_error_m": f"{r['mean_error_m']:.3f}",
                "error_median_m": f"{r['error_median_m']:.3f}",
                "error_p95_m": f"{r['error_p95_m']:.3f}",
                "deadline_miss_rate": f"{r['deadline_miss_rate']:.4f}",
                "wall_s_total": f"{r['wall_s_total']:.1f}",
                "wall_s_per_training_episode": f"{r['wall_s_per_training_episode']:.3f}",
            }
        )
    if rows:
        with open(os.path.join(root, "summary.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    sys.exit(main())
