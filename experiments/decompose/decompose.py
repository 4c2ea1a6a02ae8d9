"""Where a trained run loses to the best classical policy: its movement or its ports.

    python3 experiments/decompose/decompose.py RUN_DIR [RUN_DIR ...] [--stream final|eval]

Plays, on the run's final-evaluation episodes (``armarl.evaluate``), four joint policies
that differ only in which half of each passive UAV's action (``movement · ports + port``)
comes from where:

- ``run``: the run's greedy agents as trained;
- ``run movement + level ports``: the run's movement, each passive UAV on the port
  ``heuristic_level`` picks (the port nearest -110 dB);
- ``formation + run ports``: MODEL.md's formation movement (``heuristic_level``'s), the
  run's ports;
- ``heuristic_level``: the formation with the level ports.

The active UAV's action (movement only) comes from the same side as the passive UAVs'
movement. Both policies are called at every slot, so each keeps its own state; the run's
recurrent agents see their own choice as the previous action even where the other half
was played (a small distortion, the same for both hybrids).
"""

from __future__ import annotations

import argparse

import armarl


class Hybrid:
    def __init__(self, mover, porter):
        self.mover, self.porter = mover, porter

    def begin(self, env):
        self.mover.begin(env)
        self.porter.begin(env)
        _, self.ports = env.core.action_parts()
        self.active = env.possible_agents[0]

    def __call__(self, observations):
        moves = self.mover(observations)
        ports = self.porter(observations)
        out = {}
        for agent, a in moves.items():
            if agent == self.active:
                out[agent] = int(a)
            else:
                out[agent] = (int(a) // self.ports) * self.ports + int(ports[agent]) % self.ports
        return out


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("--stream", default="final", choices=("final", "eval"))
    args = p.parse_args()
    print("run,policy,mse_m2,score,error_median_m,deadline_miss_rate")
    for run_dir in args.runs:
        run = armarl.policy_from_run(run_dir)
        # a reference policy binds itself to the env evaluate plays in (its begin)
        level = armarl.reference_policy
        cases = [
            ("run", run),
            ("run movement + level ports", Hybrid(run, level("heuristic_level"))),
            ("formation + run ports", Hybrid(level("heuristic_level"), run)),
            ("heuristic_level", level("heuristic_level")),
        ]
        for name, policy in cases:
            # seed None: the run's config carries its seed
            ev = armarl.evaluate(policy, config=run.armarl_config, stream=args.stream, name=name)
            print(
                f"{run_dir},{name},{ev.mse_m2:.3f},{ev.score:.4f},{ev.error_median_m:.3f},"
                f"{ev.deadline_miss_rate:.4f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
