"""Scenes between the two backends: a highway-env scenario and one scene of a batched world.

:func:`load_scene` / :func:`write_scene` convert either scenario through its converter in the
registry; :func:`scene_world` is a one-scene world holding a highway-env scene (for the search
and tests), of the MDP its ego acts in (:func:`acting_params`). The converters use only the
public state of both sides.
"""

from __future__ import annotations

import dataclasses

import torch

from bida.envs.core.config import ScenarioConfig
from bida.envs.core.registry import make_world, scenario_spec
from bida.envs.world.base import World


def load_scene(world: World, env, index: int = 0) -> None:
    """Copy the highway-env scene of `env` into scene `index` of `world`."""
    scenario_spec(world.p).converter.load_scene(world, env, index)


def write_scene(world: World, env, index: int = 0) -> None:
    """Put scene `index` of `world` into the highway-env scenario `env`."""
    scenario_spec(world.p).converter.write_scene(world, env, index)


def acting_params(env) -> ScenarioConfig:
    """The scenario parameters of `env` (``env.unwrapped``) as its ego acts now: those of
    :func:`controlled_params` while a lower level drives it."""
    u = env.unwrapped
    return u.params if u.vehicle.controller is None else controlled_params(u.params)


def controlled_params(params: ScenarioConfig) -> ScenarioConfig:
    """`params` as the ego acts with a lower level attached (the closed loop's planner + MPC
    drive it): the decision level's speed controller, and so its crosswalk stops
    (``ego_crosswalk_stops``), do not act."""
    if getattr(params, "ego_crosswalk_stops", False):
        return dataclasses.replace(params, ego_crosswalk_stops=False)
    return params


def scene_world(env, dtype: torch.dtype = torch.float32) -> World:
    """A one-scene world holding `env`'s current highway-env scene, with room for as many
    vehicles as the scene has (a hand-built one may have more than its config's)."""
    u = env.unwrapped
    vehicles = max(len(u.road.vehicles) - 1, u.params.vehicles_count)
    params = dataclasses.replace(acting_params(env), vehicles_count=vehicles)
    world = make_world(params, 1, dtype=dtype)
    load_scene(world, env)
    return world
