"""Cost of one decision of the search's transition model per state: ``interactive`` against its
peer ``cv`` (constant velocity), measured in the same run on the same states.

``--roots`` scenes of the batched world, each root expanded into every action ``--repeat``
times over (``roots x repeat x actions`` states per call, 1024 by default), timed over
``--calls`` calls after a warm-up.

    python benchmarks/transition_model.py [--env highway|intersection] [--roots 64]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from bida.envs.core.config import HighwayConfig, IntersectionConfig
from bida.envs.core.registry import make_world
from bida.search import make_model
from bida.search.config import Prediction

CONFIGS = {"highway": HighwayConfig, "intersection": IntersectionConfig}


def per_state(model, world, repeat: int, calls: int) -> float:
    """Median seconds per state of ``model.step`` on every action of every root."""
    root = model.root(world)
    b, a = world.batch, model.n_actions
    state = root.state[:, None].expand(b, a * repeat).clone()
    action = torch.arange(a).repeat(repeat).expand(b, -1)
    model.step(root.context, state, action)
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        model.step(root.context, state, action)
        times.append(time.perf_counter() - start)
    return float(np.median(times)) / (b * a * repeat)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--env", choices=sorted(CONFIGS), default="highway")
    parser.add_argument("--roots", type=int, default=64)
    parser.add_argument("--repeat", type=int, help="default: about 1024 states per call")
    parser.add_argument("--calls", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    world = make_world(CONFIGS[args.env](), args.roots, seed=0)
    world.reset()
    cost = {}
    for prediction in Prediction:
        model = make_model(world, 0.125, prediction)
        repeat = args.repeat or max(1, round(1024 / (args.roots * model.n_actions)))
        cost[prediction] = per_state(model, world, repeat, args.calls)
        states = args.roots * model.n_actions * repeat
        print(f"{args.env} {prediction}: {cost[prediction] * 1e6:.1f} us per state ({states})")
    ratio = cost[Prediction.interactive] / cost[Prediction.cv]
    print(f"{args.env}: interactive / cv = {ratio:.2f}x (target <= 3x)")


if __name__ == "__main__":
    main()
