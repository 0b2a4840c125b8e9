"""``python -m bida.evaluate``: seeded test episodes of a decision-maker, with the paper's metrics.

Episode ``i`` is seeded ``eval.seed + i`` for every method, so comparisons are paired. Writes
``episodes.csv`` (one row per episode) and ``results.json`` (one summary per scenario, density
and method) into the run directory, and prints the summary.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from bida.baselines.rule import RuleConfig, RuleDriver, take_over
from bida.config import hydra_main
from bida.envs import SCENARIOS
from bida.envs.torchrl_env import scenario_config
from bida.envs.traffic import SurroundingVehicle
from bida.errors import ConfigError
from bida.rl import load_agent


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
    error: str = ""


def make_decider(cfg: DictConfig) -> Callable[[gym.Env, np.ndarray], int]:
    """The decision-maker named by ``cfg.method``: (scene, observation) -> meta-action index."""
    if cfg.method == "rule":
        rule = RuleConfig(**OmegaConf.to_container(cfg.rule))
        if rule.direct:
            return _direct_rule_driver
        driver = RuleDriver(rule)
        return lambda env, obs: driver(env)
    if cfg.method == "random":
        rng = np.random.default_rng(cfg.eval.seed)
        return lambda env, obs: int(rng.integers(env.action_space.n))
    if cfg.method == "policy":
        policy, _ = load_agent(cfg.checkpoint)

        @torch.no_grad()
        def greedy(env, obs) -> int:
            return int(policy(torch.as_tensor(obs)).argmax())

        return greedy
    raise NotImplementedError(cfg.method)


def _direct_rule_driver(env: gym.Env, obs: np.ndarray) -> int:
    """Hand a fresh episode's ego to highway-env's IDM / MOBIL; the returned action is ignored."""
    if not isinstance(env.unwrapped.vehicle, SurroundingVehicle):
        take_over(env)
    return 0


def run_episode(
    env: gym.Env, decide: Callable, seed: int, method: str, scenario: str
) -> EpisodeResult:
    """Drive one seeded episode; a failure inside it is recorded, not raised."""
    row = EpisodeResult(
        method=method,
        scenario=scenario,
        vehicles_count=int(env.unwrapped.params.vehicles_count),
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
    decision_time, speed_sum = 0.0, 0.0
    try:
        obs, _ = env.reset(seed=seed)
        done, info = False, {}
        while not done:
            start = time.perf_counter()
            action = decide(env, obs)
            decision_time += time.perf_counter() - start
            obs, reward, terminated, truncated, info = env.step(action)
            row.episode_return += float(reward)
            row.decisions += 1
            speed_sum += float(info["speed"])
            done = terminated or truncated
    except Exception as error:  # noqa: BLE001 - an episode's failure is data, the sweep goes on
        traceback.print_exc()
        row.error = f"{type(error).__name__}: {error}"
        return row
    row.outcome = "collision" if info["crashed"] else "success" if info["success"] else "timeout"
    row.task_time = float(info["task_time"])
    row.invasive_actions = int(info["invasive_actions"])
    row.min_distance = float(info["episode_min_distance"])
    row.mean_speed = speed_sum / max(row.decisions, 1)
    row.mean_decision_ms = 1e3 * decision_time / max(row.decisions, 1)
    return row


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
                "errors": sum(r.outcome == "error" for r in rows),
                "mean_task_time_s": sum(times) / len(times) if times else None,
                "mean_return": _mean([r.episode_return for r in rows]),
                "invasive_actions": sum(r.invasive_actions for r in rows),
                "mean_decision_ms": _mean([r.mean_decision_ms for r in rows]),
            }
        )
    return summaries


def _mean(values: list[float]) -> float | None:
    finite = [v for v in values if not math.isnan(v)]
    return sum(finite) / len(finite) if finite else None


def write_results(out_dir: Path, results: list[EpisodeResult]) -> list[dict]:
    """``episodes.csv`` and ``results.json``, each written to a temporary file then renamed."""
    out_dir.mkdir(parents=True, exist_ok=True)
    fields = [f.name for f in dataclasses.fields(EpisodeResult)]
    tmp = out_dir / "episodes.csv.tmp"
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(dataclasses.asdict(r) for r in results)
    os.replace(tmp, out_dir / "episodes.csv")
    summaries = summarize(results)
    tmp = out_dir / "results.json.tmp"
    tmp.write_text(json.dumps(summaries, indent=2))
    os.replace(tmp, out_dir / "results.json")
    return summaries


def evaluate(cfg: DictConfig, out_dir: Path) -> list[dict]:
    """Run ``cfg.eval.episodes`` episodes of ``cfg.method`` on ``cfg.env``; write the results."""
    if cfg.env.backend != "highway_env":
        raise ConfigError("env.backend", "bida.evaluate runs episodes on highway_env for now")
    decide = make_decider(cfg)
    env = gym.make(SCENARIOS[cfg.env.name], config=scenario_config(cfg.env, cfg.reward))
    results = []
    for i in range(cfg.eval.episodes):
        results.append(run_episode(env, decide, cfg.eval.seed + i, cfg.method, cfg.env.name))
    env.close()
    return write_results(out_dir, results)


def format_summary(summary: dict) -> str:
    n = summary["episodes"]
    time_s = summary["mean_task_time_s"]
    return (
        f"{summary['scenario']} ({summary['vehicles_count']} SVs) {summary['method']}: "
        f"success {summary['successes']}/{n}, collisions {summary['collisions']}/{n}, "
        f"timeouts {summary['timeouts']}/{n}, errors {summary['errors']}, "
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
