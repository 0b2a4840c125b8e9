"""The batched world's rate while another CPU-bound process runs, as a ratio to its quiet rate.

For each thread count (default: what ``runtime.threads=null`` gives this process, and 1 and 2),
the world is stepped quiet, then with a competitor beside it (one process spinning a pure-Python
loop, as a second job or a test suite would keep a core busy), then quiet again; the ratio is
the loaded rate over the mean of the two quiet ones, all in one run.

    python benchmarks/world_under_load.py [--env highway] [--vehicles 20] [--batch 256]
        [--seconds 5] [--threads 1 2]
"""

from __future__ import annotations

# isort: off
import bida  # noqa: F401  first: it sets OpenMP's wait policy before torch loads (bida/__init__.py)

# isort: on
import argparse
import subprocess
import sys
import time

import torch

from bida.envs.core.config import HighwayConfig, IntersectionConfig
from bida.envs.world.highway import HighwayWorld
from bida.envs.world.intersection import IntersectionWorld
from bida.runtime import apply_threads, resolve_threads

WORLDS = {
    "highway": (HighwayConfig, HighwayWorld, 5),
    "intersection": (IntersectionConfig, IntersectionWorld, 3),
}
SPIN = "import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end: pass\n"


def rate(world, actions: int, seconds: float, generator: torch.Generator) -> float:
    """Decision steps/s of `world` over about `seconds` (random actions, partial resets)."""
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        out = world.step(torch.randint(actions, (world.batch,), generator=generator))
        world.reset(out["terminated"] | out["truncated"])
        steps += world.batch
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", choices=sorted(WORLDS), default="highway")
    parser.add_argument("--vehicles", type=int, default=20)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--threads", type=int, nargs="+", default=None)
    args = parser.parse_args()
    policy = resolve_threads(None, jobs=1)
    counts = args.threads or sorted({policy, 1, 2})
    config, world_class, actions = WORLDS[args.env]
    print(f"{args.env}, {args.vehicles} SVs, B={args.batch}; runtime.threads=null gives {policy}")
    for threads in counts:
        apply_threads(threads)
        world = world_class(config(vehicles_count=args.vehicles), args.batch)
        generator = torch.Generator().manual_seed(0)
        rate(world, actions, 1.0, generator)  # warm up
        before = rate(world, actions, args.seconds, generator)
        spin = SPIN.format(seconds=args.seconds + 2)
        competitor = subprocess.Popen([sys.executable, "-c", spin])
        time.sleep(0.5)
        loaded = rate(world, actions, args.seconds, generator)
        competitor.wait()
        after = rate(world, actions, args.seconds, generator)
        quiet = (before + after) / 2
        print(
            f"threads={threads}: quiet {before:8.1f} / {after:8.1f} steps/s, "
            f"loaded {loaded:8.1f} steps/s = {loaded / quiet:.2f} of quiet"
        )


if __name__ == "__main__":
    main()
