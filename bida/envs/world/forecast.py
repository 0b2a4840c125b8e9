"""The other road users over a planning horizon, reacting to given ego trajectories: the search's
reactive prediction (:mod:`.reactive`) for a planner below the search.

A :class:`Forecast` observes one scene of a world (what the ego sees, never the hidden draws: see
:mod:`.reactive`) and rolls it forward beside each of ``C`` candidate ego trajectories at once:
followers brake for an ego that cuts in or stops in front of them, the T's turning vehicles
follow their inferred routes and yield by the priority rule, pedestrians cross as the crosswalk
rule lets them.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from bida.envs.scenarios.pedestrians import Pedestrian
from bida.envs.world.base import World
from bida.envs.world.highway import HighwayWorld
from bida.envs.world.intersection import IntersectionWorld
from bida.envs.world.models import MODEL
from bida.envs.world.reactive import Fields, HighwayReaction, IntersectionReaction


class Motion(NamedTuple):
    """Poses ``[C, M, K]`` of the road users at ``K`` times, beside `C` ego trajectories (their
    sizes and which columns hold one: the forecast's `length`, `width`, `present`)."""

    x: Tensor
    y: Tensor
    heading: Tensor


def make_reaction(world: World) -> HighwayReaction | IntersectionReaction:
    """The reactive prediction of `world`'s scenario."""
    if isinstance(world, IntersectionWorld):
        return IntersectionReaction(world)
    if isinstance(world, HighwayWorld):
        return HighwayReaction(world.p)
    raise TypeError(f"no reactive prediction for {type(world).__name__}")


class Forecast:
    """Scene `index` of `world` as observed now, ready to roll forward beside ego plans
    (`reaction`: `world`'s :func:`make_reaction`, built anew when not given)."""

    def __init__(
        self,
        world: World,
        index: int = 0,
        reaction: HighwayReaction | IntersectionReaction | None = None,
    ) -> None:
        state = world.state[index : index + 1]
        self.reaction = make_reaction(world) if reaction is None else reaction
        self.fixed, self.moving = self.reaction.observe(state)
        self.ego_lane = state["lane"][:, 0]
        vehicles = state["present"][0, 1:]
        walkers = (
            torch.ones_like(state["walk_along"][0], dtype=torch.bool)
            if isinstance(world, IntersectionWorld)
            else vehicles[:0]
        )
        self.present = torch.cat([vehicles, walkers])
        size = lambda n, length, width: (  # noqa: E731
            torch.full((n,), length, dtype=world.dtype),
            torch.full((n,), width, dtype=world.dtype),
        )
        v_length, v_width = size(len(vehicles), MODEL.length, MODEL.width)
        w_length, w_width = size(len(walkers), Pedestrian.LENGTH, Pedestrian.WIDTH)
        self.length = torch.cat([v_length, w_length])
        self.width = torch.cat([v_width, w_width])
        self.dtype = world.dtype

    def now(self) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(x, y, heading, speed) ``[M]`` of the road users as observed."""
        return tuple(a[0] for a in self.reaction.poses(self.fixed, self.moving))  # type: ignore[return-value]

    def roll(self, x: Tensor, y: Tensor, heading: Tensor, speed: Tensor, dt: float) -> Motion:
        """The road users at the ``K`` times ``k dt`` (k = 0..K-1) beside the ego trajectories
        (x, y, heading, speed) ``[C, K]`` (row k at time ``k dt``): the priority rule decided
        once at the ego's start, then one reaction step per interval."""
        x, y, heading, speed = (t.to(self.dtype) for t in (x, y, heading, speed))
        candidates, steps = x.shape
        moving = {k: v.expand(candidates, *v.shape[1:]).clone() for k, v in self.moving.items()}
        ego = lambda k: {  # noqa: E731
            "x": x[:, k],
            "y": y[:, k],
            "heading": heading[:, k],
            "speed": speed[:, k],
            "lane": self.ego_lane.expand(candidates),
        }
        self.reaction.decide(self.fixed, moving, ego(0))
        poses = [self._poses(moving)]
        for k in range(1, steps):
            self.reaction.step(self.fixed, moving, ego(k), dt)
            poses.append(self._poses(moving))
        ux, uy, uh = (torch.stack(p, -1) for p in zip(*poses, strict=True))
        return Motion(ux, uy, uh)

    def _poses(self, moving: Fields) -> tuple[Tensor, Tensor, Tensor]:
        x, y, heading, _ = self.reaction.poses(self.fixed, moving)
        return x, y, heading
