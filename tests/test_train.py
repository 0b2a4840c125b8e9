"""Training end to end on the real scenarios: checkpoints, resume, seeding, TRPO's trust region."""

from __future__ import annotations

import copy
import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tensordict import TensorDict
from torchrl.data import OneHot
from torchrl.envs.utils import ExplorationType, set_exploration_type

from bida.config import compose
from bida.errors import ConfigError
from bida.rl import load_agent, training_gamma, training_reward
from bida.rl.checkpoint import CheckpointError
from bida.rl.configs import TRPOConfig
from bida.rl.networks import EgoAttention, NetworkSpec, make_action_value
from bida.rl.trpo import TRPO, categorical_kl
from bida.train import train

SMOKE = ["train=smoke", "train.steps=100", "env.vehicles_count=6"]


def rows(run_dir: Path) -> list[dict]:
    with (run_dir / "metrics.csv").open() as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("scenario", ["highway", "intersection"])
@pytest.mark.parametrize("algo", ["sac", "ppo", "trpo"])
def test_each_algorithm_trains_and_writes_a_loadable_checkpoint(algo, scenario, tmp_path):
    cfg = compose([f"algo={algo}", f"env={scenario}", *SMOKE])
    progress = train(cfg, tmp_path)
    assert progress.step == 100
    logged = rows(tmp_path)
    assert logged and int(logged[-1]["step"]) == 100
    assert any(r["loss_critic" if algo != "sac" else "loss_qvalue"] for r in logged)
    actor, value = load_agent(tmp_path)
    obs = TensorDict(observation=torch.randn(7, 11, 8), batch_size=[7])
    probs = actor.get_dist(obs).probs
    assert probs.shape == (7, 3 if scenario == "intersection" else 5)
    torch.testing.assert_close(probs.sum(-1), torch.ones(7))
    state_value = value(obs)["state_value"]
    assert state_value.shape == (7, 1) and torch.isfinite(state_value).all()
    assert training_gamma(tmp_path) == cfg.algo.gamma == (0.95 if algo == "sac" else 0.99)
    assert training_reward(tmp_path) == OmegaConf.to_container(cfg.reward)


@pytest.mark.parametrize("algo", ["sac", "ppo", "trpo"])
def test_each_algorithm_trains_and_exports_ego_attention(algo, tmp_path):
    cfg = compose([f"algo={algo}", "env=intersection", *SMOKE, "algo.network=attention"])
    train(cfg, tmp_path)
    actor, value = load_agent(tmp_path)
    assert isinstance(actor.module[0].module, EgoAttention)
    obs = TensorDict(observation=torch.zeros(4, 11, 8), batch_size=[4])
    obs["observation"][..., 0, 0] = 1.0
    assert actor.get_dist(obs).probs.shape == (4, 3)
    assert torch.isfinite(value(obs)["state_value"]).all()


def greedy_return(run_dir: Path) -> float:
    """Mean return of the greedy policy of a run on 64 fixed T scenes (seeds 900000-900063,
    disjoint from every evaluation's)."""
    from bida.evaluate import run_batched_episodes

    over = [
        "env=intersection",
        "env.backend=torch",
        "eval.closed_loop=false",
        "method=sac",
        "eval.episodes=64",
    ]
    over += ["eval.seed=900000", "eval.progress=false", f"checkpoint={run_dir}"]
    rows = run_batched_episodes(compose(over))
    return sum(r.episode_return for r in rows) / len(rows)


def test_a_short_training_run_learns(tmp_path):
    """4096 SAC steps on the batched T against the same network before its first update (a
    run stopped inside its random frames): the greedy return on fixed scenes rises by more than
    2 (measured: -9.5 -> -4.9; an untrained greedy policy drives into the junction's traffic)."""
    common = ["algo=sac", "env=intersection", "seed=0", "train.progress=false"]
    for name, steps in (("before", 1), ("after", 4096)):  # as `python -m bida.train` would
        train(compose([*common, f"train.steps={steps}"], config_name="training"), tmp_path / name)
    before, after = greedy_return(tmp_path / "before"), greedy_return(tmp_path / "after")
    assert after > before + 2.0, (before, after)


def test_same_seed_same_first_losses(tmp_path):
    first = []
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        cfg = compose(["algo=ppo", *SMOKE, f"seed={seed}"])
        train(cfg, tmp_path / name)
        first.append(rows(tmp_path / name)[0])
    assert first[0]["loss_objective"] == first[1]["loss_objective"]
    assert first[0]["episode_reward"] == first[1]["episode_reward"]
    assert first[0]["loss_critic"] != first[2]["loss_critic"]


def test_the_tensorboard_logger_holds_every_metrics_row(tmp_path):
    train(compose(["algo=ppo", *SMOKE, "logger.backend=tensorboard"]), tmp_path)
    events = EventAccumulator(str(tmp_path / "logs" / "train")).Reload()
    logged = rows(tmp_path)
    for name in ("episode_reward", "loss_critic", "loss_objective"):
        expected = [(int(r["step"]), float(r[name])) for r in logged if r[name]]
        scalars = events.Scalars(name)
        assert len(expected) >= 1
        assert [e.step for e in scalars] == [step for step, _ in expected]
        assert [e.value for e in scalars] == pytest.approx([v for _, v in expected], rel=1e-6)


@pytest.mark.parametrize("backend", ["csv", "none"])
def test_the_csv_logger_writes_a_file_per_scalar_and_none_writes_nothing(backend, tmp_path):
    train(compose(["algo=sac", *SMOKE, f"logger.backend={backend}"]), tmp_path)
    scalars = tmp_path / "logs" / "train" / "scalars"
    if backend == "none":
        assert not (tmp_path / "logs").exists()
        return
    written = scalars / "loss_qvalue.csv"
    expected = [r["loss_qvalue"] for r in rows(tmp_path) if r["loss_qvalue"]]
    assert len(written.read_text().splitlines()) == len(expected) >= 1


def test_resume_continues_the_step_count_and_the_curve(tmp_path):
    train(compose(["algo=sac", *SMOKE]), tmp_path)
    before = rows(tmp_path)
    progress = train(
        compose(["algo=sac", *SMOKE, "train.steps=200", "train.resume=true"]), tmp_path
    )
    after = rows(tmp_path)
    assert progress.step == 200
    assert after[: len(before)] == before
    steps = [int(r["step"]) for r in after]
    assert steps == sorted(steps) and steps[-1] == 200


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_a_stopped_and_resumed_run_equals_the_uninterrupted_one(algo, tmp_path):
    """The replay buffer, the world's scenes, the collector's carrier and the RNG all come back:
    every metric of every row is equal (the wall time aside). The stopped run saves at its end,
    the uninterrupted one inside its loop at the same step."""
    run = [f"algo={algo}", "train=smoke", "env.backend=torch", "train.num_envs=8"]
    run += ["env.vehicles_count=6", "algo.frames_per_batch=48"]
    if algo == "sac":
        # updates start before the stop, and the buffer has wrapped round by then
        run += ["algo.random_frames=48", "algo.buffer_size=100", "algo.batch_size=32"]
    train(compose([*run, "train.steps=288"]), tmp_path / "whole")
    train(compose([*run, "train.steps=144"]), tmp_path / "parts")
    train(compose([*run, "train.steps=288", "train.resume=true"]), tmp_path / "parts")

    def curve(name: str) -> list[dict]:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows(tmp_path / name)]

    whole, parts = curve("whole"), curve("parts")
    assert [r["step"] for r in whole] == [r["step"] for r in parts] and len(whole) >= 4
    assert int(whole[-1]["episodes"]) > 0
    assert parts == whole


def test_training_into_a_finished_run_without_resume_is_refused(tmp_path):
    train(compose(["algo=sac", *SMOKE]), tmp_path)
    before = (
        (tmp_path / "metrics.csv").read_bytes(),
        (tmp_path / "checkpoints" / "last.pt").read_bytes(),
    )
    with pytest.raises(ConfigError) as error:
        train(compose(["algo=sac", *SMOKE, "train.steps=200"]), tmp_path)
    assert error.value.key == "train.resume"
    after = (
        (tmp_path / "metrics.csv").read_bytes(),
        (tmp_path / "checkpoints" / "last.pt").read_bytes(),
    )
    assert after == before


def test_a_killed_run_resumes_from_its_last_checkpoint(tmp_path):
    args = [
        sys.executable,
        "-m",
        "bida.train",
        "algo=ppo",
        "env=highway",
        "env.backend=highway_env",  # slow enough to be killed mid-run
        "train=smoke",
        "train.steps=100000",
        "train.checkpoint_every=50",
        "env.vehicles_count=6",
        f"hydra.run.dir={tmp_path}",
    ]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    meta = tmp_path / "checkpoints" / "meta.json"
    deadline = time.time() + 240
    while time.time() < deadline and not (meta.exists() and '"step": 100' in meta.read_text()):
        time.sleep(0.5)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    ckpt_step = int(load_meta(tmp_path)["step"])
    assert ckpt_step >= 100
    resumed = subprocess.run(
        [*args[:-3], f"train.steps={ckpt_step + 50}", "train.resume=true", args[-2], args[-1]],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert resumed.returncode == 0, resumed.stderr
    assert f"for {ckpt_step + 50} steps" in resumed.stdout
    run_log = (tmp_path / "train.log").read_text()  # Python logging, both runs
    assert f"resumed from {tmp_path / 'checkpoints'} at step {ckpt_step}" in run_log
    assert run_log.count("training ppo (mlp) on highway") == 2
    steps = [int(r["step"]) for r in rows(tmp_path)]
    assert steps == sorted(steps) and steps[-1] == ckpt_step + 50


def load_meta(run_dir: Path) -> dict:
    import json

    return json.loads((run_dir / "checkpoints" / "meta.json").read_text())


def test_a_corrupt_checkpoint_gives_a_clear_error(tmp_path):
    train(compose(["algo=trpo", *SMOKE]), tmp_path)
    path = tmp_path / "checkpoints" / "last.pt"
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="unreadable"):
        load_agent(tmp_path)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_agent(tmp_path / "nowhere")


def test_bytes_changed_inside_the_weights_are_caught(tmp_path):
    import zipfile

    train(compose(["algo=sac", *SMOKE]), tmp_path)
    path = tmp_path / "checkpoints" / "last.pt"
    load_agent(tmp_path)  # intact: loads
    with zipfile.ZipFile(path) as archive:  # torch.save's records are stored, not compressed
        record = max(archive.infolist(), key=lambda info: info.file_size)
    raw = bytearray(path.read_bytes())
    name_and_extra = int.from_bytes(
        raw[record.header_offset + 26 : record.header_offset + 30], "little"
    )
    start = record.header_offset + 30 + (name_and_extra & 0xFFFF) + (name_and_extra >> 16)
    middle = start + record.file_size // 2
    raw[middle : middle + 16] = bytes(16)  # 16 bytes of weights zeroed, the archive intact
    path.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match="corrupt"):
        load_agent(tmp_path)


def test_the_shared_q_sac_loss_equals_torchrls_discrete_sac_loss():
    """The same losses and gradients as ``DiscreteSACLoss`` on a batch of real transitions
    (terminations included), from the same parameters (target critics apart from the online
    ones)."""
    from torchrl.objectives import DiscreteSACLoss

    from bida.envs import make_env
    from bida.rl.algorithms import make_algorithm
    from bida.rl.sac import loss_settings
    from bida.train import network_spec

    torch.manual_seed(0)
    cfg = compose(["algo=sac", "env=highway", "env.vehicles_count=12"], "training")
    env = make_env(cfg, num_envs=32, seed=3)
    spec = network_spec(env, cfg)
    sac = make_algorithm(cfg.algo, spec, env.action_spec_unbatched)
    batch = env.rollout(40, break_when_any_done=False).reshape(-1)
    assert batch["next", "terminated"].any()
    with torch.no_grad():  # target critics that differ from the online ones, as in training
        for target in sac.loss.target_qvalue_network_params.values(True, True):
            target.add_(0.05 * torch.randn_like(target))
    reference = DiscreteSACLoss(
        sac.policy,
        make_action_value(spec),
        **loss_settings(cfg.algo, spec, env.action_spec_unbatched),
    )
    reference.make_value_estimator(gamma=cfg.algo.gamma)
    reference.load_state_dict(sac.loss.state_dict())
    grads = []
    for loss in (sac.loss, reference):
        loss.zero_grad()
        out = loss(batch.clone())
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        grads.append({k: p.grad.clone() for k, p in loss.named_parameters() if p.grad is not None})
        grads.append({k: out[k].detach() for k in sac.loss_keys})
    shared, shared_out, torchrl, torchrl_out = grads
    assert shared.keys() == torchrl.keys() and len(shared) >= 10
    for key in shared:
        torch.testing.assert_close(shared[key], torchrl[key], rtol=1e-6, atol=1e-8)
    for key in sac.loss_keys:
        torch.testing.assert_close(shared_out[key], torchrl_out[key], rtol=1e-6, atol=1e-8)
    assert shared_out["loss_qvalue"] > 0 and shared_out["loss_actor"] != 0


def test_sacs_one_adam_steps_as_three_did_and_resumes_their_checkpoints():
    """One Adam with a group each for the actor, the critics and the temperature takes the
    steps three Adams took, and a state saved with three (checkpoints before the change)
    resumes into it: the next steps are the same."""
    from bida.envs import make_env
    from bida.rl.algorithms import make_algorithm
    from bida.train import network_spec

    cfg = compose(["algo=sac", "env=highway", "env.vehicles_count=6"], "training")
    env = make_env(cfg, num_envs=8, seed=1)
    spec = network_spec(env, cfg)
    batch = env.rollout(32, break_when_any_done=False).reshape(-1)

    def fresh():
        torch.manual_seed(0)
        return make_algorithm(cfg.algo, spec, env.action_spec_unbatched)

    one, three = fresh(), fresh()
    adams = [
        torch.optim.Adam(group["params"], lr=cfg.algo.lr, fused=True)
        for group in three.optimizer.param_groups
    ]

    def three_adams_step(sample):
        out = three.loss(sample)
        for adam in adams:
            adam.zero_grad()
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        for adam in adams:
            adam.step()
        three.target_update.step()

    samples = batch.split(64)
    for sample in samples[:3]:
        one.gradient_step(sample.clone())
        three_adams_step(sample.clone())
    for a, b in zip(one.loss.parameters(), three.loss.parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    saved = {
        "loss": three.loss.state_dict(),
        "optimizers": {
            name: adam.state_dict()
            for name, adam in zip(("actor", "critic", "alpha"), adams, strict=True)
        },
    }
    resumed = fresh()
    resumed.load_state_dict(copy.deepcopy(saved))  # a state of its own, as read from disk
    for sample in samples[3:]:
        resumed.gradient_step(sample.clone())
        three_adams_step(sample.clone())
    moved = [
        (a, b, c)
        for a, b, c in zip(
            resumed.loss.parameters(),
            three.loss.parameters(),
            one.loss.parameters(),
            strict=True,
        )
    ]
    for a, b, _ in moved:
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert any(not torch.equal(a, c) for a, _, c in moved)  # the later steps moved them


def test_sacs_soft_update_equals_torchrls_and_follows_a_loaded_state():
    """``ForeachSoftUpdate`` moves the target critics as TorchRL's ``SoftUpdate`` does, and
    after the loss loads a state (a resumed run) it moves the loaded tensors."""
    from torchrl.objectives import SoftUpdate

    from bida.rl.sac import SAC

    cfg = compose(["algo=sac", "env=highway"], "training").algo
    spec, actions = NetworkSpec((3, 2), 4, (16,)), OneHot(4)

    def fresh():
        torch.manual_seed(0)
        return SAC(cfg, spec, actions)

    def jolt(*sacs):
        torch.manual_seed(1)
        noise = [
            0.1 * torch.randn_like(p) for p in sacs[0].loss.qvalue_network_params.values(True, True)
        ]
        with torch.no_grad():
            for sac in sacs:
                for p, n in zip(
                    sac.loss.qvalue_network_params.values(True, True), noise, strict=True
                ):
                    p.add_(n)

    def targets(sac):
        return [t.clone() for t in sac.loss.target_qvalue_network_params.values(True, True)]

    ours, torchrls = fresh(), fresh()
    reference = SoftUpdate(torchrls.loss, tau=cfg.tau)
    before = targets(ours)
    jolt(ours, torchrls)
    for _ in range(3):
        ours.target_update.step()
        reference.step()
    for a, b, c in zip(targets(ours), targets(torchrls), before, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
        assert not torch.equal(a, c)
    jolt(torchrls)
    loaded = fresh()
    loaded.loss.load_state_dict(copy.deepcopy(torchrls.loss.state_dict()))
    loaded.target_update.step()
    reference.step()
    for a, b in zip(targets(loaded), targets(torchrls), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_trpo_step_stays_in_the_trust_region_and_improves_the_surrogate():
    torch.manual_seed(0)
    cfg = TRPOConfig(hidden_sizes=[16], max_kl=0.01)
    algo = TRPO(cfg, NetworkSpec((3, 2), 4, (16,)), OneHot(4))
    batch = TensorDict({"observation": torch.randn(512, 3, 2)}, [512])
    best_prob = []
    for _ in range(6):
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            algo.policy(batch)  # the collecting policy samples: logits, action, log-prob
        good = batch["action"].argmax(-1) == 0
        batch["advantage"] = torch.where(good, 1.0, -0.3).unsqueeze(-1)
        batch["value_target"] = torch.zeros(512, 1)
        with torch.no_grad():
            before = float(algo.loss(batch)["loss_objective"])
        old_logits = batch["logits"].clone()
        stats = algo.policy_step(batch)
        with torch.no_grad():
            new_logits = algo.policy.module[0](batch.select("observation").clone())["logits"]
        kl = float(categorical_kl(old_logits, new_logits).mean())
        assert stats["step_fraction"] > 0
        assert kl <= cfg.max_kl + 1e-6 and stats["kl"] == pytest.approx(kl, abs=1e-5)
        assert stats["loss_objective"] < before
        best_prob.append(float(torch.softmax(new_logits, -1)[:, 0].mean()))
    assert best_prob == sorted(best_prob) and best_prob[-1] > best_prob[0] + 0.1


def test_an_interrupted_sweep_run_again_retrains_nothing_finished_and_repeats_no_step(tmp_path):
    """``+sweep=fig3`` on two seeds (highway-env: slow enough to be killed mid-run), killed
    while the second run trains, then the same command again."""
    args = [sys.executable, "-m", "bida.train", "-m", "+sweep=fig3", "hydra/launcher=basic"]
    args += [f"hydra.sweep.dir={tmp_path}", "algo=ppo", "env=highway", "seed=0,1", "train=smoke"]
    args += ["env.backend=highway_env", "env.vehicles_count=6", "train.steps=150"]
    args += ["train.checkpoint_every=50", "logger.backend=none"]
    first, second = (tmp_path / "ppo_highway" / f"seed{s}" for s in (0, 1))

    def step(run: Path) -> int:
        meta = run / "checkpoints" / "meta.json"
        return int(load_meta(run)["step"]) if meta.exists() and meta.read_text() else 0

    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and not (step(first) == 150 and step(second) >= 50):
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = step(second)
    assert step(first) == 150 and 50 <= killed_at < 150
    finished = (first / "checkpoints" / "last.pt").stat().st_mtime_ns, rows(first)
    again = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert ((first / "checkpoints" / "last.pt").stat().st_mtime_ns, rows(first)) == finished
    assert "is complete at step 150" in (first / "train.log").read_text()
    assert (
        f"resumed from {second / 'checkpoints'} at step {killed_at}"
        in (second / "train.log").read_text()
    )
    for run in (first, second):
        steps = [int(r["step"]) for r in rows(run)]
        assert steps == sorted(set(steps)) and steps[-1] == 150 == step(run)
