"""Training throughput per algorithm, against the environment it trains on, in one run.

Collects `--frames` environment steps from the scenario (TorchRL env, random actions) and times
them: the peer figure. Then times each algorithm's update on those frames (SAC: gradient steps
on its replay buffer, one per frame; PPO / TRPO: their whole update of the batch) and prints the
update's cost per environment step as a ratio of the environment's own cost per step, and the
training throughput both together allow (environment steps/s of a run that collects and learns).
For SAC also its update against the one it made before (TorchRL's ``DiscreteSACLoss``, three
for-loop Adam optimisers, a replay-buffer draw per gradient step), alternating in the same run.

    python benchmarks/train_throughput.py --env highway --frames 512
"""

from __future__ import annotations

import argparse
import time

import torch
from torchrl.envs import RewardSum, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import DiscreteSACLoss, SoftUpdate

from bida.config import compose
from bida.envs import make_env
from bida.rl.algorithms import make_algorithm
from bida.rl.networks import make_action_value, make_actor
from bida.rl.sac import loss_settings
from bida.train import network_spec


def reference_sac_step(algo, cfg, spec, action_spec):
    """The gradient step SAC made before ``SharedQDiscreteSACLoss`` and fused Adam: TorchRL's
    ``DiscreteSACLoss``, three Adam optimisers (for-loop), the soft target update; from SAC's
    current parameters."""
    networks = make_actor(spec, action_spec), make_action_value(spec)
    loss = DiscreteSACLoss(*networks, **loss_settings(cfg, spec, action_spec))
    loss.make_value_estimator(gamma=cfg.gamma)
    loss.load_state_dict(algo.loss.state_dict())
    target_update = SoftUpdate(loss, tau=cfg.tau)
    optimizers = [
        torch.optim.Adam(list(params.flatten_keys().values()), lr=cfg.lr)
        for params in (loss.actor_network_params, loss.qvalue_network_params)
    ] + [torch.optim.Adam([loss.log_alpha], lr=cfg.lr)]

    def step(sample):
        out = loss(sample)
        for optimizer in optimizers:
            optimizer.zero_grad()
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        for optimizer in optimizers:
            optimizer.step()
        target_update.step()
        return out

    return step


def compare_sac_updates(algo, cfg, spec, action_spec, batch, repeats: int) -> None:
    """Gradient steps/s of SAC's update of a collected `batch` (``SharedQDiscreteSACLoss``,
    one fused Adam, ``ForeachSoftUpdate``, the round's batches in one draw) against the update
    it made before (a draw and a ``reference_sac_step`` per gradient step: the same losses and
    gradients), on the same replay buffer, the two alternating so that load hits both."""
    reference = reference_sac_step(algo, cfg, spec, action_spec)
    steps = max(1, round(cfg.updates_per_frame * batch.numel()))

    def before(batch):
        algo.buffer.extend(batch.reshape(-1))
        for _ in range(steps):
            reference(algo.buffer.sample())

    updates = {"SAC's update": algo.update, "before (TorchRL's DiscreteSACLoss)": before}
    seconds = dict.fromkeys(updates, 0.0)
    for _ in range(repeats):
        for name, update in updates.items():
            start = time.perf_counter()
            update(batch.clone())
            seconds[name] += time.perf_counter() - start
    rates = {name: repeats * steps / s for name, s in seconds.items()}
    for name, rate in rates.items():
        print(f"    {name}: {rate:.1f} gradient steps/s")
    now, then = rates.values()
    print(f"    SAC's / before: {now / then:.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--env", default="highway")
    parser.add_argument("--frames", type=int, default=512)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=5, help="SAC update comparison rounds")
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
            compare_sac_updates(
                algo, algo_cfg.algo, spec, env.action_spec_unbatched, batch, args.repeats
            )


if __name__ == "__main__":
    main()
