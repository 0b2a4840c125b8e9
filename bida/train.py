"""``python -m bida.train algo=sac env=intersection seed=0``: train an agent with TorchRL.

The run directory (Hydra's) gets ``metrics.csv`` (one row per collected batch that finished an
episode or updated the networks), the resolved config (``.hydra/config.yaml``) and
``checkpoints/`` (policy and value networks, optimiser states, step counter), written
atomically every ``train.checkpoint_every`` steps and at the end. ``train.resume=true``
continues from the last checkpoint of the run directory, keeping the curve up to it. The same
scalars go to a TorchRL logger (``logger.backend=tensorboard|csv|none``, under ``logs/``), and
the run's progress to Python logging (Hydra's ``train.log`` in the run dir).
"""

from __future__ import annotations

import csv
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import RewardSum, TransformedEnv
from torchrl.record.loggers import Logger, get_logger
from tqdm import tqdm

from bida.config import hydra_main, record_run_config
from bida.envs import make_env
from bida.envs.world.env import WorldEnv
from bida.errors import require
from bida.files import atomic_write
from bida.memory import require_memory, row_bytes
from bida.rl.algorithms import make_algorithm
from bida.rl.checkpoint import CheckpointError, read_checkpoint, write_checkpoint
from bida.rl.configs import LoggerBackend
from bida.rl.networks import Network, NetworkSpec

log = logging.getLogger(__name__)

EPISODE_COLUMNS = [
    "step",
    "wall_time_s",
    "episodes",
    "episode_reward",
    "success_rate",
    "collision_rate",
]


@dataclass
class Progress:
    step: int = 0
    episodes: int = 0
    wall_time_s: float = 0.0


class MetricsLog:
    """``metrics.csv``, appended row by row; on resume, cut back to the checkpoint's step."""

    def __init__(self, path: Path, columns: list[str], resume_step: int | None) -> None:
        self.path, self.columns = path, columns
        if resume_step is not None and path.exists():
            with path.open() as f:
                kept = [row for row in csv.DictReader(f) if int(row["step"]) <= resume_step]
            self._rewrite(kept)
        elif not path.exists() or resume_step is None:
            self._rewrite([])

    def _rewrite(self, rows: list[dict]) -> None:
        def write(f) -> None:
            writer = csv.DictWriter(f, fieldnames=self.columns)
            writer.writeheader()
            writer.writerows(rows)

        atomic_write(self.path, write)

    def append(self, row: dict) -> None:
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.columns).writerow(row)


def make_logger(cfg: DictConfig, run_dir: Path) -> Logger | None:
    """The TorchRL logger ``logger.backend`` names, writing under ``<run dir>/logs/``."""
    if cfg.logger.backend == LoggerBackend.none:
        return None
    return get_logger(str(cfg.logger.backend), str(run_dir / "logs"), cfg.logger.exp_name)


def log_scalars(logger: Logger | None, row: dict) -> None:
    """A ``metrics.csv`` row's values, at its step (the curve and the losses)."""
    if logger is None:
        return
    for name, value in row.items():
        if name != "step" and isinstance(value, float | int) and math.isfinite(value):
            logger.log_scalar(name, value, step=row["step"])


def network_spec(env, cfg: DictConfig) -> NetworkSpec:
    obs = env.observation_spec["observation"].shape[-2:]
    algo = cfg.algo
    return NetworkSpec(
        tuple(obs),
        int(env.action_spec.shape[-1]),
        tuple(algo.hidden_sizes),
        Network(algo.network),
        int(algo.attention_size),
        int(algo.attention_heads),
    )


def train(cfg: DictConfig, run_dir: Path) -> Progress:
    """Train ``cfg.algo`` on ``cfg.env`` into `run_dir`; returns where it stopped."""
    require(
        cfg.train.resume or not (run_dir / "checkpoints" / "last.pt").exists(),
        "train.resume",
        f"{run_dir} holds a training run: train.resume=true continues it, another "
        "hydra.run.dir starts a new one (nothing was overwritten)",
    )
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    check_memory(cfg)
    env = TransformedEnv(make_env(cfg, num_envs=env_count(cfg), seed=cfg.seed), RewardSum())
    spec = network_spec(env, cfg)
    action_spec = env.action_spec_unbatched
    algo = make_algorithm(cfg.algo, spec, action_spec)
    checkpoints = run_dir / "checkpoints"
    progress, saved = Progress(), None
    if cfg.train.resume and (checkpoints / "last.pt").exists():
        saved = read_checkpoint(checkpoints)
        progress = restore(algo, saved, checkpoints, cfg)
        log.info("resumed from %s at step %d", checkpoints, progress.step)
    if HydraConfig.initialized():  # the run dir is ours: record what runs in it
        record_run_config(cfg, run_dir)
    metrics = MetricsLog(
        run_dir / "metrics.csv",
        EPISODE_COLUMNS + algo.loss_keys,
        progress.step if cfg.train.resume else None,
    )
    remaining = cfg.train.steps - progress.step
    if remaining <= 0:
        log.info(
            "%s is complete at step %d (train.steps=%d)", run_dir, progress.step, cfg.train.steps
        )
        return progress
    log.info(
        "training %s (%s) on %s (%s backend, %d scenes), seed %d, %d steps -> %s",
        cfg.algo.name,
        cfg.algo.network,
        cfg.env.name,
        cfg.env.backend,
        env_count(cfg),
        cfg.seed,
        cfg.train.steps,
        run_dir,
    )
    logger = make_logger(cfg, run_dir)
    random_frames = max(algo.random_frames - progress.step, 0)
    collector = Collector(
        env,
        algo.policy,
        frames_per_batch=algo.frames_per_batch,
        total_frames=remaining,
        init_random_frames=random_frames or None,
        auto_register_policy_transforms=False,
    )
    if saved is not None:
        resume_rollout(env, collector, saved)
    start, last_checkpoint = time.perf_counter() - progress.wall_time_s, progress.step
    bar = tqdm(
        total=cfg.train.steps,
        initial=progress.step,
        disable=not cfg.train.progress,
        desc=f"{cfg.algo.name} {cfg.env.name}",
        unit="step",
        dynamic_ncols=True,
    )
    for batch in collector:
        losses = algo.update(batch)
        progress.step += batch.numel()
        progress.wall_time_s = time.perf_counter() - start
        done = batch["next", "done"].squeeze(-1)
        finished = int(done.sum())
        progress.episodes += finished
        row = {
            "step": progress.step,
            "wall_time_s": round(progress.wall_time_s, 3),
            "episodes": progress.episodes,
            **losses,
        }
        if finished:
            rewards = batch["next", "episode_reward"].squeeze(-1)[done]
            row.update(
                episode_reward=float(rewards.mean()),
                success_rate=float(batch["next", "success"][done].float().mean()),
                collision_rate=float(batch["next", "crashed"][done].float().mean()),
            )
            bar.set_postfix(reward=f"{row['episode_reward']:.2f}")
        if finished or losses:
            metrics.append(row)
            log_scalars(logger, row)
        bar.update(batch.numel())
        if progress.step - last_checkpoint >= cfg.train.checkpoint_every:
            save(algo, checkpoints, cfg, spec, progress, rollout_state(env, collector))
            last_checkpoint = progress.step
            if logger is not None:
                logger.flush()
            log.info(
                "step %d: %d episodes, %.0f steps/s, checkpoint written",
                progress.step,
                progress.episodes,
                progress.step / max(progress.wall_time_s, 1e-9),
            )
    save(algo, checkpoints, cfg, spec, progress, rollout_state(env, collector))
    bar.close()
    collector.shutdown()
    if logger is not None:
        logger.close()
    return progress


def save(
    algo, folder: Path, cfg: DictConfig, spec: NetworkSpec, progress: Progress, rollout: dict
) -> None:
    rng = torch.get_rng_state()
    with torch.random.fork_rng(devices=[]):  # building the exported modules draws: not the run's
        exported = algo.export()
    payload = {
        "step": progress.step,
        "episodes": progress.episodes,
        "wall_time_s": progress.wall_time_s,
        "algo_state": algo.state_dict(),
        "export": {name: module.state_dict() for name, module in exported.items()},
        "torch_rng": rng,
        "rollout": rollout,
    }
    meta = {
        "algo": cfg.algo.name,
        "env": cfg.env.name,
        "seed": int(cfg.seed),
        "step": progress.step,
        **spec.meta(),
        "value_kind": algo.value_kind,
        "gamma": float(cfg.algo.gamma),
        "reward": {key: float(value) for key, value in cfg.reward.items()},
    }
    write_checkpoint(folder, payload, meta)


def restore(algo, ckpt: dict, folder: Path, cfg: DictConfig) -> Progress:
    """Load the updater's state (networks, optimisers, a replay buffer) from checkpoint `ckpt`."""
    if ckpt["meta"]["algo"] != cfg.algo.name or ckpt["meta"]["env"] != cfg.env.name:
        raise CheckpointError(
            f"checkpoint in {folder} is {ckpt['meta']['algo']} on {ckpt['meta']['env']}, "
            f"not {cfg.algo.name} on {cfg.env.name}"
        )
    require(
        int(ckpt["meta"]["seed"]) == int(cfg.seed),
        "seed",
        f"the run in {folder.parent} was trained with seed={ckpt['meta']['seed']}; resume it "
        f"with that seed, or train seed={cfg.seed} into another hydra.run.dir",
    )
    algo.load_state_dict(ckpt["algo_state"])
    return Progress(int(ckpt["step"]), int(ckpt["episodes"]), float(ckpt["wall_time_s"]))


def rollout_state(env, collector: Collector) -> dict:
    """Where collection stands: the batched world's scenes and generator, and the collector's
    carrier (each scene's last observation and its episode's reward so far). Empty on
    highway-env, whose scenes are not saved: a run resumed there starts new episodes."""
    if not isinstance(env.base_env, WorldEnv):
        return {}
    return {"world": env.base_env.world.state_dict(), "carrier": collector._carrier.to_dict()}


def resume_rollout(env, collector: Collector, ckpt: dict) -> None:
    """Put the scenes, the carrier and the RNG back as :func:`save` found them, so that the run
    goes on as if it had not stopped (the collector's reset at construction is undone)."""
    rollout = ckpt.get("rollout") or {}
    if rollout:
        env.base_env.world.load_state_dict(rollout["world"])
        carrier = TensorDict(rollout["carrier"], batch_size=env.batch_size, device=env.device)
        collector._carrier.update(carrier)
    torch.set_rng_state(ckpt["torch_rng"])


def check_memory(cfg: DictConfig) -> None:
    """The batched world and the replay buffer fit, before either is allocated."""
    probe = TransformedEnv(make_env(cfg, num_envs=1), RewardSum())
    step = row_bytes(probe.fake_tensordict())  # one transition, its next observation included
    probe.close()
    if cfg.env.backend == "torch":
        key = "train.num_envs" if cfg.train.num_envs is not None else "train.world_batch"
        scene = row_bytes(probe.base_env.world.state)
        require_memory(key, env_count(cfg) * scene, f"a batched world of {env_count(cfg)} scenes")
    if "buffer_size" in cfg.algo:
        size = int(cfg.algo.buffer_size)
        require_memory("algo.buffer_size", size * step, f"a replay buffer of {size} transitions")


def env_count(cfg: DictConfig) -> int:
    """``train.num_envs``, by default ``train.world_batch`` scenes of the batched world or one
    highway-env (each more is a worker process)."""
    if cfg.train.num_envs is not None:
        return int(cfg.train.num_envs)
    return int(cfg.train.world_batch) if cfg.env.backend == "torch" else 1


@hydra_main(config_name="training")
def main(cfg: DictConfig) -> None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    progress = train(cfg, run_dir)
    log.info(
        "trained %s on %s for %d steps (%d episodes, %.0f s) -> %s",
        cfg.algo.name,
        cfg.env.name,
        progress.step,
        progress.episodes,
        progress.wall_time_s,
        run_dir,
    )


if __name__ == "__main__":
    main()
