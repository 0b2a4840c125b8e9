"""Transition models T(s, a) of eq. 13: what the search expands its nodes with.

A model steps a batch of states ``[B]`` (a TensorDict) by one decision and returns the next
states, rewards, terminal flags and the observations the policy / value networks read.
:class:`HighwayModel` is the paper's model on the batched highway world: surrounding vehicles
keep their speed and heading (constant velocity), the ego follows the meta-action with the
world's own controllers: a world subclass whose simulation step zeroes the others' controls.
Another scenario is one more such pair (a world subclass and a model with the same members).
"""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple, Protocol

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.highway import HighwayConfig
from bida.envs.world.highway import HighwayWorld
from bida.errors import require


class Step(NamedTuple):
    """One decision of a model, for every state of the batch."""

    state: TensorDict  # [B]
    reward: Tensor  # [B]
    terminal: Tensor  # [B] bool
    observation: Tensor  # [B, ...]


class TransitionModel(Protocol):
    """What :func:`bida.search.search` needs of a model. `step` must not modify its input."""

    n_actions: int

    def root(self, *args, **kwargs) -> TensorDict: ...

    def observe(self, state: TensorDict) -> Tensor: ...

    def step(self, state: TensorDict, action: Tensor) -> Step: ...


class ConstantVelocityHighway(HighwayWorld):
    """The highway world with eq. 13's traffic: every vehicle but the ego gets zero controls,
    which in the world's bicycle model is motion at constant speed and heading. The ego keeps
    the world's controllers (lane keeping to its target lane, speed to its target speed)."""

    def _simulation_step(self, dt: float) -> None:
        steering, accel = self._act()
        ego = torch.zeros_like(accel, dtype=torch.bool)
        ego[:, 0] = True
        zero = torch.zeros_like(accel)
        self._physics(torch.where(ego, steering, zero), torch.where(ego, accel, zero), dt)


class HighwayModel:
    """T(s, a) on :class:`HighwayWorld` states (``[B]`` TensorDicts of ``[B, N]`` road-user
    columns, column 0 the ego): one decision of :class:`ConstantVelocityHighway`, integrated
    at `dt` instead of 1 / simulation_frequency.

    Everything else is the world's own: the meta-actions, contacts, off-road and task tests,
    the observation, and the reward (eq. 3-8, per-decision averages); its interaction term is
    0, as no vehicle reacts to the ego under constant velocity. Terminal: collision, off-road
    or task complete. Surrounding vehicles' lane changes are switched off in the root states
    (under constant velocity they keep their lane anyway).
    """

    n_actions = 5

    def __init__(
        self,
        params: HighwayConfig,
        dt: float,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        frequency = round(1.0 / dt)
        require(
            abs(frequency * dt - 1.0) < 1e-9 and frequency % params.policy_frequency == 0,
            "model_dt",
            f"must be 1 / a multiple of policy_frequency ({params.policy_frequency}), got {dt}",
        )
        self.params = replace(params, simulation_frequency=frequency)
        self.device, self.dtype = device, dtype
        self._worlds: dict[int, ConstantVelocityHighway] = {}

    def root(self, world: HighwayWorld, index: Tensor | None = None) -> TensorDict:
        """Root states from `world`'s scenes (all, or those `index` selects)."""
        state = (world.state if index is None else world.state[index]).clone()
        state["lane_changes"] = torch.zeros_like(state["lane_changes"])
        return state

    def observe(self, state: TensorDict) -> Tensor:
        """The world's observation of `state` ``[B, K + 1, F]``."""
        world = self._world(state.batch_size[0])
        world.state = state
        return world.observe()

    def step(self, state: TensorDict, action: Tensor) -> Step:
        world = self._world(state.batch_size[0])
        world.state = state.clone()
        out = world.step(action)
        return Step(world.state, out["reward"], out["terminated"], out["observation"])

    def _world(self, batch: int) -> ConstantVelocityHighway:
        """The world that steps `batch` states (one per batch size, its scenes replaced)."""
        if batch not in self._worlds:
            self._worlds[batch] = ConstantVelocityHighway(
                self.params, batch, device=self.device, dtype=self.dtype
            )
        return self._worlds[batch]
