"""A highway-env scene in the TensorDict: what ``WorldEnv(scene=True)`` gives on the torch
backend, for the highway-env one (``make_env(..., scene=True)``)."""

from __future__ import annotations

from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import Transform

from bida.envs.convert import load_scene
from bida.envs.core.registry import make_world
from bida.envs.world.base import World
from bida.envs.world.env import SCENE_KEY, scene_spec


class SceneState(Transform):
    """After every reset and step of a ``GymEnv`` over a bida scenario, its scene read into a
    one-scene batched world, whose state goes under ``"scene"`` (public state only, as
    :func:`~bida.envs.convert.load_scene` reads it)."""

    def __init__(self) -> None:
        super().__init__(in_keys=[], out_keys=[SCENE_KEY])
        self._world: World | None = None

    def _scenario(self):
        return self.parent.base_env._env.unwrapped

    def _scene_world(self) -> World:
        if self._world is None:  # sized by the scenario's config, so the spec is fixed
            self._world = make_world(self._scenario().params, 1)
        return self._world

    def _read(self, tensordict: TensorDictBase) -> TensorDictBase:
        world = self._scene_world()
        load_scene(world, self._scenario())
        return tensordict.set(SCENE_KEY, world.state[0].clone())

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._read(next_tensordict)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._read(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec[SCENE_KEY] = scene_spec(self._scene_world().state[0])
        return observation_spec
