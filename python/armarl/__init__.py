"""armarl's world in Python: UAVs with fluid antennas positioning a moving target, as a
PettingZoo ``ParallelEnv`` whose every step runs in the Rust code an ``armarl train``
cluster runs.

- ``parallel_env(config, seed)``: the world of a run (``ArmarlEnv``).
- ``evaluate(policy, config, seed)``: a policy scored on the run's final evaluation
  episodes beside the reference policies, as ``references.csv`` scores a run.
- ``reference_policy(name)``: ``random``, ``straight``, ``heuristic``,
  ``heuristic_level``, ``oracle_independent``, ``oracle``.
- ``policy_from_run(run_dir)``: a trained run's agents.
- ``Tally`` and ``score(tally, config, seed)``: episodes played in your own loop, scored
  as ``evaluate`` scores them.
- ``ConfigError``: a config armarl refuses (the message names the key).
"""

from ._core import ConfigError, Tally, __version__
from .env import STREAMS, ArmarlEnv, agent_name, parallel_env
from .evaluate import Evaluation, evaluate, score
from .policies import ReferencePolicy, RunPolicy, policy_from_run, reference_policy

__all__ = [
    "ArmarlEnv",
    "ConfigError",
    "Evaluation",
    "ReferencePolicy",
    "RunPolicy",
    "STREAMS",
    "Tally",
    "__version__",
    "agent_name",
    "evaluate",
    "parallel_env",
    "policy_from_run",
    "reference_policy",
    "score",
]
