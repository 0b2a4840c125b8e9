"""Cost of one decision of the search's transition model per state: ``interactive`` against its
peer ``cv`` (constant velocity), measured in the same run on the same states.

``--roots`` scenes of the batched world, each root expanded into every action ``--repeat``
times over (``roots x repeat x actions`` states per call, 1024 by default), timed over
``--calls`` calls after a warm-up, the two models alternating call by call.

    python benchmarks/transition_model.py [--env highway|intersection] [--roots 64] [--compile]

``--compile``: both models' steps through ``torch.compile`` (``search.compile``), each compiled
by its first call (the warm-up, not timed).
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


def calls_of(model, world, repeat: int):
    """A call of ``model.step`` on every action of every root, and its number of states."""
    b, a = world.batch, model.n_actions
    with torch.inference_mode():  # inference tensors, as a search's (one compiled graph)
        root = model.root(world)
        state = root.state[:, None].expand(b, a * repeat).clone()
    action = torch.arange(a).repeat(repeat).expand(b, -1)
    return (lambda: model.step(root.context, state, action)), b * a * repeat


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--env", choices=sorted(CONFIGS), default="highway")
    parser.add_argument("--roots", type=int, default=64)
    parser.add_argument("--repeat", type=int, help="default: about 1024 states per call")
    parser.add_argument("--calls", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--compile", action="store_true", help="the models compiled")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    world = make_world(CONFIGS[args.env](), args.roots, seed=0)
    world.reset()
    calls, times = {}, {}
    for prediction in Prediction:
        model = make_model(world, 0.125, prediction, compiled=args.compile)
        repeat = args.repeat or max(1, round(1024 / (args.roots * model.n_actions)))
        calls[prediction] = calls_of(model, world, repeat)
        times[prediction] = []
    with torch.inference_mode():
        for _ in range(args.calls + 1):  # the models alternate: load on the machine hits both
            for prediction, (call, _) in calls.items():
                start = time.perf_counter()
                call()
                times[prediction].append(time.perf_counter() - start)
    cost = {}
    for prediction, (_, states) in calls.items():
        cost[prediction] = float(np.median(times[prediction][1:])) / states  # after a warm-up
        label = f"{args.env} {prediction}{' compiled' if args.compile else ''}"
        print(f"{label}: {cost[prediction] * 1e6:.1f} us per state ({states})")
    ratio = cost[Prediction.interactive] / cost[Prediction.cv]
    print(f"{args.env}: interactive / cv = {ratio:.2f}x (target <= 3x)")


if __name__ == "__main__":
    main()
