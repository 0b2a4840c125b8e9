"""Hydra configuration: structured schemas for every group, composition, one-line errors.

The dataclasses below (and the scenario / algorithm configs they build on) are the schemas and
hold every default, each documented where it is set; ``conf/`` only selects the groups and
overrides what a preset changes. An unknown key, a wrong type or a value outside a choice's enum
fails at composition, and each ``__post_init__`` checks values. :func:`compose` is what scripts
and notebooks call; :func:`hydra_main` wraps a CLI entry point so that bad input ends with one
line naming the key.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import logging
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import StrEnum, auto
from pathlib import Path
from typing import Any

import hydra
from hydra._internal.utils import get_args_parser
from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException, MissingConfigException
from hydra.types import RunMode
from omegaconf import MISSING, DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from bida.baselines.rule import RuleConfig
from bida.cli import fail
from bida.envs.core.config import HighwayConfig, IntersectionConfig
from bida.envs.core.reward import RewardConfig
from bida.errors import ConfigError, InputError, require
from bida.files import atomic_write
from bida.motion.config import MotionConfig
from bida.paths import CONF_DIR
from bida.rl.configs import LoggerConfig, PPOConfig, SACConfig, TrainConfig, TRPOConfig
from bida.rl.pretrained import SAFE_LANE_CHANGES, shipped_run
from bida.runtime import RuntimeConfig, apply_threads, resolve_threads, usable_cores
from bida.search.config import SearchConfig

log = logging.getLogger(__name__)


class Method(StrEnum):
    """The decision-makers ``bida.evaluate`` runs (``method=``)."""

    bida = auto()
    """the tree search with the trained networks (PUCT, prior, value network)"""
    mcts = auto()
    """plain MCTS (UCB1, random rollouts)"""
    sac = auto()
    """the trained policy alone, greedy"""
    rule = auto()
    """the rule-based driver (MOBIL on the highway, IDM + gap acceptance at the T)"""
    random = auto()
    """uniformly random meta-actions"""


NEEDS_CHECKPOINT = (Method.bida, Method.sac)


class Backend(StrEnum):
    """What simulates a scenario."""

    highway_env = auto()
    """highway-env itself, one scene per environment"""
    torch = auto()
    """the batched torch world"""


@dataclass
class EnvIdentity:
    """Which scenario, simulated by which backend."""

    name: str = MISSING
    """the scenario (each schema sets its own)"""
    backend: Backend = Backend.highway_env
    """what simulates it: highway-env or the batched torch world"""


@dataclass
class HighwayEnvConfig(HighwayConfig, EnvIdentity):
    """``env=highway``: the highway scenario's keys and its identity."""

    name: str = "highway"
    """the scenario"""


@dataclass
class IntersectionEnvConfig(IntersectionConfig, EnvIdentity):
    """``env=intersection``: the T-intersection scenario's keys and its identity."""

    name: str = "intersection"
    """the scenario"""


class SceneSource(StrEnum):
    """Where the batched world's episodes come from."""

    world = auto()
    """drawn by the world: scene ``i`` from seed ``eval.seed + i`` alone"""
    highway_env = auto()
    """highway-env's scene of each seed, converted: the episodes highway-env plays"""


@dataclass
class EvalConfig:
    """The test episodes of ``bida.evaluate``."""

    episodes: int = 20
    """test episodes to run"""
    seed: int = 0
    """seed of the first episode (episode i uses seed + i)"""
    closed_loop: bool = True
    """the ego is driven by the planner + MPC (false: by highway-env's controllers on
    highway_env, the decision level on the batched world)"""
    scenes: SceneSource = SceneSource.world
    """the batched world's episodes: its own scene of each seed, or highway-env's (the same
    episodes as env.backend=highway_env, for pairs across the backends)"""
    resume: bool = True
    """keep the episodes a killed run in the same run dir finished (highway_env)"""
    progress: bool = True
    """show a progress bar over the episodes"""

    def __post_init__(self) -> None:
        require(self.episodes >= 1, "episodes", f"must be >= 1, got {self.episodes}")
        require(self.seed >= 0, "seed", f"must be >= 0 (gymnasium's seeds are), got {self.seed}")


@dataclass
class RecordConfig:
    """Rerun recordings (highway_env backend): ``<run dir>/recordings/*.rrd``."""

    enabled: bool = False
    """record the test episodes"""
    episodes: int = 1
    """the first this many episodes"""

    def __post_init__(self) -> None:
        require(self.episodes >= 0, "episodes", f"must be >= 0, got {self.episodes}")


@dataclass
class Config:
    """bida's root config: the groups (``algo``, ``env``, ...) and the evaluation's choices."""

    algo: Any = MISSING
    """the algorithm (``algo=sac|ppo|trpo``)"""
    env: Any = MISSING
    """the scenario (``env=highway|intersection``)"""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """the reward's weights and constants"""
    seed: int = 0
    """seed of a training run (networks, exploration, environments)"""
    method: Method = Method.rule
    """the decision-maker bida.evaluate runs"""
    checkpoint: str | None = None
    """training run dir whose networks method=bida / sac use; null: the networks shipped for
    the scenario (``bida/pretrained``, see bida.rl.pretrained)"""
    eval: EvalConfig = field(default_factory=EvalConfig)
    """the test episodes"""
    record: RecordConfig = field(default_factory=RecordConfig)
    """recordings of test episodes"""
    rule: RuleConfig = field(default_factory=RuleConfig)
    """the rule-based drivers"""
    train: TrainConfig = field(default_factory=TrainConfig)
    """the training run"""
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    """the training run's TorchRL logger"""
    search: SearchConfig = field(default_factory=SearchConfig)
    """the tree search of method=bida / mcts"""
    motion: MotionConfig = field(default_factory=MotionConfig)
    """the lower level: lattice planner and MPC"""
    runtime: RuntimeConfig = field(default_factory=RuntimeConfig)
    """this process's compute threads"""


SCHEMAS = {
    ("env", "highway_schema"): HighwayEnvConfig,
    ("env", "intersection_schema"): IntersectionEnvConfig,
    ("algo", "sac_schema"): SACConfig,
    ("algo", "ppo_schema"): PPOConfig,
    ("algo", "trpo_schema"): TRPOConfig,
    ("reward", "default"): RewardConfig,
    ("train", "default"): TrainConfig,
    ("search", "default"): SearchConfig,
    ("motion", "default"): MotionConfig,
}
"""The structured configs Hydra finds by group and name: each option's schema (selected by its
YAML), and the ``default`` option of the groups whose defaults are their schema's alone."""


def register_schemas() -> None:
    """Put :data:`SCHEMAS` and the root schema into Hydra's config store."""
    store = ConfigStore.instance()
    store.store(name="config_schema", node=Config)
    for (group, name), node in SCHEMAS.items():
        store.store(group=group, name=name, node=node)


register_schemas()


def validate(cfg: DictConfig) -> DictConfig:
    """Run every group's value checks; raise :class:`ConfigError` naming the dotted key."""
    _reject_unknown_keys(cfg, "")
    _reject_env_reward(cfg)
    for key, node in cfg.items_ex(resolve=False):  # every group: env, algo, ..., runtime
        if isinstance(node, DictConfig):
            _check(node, str(key))
    require(cfg.seed >= 0, "seed", f"must be >= 0, got {cfg.seed}")
    require(
        not cfg.record.enabled or cfg.env.backend == Backend.highway_env,
        "record.enabled",
        "recordings are of highway-env episodes: add env.backend=highway_env",
    )
    if cfg.method in NEEDS_CHECKPOINT and not cfg.checkpoint:
        shipped_networks(cfg)  # the networks shipped for the scenario, or a ConfigError
    return cfg


def shipped_variant(cfg: DictConfig) -> str | None:
    """Which of a scenario's shipped networks a run takes where ``checkpoint`` is unset: those
    trained in the MDP its decider acts in. Where the scenario has the option (the highway),
    SAC's is ``env.ego_safe_lane_changes``'s; BIDA's search with ``search.safe_lane_changes``
    plans in that MDP too."""
    if "ego_safe_lane_changes" not in cfg.env:
        return None
    safe = cfg.env.ego_safe_lane_changes or (cfg.method == "bida" and cfg.search.safe_lane_changes)
    return SAFE_LANE_CHANGES if safe else None


def shipped_networks(cfg: DictConfig) -> Path:
    """The shipped run `cfg`'s method takes (:func:`shipped_variant`), or a ConfigError."""
    return shipped_run(cfg.env.name, shipped_variant(cfg))


def _reject_env_reward(cfg: DictConfig) -> None:
    """The reward has one home, the ``reward`` group: the scenario schema's ``reward`` field (for
    gymnasium's config dict) is replaced by it, so a value set under ``env.reward`` would be
    lost silently."""
    if "env" not in cfg or "reward" not in cfg.env:
        return
    default = RewardConfig()
    for key, value in cfg.env.reward.items():
        if value != getattr(default, str(key)):
            raise ConfigError(
                f"env.reward.{key}", f"the reward is its own group: set reward.{key}={value}"
            )


def _reject_unknown_keys(node: DictConfig, path: str) -> None:
    """Keys a schema does not have (Hydra's ``+key=value`` adds them even to structured
    configs) are errors, like unknown keys without the ``+``."""
    schema = OmegaConf.get_type(node)
    if not dataclasses.is_dataclass(schema):
        return
    fields = [f.name for f in dataclasses.fields(schema)]
    for name, child in node.items_ex(resolve=False):
        key = f"{path}.{name}" if path else str(name)
        if name not in fields:
            close = difflib.get_close_matches(str(name), fields, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise ConfigError(key, f"no such key in {schema.__name__}{hint}")
        if isinstance(child, DictConfig):
            _reject_unknown_keys(child, key)


def _check(node: DictConfig, key: str) -> None:
    """Build the structured config at `node` (dotted `key`), its nested ones first, so that a
    failed check names the whole path (``motion.lattice.dt``, not ``motion.dt``)."""
    for name, child in node.items_ex(resolve=False):
        if isinstance(child, DictConfig) and dataclasses.is_dataclass(OmegaConf.get_type(child)):
            _check(child, f"{key}.{name}")
    try:
        OmegaConf.to_object(node)
    except ConfigError as error:
        raise error.under(key) from None
    except OmegaConfBaseException as error:
        raise _from_omegaconf(error) from None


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
    parser = get_args_parser()  # Hydra's own CLI parsing, its errors one line
    parser.error = lambda message: fail(f"{parser.prog}: {message}")  # type: ignore[method-assign]
    overrides = parser.parse_args(list(args)).overrides
    try:
        sets = _override_sets(overrides)
    except HydraException as error:
        raise one_line_error(error) from None
    for override_set in sets:
        compose(override_set, config_name)
    for line in overrides:
        key, _, value = line.partition("=")
        if key.lstrip("+~") in ("hydra.run.dir", "hydra.sweep.dir"):
            _check_run_dir(key.lstrip("+~"), value)


def _check_run_dir(key: str, value: str) -> None:
    """A run dir given on the command line must be a directory or not exist yet."""
    require(bool(value.strip()), key, "is empty (it would write into the current directory)")
    path = Path(value)
    for parent in (path, *path.parents):
        if parent.exists():
            require(parent.is_dir(), key, f"{parent} is a file, not a directory")
            break


def concurrent_jobs() -> int:
    """How many jobs of this Hydra run compute at once: a joblib launcher's ``n_jobs`` inside a
    multirun (negative as joblib reads it: -1 all cores), else 1 (one run; the basic launcher
    runs its jobs one after another; Slurm gives each job its own cores)."""
    if not HydraConfig.initialized() or HydraConfig.get().mode != RunMode.MULTIRUN:
        return 1
    n_jobs = HydraConfig.get().launcher.get("n_jobs")
    if n_jobs is None:
        return 1
    return n_jobs if n_jobs > 0 else max(1, usable_cores() + 1 + n_jobs)


def hydra_main(config_name: str = "config") -> Callable:
    """``@hydra.main`` that first rejects bad input with one line (``error: key: message``)."""

    def decorate(task: Callable[[DictConfig], Any]) -> Callable[[], Any]:
        @functools.wraps(task)
        def run_task(cfg: DictConfig) -> Any:
            try:
                cfg = validate(cfg)
                jobs = concurrent_jobs()
                threads = resolve_threads(cfg.runtime.threads, jobs)
                apply_threads(threads)
                log.info("compute threads: %d (%d concurrent jobs)", threads, jobs)
                return task(cfg)
            except InputError as error:  # at start, or an input the task found unfit
                fail(str(error))

        hydra_entry = hydra.main(
            config_path=str(CONF_DIR), config_name=config_name, version_base="1.3"
        )(run_task)

        @functools.wraps(task)
        def entry() -> Any:
            try:
                check_cli(sys.argv[1:], config_name)
            except ConfigError as error:
                fail(str(error))
            GlobalHydra.instance().clear()
            return hydra_entry()

        return entry

    return decorate


def record_run_config(cfg: DictConfig, run_dir: Path) -> None:
    """``.hydra/config.yaml``, ``overrides.yaml`` and ``hydra.yaml``, as Hydra writes them, but
    only once the task has accepted `run_dir` (Hydra's own writing is off: a run refused for
    the dir it was pointed at must not rewrite the record of the run that owns it)."""
    folder = run_dir / ".hydra"
    folder.mkdir(parents=True, exist_ok=True)
    hydra_cfg = HydraConfig.get()
    records = {
        "config.yaml": cfg,
        "overrides.yaml": OmegaConf.create(list(hydra_cfg.overrides.task)),
        "hydra.yaml": OmegaConf.create({"hydra": OmegaConf.to_container(hydra_cfg)}),
    }
    for name, node in records.items():
        atomic_write(folder / name, lambda f, node=node: OmegaConf.save(node, f))
