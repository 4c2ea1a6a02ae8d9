"""armarl's world as a PettingZoo ``ParallelEnv``.

The world, the BS's estimator and the reward run in Rust (``armarl._core.World``), in the
library code an ``armarl train`` cluster runs: one ``step`` is one slot of the same episode
the cluster would play with the same config, seed and actions.
"""

from __future__ import annotations

import numbers
import warnings
from typing import Any, Mapping, Optional

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from . import _core

#: The streams of episodes an env can play: training episodes (seeded by ``seeds.seed``),
#: the per-epoch evaluation episodes and the final evaluation's (both seeded by
#: ``seeds.eval_seed``, the same for every scheme and seed of a config).
STREAMS = ("train", "eval", "final")


def agent_name(k: int) -> str:
    """The name of UAV k: ``uav_0`` is the active radar, ``uav_1`` … the passive ones."""
    return f"uav_{k}"


class ArmarlEnv(ParallelEnv):
    """The world of one armarl run: five UAVs (by default) positioning a moving target.

    Agents ``uav_0`` (the active transmitter: 25 movements by default) and ``uav_1`` …
    (passive receivers: a movement and one of their FAS ports, ``movement · ports +
    port``, 800 actions by default). Each agent observes what an agent of the cluster
    observes (``docs/python.md`` gives the layout and its bounds), with the BS's latest
    estimate of the target written in when ``learning.observe_estimate`` is on. Every
    agent gets the team reward the BS computes; ``infos`` carry the slot's positioning
    error (for logging: it needs the truth, which no agent observes), the reports that
    arrived, the deadline misses and the geometry's predicted MSE at the truth. An episode
    is ``motion.episode_slots`` slots; its last slot is terminal (``terminations`` true),
    as in the TD target of armarl's learner.

    ``reset(seed=S)`` plays the run of seed ``S`` (``seeds.seed``, as ``armarl train
    --seed``) from its first training episode; each ``reset()`` after it plays the next
    one. ``reset(options={"stream": "final", "episode": i})`` plays episode ``i`` of
    another stream (``"train"``, ``"eval"`` or ``"final"``).
    """

    metadata = {"name": "armarl_v0", "render_modes": ["ansi", "human"], "is_parallelizable": True}

    def __init__(self, config: Any = None, seed: Optional[int] = None, render_mode: Optional[str] = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not one of {self.metadata['render_modes']}"
            )
        if seed is not None:
            seed = _check_seed(seed)
        self.core = _core.World(config, seed)
        self.render_mode = render_mode
        self.possible_agents = [agent_name(k) for k in range(self.core.uav_count)]
        self.agents: list[str] = []
        self._index = {a: k for k, a in enumerate(self.possible_agents)}
        self._next_train = 0
        self.state_space = spaces.Box(
            -np.inf, np.inf, shape=(self.core.state_len(),), dtype=np.float32
        )
        # One space object per agent, the same at every call (PettingZoo seeds them), and
        # the dicts some libraries read.
        self.observation_spaces = {
            a: spaces.Box(*self.core.observation_bounds(k), dtype=np.float32)
            for k, a in enumerate(self.possible_agents)
        }
        self.action_spaces = {
            a: spaces.Discrete(self.core.action_count(k))
            for k, a in enumerate(self.possible_agents)
        }

    # -- spaces ---------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        self._agent_index(agent)
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        self._agent_index(agent)
        return self.action_spaces[agent]

    def _agent_index(self, agent: str) -> int:
        try:
            return self._index[agent]
        except (KeyError, TypeError):
            raise ValueError(
                f"unknown agent {agent!r}: the agents are {', '.join(self.possible_agents)}"
            ) from None

    # -- episodes -------------------------------------------------------------------
    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        if seed is not None:
            seed = _check_seed(seed)
            if seed != self.core.seed:
                self.core = self.core.with_seed(seed)
            self._next_train = 0
        stream, index = self._episode_of(options)
        obs = self.core.reset(stream, index)
        if stream == "train":
            self._next_train = index + 1
        self.agents = list(self.possible_agents)
        info = {"slot": 0, "episode": (stream, index), "estimate": self.core.estimate()}
        return (
            dict(zip(self.possible_agents, obs)),
            {a: dict(info) for a in self.possible_agents},
        )

    def _episode_of(self, options: Optional[dict]) -> tuple[str, int]:
        if options is None:
            return "train", self._next_train
        if not isinstance(options, Mapping):
            raise TypeError(f"options must be a dict, not {type(options).__name__}")
        unknown = set(options) - {"stream", "episode"}
        if unknown:
            warnings.warn(
                f"reset ignores the options {sorted(map(str, unknown))}: it takes "
                "'stream' and 'episode'",
                stacklevel=3,
            )
        stream = options.get("stream", "train")
        if stream not in STREAMS:
            raise ValueError(f"options['stream'] = {stream!r} is not one of {STREAMS}")
        if "episode" not in options:
            if stream != "train":
                raise ValueError(f"options['stream'] = {stream!r} needs options['episode']")
            return stream, self._next_train
        episode = options["episode"]
        if isinstance(episode, bool) or not isinstance(episode, numbers.Integral) or episode < 0:
            raise ValueError(f"options['episode'] = {episode!r} is not a whole number ≥ 0")
        return stream, int(episode)

    def step(self, actions: Mapping[str, Any]):
        if not self.agents:
            raise RuntimeError(
                "the episode is over (or was never started): call reset() before step()"
            )
        agents = self.possible_agents
        try:
            # The fast path: Rust takes the integers and checks each against its range.
            if len(actions) != len(agents):
                raise ValueError
            obs, reward, done, info = self.core.step([actions[a] for a in agents])
        except (KeyError, TypeError, ValueError, OverflowError) as e:
            # Rust refused and changed nothing: name what was wrong, by agent.
            self._joint_action(actions)
            raise e
        rewards = dict.fromkeys(agents, reward)
        terminations = dict.fromkeys(agents, done)
        truncations = dict.fromkeys(agents, False)
        infos = {a: info.copy() for a in agents}
        observations = dict(zip(self.possible_agents, obs))
        if done:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _joint_action(self, actions: Mapping[str, Any]) -> list[int]:
        if not isinstance(actions, Mapping):
            raise TypeError(
                f"actions must be a dict from agent name to action, not {type(actions).__name__}"
            )
        unknown = [a for a in actions if a not in self._index]
        if unknown:
            raise ValueError(
                f"actions for unknown agents {unknown}: the agents are {', '.join(self.possible_agents)}"
            )
        joint = []
        for agent in self.possible_agents:
            if agent not in actions:
                raise ValueError(f"no action for {agent}: every agent acts in every slot")
            joint.append(self._action_of(agent, actions[agent]))
        return joint

    def _action_of(self, agent: str, a: Any) -> int:
        n = self.action_spaces[agent].n
        if isinstance(a, np.ndarray):
            if a.shape != ():
                raise ValueError(
                    f"the action of {agent} has shape {a.shape}: it is one integer in 0..{n - 1}"
                )
            a = a[()]
        if isinstance(a, (bool, np.bool_)) or not isinstance(a, numbers.Integral):
            raise TypeError(
                f"the action of {agent} must be an integer in 0..{n - 1}, "
                f"not the {type(a).__name__} {a!r}"
            )
        a = int(a)
        if not 0 <= a < n:
            raise ValueError(f"the action {a} of {agent} is outside its action set 0..{n - 1}")
        return a

    # -- what else a ParallelEnv offers ---------------------------------------------
    def state(self) -> np.ndarray:
        """The global state for centralised training: every UAV's kinematics (as in its
        observation), the BS's estimate in the box and the slot's share of the episode.
        The target's true position is not in it. After the last slot, the state the
        episode ended in (as the observations returned then)."""
        if self.core.current_episode() is None:
            raise RuntimeError("no episode is running: call reset() first")
        return self.core.state()

    def last_episode(self):
        """The tallies of the last episode played to its end, to add to an
        ``armarl.Tally`` (``armarl.score`` turns one into ``references.csv``'s figures)."""
        return _core.Tally.last_episode_of(self.core)

    @property
    def estimate(self) -> tuple[float, float, float]:
        """The BS's estimate of the target (m) that the agents act on in this slot."""
        return self.core.estimate()

    def render(self):
        text = self.core.summary()
        if self.render_mode == "human":
            print(text, end="")
            return None
        return text

    def close(self):
        pass

    def __repr__(self) -> str:
        return f"ArmarlEnv(seed={self.core.seed}, agents={len(self.possible_agents)})"


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= seed < 2**64:
        raise ValueError(f"seed {seed!r} is not a whole number in [0, 2⁶⁴)")
    return int(seed)


def parallel_env(config: Any = None, seed: Optional[int] = None, render_mode: Optional[str] = None) -> ArmarlEnv:
    """The world of the run ``config`` describes, as a PettingZoo ``ParallelEnv``.

    ``config``: ``None`` (the default preset), a TOML file's path (a run folder's
    ``config.toml`` or a user's file, as ``armarl train --config`` takes it) or a dict of
    keys laid over the preset (``{"fas": {"ports": 16}}``). A key armarl does not know or
    a value out of its range raises ``armarl.ConfigError`` naming the key. ``seed`` sets
    ``seeds.seed`` as ``armarl train --seed`` does.
    """
    return ArmarlEnv(config, seed, render_mode)
