"""The batched worlds as a TorchRL ``EnvBase`` with ``batch_size=[B]`` and auto-reset."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, OneHot, Unbounded
from torchrl.envs import EnvBase

from bida.envs.core.config import ScenarioConfig
from bida.envs.core.info import INFO_KEYS
from bida.envs.core.observation import FEATURES, observation_bounds
from bida.envs.core.registry import make_world

SCENE_KEY = "scene"
"""Where an env that exposes its scenes puts each one's world state (what the search reads)."""


def scene_spec(state: TensorDictBase) -> Composite:
    """The spec of a world's state ``[B, ...]`` (every field unbounded, its dtype kept)."""
    return Composite(
        {
            key: Unbounded(value.shape, dtype=value.dtype, device=value.device)
            for key, value in state.items()
        },
        shape=state.batch_size,
        device=state.device,
    )


class WorldEnv(EnvBase):
    """``B`` scenes of a batched world; the same observation, one-hot meta-actions, reward and
    info keys as the highway-env scenario wrapped by :func:`bida.envs.make.make_env`. Finished
    scenes are redrawn by TorchRL's partial reset (``_reset`` mask). With ``scene=True`` each
    output also holds the scenes' world state under ``"scene"`` (a state spec entry), for a
    policy that searches from it (``bida.search.module.SearchPolicy``); training leaves it out
    (a replay buffer would store it)."""

    batch_locked = True

    def __init__(
        self,
        params: ScenarioConfig,
        batch: int,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
        seed: int = 0,
        scene: bool = False,
    ) -> None:
        super().__init__(batch_size=torch.Size([batch]), device=device)
        self.world = make_world(params, batch, device=device, dtype=dtype, seed=seed)
        self.scene = scene
        actions = self.world.n_actions
        shape = (batch, params.observed_objects + 1, len(FEATURES))
        low, high = (b.to(torch.float32).expand(shape) for b in observation_bounds(params))
        self.observation_spec = Composite(
            observation=Bounded(low, high, shape, device=device, dtype=torch.float32),
            **{
                key: Unbounded((batch,), dtype=dtype_, device=device)
                for key, dtype_ in INFO_KEYS.items()
            },
            shape=(batch,),
            device=device,
        )
        if scene:
            self.observation_spec[SCENE_KEY] = scene_spec(self.world.state)
        self.action_spec = OneHot(actions, shape=(batch, actions), device=device)
        self.reward_spec = Unbounded((batch, 1), device=device)
        flag = Categorical(2, shape=(batch, 1), dtype=torch.bool, device=device)
        self.done_spec = Composite(
            done=flag,
            terminated=flag.clone(),
            truncated=flag.clone(),
            shape=(batch,),
            device=device,
        )

    def _scene(self) -> dict:
        return {SCENE_KEY: self.world.state.clone()} if self.scene else {}

    def _info_zeros(self) -> dict:
        b = self.batch_size[0]
        return {
            key: torch.zeros(b, dtype=dtype, device=self.device) for key, dtype in INFO_KEYS.items()
        }

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(-1)
        self.world.reset(mask)
        return TensorDict(
            {"observation": self.world.observe(), **self._info_zeros(), **self._scene()},
            batch_size=self.batch_size,
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = self.world.step(tensordict["action"].long().argmax(-1))
        terminated = out["terminated"][:, None]
        truncated = out["truncated"][:, None]
        fields = {key: out[key].to(dtype) for key, dtype in INFO_KEYS.items()}
        return TensorDict(
            {
                "observation": out["observation"],
                "reward": out["reward"].to(torch.float32)[:, None],
                "terminated": terminated,
                "truncated": truncated,
                "done": terminated | truncated,
                **fields,
                **self._scene(),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self.world.generator.manual_seed(seed)
