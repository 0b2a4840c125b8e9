"""Fig. 3: mean episodic reward vs update step per algorithm, 90 % confidence band over seeds.

Reads every ``metrics.csv`` below a (multi)run directory together with the run's
``.hydra/config.yaml`` (scenario, algorithm, seed). Each run's episode rewards are averaged in
`bins` equal step bins (a bin without a finished episode keeps the previous value); across
seeds, the curve is the mean and the band the 5th-95th percentile of a bootstrap of the mean.
"""

from __future__ import annotations

import csv
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from bida.errors import InputError  # noqa: E402


def read_runs(root: Path, by_folder: bool = False) -> dict[tuple[str, str, str], list[np.ndarray]]:
    """(scenario, algorithm, group) -> one ``[n, 2]`` array (step, episode_reward) per seed; the
    group is the run's top folder under `root` where `by_folder` (two sweeps side by side),
    else empty."""
    runs: dict[tuple[str, str, str], list[np.ndarray]] = defaultdict(list)
    for metrics in sorted(root.rglob("metrics.csv")):
        config = metrics.parent / ".hydra" / "config.yaml"
        if not config.exists():
            continue
        cfg = OmegaConf.load(config)
        with metrics.open() as f:
            rows = [
                (float(r["step"]), float(r["episode_reward"]))
                for r in csv.DictReader(f)
                if r.get("episode_reward")
            ]
        if rows:
            group = metrics.relative_to(root).parts[0] if by_folder else ""
            runs[(cfg.env.name, cfg.algo.name, group)].append(np.array(rows))
    return runs


def binned(run: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mean reward of the episodes that ended in each step bin, carried forward over gaps."""
    out = np.full(len(edges) - 1, np.nan)
    index = np.clip(np.searchsorted(edges, run[:, 0], side="right") - 1, 0, len(out) - 1)
    for i in range(len(out)):
        chosen = run[index == i, 1]
        if chosen.size:
            out[i] = chosen.mean()
        elif i > 0:
            out[i] = out[i - 1]
    first = np.flatnonzero(~np.isnan(out))
    if first.size:
        out[: first[0]] = out[first[0]]
    return out


def bootstrap_band(
    values: np.ndarray, level: float = 0.9, resamples: int = 2000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Percentile bootstrap of the mean over axis 0 (seeds): the `level` two-sided band."""
    n = values.shape[0]
    if n == 0:
        raise ValueError("a confidence band needs at least one seed")
    if n == 1:
        return values[0], values[0]
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, n, size=(resamples, n))
    means = values[picks].mean(axis=1)
    tail = (1 - level) / 2 * 100
    return np.percentile(means, tail, axis=0), np.percentile(means, 100 - tail, axis=0)


def reward_curves(root: Path, bins: int = 50, by_folder: bool = False) -> list[dict]:
    """Rows (scenario, algo, group, step, mean, low, high, seeds) of every curve below `root`
    (see :func:`read_runs` for the group)."""
    rows = []
    for (scenario, algo, group), runs in sorted(read_runs(root, by_folder).items()):
        top = max(run[:, 0].max() for run in runs)
        edges = np.linspace(0.0, top, bins + 1)
        values = np.stack([binned(run, edges) for run in runs])
        low, high = bootstrap_band(values)
        centres = (edges[:-1] + edges[1:]) / 2
        for step, mean, lo, hi in zip(centres, values.mean(0), low, high, strict=True):
            rows.append(
                {
                    "scenario": scenario,
                    "algo": algo,
                    "group": group,
                    "step": float(step),
                    "mean": float(mean),
                    "low": float(lo),
                    "high": float(hi),
                    "seeds": len(runs),
                }
            )
    return rows


def plot_curves(
    root: Path, out_png: Path, out_csv: Path, bins: int = 50, by_folder: bool = False
) -> list[dict]:
    """Draw Fig. 3 (one panel per scenario; a curve per algorithm, and per top folder under
    `root` where `by_folder`) and write the CSV it is drawn from."""
    rows = reward_curves(root, bins, by_folder)
    if not rows:
        raise InputError(f"no training runs (metrics.csv + .hydra/config.yaml) under {root}")
    with out_csv.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    scenarios = sorted({r["scenario"] for r in rows})
    fig, axes = plt.subplots(1, len(scenarios), figsize=(6 * len(scenarios), 4), squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        for algo, group in sorted(
            {(r["algo"], r["group"]) for r in rows if r["scenario"] == scenario}
        ):
            curve = [
                r for r in rows if (r["scenario"], r["algo"], r["group"]) == (scenario, algo, group)
            ]
            steps = [r["step"] for r in curve]
            name = f"{algo.upper()} {group}".strip()
            (line,) = ax.plot(
                steps, [r["mean"] for r in curve], label=f"{name} ({curve[0]['seeds']} seeds)"
            )
            ax.fill_between(
                steps,
                [r["low"] for r in curve],
                [r["high"] for r in curve],
                color=line.get_color(),
                alpha=0.25,
            )
        ax.set_title(scenario)
        ax.set_xlabel("update step")
        ax.set_ylabel("episodic reward")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
    return rows
