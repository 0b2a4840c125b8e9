"""``python -m bida.evaluate``: seeded test episodes of a decision-maker, with the paper's metrics.

Episode ``i`` is seeded ``eval.seed + i`` for every method, so comparisons are paired. On
``env.backend=highway_env`` each episode is a highway-env scenario reset with that seed; on
``env.backend=torch eval.closed_loop=false`` all episodes run at once, at the decision level, as
the scenes of one batched world (scene ``i`` is episode ``eval.seed + i``, drawn from that
seed alone: the same scene in a run of any ``eval.episodes``). Writes ``episodes.csv`` (one
row per episode) and ``results.json`` (one summary per scenario, density and method) into the
run directory, and prints the summary.
"""

from __future__ import annotations

import logging
import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from torch import Tensor
from tqdm import tqdm

from bida.config import (
    NEEDS_CHECKPOINT,
    Backend,
    SceneSource,
    hydra_main,
    record_run_config,
    shipped_networks,
)
from bida.deciders import make_batched_decider, make_decider
from bida.envs.convert import controlled_params, load_scene
from bida.envs.core import collision, invasive
from bida.envs.core.registry import make_world, seeded_world
from bida.envs.make import make_scenario, scenario_params
from bida.envs.world.base import World
from bida.errors import InputError, require
from bida.memory import require_memory, row_bytes
from bida.motion.batched import BatchedLowerLevel
from bida.motion.closed_loop import EpisodeTrace, LowerLevel
from bida.recording import Recorder
from bida.results_dir import ResultsDir, open_results_dir
from bida.search import SearchResult

log = logging.getLogger(__name__)


@dataclass
class EpisodeResult:
    """One test episode, as a row of ``episodes.csv``."""

    method: str
    scenario: str
    vehicles_count: int
    seed: int
    outcome: str  # success | collision | timeout | error
    task_time: float
    invasive_actions: int
    min_distance: float
    mean_speed: float
    episode_return: float
    decisions: int
    mean_decision_ms: float
    tracking_error_m: float = math.nan  # closed loop: RMS lateral distance to the planned path
    mpc_fallbacks: int = 0  # closed loop: simulation steps the MPC fell back to braking
    plans_comfort: int = 0  # closed loop: decisions the planner answered with a comfort fallback
    plans_emergency: int = 0  # ... with an emergency one (bida.motion.lattice.TIERS)
    mean_tree_nodes: float = math.nan  # search methods: nodes per decision's tree (root included)
    mean_tree_depth: float = math.nan  # search methods: depth of its deepest node
    collision_with: str = ""  # vehicle | pedestrian | offroad (bida.envs.core.collision)
    collision_role: str = ""  # leader, follower, side, priority, crossing, wreck, pedestrian:cw
    collision_phase: str = ""  # approach | at_line | arc | exit | lane_keeping | lane_change
    invasive_cut_in: int = 0  # invasive_actions by category (bida.envs.core.invasive)
    invasive_junction: int = 0
    invasive_crosswalk: int = 0
    invasive_other: int = 0
    hard_braking_onsets: int = 0  # the earlier count, a diagnostic (bida.envs.core.invasive)
    error: str = ""


def run_episode(
    env,
    decide: Callable,
    seed: int,
    method: str,
    scenario: str,
    lower: LowerLevel | None = None,
    record: Path | None = None,
) -> EpisodeResult:
    """Drive one seeded episode (through the planner + MPC `lower` when given, into a Rerun
    recording at `record` when given); a failure inside it is recorded, not raised."""
    row = _unfinished(method, scenario, int(env.unwrapped.params.vehicles_count), seed)
    decision_time, speed_sum = 0.0, 0.0
    trees = TreeSizes(1)
    recorder = None
    try:
        obs, _ = env.reset(seed=seed)
        if lower is not None:
            lower.attach(env, seed)
        recorder = Recorder(record, env, lower) if record is not None else None
        done, info = False, {}
        while not done:
            start = time.perf_counter()
            action = decide(env, obs)
            decision_time += time.perf_counter() - start
            last = getattr(decide, "last", None)
            trees.add(last, torch.ones(1, dtype=torch.bool))
            if recorder is not None:
                recorder.decision(None if last is None else last.tree.export(last.action), action)
            obs, reward, terminated, truncated, info = env.step(action)
            if recorder is not None:
                recorder.step(env, info, lower)
            row.episode_return += float(reward)
            row.decisions += 1
            speed_sum += float(info["speed"])
            done = terminated or truncated
    except InputError:  # the input is unfit for every episode: the run stops, with one line
        raise
    except Exception as error:  # noqa: BLE001 - an episode's failure is data, the sweep goes on
        traceback.print_exc()
        row.error = f"{type(error).__name__}: {error}"
        return row
    finally:
        if recorder is not None:
            recorder.close()
    _finish(row, info, speed_sum, decision_time, _crosswalks(env.unwrapped))
    trees.finish(row, 0)
    if lower is not None:
        _finish_lower_level(row, lower.trace)
    return row


def _finish_lower_level(row: EpisodeResult, trace: EpisodeTrace) -> None:
    """A closed-loop row's tracking error, MPC fallbacks and fallback plans."""
    if trace.steps:
        row.tracking_error_m = float(np.sqrt(np.mean(trace.column("lateral_error") ** 2)))
        row.mpc_fallbacks = int(trace.column("fallback").sum())
        row.plans_comfort = trace.plan_tiers["comfort"]
        row.plans_emergency = trace.plan_tiers["emergency"]


def _unfinished(method: str, scenario: str, vehicles: int, seed: int) -> EpisodeResult:
    """A row that says "error" until the episode is finished."""
    return EpisodeResult(
        method=method,
        scenario=scenario,
        vehicles_count=vehicles,
        seed=seed,
        outcome="error",
        task_time=math.nan,
        invasive_actions=0,
        min_distance=math.nan,
        mean_speed=math.nan,
        episode_return=0.0,
        decisions=0,
        mean_decision_ms=math.nan,
    )


def _crosswalks(source) -> tuple[str, ...]:
    """The names of a scenario's (or world's) crosswalks, in the order collision codes use."""
    return tuple(cw.name for cw in getattr(source, "crosswalks", ()))


def _finish(
    row: EpisodeResult, info, speed_sum: float, decision_time: float, crosswalks: tuple[str, ...]
) -> None:
    """Fill a row from an episode's last info (a mapping of scalars)."""
    if info["crashed"]:
        row.outcome = "collision"
        codes = (int(info[key]) for key in collision.KEYS)
        for key, name in collision.names(*codes, crosswalks).items():
            setattr(row, key, name)
    elif info["success"]:
        row.outcome = "success"
    elif info.get("no_feasible_plan", False):
        row.outcome = "no_feasible_plan"
    else:
        row.outcome = "timeout"
    row.task_time = float(info["task_time"]) if info["success"] else math.nan
    for key in ("invasive_actions", *invasive.KEYS, "hard_braking_onsets"):
        setattr(row, key, int(info[key]))
    row.min_distance = float(info["episode_min_distance"])
    row.mean_speed = speed_sum / max(row.decisions, 1)
    row.mean_decision_ms = 1e3 * decision_time / max(row.decisions, 1)


# --- the batched world: every episode at once ----------------------------------------------
BATCHED_INFO = (
    "crashed",
    "success",
    "no_feasible_plan",
    "task_time",
    "invasive_actions",
    *invasive.KEYS,
    "hard_braking_onsets",
    "episode_min_distance",
    *collision.KEYS,
)
"""The world's outcome fields an episode's row is filled from."""


def run_batched_episodes(cfg: DictConfig) -> list[EpisodeResult]:
    """``cfg.eval.episodes`` episodes as the scenes of one batched world, stepped until every
    scene has ended once (each ego through planner + MPC with ``eval.closed_loop``, in float64
    as highway-env); a failure ends the still-running episodes as errors."""
    world = batched_world(cfg)
    n = world.batch
    params = world.p
    seeds = range(cfg.eval.seed, cfg.eval.seed + n)
    lower = (
        BatchedLowerLevel(OmegaConf.to_object(cfg.motion), world, seeds)
        if cfg.eval.closed_loop
        else None
    )
    decide = make_batched_decider(cfg, world)
    rows = [
        _unfinished(cfg.method, cfg.env.name, params.vehicles_count, cfg.eval.seed + i)
        for i in range(n)
    ]
    running = torch.ones(n, dtype=torch.bool)
    returns, speed_sum = torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.float64)
    decisions, decision_time = torch.zeros(n, dtype=torch.long), 0.0
    trees = TreeSizes(n)
    bar = tqdm(
        total=n,
        desc=f"{cfg.env.name} {params.vehicles_count} {cfg.method}",
        disable=not cfg.eval.progress,
    )
    try:
        while running.any():
            if lower is not None:
                lower.active = running
            start = time.perf_counter()
            with torch.no_grad():
                action = decide(world, world.observe().float())  # highway-env's dtype
            decision_time += time.perf_counter() - start
            trees.add(getattr(decide, "last", None), running)
            out = world.step(action)
            returns += out["reward"].double() * running
            speed_sum += out["speed"].double() * running
            decisions += running.long()
            ended = running & (out["terminated"] | out["truncated"])
            for i in ended.nonzero().flatten().tolist():
                rows[i].episode_return, rows[i].decisions = float(returns[i]), int(decisions[i])
                info = {key: out[key][i].item() for key in BATCHED_INFO}
                time_per_scene = decision_time / n  # the batch's time, shared
                _finish(rows[i], info, float(speed_sum[i]), time_per_scene, _crosswalks(world))
                trees.finish(rows[i], i)
                if lower is not None:
                    _finish_lower_level(rows[i], lower.levels[i].trace)
            running &= ~ended
            bar.update(int(ended.sum()))
    except InputError:
        raise
    except Exception as error:  # noqa: BLE001 - recorded: the sweep goes on
        traceback.print_exc()
        for i in running.nonzero().flatten().tolist():
            rows[i].episode_return, rows[i].decisions = float(returns[i]), int(decisions[i])
            rows[i].error = f"{type(error).__name__}: {error}"
    bar.close()
    return rows


def batched_world(cfg: DictConfig) -> World:
    """The batched world of an evaluation: a scene per episode, drawn by the world or
    converted from highway-env (``eval.scenes``), of the MDP its egos act in (planner + MPC
    with ``eval.closed_loop``: float64, as highway-env)."""
    params = scenario_params(cfg)
    n = cfg.eval.episodes
    closed = cfg.eval.closed_loop
    if closed:
        params = controlled_params(params)
    dtype = torch.float64 if closed else torch.float32
    scene = row_bytes(make_world(params, 1, dtype=dtype).state)
    require_memory("eval.episodes", n * scene, f"a batched world of {n} scenes")
    world = seeded_world(params, cfg.eval.seed, n, dtype=dtype)
    if cfg.eval.scenes == SceneSource.highway_env:
        env = make_scenario(cfg)
        for i in range(n):
            env.reset(seed=cfg.eval.seed + i)
            load_scene(world, env, i)
        env.close()
    return world


class TreeSizes:
    """Per episode, the search trees' node counts and depths summed over its decisions (for
    deciders that search: their ``last`` result), so a row gets their means."""

    def __init__(self, episodes: int) -> None:
        self.nodes = torch.zeros(episodes, dtype=torch.float64)
        self.depth = torch.zeros(episodes, dtype=torch.float64)
        self.searches = torch.zeros(episodes, dtype=torch.float64)

    def add(self, result: SearchResult | None, running: Tensor) -> None:
        """Count the trees of one decision in the episodes still `running` ``[episodes]``."""
        if result is None:
            return
        nodes, depth = result.tree.size()
        live = running.to(torch.float64)
        self.nodes += nodes.cpu().double() * live
        self.depth += depth.cpu().double() * live
        self.searches += live

    def finish(self, row: EpisodeResult, index: int) -> None:
        if self.searches[index] > 0:
            row.mean_tree_nodes = float(self.nodes[index] / self.searches[index])
            row.mean_tree_depth = float(self.depth[index] / self.searches[index])


def summarize(results: list[EpisodeResult]) -> list[dict]:
    """One summary per (scenario, vehicles_count, method)."""
    groups: dict[tuple, list[EpisodeResult]] = {}
    for r in results:
        groups.setdefault((r.scenario, r.vehicles_count, r.method), []).append(r)
    summaries = []
    for (scenario, vehicles, method), rows in groups.items():
        times = [r.task_time for r in rows if r.outcome == "success"]
        summaries.append(
            {
                "scenario": scenario,
                "vehicles_count": vehicles,
                "method": method,
                "episodes": len(rows),
                "collisions": sum(r.outcome == "collision" for r in rows),
                "successes": sum(r.outcome == "success" for r in rows),
                "timeouts": sum(r.outcome == "timeout" for r in rows),
                "no_feasible_plans": sum(r.outcome == "no_feasible_plan" for r in rows),
                "errors": sum(r.outcome == "error" for r in rows),
                "mean_task_time_s": sum(times) / len(times) if times else None,
                "mean_return": _mean([r.episode_return for r in rows]),
                "invasive_actions": sum(r.invasive_actions for r in rows),
                "mean_decision_ms": _mean([r.mean_decision_ms for r in rows]),
                "mean_tree_nodes": _mean([r.mean_tree_nodes for r in rows]),
                "mean_tree_depth": _mean([r.mean_tree_depth for r in rows]),
            }
        )
    return summaries


def _mean(values: list[float]) -> float | None:
    finite = [v for v in values if not math.isnan(v)]
    return sum(finite) / len(finite) if finite else None


def row_key(row: EpisodeResult) -> tuple:
    """What identifies a row in a run dir (its order there, too)."""
    return (row.scenario, row.vehicles_count, row.method, row.seed)


def evaluate(cfg: DictConfig, out_dir: Path) -> list[dict]:
    """Run ``cfg.eval.episodes`` episodes of ``cfg.method`` on ``cfg.env``; write the results
    beside those of other methods, densities and seeds already in `out_dir`
    (:mod:`bida.results_dir`)."""
    require(
        cfg.env.backend == Backend.torch or cfg.eval.scenes == SceneSource.world,
        "eval.scenes",
        "chooses the batched world's episodes: it needs env.backend=torch",
    )
    if cfg.method in NEEDS_CHECKPOINT and not cfg.checkpoint:
        cfg.checkpoint = str(shipped_networks(cfg))
        log.info("method=%s on the shipped networks %s", cfg.method, cfg.checkpoint)
    with open_results_dir(out_dir, cfg, EpisodeResult, row_key) as store:
        if HydraConfig.initialized():
            record_run_config(cfg, out_dir)
        seeds = range(cfg.eval.seed, cfg.eval.seed + cfg.eval.episodes)
        this_run = (cfg.env.name, cfg.env.vehicles_count, cfg.method)
        claimed = store.claim(lambda row: row_key(row)[:3] == this_run and row.seed in seeds)
        if cfg.env.backend == "torch":
            return store.write(run_batched_episodes(cfg), summarize)
        done = {k[-1]: r for k, r in claimed.items() if r.outcome != "error"}
        return run_scenario_episodes(cfg, out_dir, done if cfg.eval.resume else {}, store)


def run_scenario_episodes(
    cfg: DictConfig, out_dir: Path, done: dict[int, EpisodeResult], store: ResultsDir
) -> list[dict]:
    """The episodes on highway-env, one after another, each written when it ends (a killed
    run keeps them); those in `done` (by seed, from a killed run) are kept, not run again."""
    decide = make_decider(cfg)
    env = make_scenario(cfg)
    direct = cfg.method == "rule" and cfg.rule.direct  # highway-env's IDM drives the ego itself
    lower = (
        LowerLevel(OmegaConf.to_object(cfg.motion)) if cfg.eval.closed_loop and not direct else None
    )
    results = []
    label = f"{cfg.env.name} {cfg.env.vehicles_count} {cfg.method}"
    for i in tqdm(range(cfg.eval.episodes), desc=label, disable=not cfg.eval.progress):
        seed = cfg.eval.seed + i
        if seed in done:
            results.append(done[seed])
            continue
        record = None
        if cfg.record.enabled and i < cfg.record.episodes:
            name = f"{cfg.env.name}_{cfg.env.vehicles_count}_{cfg.method}_seed{seed}.rrd"
            record = out_dir / "recordings" / name
        results.append(run_episode(env, decide, seed, cfg.method, cfg.env.name, lower, record))
        store.write(results, summarize)
    env.close()
    return store.write(results, summarize)


def format_summary(summary: dict) -> str:
    n = summary["episodes"]
    time_s = summary["mean_task_time_s"]
    return (
        f"{summary['scenario']} ({summary['vehicles_count']} SVs) {summary['method']}: "
        f"success {summary['successes']}/{n}, collisions {summary['collisions']}/{n}, "
        f"timeouts {summary['timeouts']}/{n}, no feasible plan {summary['no_feasible_plans']}/{n}, "
        f"errors {summary['errors']}, "
        f"mean task time {'-' if time_s is None else f'{time_s:.2f} s'}, "
        f"invasive actions {summary['invasive_actions']}, "
        f"mean return {summary['mean_return']:.2f}"
    )


@hydra_main()
def main(cfg: DictConfig) -> None:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    for summary in evaluate(cfg, out_dir):
        print(format_summary(summary))
    print(f"results in {out_dir}")


if __name__ == "__main__":
    main()
