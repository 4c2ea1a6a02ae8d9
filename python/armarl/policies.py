"""Policies for ``armarl.evaluate`` and for a user's own loop.

A policy is any callable from the agents' observations (the dict an ``ArmarlEnv`` step
returns) to their actions (a dict from agent name to an integer). A policy that keeps
state through an episode also has ``begin(env)``, which ``evaluate`` calls after each
``reset``; call it yourself in your own loop.
"""

from __future__ import annotations

import os
from typing import Optional

from . import _core


class ReferencePolicy:
    """One of armarl's reference policies, played by the Rust code the cluster plays it
    with: ``random``, ``straight`` (the score's zero), ``heuristic`` (MODEL.md's
    formation), ``heuristic_level`` (the formation, each passive UAV on the port nearest
    −110 dB), ``oracle_independent`` and ``oracle`` (the score's one; both plan from the
    world's truth, so they read the env they are bound to)."""

    def __init__(self, name: str, env=None):
        self.name = name
        self._core = None
        self._world = None
        self._agents = None
        if env is not None:
            self.begin(env)

    def begin(self, env) -> None:
        """Binds the policy to ``env``; its random streams run on from one episode to the
        next while it stays bound to the same env, as an agent process's do."""
        if self._world is not env.core:
            self._core = _core.ReferencePolicy(self.name, env.core)
            self._world = env.core
            self._agents = list(env.possible_agents)

    def __call__(self, observations):
        if self._core is None:
            raise RuntimeError(
                f"the {self.name} policy is bound to no env: call begin(env) after reset()"
            )
        actions = self._core.act(self._world, [observations[a] for a in self._agents])
        return dict(zip(self._agents, actions))

    def __repr__(self) -> str:
        return f"ReferencePolicy({self.name!r})"


def reference_policy(name: str, env=None) -> ReferencePolicy:
    """The reference policy ``name``, bound to ``env`` if one is given."""
    return ReferencePolicy(name, env)


class RunPolicy:
    """A trained run's agents: each UAV's network of the run's newest kept epoch (or
    ``epoch``), acting greedily as in the run's final evaluation. ``config`` is the run's
    resolved config, the world to play it in."""

    def __init__(self, run_dir: "str | os.PathLike", epoch: Optional[int] = None):
        self._core = _core.RunPolicy(os.fspath(run_dir), epoch)
        self.run_dir = os.fspath(run_dir)
        #: The run's resolved config: ``evaluate`` plays the policy in it.
        self.armarl_config = os.fspath(self._core.config_path)
        self.epoch = self._core.epoch
        self._agents = None

    def begin(self, env) -> None:
        """Starts an episode: every agent's hidden state zero, no previous action."""
        self._core.begin(env.core)
        self._agents = list(env.possible_agents)

    def __call__(self, observations):
        if self._agents is None:
            raise RuntimeError("call begin(env) after each reset() before acting")
        actions = self._core.act([observations[a] for a in self._agents])
        return dict(zip(self._agents, actions))

    def __repr__(self) -> str:
        return f"RunPolicy({self.run_dir!r}, epoch={self.epoch})"


def policy_from_run(run_dir: "str | os.PathLike", epoch: Optional[int] = None) -> RunPolicy:
    """The agents of the ``armarl train`` run in ``run_dir`` as a policy."""
    return RunPolicy(run_dir, epoch)
