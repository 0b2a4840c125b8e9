"""Training throughput per algorithm, against the environment it trains on, in one run.

Collects `--frames` environment steps from the scenario (TorchRL env, random actions) and times
them: the peer figure. Then times each algorithm's update on those frames (SAC: gradient steps
on its replay buffer, one per frame; PPO / TRPO: their whole update of the batch) and prints the
update's cost per environment step as a ratio of the environment's own cost per step, and the
training throughput both together allow (environment steps/s of a run that collects and learns).
For SAC also its loss against TorchRL's ``DiscreteSACLoss`` (the code before it), loss and
backward per gradient step, alternating in the same run.

    python benchmarks/train_throughput.py --env highway --frames 512
"""

from __future__ import annotations

import argparse
import time

import torch
from torchrl.envs import RewardSum, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import DiscreteSACLoss

from bida.config import compose
from bida.envs import make_env
from bida.rl.algorithms import make_algorithm
from bida.rl.networks import make_action_value
from bida.rl.sac import loss_settings
from bida.train import network_spec


def compare_sac_losses(algo, cfg, spec, action_spec, repeats: int) -> None:
    """Gradient steps/s of SAC's loss (``SharedQDiscreteSACLoss``) against TorchRL's
    ``DiscreteSACLoss`` (what SAC used before it; the same losses and gradients) on the same
    networks and replay buffer, the two alternating so that load hits both."""
    reference = DiscreteSACLoss(
        algo.policy, make_action_value(spec), **loss_settings(cfg.algo, spec, action_spec)
    )
    reference.make_value_estimator(gamma=cfg.algo.gamma)
    reference.load_state_dict(algo.loss.state_dict())
    losses = {"shared Q (SAC's)": algo.loss, "TorchRL's DiscreteSACLoss": reference}
    seconds = dict.fromkeys(losses, 0.0)
    steps = 20
    for _ in range(repeats):
        for name, loss in losses.items():
            start = time.perf_counter()
            for _ in range(steps):
                out = loss(algo.buffer.sample())
                loss.zero_grad()
                (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
            seconds[name] += time.perf_counter() - start
    rates = {name: repeats * steps / s for name, s in seconds.items()}
    for name, rate in rates.items():
        print(f"    {name}: {rate:.1f} loss + backward steps/s")
    shared, torchrl = rates.values()
    print(f"    shared Q / TorchRL's: {shared / torchrl:.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--env", default="highway")
    parser.add_argument("--frames", type=int, default=512)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=5, help="SAC loss comparison rounds")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    cfg = compose([f"env={args.env}"])
    env = TransformedEnv(make_env(cfg, seed=0), RewardSum())
    spec = network_spec(env, cfg)
    actor = make_algorithm(cfg.algo, spec, env.action_spec_unbatched).policy
    start = time.perf_counter()
    with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():
        batch = env.rollout(args.frames, actor, break_when_any_done=False)
    env_per_step = (time.perf_counter() - start) / args.frames
    print(f"{args.env}: environment {1 / env_per_step:.1f} steps/s (peer, policy forward included)")
    for name in ("sac", "ppo", "trpo"):
        algo_cfg = compose(
            [
                f"algo={name}",
                f"env={args.env}",
                f"algo.frames_per_batch={args.frames}",
                "algo.random_frames=0",
            ]
        )
        algo = make_algorithm(algo_cfg.algo, spec, env.action_spec_unbatched)
        algo.update(batch.clone())  # warm-up (allocations, first buffer fill)
        start = time.perf_counter()
        algo.update(batch.clone())
        update_per_step = (time.perf_counter() - start) / args.frames
        training = 1 / (env_per_step + update_per_step)
        updates = ""
        if name == "sac":
            updates = f", {algo_cfg.algo.updates_per_frame / update_per_step:.0f} gradient steps/s"
        print(
            f"  {name}: update {update_per_step / env_per_step:.2f}x the environment's time per "
            f"step; training {training:.1f} env steps/s = {training * env_per_step:.2f}x the "
            f"environment alone{updates}"
        )
        if name == "sac":
            compare_sac_losses(algo, algo_cfg, spec, env.action_spec_unbatched, args.repeats)


if __name__ == "__main__":
    main()
