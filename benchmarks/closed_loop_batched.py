"""Closed-loop episodes per second on the batched world against highway-env's, in one run.

The same episodes (highway-env's scenes of the seeds, ``eval.scenes=highway_env``), each ego
driven by the lattice planner and the MPC: one after another on highway-env (the peer, as
``env.backend=highway_env`` runs them) and all at once as the scenes of one batched world
(``env.backend=torch``). Prints both rates, their ratio and how many episodes ended alike (the
same outcome and decisions; RMS tracking error within 1 cm).

    python benchmarks/closed_loop_batched.py [--scenario intersection] [--vehicles 8]
        [--method rule] [--episodes 16] [--seed 100000]
"""

from __future__ import annotations

import argparse
import csv
import tempfile
import time
from pathlib import Path

from bida.config import compose
from bida.evaluate import evaluate


def episodes(overrides: list[str], out: Path) -> tuple[float, list[dict]]:
    """Seconds of one ``bida.evaluate`` run of `overrides` into `out`, and its rows."""
    cfg = compose(overrides)
    start = time.perf_counter()
    evaluate(cfg, out)
    seconds = time.perf_counter() - start
    with (out / "episodes.csv").open() as f:
        return seconds, sorted(csv.DictReader(f), key=lambda row: int(row["seed"]))


def alike(a: dict, b: dict) -> bool:
    """Two rows of one seed with the same outcome and decisions, tracking within 1 cm."""
    same = all(a[key] == b[key] for key in ("seed", "outcome", "decisions"))
    return same and abs(float(a["tracking_error_m"]) - float(b["tracking_error_m"])) <= 0.01


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", choices=("highway", "intersection"), default="intersection")
    parser.add_argument("--vehicles", type=int, default=8)
    parser.add_argument("--method", default="rule")
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--seed", type=int, default=100000)
    args = parser.parse_args()
    common = [
        f"method={args.method}",
        f"env={args.scenario}",
        f"env.vehicles_count={args.vehicles}",
        f"eval.episodes={args.episodes}",
        f"eval.seed={args.seed}",
        "eval.progress=false",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        peer, peer_rows = episodes([*common, "env.backend=highway_env"], Path(tmp) / "peer")
        world, rows = episodes(
            [*common, "env.backend=torch", "eval.scenes=highway_env"], Path(tmp) / "world"
        )
    same = sum(alike(a, b) for a, b in zip(rows, peer_rows, strict=True))
    n = args.episodes
    print(
        f"{args.scenario} ({args.vehicles} SVs), {args.method}, {n} closed-loop episodes: "
        f"highway-env {n / peer:.3f} episodes/s ({peer:.1f} s), batched world "
        f"{n / world:.3f} episodes/s ({world:.1f} s) = {peer / world:.2f}x; "
        f"{same} of {n} episodes alike"
    )


if __name__ == "__main__":
    main()
