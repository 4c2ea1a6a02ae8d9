"""The Python env's step beside the same slots played in Rust alone, in one run.

    python python/bench/step.py [--episodes 40] [--repeats 7] [--config FILE]

Both play the same final-evaluation episodes with the same joint actions (drawn once from
a seeded generator): the env through `reset` and `step` from Python (dicts of numpy
observations, the checks of every action, the infos), the Rust loop through
`armarl._core.World.time_episode_in_rust` (every observation written with the BS's
estimate, the world stepped, the slot scored). The two alternate, episode by episode, so
that a busy machine slows both alike; the answer is the median over the episodes of each
episode's ratio of the two times. Prints the per-slot medians and that ratio.
"""

import argparse
import statistics
import time

import numpy as np

import armarl


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--config", default=None)
    a = p.parse_args()
    env = armarl.parallel_env(a.config, seed=1)
    core = env.core
    rng = np.random.default_rng(1)
    slots, agents = core.episode_slots, env.possible_agents
    plans = [
        rng.integers(0, [env.action_space(x).n for x in agents], size=(slots, len(agents)))
        for _ in range(a.episodes)
    ]
    dicts = [[dict(zip(agents, map(int, row))) for row in plan] for plan in plans]
    flat = [[int(x) for x in plan.ravel()] for plan in plans]
    py_times, rust_times, ratios = [], [], []
    for _ in range(a.repeats):
        for e in range(a.episodes):
            start = time.perf_counter()
            env.reset(options={"stream": "final", "episode": e})
            for actions in dicts[e]:
                env.step(actions)
            py = (time.perf_counter() - start) / slots
            rust = core.time_episode_in_rust("final", e, flat[e]) / slots
            py_times.append(py)
            rust_times.append(rust)
            ratios.append(py / rust)
    print(f"episodes: {a.episodes} × {a.repeats} repeats, {slots} slots each")
    print(f"python env step (reset included): median {statistics.median(py_times) * 1e6:.1f} µs per slot")
    print(f"rust loop, same slots:            median {statistics.median(rust_times) * 1e6:.1f} µs per slot")
    print(f"ratio, episode by episode: median {statistics.median(ratios):.2f}×")


if __name__ == "__main__":
    main()
