"""Scenarios of the paper as gymnasium environments, and their TorchRL wrapping.

Importing this package registers ``bida/highway-v0`` and ``bida/t-intersection-v0``.
"""

from __future__ import annotations

import gymnasium as gym

SCENARIOS = {
    "highway": "bida/highway-v0",
    "intersection": "bida/t-intersection-v0",
}

if "bida/highway-v0" not in gym.registry:
    gym.register(id="bida/highway-v0", entry_point="bida.envs.highway:HighwayScenario")
    gym.register(
        id="bida/t-intersection-v0", entry_point="bida.envs.intersection:TIntersectionScenario"
    )

from bida.envs.torchrl_env import INFO_KEYS, make_env  # noqa: E402

__all__ = ["INFO_KEYS", "SCENARIOS", "make_env"]
