"""``python -m bida.compare <run dir>...``: runs of ``bida.evaluate`` side by side, and paired.

Where :mod:`bida.report` pools runs into the paper's tables by (scenario, SVs, method), this
keeps every run apart (e.g. one per search variant) and labels it by its directory relative to
``--root`` (default: the runs' common parent). Each row: successes, collisions and timeouts out
of its episodes with 95 % Wilson intervals, mean invasive actions per episode and mean task time
with bootstrap intervals, and the mean tree size for the searches. ``--paired A B`` (labels)
compares two runs on the seeds both ran: the paired difference in successes (percentage
points, bootstrap interval), the seeds with the same outcome, the seeds where only one collided
(an exact two-sided sign test on them, McNemar's), the paired mean difference of invasive
actions, the task times of the seeds only one run succeeded on, the paired task-time difference
where both succeeded, and for closed-loop runs the RMS tracking error per episode, paired.

    python -m bida.compare multirun/issue12/highway_20/* [--paired bida_cv_gumbel sac]
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from bida.cli import Parser, one_line_errors
from bida.report import read_episodes
from bida.stats import bootstrap_mean, wilson_count

COMPARED_COLUMNS = ("seed", "outcome", "task_time", "invasive_actions")
"""The ``episodes.csv`` columns a comparison reads (``mean_tree_nodes`` where present)."""


def load_runs(dirs: list[Path], root: Path | None) -> dict[str, dict[int, dict]]:
    """Each run's episodes by seed, labelled by its directory relative to `root` (links kept:
    a run linked under `root` is labelled by its link)."""
    absolute = [os.path.abspath(d) for d in dirs]
    base = os.path.abspath(root) if root else os.path.commonpath(absolute)
    if len(dirs) == 1 and root is None:
        base = os.path.dirname(absolute[0])
    runs = {}
    for d, full in zip(dirs, absolute, strict=True):
        path = d / "episodes.csv"
        if path.exists():
            label = os.path.relpath(full, base)
            rows = read_episodes(path, COMPARED_COLUMNS)
            runs[label] = {int(row["seed"]): row for row in rows}
    return runs


def _count(rows: list[dict], outcome: str) -> str:
    k, n = sum(row["outcome"] == outcome for row in rows), len(rows)
    low, high = wilson_count(k, n)
    return f"{k} [{low:.0f}, {high:.0f}]"


def _mean(values: list[float], digits: int) -> str:
    values = [v for v in values if not math.isnan(v)]
    if not values:
        return "-"
    low, high = bootstrap_mean(np.array(values))
    return f"{np.mean(values):.{digits}f} [{float(low):.{digits}f}, {float(high):.{digits}f}]"


def table(runs: dict[str, dict[int, dict]]) -> list[str]:
    lines = [
        "| run | episodes | successes | collisions | timeouts | invasive / episode "
        "| task time [s] | tree nodes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, by_seed in runs.items():
        rows = list(by_seed.values())
        times = [float(r["task_time"]) for r in rows if r["outcome"] == "success"]
        nodes = [float(r.get("mean_tree_nodes") or "nan") for r in rows]
        invasive = [float(r["invasive_actions"]) for r in rows]
        lines.append(
            f"| {label} | {len(rows)} | {_count(rows, 'success')} | {_count(rows, 'collision')} "
            f"| {_count(rows, 'timeout')} | {_mean(invasive, 2)} "
            f"| {_mean(times, 1)} | {_mean(nodes, 1)} |"
        )
    return lines


def sign_test(wins: int, losses: int) -> float:
    """Exact two-sided p-value of `wins` against `losses` under a fair coin."""
    n = wins + losses
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(wins, losses) + 1)) / 2**n
    return min(1.0, 2 * tail)


def _difference(values: np.ndarray, unit: str, digits: int) -> str:
    """The mean of paired differences `values` with its bootstrap interval."""
    low, high = bootstrap_mean(values)
    return (
        f"{values.mean():+.{digits}f}{unit} [{float(low):+.{digits}f}, {float(high):+.{digits}f}]"
    )


def paired(runs: dict[str, dict[int, dict]], a: str, b: str) -> list[str]:
    seeds = sorted(set(runs[a]) & set(runs[b]))

    def column(key: str, name: str) -> np.ndarray:
        return np.array([runs[key][s][name] for s in seeds])

    crash = {k: column(k, "outcome") == "collision" for k in (a, b)}
    done = {k: column(k, "outcome") == "success" for k in (a, b)}
    times = {k: column(k, "task_time").astype(float) for k in (a, b)}
    invasive = {k: column(k, "invasive_actions").astype(float) for k in (a, b)}
    only_a, only_b = int((crash[a] & ~crash[b]).sum()), int((crash[b] & ~crash[a]).sum())
    won, lost = done[a] & ~done[b], done[b] & ~done[a]
    both = done[a] & done[b]
    lines = [
        f"paired on {len(seeds)} seeds, {a} vs {b}: successes {int(done[a].sum())} vs "
        f"{int(done[b].sum())}, paired difference "
        f"{_difference(100.0 * (done[a].astype(float) - done[b]), ' points', 1)}; collisions "
        f"{int(crash[a].sum())} vs {int(crash[b].sum())}; only {a} collided on {only_a} seeds, "
        f"only {b} on {only_b} (sign test p = {sign_test(only_a, only_b):.3g}); invasive "
        f"actions per episode {invasive[a].mean():.2f} vs {invasive[b].mean():.2f}, paired "
        f"difference {_difference(invasive[a] - invasive[b], '', 2)}"
    ]
    same = column(a, "outcome") == column(b, "outcome")
    lines.append(f"the same outcome on {int(same.sum())} of {len(seeds)} seeds")
    lines += _tracking(runs, a, b, seeds)
    for key, only in ((a, won), (b, lost)):
        succeeded = ", ".join(f"{t:.2f}" for t in np.sort(times[key][only]))
        lines.append(
            f"only {key} succeeded on {int(only.sum())} seeds; its task times [s]: "
            f"{succeeded or '-'}"
        )
    if both.any():
        lines.append(
            f"task time on the {int(both.sum())} seeds both succeeded on, {a} - {b}: "
            f"{_difference(times[a][both] - times[b][both], ' s', 2)}"
        )
    return lines


def _tracking(runs: dict[str, dict[int, dict]], a: str, b: str, seeds: list[int]) -> list[str]:
    """The closed loop's RMS tracking error per episode, paired (none when a run lacks it)."""
    error = {
        k: np.array([float(runs[k][s].get("tracking_error_m") or "nan") for s in seeds])
        for k in (a, b)
    }
    both = ~np.isnan(error[a]) & ~np.isnan(error[b])
    if not both.any():
        return []
    gap = 1e3 * np.abs(error[a][both] - error[b][both])
    return [
        f"RMS tracking error per episode on the {int(both.sum())} seeds both ran closed loop "
        f"[mm]: {1e3 * error[a][both].mean():.2f} vs {1e3 * error[b][both].mean():.2f}, "
        f"|{a} - {b}| median {np.median(gap):.3g}, max {gap.max():.3g}"
    ]


@one_line_errors
def main(argv: list[str] | None = None) -> None:
    parser = Parser(prog="python -m bida.compare", description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--root", type=Path, help="labels are run dirs relative to this")
    parser.add_argument("--paired", nargs=2, action="append", default=[], metavar=("A", "B"))
    args = parser.parse_args(argv)
    runs = load_runs(args.runs, args.root)
    if not runs:
        parser.error("no episodes.csv in the given run dirs")
    lines = table(runs)
    for a, b in args.paired:
        for label in (a, b):
            if label not in runs:
                parser.error(f"--paired: no run {label!r} (runs: {', '.join(runs)})")
        lines += ["", *paired(runs, a, b)]
    print("\n".join(lines))


if __name__ == "__main__":
    main()
