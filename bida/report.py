"""``python -m bida.report <dir>``: the paper's Tables II-IV from a multirun of ``bida.evaluate``.

Every ``episodes.csv`` below `dir` is read and its episodes pooled per (scenario, number of SVs,
method); a run directory with only a ``results.json`` contributes its counts (without
per-episode values there is no interval for its means). ``<dir>/tables.md`` gets, in the
paper's layout (rows: scenario and number of SVs, then the average; columns: BIDA, MCTS, SAC,
MOBIL/IDM), each cell as ``ours [95 % CI]``, with the paper's figure beside it under
``--paper-figures``, a line of episode counts per scenario, and each cell's collisions by
partner and phase (``bida.envs.core.collision``; also printed). ``--training <dir>`` adds Fig. 3
(reward curves of a training multirun, :mod:`bida.plot.curves`).
"""

from __future__ import annotations

import csv
import json
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bida.cli import Parser, one_line_errors
from bida.envs.core.invasive import CATEGORIES as INVASIVE_CATEGORIES
from bida.envs.core.invasive import KEYS as INVASIVE_KEYS
from bida.errors import InputError
from bida.stats import bootstrap_mean, wilson_count

METHODS = {"bida": "BIDA", "mcts": "MCTS", "sac": "SAC", "rule": "MOBIL/IDM"}
"""The paper's columns, in its order: our method name -> its heading."""
LOWER_LEVEL_COLUMNS = ("plans_comfort", "plans_emergency", "mpc_fallbacks")
"""``episodes.csv`` columns of what the lower level did in a closed-loop episode"""
SCENARIOS = {
    "highway": ("Multi-lane highway", (10, 20, 30)),
    "intersection": ("Unsignalized T-intersection", (6, 8, 10)),
}

# The paper's own figures (Sec. III-C), per table, scenario and number of SVs, in the order of
# METHODS (BIDA, MCTS, SAC, MOBIL/IDM); each over 200 test episodes.
PAPER: dict[str, dict[tuple[str, int], tuple[float, ...]]] = {
    # TABLE II: Comparison of total number of collisions
    "collisions": {
        ("highway", 10): (0, 2, 12, 4),
        ("highway", 20): (1, 8, 21, 10),
        ("highway", 30): (5, 18, 28, 16),
        ("intersection", 6): (1, 9, 17, 21),
        ("intersection", 8): (3, 14, 20, 26),
        ("intersection", 10): (4, 18, 24, 29),
    },
    # TABLE III: lane-changing / intersection-passing time (seconds)
    "task_time": {
        ("highway", 10): (6.06, 6.38, 6.15, 6.85),
        ("highway", 20): (6.29, 6.89, 6.39, 6.72),
        ("highway", 30): (6.47, 6.73, 6.63, 6.60),
        ("intersection", 6): (6.79, 8.05, 7.12, 7.39),
        ("intersection", 8): (9.10, 9.82, 9.43, 9.27),
        ("intersection", 10): (11.82, 12.85, 12.15, 12.45),
    },
    # TABLE IV: Comparison of total number of invasive actions
    "invasive_actions": {
        ("highway", 10): (0, 0, 2, 1),
        ("highway", 20): (0, 3, 6, 1),
        ("highway", 30): (0, 7, 9, 4),
        ("intersection", 6): (0, 3, 5, 9),
        ("intersection", 8): (0, 4, 8, 12),
        ("intersection", 10): (0, 9, 11, 15),
    },
}
PAPER_AVERAGE = {
    # the tables' "Average" rows, as printed
    "collisions": {"highway": (2, 9.33, 20.33, 10), "intersection": (2.67, 13.67, 20.33, 25.33)},
    "task_time": {"highway": (6.27, 6.67, 6.39, 6.72), "intersection": (9.24, 10.24, 9.57, 9.70)},
    "invasive_actions": {"highway": (0, 3.33, 5.67, 2), "intersection": (0, 5.33, 8, 12)},
}

Key = tuple[str, int, str]  # (scenario, vehicles_count, method)


@dataclass
class Cell:
    """The pooled episodes of one (scenario, number of SVs, method)."""

    episodes: int = 0
    errors: int = 0
    collisions: int = 0
    invasive_actions: int = 0
    task_times: list[float] = field(default_factory=list)  # successful episodes
    invasive_per_episode: list[int] = field(default_factory=list)
    summary_only: int = 0  # episodes known from a results.json alone (counts, no values)
    partners: Counter = field(default_factory=Counter)  # collisions by who was hit
    phases: Counter = field(default_factory=Counter)  # collisions by the ego's phase
    invasive_kinds: Counter = field(default_factory=Counter)  # invasive actions by category
    hard_braking_onsets: int = 0  # the earlier count (a diagnostic)
    lower_level: Counter = field(default_factory=Counter)  # closed loop: what the planner / MPC did

    @property
    def valid(self) -> int:
        """Episodes that ran to an outcome (errors are no evidence about the method)."""
        return self.episodes - self.errors


NEEDED_COLUMNS = ("scenario", "vehicles_count", "method", "outcome", "invasive_actions")
"""The ``episodes.csv`` columns every report needs (later columns may be absent in old runs)."""


def read_episodes(path: Path, needed: tuple[str, ...] = NEEDED_COLUMNS) -> list[dict]:
    """The rows of an ``episodes.csv``; an :class:`InputError` naming it if it is not one (or
    a row lacks one of the `needed` columns)."""
    try:
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
    except (UnicodeDecodeError, csv.Error) as error:
        raise InputError(f"{path}: not a readable episodes file ({error})") from None
    for number, row in enumerate(rows, start=2):
        missing = [c for c in needed if row.get(c) in (None, "")]
        if missing:
            raise InputError(f"{path}: line {number} lacks {', '.join(missing)}")
    return rows


def read_summaries(path: Path) -> list[dict]:
    """The summaries of a ``results.json``; an :class:`InputError` naming it if unreadable."""
    needed = ("scenario", "vehicles_count", "method", "episodes", "errors", "collisions")
    try:
        summaries = json.loads(path.read_text())
        if not all(isinstance(s, dict) and all(k in s for k in needed) for s in summaries):
            raise ValueError(f"each summary needs {', '.join(needed)}")
    except (ValueError, UnicodeDecodeError, TypeError) as error:
        raise InputError(f"{path}: not a readable results file ({error})") from None
    return summaries


def pool(root: Path) -> dict[Key, Cell]:
    """Every evaluation run below `root`, pooled per (scenario, vehicles_count, method)."""
    cells: dict[Key, Cell] = {}
    runs = {p.parent for p in root.rglob("episodes.csv")}
    for path in sorted(root.rglob("episodes.csv")):
        for row in read_episodes(path):
            key = (row["scenario"], int(row["vehicles_count"]), row["method"])
            cell = cells.setdefault(key, Cell())
            cell.episodes += 1
            if row["outcome"] == "error":
                cell.errors += 1
                continue
            cell.collisions += row["outcome"] == "collision"
            if row["outcome"] == "collision":
                cell.partners[_partner(row)] += 1
                cell.phases[row.get("collision_phase") or "unclassified"] += 1
            invasive = int(row["invasive_actions"])
            cell.invasive_actions += invasive
            for name, column in zip(INVASIVE_CATEGORIES, INVASIVE_KEYS, strict=True):
                cell.invasive_kinds[name] += int(row.get(column) or 0)
            cell.hard_braking_onsets += int(row.get("hard_braking_onsets") or 0)
            if row.get("tracking_error_m") not in (None, "", "nan"):  # a closed-loop episode
                cell.lower_level["episodes"] += 1
                cell.lower_level["no_feasible_plan"] += row["outcome"] == "no_feasible_plan"
                for column in LOWER_LEVEL_COLUMNS:
                    cell.lower_level[column] += int(row.get(column) or 0)
            cell.invasive_per_episode.append(invasive)
            if row["outcome"] == "success":
                cell.task_times.append(float(row["task_time"]))
    for path in sorted(root.rglob("results.json")):
        if path.parent in runs:
            continue
        for s in read_summaries(path):
            cell = cells.setdefault((s["scenario"], int(s["vehicles_count"]), s["method"]), Cell())
            cell.episodes += s["episodes"]
            cell.errors += s["errors"]
            cell.collisions += s["collisions"]
            cell.invasive_actions += s["invasive_actions"]
            cell.summary_only += s["episodes"] - s["errors"]
    return cells


def _partner(row: dict) -> str:
    """Who a collision of an ``episodes.csv`` row was with: ``vehicle:<role>``,
    ``pedestrian:<crosswalk>``, ``offroad`` (``unclassified`` in runs older than the columns)."""
    kind, role = row.get("collision_with") or "", row.get("collision_role") or ""
    if kind == "vehicle":
        return f"vehicle:{role}"
    return role if kind == "pedestrian" else kind or "unclassified"


def collision_breakdown(cells: dict[Key, Cell]) -> list[str]:
    """A line per cell with collisions: how many with whom, and in which phase."""
    lines = ["### Collisions by partner and phase", ""]
    for (scenario, vehicles, method), cell in sorted(cells.items()):
        if not cell.partners:
            continue
        partners = ", ".join(f"{k} {n}" for k, n in cell.partners.most_common())
        phases = ", ".join(f"{k} {n}" for k, n in cell.phases.most_common())
        head = f"{scenario} {vehicles} SVs, {METHODS.get(method, method)}"
        lines.append(f"- {head} ({cell.collisions}): {partners}; phases: {phases}")
    return [*lines, ""]


def invasive_breakdown(cells: dict[Key, Cell]) -> list[str]:
    """A line per cell with invasive actions: how many of each category, and the earlier count
    of every hard-braking onset the ego caused (a diagnostic)."""
    lines = ["### Invasive actions by category", ""]
    for (scenario, vehicles, method), cell in sorted(cells.items()):
        if cell.summary_only or not (cell.invasive_actions or cell.hard_braking_onsets):
            continue
        kinds = ", ".join(f"{k} {n}" for k, n in cell.invasive_kinds.most_common() if n)
        head = f"{scenario} {vehicles} SVs, {METHODS.get(method, method)}"
        lines.append(
            f"- {head} ({cell.invasive_actions}): {kinds or 'none'}; "
            f"hard-braking onsets {cell.hard_braking_onsets}"
        )
    return [*lines, ""]


def lower_level_breakdown(cells: dict[Key, Cell]) -> list[str]:
    """A line per cell with closed-loop episodes: "no feasible plan" endings, the decisions the
    planner answered with a fallback of each tier, the MPC's fallback steps."""
    lines = ["### Lower level (closed-loop episodes)", ""]
    for (scenario, vehicles, method), cell in sorted(cells.items()):
        counts = cell.lower_level
        if not counts["episodes"]:
            continue
        head = f"{scenario} {vehicles} SVs, {METHODS.get(method, method)}"
        lines.append(
            f"- {head} ({counts['episodes']} episodes): no feasible plan "
            f"{counts['no_feasible_plan']}; fallback plans: comfort {counts['plans_comfort']}, "
            f"emergency {counts['plans_emergency']}; MPC fallback steps {counts['mpc_fallbacks']}"
        )
    return [*lines, ""]


# --- one figure per cell: value, interval ------------------------------------------------
Figure = tuple[float, float, float] | None  # (value, low, high); None: no data


def collisions(cell: Cell) -> Figure:
    """Total collisions, Wilson interval in counts."""
    if cell.valid <= 0:
        return None
    return (cell.collisions, *wilson_count(cell.collisions, cell.valid))


def task_time(cell: Cell) -> Figure:
    """Mean task time of the successful episodes, bootstrap interval."""
    if not cell.task_times:
        return None
    low, high = bootstrap_mean(np.array(cell.task_times))
    return float(np.mean(cell.task_times)), float(low), float(high)


def invasive_actions(cell: Cell) -> Figure:
    """Total invasive actions: episodes x a bootstrap interval of the mean per episode."""
    if cell.valid <= 0:
        return None
    if cell.summary_only:
        return float(cell.invasive_actions), math.nan, math.nan
    n = len(cell.invasive_per_episode)
    low, high = bootstrap_mean(np.array(cell.invasive_per_episode, dtype=float))
    return float(cell.invasive_actions), float(low) * n, float(high) * n


@dataclass(frozen=True)
class Table:
    name: str  # key of PAPER
    title: str
    figure: Callable[[Cell], Figure]
    digits: int


TABLES = (
    Table("collisions", "Table II: total number of collisions", collisions, 0),
    Table(
        "task_time",
        "Table III: lane-changing / intersection-passing time (s, successful episodes)",
        task_time,
        2,
    ),
    Table("invasive_actions", "Table IV: total number of invasive actions", invasive_actions, 0),
)


def format_figure(figure: Figure, digits: int) -> str:
    if figure is None:
        return "-"
    value, low, high = figure
    text = f"{value:.{digits}f}"
    if math.isnan(low):
        return text
    return f"{text} [{low:.{digits + 1}f}, {high:.{digits + 1}f}]"


def render_table(table: Table, cells: dict[Key, Cell], paper: bool) -> list[str]:
    """One table as markdown lines, in the paper's layout."""
    heads = [h for m in METHODS.values() for h in ((m, "paper") if paper else (m,))]
    lines = [
        f"### {table.title}",
        "",
        "| Scenario | SVs | " + " | ".join(heads) + " |",
        "|---|---|" + "---|" * len(heads),
    ]
    for scenario, (label, densities) in SCENARIOS.items():
        values: dict[str, list[float]] = {m: [] for m in METHODS}
        for i, density in enumerate(densities):
            row = [label if i == 0 else "", str(density)]
            for j, method in enumerate(METHODS):
                figure = _figure(table, cells, (scenario, density, method))
                row.append(format_figure(figure, table.digits))
                if figure is not None:
                    values[method].append(figure[0])
                if paper:
                    row.append(f"{PAPER[table.name][(scenario, density)][j]:g}")
            lines.append("| " + " | ".join(row) + " |")
        row = ["", "Average"]
        for j, method in enumerate(METHODS):
            full = len(values[method]) == len(densities)
            row.append(f"{np.mean(values[method]):.2f}" if full else "-")
            if paper:
                row.append(f"{PAPER_AVERAGE[table.name][scenario][j]:g}")
        lines.append("| " + " | ".join(row) + " |")
    return [*lines, ""]


def _figure(table: Table, cells: dict[Key, Cell], key: Key) -> Figure:
    cell = cells.get(key)
    return None if cell is None else table.figure(cell)


def episode_counts(cells: dict[Key, Cell]) -> list[str]:
    """A line per scenario: the episodes behind each cell (valid / run, errors)."""
    lines = ["### Episodes per cell", ""]
    for scenario, (label, densities) in SCENARIOS.items():
        parts = []
        for density in densities:
            for method, head in METHODS.items():
                cell = cells.get((scenario, density, method), Cell())
                errors = f", {cell.errors} errors" if cell.errors else ""
                parts.append(f"{density} SVs {head} {cell.valid}/{cell.episodes}{errors}")
        lines.append(f"- {label}: " + "; ".join(parts))
    others = sorted({k for k in cells if k[2] not in METHODS or k[0] not in SCENARIOS})
    if others:
        lines.append(
            "- not in the paper's tables: " + ", ".join(f"{s} {v} SVs {m}" for s, v, m in others)
        )
    return [*lines, ""]


def render(cells: dict[Key, Cell], paper: bool, curves: Path | None = None) -> str:
    """The whole ``tables.md``."""
    lines = [
        "# Evaluation: the paper's Tables II-IV",
        "",
        "Each cell: ours [95 % CI] (collisions: Wilson score interval, in counts; times and",
        "invasive actions: percentile bootstrap, 10 000 resamples). Episodes that ended in an",
        "error are left out of every count.",
        "",
    ]
    for table in TABLES:
        lines += render_table(table, cells, paper)
    lines += episode_counts(cells)
    lines += collision_breakdown(cells)
    lines += invasive_breakdown(cells)
    lines += lower_level_breakdown(cells)
    if curves is not None:
        lines += [
            "### Fig. 3: reward curves (mean, 90 % band over seeds)",
            "",
            f"![]({curves.name})",
            "",
        ]
    return "\n".join(lines)


@one_line_errors
def main(argv: list[str] | None = None) -> None:
    parser = Parser(prog="python -m bida.report", description=__doc__.splitlines()[0])
    parser.add_argument("dir", type=Path, help="a (multi)run directory of bida.evaluate")
    parser.add_argument(
        "--paper-figures", action="store_true", help="the paper's figure beside each cell"
    )
    parser.add_argument("--training", type=Path, help="a training multirun: add Fig. 3")
    args = parser.parse_args(argv)
    if not args.dir.is_dir():
        parser.error(f"no directory {args.dir}")
    cells = pool(args.dir)
    if not cells:
        parser.error(f"no episodes.csv or results.json below {args.dir}")
    curves = None
    if args.training is not None:
        from bida.plot.curves import plot_curves

        curves = args.dir / "curves.png"
        plot_curves(args.training, curves, curves.with_suffix(".csv"))
    out = args.dir / "tables.md"
    out.write_text(render(cells, args.paper_figures, curves))
    breakdowns = collision_breakdown(cells) + invasive_breakdown(cells)
    print("\n".join(breakdowns + lower_level_breakdown(cells)))
    print(f"wrote {out} ({sum(c.episodes for c in cells.values())} episodes, {len(cells)} cells)")


if __name__ == "__main__":
    main()
