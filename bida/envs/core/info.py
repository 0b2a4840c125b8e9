"""The per-step info fields every backend reports (``info`` of a highway-env step, ``next``
entries of a TensorDict), with their dtypes.

``task_time`` is the simulation time [s] at which the ego completed its task, and 0 until it has
(a completion takes at least one simulation step, so 0 is never a completion time): a number
that compares equal, so that two equal episodes report equal infos (gymnasium's determinism
checks compare them; NaN would differ from itself). Read it where ``success`` is set.
"""

from __future__ import annotations

import torch

from bida.envs.core.invasive import KEYS as INVASIVE_KEYS

INFO_KEYS: dict[str, torch.dtype] = {
    "crashed": torch.bool,
    "success": torch.bool,
    "timeout": torch.bool,
    "no_feasible_plan": torch.bool,
    "task_time": torch.float32,
    "invasive_actions": torch.int64,
    **dict.fromkeys(INVASIVE_KEYS, torch.int64),
    "hard_braking_onsets": torch.int64,
    "min_distance": torch.float32,
    "episode_min_distance": torch.float32,
    "speed": torch.float32,
    "reward_success": torch.float32,
    "reward_safety": torch.float32,
    "reward_comfort": torch.float32,
    "reward_efficiency": torch.float32,
    "reward_interaction": torch.float32,
}
"""Per-step info fields carried into the TensorDict (``next`` entries), with their dtypes."""
