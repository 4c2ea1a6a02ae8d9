"""armarl's world as a BenchMARL task, and a trained BenchMARL policy as an ``armarl`` policy.

The adapter (choice (a) of the README): the five UAVs form ONE BenchMARL group ``uavs``
with a common action space of ``Discrete(A)``, ``A`` = the passive UAVs' action count
(800 by default), and an action mask:

- ``uav_0`` (the active radar, 25 movements) may take only the indices ``0 … 24``, which
  are its own actions, unchanged (mask true on ``0 … 24``, false elsewhere);
- ``uav_1 … uav_4`` take all ``A`` indices, unchanged (``movement · ports + port``).

So the translation of an action back to the env is the identity on every index the mask
allows; :func:`decode_actions` refuses a masked index rather than folding it.

Observations are padded to one length ``L + 1`` (``L`` = the longest observation, 49 by
default): the agent's own observation, zeros up to ``L``, then a role flag (1 for the
active UAV, 0 for a passive one). :func:`decode_observations` gives the env's
observations back, bit for bit.

The global state (``env.state()``, 34 values) is the task's ``state``: QMIX's mixer and
MAPPO's critic read it, as AR-MARL's mixer reads the same state.

Episodes: a vectorised env of ``n`` copies plays, in copy ``j``, the episodes
``j, j + n, j + 2n, …`` of one stream of the run's seed. The training env plays the
``train`` stream of ``seeds.seed = seed``, so ``n`` copies over 30 000 frames play exactly
the training episodes ``0 … 1199`` that ``armarl train --seed seed`` plays. BenchMARL's
own test env (the first env the experiment builds) plays the ``eval`` stream; the
``final`` stream is left to ``armarl.evaluate``.
"""

from __future__ import annotations

import copy
from typing import Any, Callable, Dict, List, Optional

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

import armarl
from benchmarl.environments.common import Task, TaskClass

GROUP = "uavs"


class Layout:
    """Sizes of one config's world and the padding/mask of the single-group adapter."""

    def __init__(self, config: Any = None):
        env = armarl.parallel_env(config)
        self.agents: List[str] = list(env.possible_agents)
        self.n_agents = len(self.agents)
        self.obs_lens = [env.observation_space(a).shape[0] for a in self.agents]
        self.action_counts = [env.action_space(a).n for a in self.agents]
        self.obs_len = max(self.obs_lens)  # padded own observation
        self.obs_dim = self.obs_len + 1  # + role flag
        self.n_actions = max(self.action_counts)
        self.state_len = env.state_space.shape[0]
        self.episode_slots = int(env.core.episode_slots)
        mask = np.zeros((self.n_agents, self.n_actions), dtype=bool)
        for k, n in enumerate(self.action_counts):
            mask[k, :n] = True
        self.mask = mask
        self.role = np.array([1.0 if k == 0 else 0.0 for k in range(self.n_agents)], np.float32)


def encode_observations(layout: Layout, obs: Dict[str, np.ndarray]) -> np.ndarray:
    """The env's observations as the group's ``[n_agents, L + 1]`` array."""
    out = np.zeros((layout.n_agents, layout.obs_dim), dtype=np.float32)
    for k, a in enumerate(layout.agents):
        o = np.asarray(obs[a], dtype=np.float32)
        assert o.shape == (layout.obs_lens[k],), (a, o.shape)
        out[k, : o.shape[0]] = o
        out[k, layout.obs_len] = layout.role[k]
    return out


def decode_observations(layout: Layout, arr: np.ndarray) -> Dict[str, np.ndarray]:
    """Inverse of :func:`encode_observations`."""
    return {a: np.asarray(arr[k, : layout.obs_lens[k]], dtype=np.float32) for k, a in enumerate(layout.agents)}


def encode_actions(layout: Layout, actions: Dict[str, Any]) -> np.ndarray:
    """The env's actions as the group's action indices (the identity)."""
    return np.array([int(actions[a]) for a in layout.agents], dtype=np.int64)


def decode_actions(layout: Layout, idx) -> Dict[str, int]:
    """The group's action indices as the env's actions; a masked index is an error."""
    idx = np.asarray(idx).reshape(-1)
    out = {}
    for k, a in enumerate(layout.agents):
        i = int(idx[k])
        if not layout.mask[k, i]:
            raise ValueError(f"{a} chose the masked index {i} (its actions are 0..{layout.action_counts[k] - 1})")
        out[a] = i
    return out


class ArmarlTorchEnv(EnvBase):
    """``n`` armarl worlds as one batched TorchRL env with the single ``uavs`` group."""

    batch_locked = True

    def __init__(
        self,
        num_envs: int = 1,
        seed: Optional[int] = None,
        config: Any = None,
        stream: str = "train",
        device: Any = "cpu",
    ):
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.config = config
        self.stream = stream
        self.layout = Layout(config)
        self.num_envs = num_envs
        self.worlds = [armarl.parallel_env(config, seed=seed) for _ in range(num_envs)]
        self._seed = seed
        self._restart_streams()
        self._make_specs()

    # -- episodes ----------------------------------------------------------------
    def _restart_streams(self):
        self.episodes_started = [0] * self.num_envs  # resets of copy j so far
        self.slots_played = [0] * self.num_envs
        self.current = [None] * self.num_envs
        #: if set, a list of episode indices per copy (for tests: play given episodes)
        self.schedule: Optional[List[List[int]]] = None

    def stream_state(self) -> Dict[str, List[int]]:
        """Where each copy is in its stream of episodes (for a checkpoint); taken between
        episodes, where BenchMARL's collection batches end (a batch is whole episodes)."""
        if any(p != 0 for p in self.slots_played):
            raise RuntimeError(f"a copy is inside an episode (slots played: {self.slots_played})")
        return {
            "episodes_started": list(self.episodes_started),
            "current": [-1 if c is None else int(c) for c in self.current],
        }

    def load_stream_state(self, state: Dict[str, List[int]]) -> None:
        """Puts each copy where ``stream_state`` found it: its next reset replays the
        episode it had been reset into, and the copy goes on from there."""
        started, current = list(state["episodes_started"]), list(state["current"])
        if len(started) != self.num_envs or len(current) != self.num_envs:
            raise ValueError(f"a stream state of {len(started)} copies for an env of {self.num_envs}")
        self.episodes_started = [int(e) for e in started]
        self.current = [None if c < 0 else int(c) for c in current]
        self.slots_played = [0] * self.num_envs

    def _next_episode(self, j: int) -> int:
        if self.schedule is not None:
            return self.schedule[j].pop(0)
        # copy j plays j, j + n, j + 2n, … ; a reset before any step replays the same one
        if self.current[j] is not None and self.slots_played[j] == 0:
            return self.current[j]
        e = j + self.num_envs * self.episodes_started[j]
        self.episodes_started[j] += 1
        return e

    def _make_specs(self):
        n, L = self.num_envs, self.layout
        na = L.n_agents
        self.observation_spec = Composite(
            {
                GROUP: Composite(
                    {
                        "observation": Unbounded(shape=(n, na, L.obs_dim), dtype=torch.float32, device=self.device),
                        "action_mask": Categorical(n=2, shape=(n, na, L.n_actions), dtype=torch.bool, device=self.device),
                    },
                    shape=(n, na),
                    device=self.device,
                ),
                "state": Unbounded(shape=(n, L.state_len), dtype=torch.float32, device=self.device),
            },
            shape=(n,),
            device=self.device,
        )
        self.action_spec = Composite(
            {
                GROUP: Composite(
                    {
                        # the spec carries the mask too, so that its random samples are valid
                        "action": Categorical(
                            n=L.n_actions,
                            shape=(n, na),
                            dtype=torch.int64,
                            device=self.device,
                            mask=torch.as_tensor(L.mask, device=self.device).expand(n, na, L.n_actions).clone(),
                        )
                    },
                    shape=(n, na),
                    device=self.device,
                )
            },
            shape=(n,),
            device=self.device,
        )
        self.reward_spec = Composite(
            {GROUP: Composite({"reward": Unbounded(shape=(n, na, 1), dtype=torch.float32, device=self.device)}, shape=(n, na), device=self.device)},
            shape=(n,),
            device=self.device,
        )
        self.done_spec = Composite(
            {
                k: Categorical(n=2, shape=(n, 1), dtype=torch.bool, device=self.device)
                for k in ("done", "terminated", "truncated")
            },
            shape=(n,),
            device=self.device,
        )

    def _obs_td(self, obs_arr, state_arr) -> Dict[str, torch.Tensor]:
        n, L = self.num_envs, self.layout
        mask = torch.as_tensor(L.mask, device=self.device).expand(n, L.n_agents, L.n_actions).clone()
        return {
            GROUP: TensorDict(
                {"observation": torch.as_tensor(obs_arr, device=self.device), "action_mask": mask},
                batch_size=(n, L.n_agents),
                device=self.device,
            ),
            "state": torch.as_tensor(state_arr, device=self.device),
        }

    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDictBase:
        n, L = self.num_envs, self.layout
        if tensordict is not None and "_reset" in tensordict.keys():
            which = tensordict.get("_reset").reshape(n).tolist()
        else:
            which = [True] * n
        if not hasattr(self, "_obs"):
            self._obs = np.zeros((n, L.n_agents, L.obs_dim), np.float32)
            self._state = np.zeros((n, L.state_len), np.float32)
        for j in range(n):
            if not which[j]:
                continue
            e = self._next_episode(j)
            obs, _ = self.worlds[j].reset(options={"stream": self.stream, "episode": e})
            self.current[j] = e
            self.slots_played[j] = 0
            self._obs[j] = encode_observations(L, obs)
            self._state[j] = self.worlds[j].state()
        false = torch.zeros((n, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            {**self._obs_td(self._obs.copy(), self._state.copy()), "done": false, "terminated": false.clone(), "truncated": false.clone()},
            batch_size=(n,),
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        n, L = self.num_envs, self.layout
        act = tensordict.get((GROUP, "action")).reshape(n, L.n_agents).cpu().numpy()
        reward = np.zeros((n, 1), np.float32)
        done = np.zeros((n, 1), bool)
        for j in range(n):
            world = self.worlds[j]
            if not world.agents:
                raise RuntimeError(f"copy {j} stepped after its episode ended")
            obs, rew, term, trunc, _ = world.step(decode_actions(L, act[j]))
            self.slots_played[j] += 1
            reward[j, 0] = rew[L.agents[0]]
            done[j, 0] = bool(term[L.agents[0]] or trunc[L.agents[0]])
            self._obs[j] = encode_observations(L, obs)
            # the state of the slot after (its last value kept after the terminal slot)
            if world.agents:
                self._state[j] = world.state()
        r = torch.as_tensor(reward, device=self.device).unsqueeze(1).expand(n, L.n_agents, 1).clone()
        d = torch.as_tensor(done, device=self.device)
        out = self._obs_td(self._obs.copy(), self._state.copy())
        out[GROUP].set("reward", r)
        return TensorDict(
            {**out, "done": d, "terminated": d.clone(), "truncated": torch.zeros_like(d)},
            batch_size=(n,),
            device=self.device,
        )

    def _set_seed(self, seed: Optional[int]):
        if seed is not None:
            self._seed = int(seed)
            self.worlds = [armarl.parallel_env(self.config, seed=self._seed) for _ in range(self.num_envs)]
            self._restart_streams()
        return seed


class ArmarlClass(TaskClass):
    """BenchMARL's task class for armarl (config: ``{"armarl_config": None | path | dict}``)."""

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: Optional[int], device) -> Callable[[], EnvBase]:
        # Experiment._setup_task asks first for its test env, then for the training one.
        made = getattr(self, "_envs_made", 0)
        self._envs_made = made + 1
        stream = "eval" if made == 0 else "train"
        cfg = copy.deepcopy(self.config.get("armarl_config"))
        return lambda: ArmarlTorchEnv(num_envs=num_envs, seed=seed, config=cfg, stream=stream, device=device)

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return env.base_env.layout.episode_slots if hasattr(env, "base_env") else env.layout.episode_slots

    def group_map(self, env: EnvBase) -> Dict[str, List[str]]:
        base = env.base_env if hasattr(env, "base_env") else env
        return {GROUP: list(base.layout.agents)}

    # BenchMARL takes the specs of one env copy (no batch dimension), as for VMAS
    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        del spec[GROUP]["action_mask"]
        del spec["state"]
        return spec

    def action_mask_spec(self, env: EnvBase) -> Optional[Composite]:
        spec = env.full_observation_spec_unbatched.clone()
        del spec[GROUP]["observation"]
        del spec["state"]
        return spec

    def state_spec(self, env: EnvBase) -> Optional[Composite]:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def info_spec(self, env: EnvBase) -> Optional[Composite]:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    @staticmethod
    def env_name() -> str:
        return "armarl"


class ArmarlTask(Task):
    """armarl's tasks for BenchMARL: ``DEFAULT`` is the world of ``armarl_config``."""

    DEFAULT = None

    @staticmethod
    def associated_class():
        return ArmarlClass


def make_task(armarl_config: Any = None) -> ArmarlClass:
    return ArmarlTask.DEFAULT.get_task(config={"armarl_config": armarl_config})


class BenchmarlPolicy:
    """A BenchMARL experiment's policy, greedy, as an ``armarl`` policy (obs dict → action dict).

    Greedy = BenchMARL's own evaluation mode (``ExplorationType.DETERMINISTIC``): argmax of
    the masked Q-values (QMIX, VDN, IQL; ε-greedy is off), the mode of the masked
    categorical (MAPPO, IPPO). A recurrent model's hidden state is zeroed in ``begin``
    (``is_init`` true on the first slot) and carried from slot to slot.
    """

    def __init__(self, experiment, config: Any = None, name: Optional[str] = None):
        self.experiment = experiment
        self.policy = experiment.policy
        self.layout = Layout(config)
        self.name = name or f"benchmarl_{experiment.algorithm_name}"
        self.is_rnn = experiment.model_config.is_rnn
        if self.is_rnn:
            inner = experiment.model_config._get_model_state_spec_inner(group=GROUP)
            self.hidden_spec = inner.expand(self.layout.n_agents, *inner.shape)
            self.hidden_keys = list(self.hidden_spec.keys(True, True))
        self._hidden = None
        self._first = True

    def begin(self, env) -> None:
        self._first = True
        self._hidden = self.hidden_spec.zero() if self.is_rnn else None

    @torch.no_grad()
    def __call__(self, observations):
        L = self.layout
        group = TensorDict(
            {
                "observation": torch.as_tensor(encode_observations(L, observations)),
                "action_mask": torch.as_tensor(L.mask),
            },
            batch_size=(L.n_agents,),
        )
        td = TensorDict({GROUP: group}, batch_size=())
        if self.is_rnn:
            td.set("is_init", torch.tensor([self._first]))
            for k in self.hidden_keys:
                td.set((GROUP, k), self._hidden.get(k))
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            out = self.policy(td)
        if self.is_rnn:
            for k in self.hidden_keys:
                self._hidden.set(k, out.get(("next", GROUP, k)))
        self._first = False
        return decode_actions(L, out.get((GROUP, "action")).cpu().numpy())
