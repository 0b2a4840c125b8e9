"""The closed loop on a batched world: planner + MPC for the ego of every scene.

:class:`BatchedLowerLevel` is the worlds' :class:`~bida.envs.world.base.WorldEgoController`:
one :class:`~bida.motion.closed_loop.LowerLevel` per scene, each reading its scene through a
:class:`~bida.motion.scene.WorldScene`, so the semantics are the highway-env closed loop's
(plans at each decision, the MPC at every simulation step, the fallbacks, "no feasible plan"
ending the episode). The scenes share one lattice planner and one CasADi solver (each keeps its
own warm start); the planners of all scenes run in step, their reactive predictions rolled as one
batch (:func:`~bida.motion.prediction.answered_together`), the rest scene by scene.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import torch
from torch import Tensor

from bida.envs.world.base import World
from bida.motion.closed_loop import LowerLevel
from bida.motion.config import MotionConfig, PredictionKind
from bida.motion.lattice import LatticePlanner
from bida.motion.mpc import MPC
from bida.motion.prediction import answered_together
from bida.motion.scene import WorldEgos, WorldForecasts, WorldScene


class BatchedLowerLevel:
    """Planner + MPC driving the ego of every scene of `world` (attached as its
    ``ego_controller``); `seeds` name the scenes' episodes in their traces."""

    def __init__(self, cfg: MotionConfig, world: World, seeds: Sequence[int]) -> None:
        planner, mpc = LatticePlanner(cfg.lattice), MPC(cfg.mpc)
        interactive = cfg.prediction == PredictionKind.interactive
        self.egos = WorldEgos(world)
        self.forecasts = WorldForecasts(world) if interactive else None
        self.levels = []
        for index, seed in enumerate(seeds):
            level = LowerLevel(cfg, planner=planner, mpc=copy.copy(mpc))
            level.attach_scene(WorldScene(world, index, self.egos, self.forecasts), seed)
            self.levels.append(level)
        self.active = torch.ones(world.batch, dtype=torch.bool)
        """the scenes whose episodes run (the evaluation clears those that ended)"""
        world.ego_controller = self

    def _live(self, world: World) -> list[int]:
        """Active scenes whose episode has not ended within this decision (highway-env stops
        simulating an ended episode; the world steps it on, undriven)."""
        s = world.state
        ended = s["crashed"][:, 0] | s["success"] | world.no_feasible_plan
        return (self.active & ~ended.cpu()).nonzero().flatten().tolist()

    def decide(self, world: World) -> None:
        self.egos.read()
        if self.forecasts is not None:
            self.forecasts.read()
        answered_together([self.levels[index].deciding() for index in self._live(world)])

    def control(self, world: World) -> tuple[Tensor, Tensor]:
        controls = torch.zeros(2, world.batch, dtype=torch.float64)
        live = self._live(world)
        if live:
            self.egos.read()
            hold = world.hold_steering().tolist()
            driven = [self.levels[i].control(hold=hold[i]) for i in live]
            controls[:, live] = torch.tensor(driven, dtype=torch.float64).T
        accel, steering = controls.to(world.device)
        return accel, steering
