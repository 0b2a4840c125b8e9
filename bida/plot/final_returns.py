"""The final greedy return of every training run of a sweep, and the networks chosen by rule.

Each run's exported policy drives `scenes` scenes of the batched world, greedily, at the
decision level, seeded from `seed` (default 300 000: disjoint from the reported test seeds
0-199 of Tables II-IV and from the development seeds 100 000-): the run's final return is the
mean over the scenes of each scene's first episode return. Per scenario and algorithm the
table gives the mean over seeds and a 95 % bootstrap interval.

The rule that picks BIDA's networks (issue 18): in each scenario, the algorithm with the
highest mean final return wins; of its runs, the one whose final return is the median (the
lower middle one of an even count) is chosen, so that the networks are typical of the
algorithm, neither its luckiest seed nor its worst. BIDA with another algorithm's networks as
its prior takes that algorithm's median run by the same rule.
"""

from __future__ import annotations

import csv
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from bida.envs.core.registry import seeded_world
from bida.envs.make import scenario_params
from bida.errors import InputError
from bida.rl import load_agent
from bida.rl.checkpoint import read_meta
from bida.stats import bootstrap_mean

FINAL_SEED = 300_000
"""First scene seed of the final-return evaluation (disjoint from test and development seeds)."""


def training_runs(root: Path) -> list[Path]:
    """Every run dir below `root` with a checkpoint and its ``.hydra/config.yaml``."""
    return sorted(
        ckpt.parent.parent
        for ckpt in root.rglob("checkpoints/last.pt")
        if (ckpt.parent.parent / ".hydra" / "config.yaml").exists()
    )


def greedy_return(run: Path, scenes: int, seed: int = FINAL_SEED) -> float:
    """Mean first-episode return of `run`'s greedy policy over `scenes` batched-world scenes."""
    cfg = OmegaConf.load(run / ".hydra" / "config.yaml")
    actor = load_agent(run, env=cfg.env.name).actor
    world = seeded_world(scenario_params(cfg), seed, scenes)
    running = torch.ones(scenes, dtype=torch.bool)
    returns = torch.zeros(scenes, dtype=torch.float64)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        while running.any():
            observation = TensorDict(observation=world.observe(), batch_size=[scenes])
            action = actor(observation)["action"].argmax(-1)
            out = world.step(action)
            returns += out["reward"].double() * running
            running &= ~(out["terminated"] | out["truncated"])
    return float(returns.mean())


def training_time(run: Path) -> float:
    """Seconds `run` spent training (``metrics.csv``'s last ``wall_time_s``: resumes add on,
    the time between a kill and its resume does not count); NaN without a row."""
    with (run / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    return float(rows[-1]["wall_time_s"]) if rows else float("nan")


def final_returns(root: Path, scenes: int, seed: int = FINAL_SEED) -> list[dict]:
    """One row (scenario, algo, seed, step, final_return, wall_time_s, run) per training run
    below `root`."""
    rows = []
    for run in training_runs(root):
        cfg = OmegaConf.load(run / ".hydra" / "config.yaml")
        meta = read_meta(run / "checkpoints")
        rows.append(
            {
                "scenario": cfg.env.name,
                "algo": cfg.algo.name,
                "seed": int(cfg.seed),
                "step": int(meta["step"]),
                "final_return": greedy_return(run, scenes, seed),
                "wall_time_s": training_time(run),
                "run": str(run),
            }
        )
    if not rows:
        raise InputError(f"no training runs (checkpoints/last.pt, .hydra/config.yaml) under {root}")
    return rows


def by_algorithm(rows: list[dict]) -> dict[tuple[str, str], list[dict]]:
    """The rows grouped by (scenario, algorithm)."""
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for row in rows:
        groups[(row["scenario"], row["algo"])].append(row)
    return groups


def summarise(rows: list[dict]) -> list[dict]:
    """Per scenario and algorithm: seeds, mean final return and its 95 % bootstrap interval,
    the median training time of a run."""
    table = []
    for (scenario, algo), runs in sorted(by_algorithm(rows).items()):
        values = [r["final_return"] for r in runs]
        times = [r["wall_time_s"] for r in runs]
        low, high = bootstrap_mean(np.array(values))
        table.append(
            {
                "scenario": scenario,
                "algo": algo,
                "seeds": len(values),
                "mean": float(np.mean(values)),
                "low": float(low),
                "high": float(high),
                "wall_time_s": float(np.median(times)),
            }
        )
    return table


def medians(rows: list[dict]) -> dict[tuple[str, str], dict]:
    """Per (scenario, algorithm), its median run by final return (the lower middle one of an
    even count; ties by seed): the networks that BIDA uses with that algorithm as its prior."""
    picks = {}
    for key, runs in by_algorithm(rows).items():
        runs.sort(key=lambda r: (r["final_return"], r["seed"]))
        picks[key] = runs[(len(runs) - 1) // 2]
    return picks


def choose(rows: list[dict]) -> dict[str, dict]:
    """Per scenario, the run the rule picks (see the module's docstring)."""
    best: dict[str, dict] = {}
    for entry in summarise(rows):
        if entry["scenario"] not in best or entry["mean"] > best[entry["scenario"]]["mean"]:
            best[entry["scenario"]] = entry
    middle = medians(rows)
    return {scenario: middle[(scenario, e["algo"])] for scenario, e in best.items()}


def write_final_returns(rows: list[dict], out_csv: Path) -> None:
    with out_csv.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def markdown_table(rows: list[dict]) -> str:
    """The final-return table and the rule's choice, as Markdown."""
    lines = [
        "| scenario | algorithm | seeds | final greedy return, mean [95 % CI] "
        "| training time per run, median |",
        "|---|---|---|---|---|",
    ]
    for e in summarise(rows):
        lines.append(
            f"| {e['scenario']} | {e['algo'].upper()} | {e['seeds']} | "
            f"{e['mean']:.2f} [{e['low']:.2f}, {e['high']:.2f}] | {e['wall_time_s']:.0f} s |"
        )
    lines.append("")
    for (scenario, algo), pick in sorted(medians(rows).items()):
        lines.append(
            f"median of {scenario} {algo.upper()}: seed {pick['seed']} "
            f"(final return {pick['final_return']:.2f}, {pick['run']})"
        )
    for scenario, pick in sorted(choose(rows).items()):
        lines.append(
            f"chosen for {scenario}: {pick['algo'].upper()} seed {pick['seed']} "
            f"(final return {pick['final_return']:.2f}, {pick['run']})"
        )
    return "\n".join(lines)
