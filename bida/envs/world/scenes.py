"""Which batched world serves which scenario, and scenes between highway-env and the worlds.

:func:`make_world` builds the world of a scenario config; :func:`load_scene` /
:func:`write_scene` convert between a highway-env scene and a world scene for either scenario;
:func:`scene_world` is a one-scene world holding a highway-env scene (for the search, tests).
"""

from __future__ import annotations

import torch

from bida.envs.highway import HighwayConfig
from bida.envs.intersection import IntersectionConfig
from bida.envs.world import highway, intersection
from bida.envs.world.base import World

WORLDS = {HighwayConfig: highway.HighwayWorld, IntersectionConfig: intersection.IntersectionWorld}
"""Scenario config type -> its batched world."""
_CONVERTERS = {highway.HighwayWorld: highway, intersection.IntersectionWorld: intersection}


def make_world(params: HighwayConfig | IntersectionConfig, batch: int, **kwargs) -> World:
    """The batched world of scenario config `params` (keywords: device, dtype, seed)."""
    return WORLDS[type(params)](params, batch, **kwargs)


def load_scene(world: World, env, index: int = 0) -> None:
    """Copy the highway-env scene of `env` into scene `index` of `world`."""
    _CONVERTERS[type(world)].load_scene(world, env, index)


def write_scene(world: World, env, index: int = 0) -> None:
    """Put scene `index` of `world` into the highway-env scenario `env`."""
    _CONVERTERS[type(world)].write_scene(world, env, index)


def scene_world(env, dtype: torch.dtype = torch.float32) -> World:
    """A one-scene world holding `env`'s current highway-env scene."""
    world = make_world(env.unwrapped.params, 1, dtype=dtype)
    load_scene(world, env)
    return world
