"""The paper's two scenarios, in layers (each imports only those before it):

* :mod:`bida.envs.core`: backend-neutral definitions (units, scenario schemas, reward,
  observation, metrics, scene samplers, info keys, the scenario registry);
* :mod:`bida.envs.scenarios`: the scenarios on highway-env (gymnasium envs);
* :mod:`bida.envs.world`: the same scenarios as batched torch worlds;
* :mod:`bida.envs.convert`: scenes between the two;
* :mod:`bida.envs.make`: ``make_env``, the TorchRL env of a composed config.

Importing this package registers every scenario's gymnasium id (``bida/highway-v0``,
``bida/t-intersection-v0``).
"""

from __future__ import annotations

from bida.envs.core.info import INFO_KEYS
from bida.envs.core.registry import SCENARIOS, ScenarioSpec, register_gym_ids, scenario_spec
from bida.envs.make import make_env, make_scenario

register_gym_ids()

__all__ = ["INFO_KEYS", "SCENARIOS", "ScenarioSpec", "make_env", "make_scenario", "scenario_spec"]
