"""The other road users over a planning horizon, reacting to given ego trajectories: the search's
reactive prediction (:mod:`.reactive`) for a planner below the search.

A :class:`Forecast` observes one scene of a world (what the ego sees, never the hidden draws: see
:mod:`.reactive`) and rolls it forward beside each of ``C`` candidate ego trajectories at once:
followers brake for an ego that cuts in or stops in front of them, the T's turning vehicles
follow their inferred routes and yield by the priority rule, pedestrians cross as the crosswalk
rule lets them.
"""

from __future__ import annotations

from collections.abc import Sequence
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


class Observation(NamedTuple):
    """Scenes of a world as a reaction observes them at one time: its fields and the ego's
    lane by rows ``[B, ...]``; which columns hold a road user ``[B, M]``, their sizes ``[M]``
    and their poses now (x, y, heading, speed) ``[B, M]``."""

    fixed: Fields
    moving: Fields
    ego_lane: Tensor
    present: Tensor
    length: Tensor
    width: Tensor
    now: tuple[Tensor, ...]


def observe(
    world: World, reaction: HighwayReaction | IntersectionReaction, rows: slice = slice(None)
) -> Observation:
    """The scenes `rows` of `world` as `reaction` observes them now: one observation of the
    batch serves every scene's forecast (:class:`Forecast`'s `observation`)."""
    state = world.state[rows]
    fixed, moving = reaction.observe(state)
    vehicles = state["present"][:, 1:]
    walkers = (
        torch.ones_like(state["walk_along"], dtype=torch.bool)
        if isinstance(world, IntersectionWorld)
        else vehicles[:, :0]
    )
    counts = torch.tensor([vehicles.shape[1], walkers.shape[1]])
    length, width = (
        torch.tensor(sizes, dtype=world.dtype).repeat_interleave(counts)
        for sizes in ((MODEL.length, Pedestrian.LENGTH), (MODEL.width, Pedestrian.WIDTH))
    )
    return Observation(
        fixed,
        moving,
        state["lane"][:, 0],
        torch.cat([vehicles, walkers], -1),
        length,
        width,
        reaction.poses(fixed, moving),
    )


class Forecast:
    """Scene `index` of `world` as observed now, ready to roll forward beside ego plans
    (`reaction`: `world`'s :func:`make_reaction`, built anew when not given; `observation`:
    :func:`observe` of every scene of `world` now, taken for this scene alone when not
    given)."""

    def __init__(
        self,
        world: World,
        index: int = 0,
        reaction: HighwayReaction | IntersectionReaction | None = None,
        observation: Observation | None = None,
    ) -> None:
        self.reaction = make_reaction(world) if reaction is None else reaction
        if observation is None:
            observation, index = observe(world, self.reaction, slice(index, index + 1)), 0
        row = slice(index, index + 1)
        self.fixed = {key: value[row] for key, value in observation.fixed.items()}
        self.moving = {key: value[row] for key, value in observation.moving.items()}
        self.ego_lane = observation.ego_lane[row]
        self.present = observation.present[index]
        self.length, self.width = observation.length, observation.width
        self._now = tuple(a[index] for a in observation.now)
        self.dtype = world.dtype

    def now(self) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(x, y, heading, speed) ``[M]`` of the road users as observed."""
        return self._now  # type: ignore[return-value]

    def roll(self, x: Tensor, y: Tensor, heading: Tensor, speed: Tensor, dt: float) -> Motion:
        """The road users at the ``K`` times ``k dt`` (k = 0..K-1) beside the ego trajectories
        (x, y, heading, speed) ``[C, K]`` (row k at time ``k dt``): the priority rule decided
        once at the ego's start, then one reaction step per interval."""
        return roll_together([self], [(x, y, heading, speed)], dt)[0]


def roll_together(
    forecasts: Sequence[Forecast], egos: Sequence[tuple[Tensor, ...]], dt: float
) -> list[Motion]:
    """:meth:`Forecast.roll` of each forecast beside its ego trajectories, all in one batch
    (forecasts of scenes of one world, sharing its reaction): the same motions, at the cost of
    one roll instead of one per scene."""
    first = forecasts[0]
    reaction, dtype = first.reaction, first.dtype
    if any(f.reaction is not reaction for f in forecasts):
        raise ValueError("forecasts rolled together share one reaction (one world's scenes)")
    egos = [tuple(t.to(dtype) for t in ego) for ego in egos]
    counts = [len(ego[0]) for ego in egos]
    x, y, heading, speed = (torch.cat(parts) for parts in zip(*egos, strict=True))
    if len(forecasts) == 1:
        fixed = first.fixed  # broadcast over the candidates
    else:
        fixed = {key: _rows([f.fixed[key] for f in forecasts], counts) for key in first.fixed}
    moving = {key: _rows([f.moving[key] for f in forecasts], counts) for key in first.moving}
    lane = _rows([f.ego_lane for f in forecasts], counts)

    def ego(k: int) -> dict[str, Tensor]:
        pose = {"x": x[:, k], "y": y[:, k], "heading": heading[:, k], "speed": speed[:, k]}
        return {**pose, "lane": lane}

    reaction.decide(fixed, moving, ego(0))
    poses = [reaction.poses(fixed, moving)[:3]]
    for k in range(1, x.shape[1]):
        reaction.step(fixed, moving, ego(k), dt)
        poses.append(reaction.poses(fixed, moving)[:3])
    ux, uy, uh = (torch.stack(p, -1) for p in zip(*poses, strict=True))
    return [Motion(*parts) for parts in zip(*(t.split(counts) for t in (ux, uy, uh)), strict=True)]


def _rows(parts: list[Tensor], counts: list[int]) -> Tensor:
    """One-row tensors `parts`, each repeated `counts` times, stacked (a fresh tensor)."""
    return torch.cat([p.expand(n, *p.shape[1:]) for p, n in zip(parts, counts, strict=True)])
