"""Hydra configuration: structured schemas for every group, composition, one-line errors.

``conf/`` holds the YAML; the dataclasses below (and the scenario / algorithm configs they build
on) are the schemas, so an unknown key or a wrong type fails at composition, and each
``__post_init__`` checks values. :func:`compose` is what scripts and notebooks call;
:func:`hydra_main` wraps a CLI entry point so that bad input ends with one line naming the key.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import hydra
from hydra._internal.utils import get_args_parser
from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException, MissingConfigException
from omegaconf import MISSING, DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from bida.baselines.rule import RuleConfig
from bida.envs.core.config import HighwayConfig, IntersectionConfig
from bida.envs.core.reward import RewardConfig
from bida.errors import ConfigError, require
from bida.motion.config import MotionConfig
from bida.paths import CONF_DIR
from bida.rl.configs import PPOConfig, SACConfig, TrainConfig, TRPOConfig
from bida.search.config import SearchConfig

BACKENDS = ("highway_env", "torch")
METHODS = ("bida", "mcts", "sac", "rule", "random")
"""Decision-makers ``bida.evaluate`` can run (``method=``): the search with the trained networks,
plain MCTS, the trained policy alone (greedy), the rule-based driver, uniform random."""
NEEDS_CHECKPOINT = ("bida", "sac")


@dataclass
class EnvIdentity:
    """Which scenario, simulated by which backend."""

    name: str = MISSING
    backend: str = "highway_env"


@dataclass
class HighwayEnvConfig(HighwayConfig, EnvIdentity):
    name: str = "highway"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_backend(self.backend)


@dataclass
class IntersectionEnvConfig(IntersectionConfig, EnvIdentity):
    name: str = "intersection"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_backend(self.backend)


def _check_backend(backend: str) -> None:
    require(
        backend in BACKENDS, "backend", f"must be one of {', '.join(BACKENDS)}, got {backend!r}"
    )


@dataclass
class EvalConfig:
    """Test episodes: how many, the seed of the first (episode i uses seed + i), and whether on
    highway-env the ego is driven by the lattice planner + MPC (``closed_loop``) or by
    highway-env's own controllers; with ``resume`` the episodes a killed run in the same run dir
    finished are kept, not run again."""

    episodes: int = 20
    seed: int = 0
    closed_loop: bool = True
    resume: bool = True
    progress: bool = True

    def __post_init__(self) -> None:
        require(self.episodes >= 1, "episodes", f"must be >= 1, got {self.episodes}")


@dataclass
class RecordConfig:
    """Rerun recordings of the first `episodes` test episodes (highway-env backend)."""

    enabled: bool = False
    episodes: int = 1

    def __post_init__(self) -> None:
        require(self.episodes >= 0, "episodes", f"must be >= 0, got {self.episodes}")


@dataclass
class Config:
    algo: Any = MISSING
    env: Any = MISSING
    reward: RewardConfig = field(default_factory=RewardConfig)
    seed: int = 0
    method: str = "rule"
    checkpoint: str | None = None
    eval: EvalConfig = field(default_factory=EvalConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    rule: RuleConfig = field(default_factory=RuleConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)


SCHEMAS = {
    ("env", "highway_schema"): HighwayEnvConfig,
    ("env", "intersection_schema"): IntersectionEnvConfig,
    ("algo", "sac_schema"): SACConfig,
    ("algo", "ppo_schema"): PPOConfig,
    ("algo", "trpo_schema"): TRPOConfig,
}


def register_schemas() -> None:
    store = ConfigStore.instance()
    store.store(name="config_schema", node=Config)
    for (group, name), node in SCHEMAS.items():
        store.store(group=group, name=name, node=node)


register_schemas()


def validate(cfg: DictConfig) -> DictConfig:
    """Run every group's value checks; raise :class:`ConfigError` naming the dotted key."""
    for key in ("env", "algo", "reward", "eval", "record", "rule", "train", "search", "motion"):
        try:
            OmegaConf.to_object(cfg[key])
        except ConfigError as error:
            raise error.under(key) from None
        except OmegaConfBaseException as error:
            raise _from_omegaconf(error) from None
    require(
        cfg.method in METHODS,
        "method",
        f"no method {cfg.method!r} (choose from {', '.join(METHODS)})",
    )
    require(
        cfg.method not in NEEDS_CHECKPOINT or bool(cfg.checkpoint),
        "checkpoint",
        f"method={cfg.method} needs checkpoint=<training run dir>",
    )
    return cfg


def compose(overrides: Sequence[str] = (), config_name: str = "config") -> DictConfig:
    """The config the CLI would build from `overrides`, validated (``bida.config.compose``)."""
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    try:
        with hydra.initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = hydra.compose(config_name=config_name, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as error:
        raise one_line_error(error) from None
    return validate(cfg)


def one_line_error(error: BaseException) -> ConfigError:
    """Reduce Hydra's / OmegaConf's multi-line messages to ``key: what is wrong``."""
    if isinstance(error, ConfigError):
        return error
    if isinstance(error, MissingConfigException) and error.missing_cfg_file:
        group, _, option = error.missing_cfg_file.rpartition("/")
        options = [o for o in error.options or [] if not o.endswith("_schema")]
        choices = f" (choose from {', '.join(options)})" if options else ""
        return ConfigError(group or option, f"no option {option!r}{choices}")
    cause = error
    while cause is not None:
        if isinstance(cause, OmegaConfBaseException) and getattr(cause, "full_key", None):
            return _from_omegaconf(cause)
        cause = cause.__cause__ or cause.__context__
    first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    return ConfigError("config", first)


def _from_omegaconf(error: OmegaConfBaseException) -> ConfigError:
    message = str(getattr(error, "msg", error)).strip().splitlines()[0]
    return ConfigError(str(error.full_key), message)


def _override_sets(args: Sequence[str]) -> list[list[str]]:
    """Override lists that cover every swept value (each with the others at their first value)."""
    parsed = [
        o
        for o in OverridesParser.create().parse_overrides(list(args))
        if not o.key_or_group.startswith("hydra")
    ]

    def line(override, value=None) -> str:
        if value is None:
            return override.input_line
        return f"{override.get_key_element()}={value}"

    firsts = [
        line(o, next(iter(o.sweep_string_iterator()))) if o.is_sweep_override() else line(o)
        for o in parsed
    ]
    sets = [firsts]
    for i, o in enumerate(parsed):
        if o.is_sweep_override():
            for value in list(o.sweep_string_iterator())[1:]:
                sets.append(firsts[:i] + [line(o, value)] + firsts[i + 1 :])
    return sets


def check_cli(args: Sequence[str], config_name: str = "config") -> None:
    """Compose the CLI's overrides (every swept value too) before Hydra starts a run."""
    overrides = get_args_parser().parse_args(list(args)).overrides  # Hydra's own CLI parsing
    try:
        sets = _override_sets(overrides)
    except HydraException as error:
        raise one_line_error(error) from None
    for override_set in sets:
        compose(override_set, config_name)


def hydra_main(config_name: str = "config") -> Callable:
    """``@hydra.main`` that first rejects bad input with one line (``error: key: message``)."""

    def decorate(task: Callable[[DictConfig], Any]) -> Callable[[], Any]:
        @functools.wraps(task)
        def run_task(cfg: DictConfig) -> Any:
            try:
                cfg = validate(cfg)
            except ConfigError as error:
                _exit_with(error)
            return task(cfg)

        hydra_entry = hydra.main(
            config_path=str(CONF_DIR), config_name=config_name, version_base="1.3"
        )(run_task)

        @functools.wraps(task)
        def entry() -> Any:
            try:
                check_cli(sys.argv[1:], config_name)
            except ConfigError as error:
                _exit_with(error)
            GlobalHydra.instance().clear()
            return hydra_entry()

        return entry

    return decorate


def _exit_with(error: ConfigError) -> None:
    print(f"error: {error}", file=sys.stderr)
    raise SystemExit(2)
