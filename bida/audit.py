"""Does the search overrule a policy that is about to collide?

The batched world is driven by the policy network's greedy action from scenes of a
development seed range. A decision point qualifies when, under the search's own transition
model, the policy's top action followed by the policy's top action at every later state ends in
a collision within ``--horizon`` seconds (a terminal step with a negative reward: eq. 4's
collision value outweighs every other term). On the first qualifying decision of each episode
the search decides from the same scene; reported: how often it picks another action, how often
another first action (the policy after it) is collision-free, and which first actions *survive*
(the policy, or holding some one action, after them is collision-free): how many of the scenes
are *doomed* (the top action does not survive), how many of those the search overrules, and in
how many the search's pick survives. With ``--qualify doomed`` a decision qualifies only where
the top action is doomed and another first action survives: the scenes where the prior is
wrong, rather than the policy's later decisions.

Every action is taken as the search may take it: an action the search holds illegal at a state
(with ``search.safe_lane_changes``, a lane change MOBIL's safety criterion refuses) is IDLE, as
the MDP with ``env.ego_safe_lane_changes`` carries it out, and the world that draws the scenes
is that MDP; the policy's top action is its top legal one.

    python -m bida.audit --env highway --checkpoint <run dir> [--scenes 50] [--seed 5000]
        [--model cv|interactive] [--root gumbel|puct] [--method bida|mcts] [--any-lane-change]
        [--qualify policy|doomed]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import torch
from torch import Tensor

from bida.cli import Parser, count, one_line_errors
from bida.envs.core.config import build_config
from bida.envs.core.registry import SCENARIOS, make_world, scenario_spec
from bida.rl import load_agent, training_gamma
from bida.search import (
    Root,
    SearchConfig,
    Step,
    TransitionModel,
    make_model,
    make_policy,
    module_prior,
    module_value,
    search,
)
from bida.search.config import Prediction, RootRule

COUNTS = (
    "scenes",
    "overruled",
    "escapable",
    "doomed",
    "doomed_overruled",
    "doomed_escapable",
    "doomed_escaped",
    "survivable",
    "survived",
)


def legalised(action: Tensor, legal: Tensor, idle: int) -> Tensor:
    """`action` ``[B, K]`` where `legal` ``[B, K, A]`` admits it, else `idle`."""
    admitted = legal.gather(-1, action[..., None])[..., 0]
    return torch.where(admitted, action, torch.full_like(action, idle))


def top_legal(logits: Tensor, legal: Tensor) -> Tensor:
    """The policy's top action ``[B, K]`` among the `legal` ones (both ``[B, K, A]``)."""
    return torch.where(legal, logits, torch.finfo(logits.dtype).min).argmax(-1)


def rollout_crashes(
    model: TransitionModel,
    root: Root,
    first: Tensor,
    then: Callable[[Step, Tensor, Tensor], Tensor],
    decisions: int,
) -> Tensor:
    """Whether `first` ``[B, K]`` (K first actions per root), then ``then(step, legal, first)``
    at every later state (`legal`: the model's legal actions there), each :func:`legalised`,
    collides within `decisions` decisions under `model` ``[B, K]``."""
    b, k = first.shape
    state = root.state[:, None].expand(b, k).clone()
    legal = model.legal(root.context, state)
    crashed = torch.zeros(b, k, dtype=torch.bool)
    alive = torch.ones_like(crashed)
    action = first
    for _ in range(decisions):
        out = model.step(root.context, state, legalised(action, legal, model.idle))
        crashed |= alive & out.terminal & (out.reward < 0)
        alive &= ~out.terminal
        state = out.state
        legal = model.legal(root.context, state)
        action = then(out, legal, first)
    return crashed


def survivors(model: TransitionModel, root: Root, policy_crashes: Tensor, decisions: int) -> Tensor:
    """Which first actions survive ``[B, A]``: the policy after them (`policy_crashes`, from
    :func:`rollout_crashes`) or holding some one action after them is collision-free within
    `decisions` decisions under `model`. An action that does not survive is *doomed*."""
    n = model.n_actions
    b = root.state.shape[0]
    first = torch.arange(n).repeat_interleave(n).expand(b, -1)
    held = torch.arange(n).repeat(n).expand(b, -1)
    crashes = rollout_crashes(model, root, first, lambda out, legal, first: held, decisions)
    return ~policy_crashes | ~crashes.view(b, n, n).all(-1)


def audit(args: argparse.Namespace) -> dict[str, float]:
    torch.manual_seed(args.seed)
    actor, value = load_agent(args.checkpoint)
    config = SearchConfig(
        model=args.model,
        root=args.root,
        gamma=training_gamma(args.checkpoint),
        safe_lane_changes=not args.any_lane_change,
    )
    overrides = {"vehicles_count": args.vehicles} if args.vehicles else {}
    if args.env == "highway":
        overrides["ego_safe_lane_changes"] = config.safe_lane_changes
    params = build_config(scenario_spec(args.env).config, overrides)
    world = make_world(params, args.batch, seed=args.seed)
    world.reset()
    prior = module_prior(actor)
    model = make_model(
        world, config.model_dt, config.model, config.lane_change_braking, config.compile
    )
    rule = make_policy(args.method, config, prior, module_value(value))
    decisions = round(args.horizon * params.policy_frequency)
    every = torch.arange(model.n_actions).expand(world.batch, -1)
    follow_policy = lambda out, legal, first: top_legal(prior(out.observation), legal)  # noqa: E731
    audited = torch.zeros(world.batch, dtype=torch.bool)
    rows = torch.arange(world.batch)
    counts = dict.fromkeys(COUNTS, 0)
    seconds = 0.0
    while counts["scenes"] < args.scenes:
        root = model.root(world)
        legal = model.legal(root.context, root.state[:, None])
        top = top_legal(prior(world.observe())[:, None], legal)[:, 0]
        crashes = rollout_crashes(model, root, every, follow_policy, decisions)
        qualifies = crashes[rows, top] & ~audited
        if qualifies.any():
            survives = survivors(model, root, crashes, decisions)
            if args.qualify == "doomed":
                qualifies &= ~survives[rows, top] & survives.any(-1)
        for index in qualifies.nonzero()[:, 0].tolist()[: args.scenes - counts["scenes"]]:
            audited[index] = True
            start = time.perf_counter()
            one = model.root(world, index)
            seed = args.seed + counts["scenes"]
            action = int(search(model, one, config, rule, seed=seed).action)
            seconds += time.perf_counter() - start
            other = action != int(top[index])
            doomed = not bool(survives[index, top[index]])
            survivable = bool(survives[index].any())
            counts["scenes"] += 1
            counts["overruled"] += other
            counts["escapable"] += bool((~crashes[index]).any())
            counts["doomed"] += doomed
            counts["doomed_overruled"] += doomed and other
            counts["doomed_escapable"] += doomed and survivable
            counts["doomed_escaped"] += doomed and bool(survives[index, action])
            counts["survivable"] += survivable
            counts["survived"] += bool(survives[index, action])
        step = world.step(top)
        done = step["terminated"] | step["truncated"]
        audited &= ~done
        world.reset(done)
    return {**counts, "mean_search_ms": 1e3 * seconds / counts["scenes"]}


@one_line_errors
def main() -> None:
    parser = Parser(prog="python -m bida.audit", description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", choices=sorted(SCENARIOS), default="highway")
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--vehicles", type=int, help="default: the scenario's")
    parser.add_argument("--scenes", type=count(1), default=50)
    parser.add_argument("--seed", type=int, default=5000, help="development seeds: keep apart")
    parser.add_argument("--batch", type=count(1), default=32)
    parser.add_argument("--horizon", type=float, default=3.0, help="[s]")
    parser.add_argument(
        "--qualify",
        choices=["policy", "doomed"],
        default="policy",
        help="policy: the top action, the policy after it, collides; doomed: besides, every "
        "one action held after the top action collides, and another first action survives",
    )
    parser.add_argument("--model", choices=[p.value for p in Prediction], default="cv")
    parser.add_argument("--root", choices=[r.value for r in RootRule], default="gumbel")
    parser.add_argument("--method", choices=["bida", "mcts"], default="bida")
    parser.add_argument(
        "--any-lane-change",
        action="store_true",
        help="highway: without search.safe_lane_changes (the paper's search)",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    r = audit(args)
    where = f"the policy's top action, the policy after it, collides within {args.horizon} s"
    if args.qualify == "doomed":
        where += ", so does every one action held after it, and another first action survives"
    print(
        f"{args.env} model={args.model} root={args.root} {args.method} "
        f"safe_lane_changes={not args.any_lane_change}: {r['scenes']} scenes where {where}; "
        f"the search picks another action in {r['overruled']} of them; "
        f"another first action avoids it (policy after) in {r['escapable']}; doomed (the top "
        f"action collides whatever action is held after it) {r['doomed']}, of which the search "
        f"overrules {r['doomed_overruled']}; of the doomed scenes where another first action "
        f"survives (the policy or one action held after it) {r['doomed_escapable']}, the search "
        f"picks a surviving action in {r['doomed_escaped']}; some first action survives in "
        f"{r['survivable']}, the search's pick in {r['survived']}; "
        f"{r['mean_search_ms']:.0f} ms per search"
    )


if __name__ == "__main__":
    main()
