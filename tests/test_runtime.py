"""The thread policy (``runtime.threads``): cores shared among the jobs that run at once, applied
by every Hydra entry point before its task, and OpenMP's waiting threads asleep."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from bida.runtime import apply_threads, default_threads, usable_cores

EVALUATE = [sys.executable, "-m", "bida.evaluate"]
EVALUATE += ["method=rule", "env.backend=torch"]
EVALUATE += ["eval.episodes=1", "eval.closed_loop=false", "env.duration=1", "eval.progress=false"]


QUIET = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}


def run(args: list[str], **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(args, env={**QUIET, **env}, capture_output=True, text=True)


def threads_logged(run_dir: Path) -> int:
    line = next(
        line
        for line in (run_dir / "evaluate.log").read_text().splitlines()
        if "compute threads" in line
    )
    return int(line.split("compute threads: ")[1].split()[0])


def test_the_cores_are_shared_among_concurrent_jobs_and_never_below_one():
    cores = usable_cores()
    assert default_threads(1) == cores
    assert default_threads(cores) == 1
    assert default_threads(4 * cores) == 1
    if cores >= 4:
        assert default_threads(2) == cores // 2


def test_applied_threads_reach_torch_and_the_workers_environment():
    before, env = torch.get_num_threads(), {k: os.environ.get(k) for k in ("OMP_NUM_THREADS",)}
    try:
        apply_threads(1)
        assert torch.get_num_threads() == 1 and os.environ["OMP_NUM_THREADS"] == "1"
    finally:
        torch.set_num_threads(before)
        for key, value in env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def test_openmp_threads_sleep_while_waiting_unless_the_user_says_otherwise():
    code = "import bida, os; print(os.environ['OMP_WAIT_POLICY'])"
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "PASSIVE"
    env["OMP_WAIT_POLICY"] = "ACTIVE"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "ACTIVE"


def test_one_run_takes_every_core_and_joblib_jobs_share_them(tmp_path):
    single = run([*EVALUATE, f"hydra.run.dir={tmp_path / 'one'}"])
    assert single.returncode == 0, single.stderr
    assert threads_logged(tmp_path / "one") == default_threads(1)
    sweep = [*EVALUATE[:3], "-m", *EVALUATE[3:], "hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    sweep += [f"hydra.sweep.dir={tmp_path / 'sweep'}", "hydra.sweep.subdir=${eval.seed}"]
    sweep += ["eval.seed=0,1"]
    jobs = run(sweep)
    assert jobs.returncode == 0, jobs.stderr
    for seed in (0, 1):
        assert threads_logged(tmp_path / "sweep" / str(seed)) == default_threads(2)


@pytest.mark.parametrize("threads", [1, 3])
def test_a_set_thread_count_is_taken_as_it_is(tmp_path, threads):
    chosen = run([*EVALUATE, f"runtime.threads={threads}", f"hydra.run.dir={tmp_path}"])
    assert chosen.returncode == 0, chosen.stderr
    assert threads_logged(tmp_path) == threads


def test_a_thread_count_the_environment_exports_is_kept_unless_the_config_sets_one(tmp_path):
    exported = run([*EVALUATE, f"hydra.run.dir={tmp_path / 'env'}"], OMP_NUM_THREADS="3")
    assert exported.returncode == 0, exported.stderr
    assert threads_logged(tmp_path / "env") == 3
    both = run(
        [*EVALUATE, "runtime.threads=1", f"hydra.run.dir={tmp_path / 'both'}"], OMP_NUM_THREADS="3"
    )
    assert both.returncode == 0, both.stderr
    assert threads_logged(tmp_path / "both") == 1
