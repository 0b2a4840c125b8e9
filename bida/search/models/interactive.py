"""``search.model=interactive``: T(s, a) where the others react to the ego.

The scenario models of :mod:`.constant_velocity` with the others predicted by the envs layer's
reactive prediction (:mod:`bida.envs.world.reactive`: IDM behind the ego and each other, the
T's priority rule, pedestrians along their crosswalks, from observable quantities only). A node
then stores the others' moving fields beside the ego's (prefix ``o_``); what stays fixed below a
root sits in the context (prefix ``r_``). Eq. 8's interaction term is the braking the ego
causes, summed over the substeps as the worlds do.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.world.base import World
from bida.envs.world.highway import HighwayWorld
from bida.envs.world.intersection import IntersectionWorld
from bida.envs.world.reactive import Fields, HighwayReaction, IntersectionReaction
from bida.search.models.highway import HighwayModel
from bida.search.models.intersection import IntersectionModel
from bida.search.models.protocol import Root

FIXED, MOVING = "r_", "o_"
CONTACT_KEYS = ("contact_present", "contact_length", "contact_width")
"""The context's boxes of what the ego must not touch (the reaction's, built once per root)."""


class Reactive:
    """Mixin over a scenario model: the others' prediction is `reaction`'s."""

    reaction: HighwayReaction | IntersectionReaction
    dt: float

    def root(self, source: World | TensorDict, index: Tensor | int | None = None) -> Root:
        root = super().root(source, index)  # type: ignore[misc]
        fixed, moving = self.reaction.observe(self._root_state(source, index))  # type: ignore[attr-defined]
        for key, value in fixed.items():  # broadcast over the walkers: [B, 1, ...]
            root.context[FIXED + key] = value[:, None]
        for key, value in moving.items():
            root.state[MOVING + key] = value
        boxes = (root.context[key] for key in ("present", "length", "width"))
        contact = self.reaction.contact_boxes(fixed, *boxes)
        for key, value in zip(CONTACT_KEYS, contact, strict=True):
            root.context[key] = value
        return root

    def _split(self, context: Fields, ego: Fields) -> tuple[Fields, Fields, Fields]:
        """The reaction's fixed fields (broadcast over the walkers), moving fields, and ego."""
        fixed = {k[len(FIXED) :]: v for k, v in context.items() if k.startswith(FIXED)}
        moving = {k[len(MOVING) :]: v for k, v in ego.items() if k.startswith(MOVING)}
        pose = {key: ego[key] for key in ("x", "y", "heading", "speed")}
        if "target_lane" in ego:
            pose["lane"] = ego["target_lane"]
        return fixed, moving, pose

    @staticmethod
    def _store(ego: Fields, moving: Fields) -> None:
        for key, value in moving.items():
            ego[MOVING + key] = value

    def _others_now(self, context: Fields, ego: Fields) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        fixed, moving, _ = self._split(context, ego)
        return self.reaction.poses(fixed, moving)

    def _contacts_now(self, context: Fields, ego: Fields) -> tuple[Tensor, Tensor]:
        fixed, moving, _ = self._split(context, ego)
        return self.reaction.contact_poses(fixed, moving)[:2]

    def _others_decide(self, context: Fields, ego: Fields) -> None:
        fixed, moving, pose = self._split(context, ego)
        self.reaction.decide(fixed, moving, pose)
        self._store(ego, moving)

    def _others_react(self, context: Fields, ego: Fields) -> tuple[Tensor, ...]:
        fixed, moving, pose = self._split(context, ego)
        braking = self.reaction.step(fixed, moving, pose, self.dt)
        self._store(ego, moving)
        return *self.reaction.contact_poses(fixed, moving), braking

    @staticmethod
    def _contact_boxes(context: Fields) -> tuple[Tensor, Tensor, Tensor]:
        return tuple(context[key] for key in CONTACT_KEYS)  # type: ignore[return-value]

    def _others_on_path(
        self, context: Fields, times: Tensor, reactions: list
    ) -> tuple[tuple[Tensor, Tensor, Tensor], Tensor]:
        x, y, heading, braking = (
            torch.stack(r, 2).flatten(1, 2) for r in zip(*reactions, strict=True)
        )
        return (x, y, heading), braking


class InteractiveHighwayModel(Reactive, HighwayModel):
    """The highway model with :class:`~bida.envs.world.reactive.HighwayReaction`."""

    def __init__(
        self, world: HighwayWorld, dt: float, lane_change_braking: float | None = None
    ) -> None:
        super().__init__(world, dt, lane_change_braking)
        self.reaction = HighwayReaction(world.p)


class InteractiveIntersectionModel(Reactive, IntersectionModel):
    """The T model with :class:`~bida.envs.world.reactive.IntersectionReaction`."""

    def __init__(self, world: IntersectionWorld, dt: float) -> None:
        super().__init__(world, dt)
        self.reaction = IntersectionReaction(world)

    def _busy_crosswalks(self, context: Fields, ego: Fields) -> Tensor:
        return ego[MOVING + "busy"]
