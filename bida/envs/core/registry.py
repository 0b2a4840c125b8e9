"""The scenario registry: one :class:`ScenarioSpec` per scenario, the only place that maps a
scenario's name to its parts.

The parts above the core (the highway-env scenario, the batched world, the scene converters) are
named by import path and loaded on first use, as gymnasium's entry points are, so the core
imports nothing above it. Callers ask the registry (or a scenario or world object itself) instead
of switching on names or types.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from bida.envs.core.config import HighwayConfig, IntersectionConfig, ScenarioConfig
from bida.errors import ConfigError

if TYPE_CHECKING:
    from bida.envs.scenarios.base import Scenario
    from bida.envs.world.base import World


def _load(path: str) -> Any:
    module, _, attribute = path.partition(":")
    loaded = importlib.import_module(module)
    return getattr(loaded, attribute) if attribute else loaded


@dataclass(frozen=True)
class ScenarioSpec:
    """One scenario: its name (``env.name``), gymnasium id, config schema and where its
    highway-env scenario, batched world and scene converters live."""

    name: str
    gym_id: str
    config: type[ScenarioConfig]
    scenario_entry: str
    world_entry: str
    converter_entry: str

    @property
    def scenario_class(self) -> type[Scenario]:
        """The highway-env scenario (a gymnasium env)."""
        return _load(self.scenario_entry)

    @property
    def world_class(self) -> type[World]:
        """The batched torch world."""
        return _load(self.world_entry)

    @property
    def converter(self) -> ModuleType:
        """The module whose ``load_scene`` / ``write_scene`` move a scene between the two."""
        return _load(self.converter_entry)


SCENARIOS: dict[str, ScenarioSpec] = {
    spec.name: spec
    for spec in (
        ScenarioSpec(
            name="highway",
            gym_id="bida/highway-v0",
            config=HighwayConfig,
            scenario_entry="bida.envs.scenarios.highway:HighwayScenario",
            world_entry="bida.envs.world.highway:HighwayWorld",
            converter_entry="bida.envs.convert.highway",
        ),
        ScenarioSpec(
            name="intersection",
            gym_id="bida/t-intersection-v0",
            config=IntersectionConfig,
            scenario_entry="bida.envs.scenarios.intersection:IntersectionScenario",
            world_entry="bida.envs.world.intersection:IntersectionWorld",
            converter_entry="bida.envs.convert.intersection",
        ),
    )
}
"""Every scenario, by name."""


def scenario_spec(scenario: str | ScenarioConfig) -> ScenarioSpec:
    """The spec of a scenario given by name or by its config; a clear error for any other."""
    if isinstance(scenario, ScenarioConfig):
        for spec in SCENARIOS.values():
            if isinstance(scenario, spec.config):
                return spec
        raise TypeError(f"no scenario has the config {type(scenario).__name__}")
    if scenario not in SCENARIOS:
        raise ConfigError(
            "env.name", f"unknown scenario {scenario!r} (choose from {', '.join(SCENARIOS)})"
        )
    return SCENARIOS[scenario]


def register_gym_ids() -> None:
    """Register every scenario's gymnasium id (once per process: workers call it too)."""
    for spec in SCENARIOS.values():
        if spec.gym_id not in gym.registry:
            gym.register(id=spec.gym_id, entry_point=spec.scenario_entry)


def make_world(params: ScenarioConfig, batch: int, **kwargs) -> World:
    """The batched world of scenario config `params` (keywords: device, dtype, seed,
    scene_seeds)."""
    return scenario_spec(params).world_class(params, batch, **kwargs)


def seeded_world(params: ScenarioConfig, first_seed: int, batch: int, **kwargs) -> World:
    """A batched world whose scene ``i`` is drawn from seed ``first_seed + i`` alone: episode
    ``first_seed + i`` is the same scene in a world of any batch (keywords: device, dtype)."""
    seeds = range(first_seed, first_seed + batch)
    return make_world(params, batch, seed=first_seed, scene_seeds=seeds, **kwargs)
