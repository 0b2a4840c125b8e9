"""Bad input on every command line ends with one line, ``error: ...`` naming the key or file,
and exit status 2: no traceback, nothing written where a run was refused.

The CLIs run in this process (``main`` with its arguments; Hydra's with ``sys.argv``), each
case as a user would type it.
"""

from __future__ import annotations

import importlib
import shutil
import sys
import zipfile
from pathlib import Path

import pytest
import torch

from bida.config import compose
from bida.rl.agent import load_agent
from bida.train import train

MODULES = {
    "evaluate": "bida.evaluate",
    "train": "bida.train",
    "report": "bida.report",
    "compare": "bida.compare",
    "plot": "bida.plot.__main__",
    "motion": "bida.motion.__main__",
    "recording": "bida.recording.__main__",
    "view": "bida.view",
    "audit": "bida.audit",
}

EVAL = ["eval.episodes=1", "eval.progress=false"]
SMOKE_T = ["train=smoke", "env=intersection"]

CASES = [
    # bida.evaluate: config values (each group), unknown keys, choices, bounds
    ("evaluate", ["env.vehicles_count=-3"], "env.vehicles_count"),
    ("evaluate", ["env.lanes=abc"], "env.lanes"),
    ("evaluate", ["env=nope"], "env"),
    ("evaluate", ["algo=nope"], "algo"),
    ("evaluate", ["method=nope"], "method"),
    ("evaluate", ["env.vehicle_count=3"], "env.vehicle_count"),
    ("evaluate", ["+eval.episode=2"], "eval.episode"),
    ("evaluate", ["+foo=1"], "foo"),
    ("evaluate", ["+search.simulation=5"], "search.simulation"),
    ("evaluate", ["eval.episodes=0"], "eval.episodes"),
    ("evaluate", ["eval.seed=-1"], "eval.seed"),
    ("evaluate", ["eval.closed_loop=maybe"], "eval.closed_loop"),
    ("evaluate", ["record.episodes=-1"], "record.episodes"),
    ("evaluate", ["record.enabled=true", "env.backend=torch"], "record.enabled"),
    ("evaluate", ["eval.scenes=highway_env"], "eval.scenes"),
    ("evaluate", ["env.backend=torch", "eval.scenes=carla"], "eval.scenes"),
    ("evaluate", ["env.backend=gpu"], "env.backend"),
    ("evaluate", ["env=intersection", "env.lanes=3"], "env.lanes"),
    ("evaluate", ["env=intersection", "env.spawn_gap=-1"], "env.spawn_gap"),
    ("evaluate", ["env.interaction_radius=-5"], "env.interaction_radius"),
    ("evaluate", ["env.ego_speed_kmh=-50"], "env.ego_speed_kmh"),
    ("evaluate", ["env.vehicles_count=100000"], "env.vehicles_count"),
    ("evaluate", ["env.reward.interaction=0.5"], "env.reward.interaction"),
    ("evaluate", ["env.policy_frequency=3"], "env.policy_frequency"),
    ("evaluate", ["env.sv_model=gipps"], "env.sv_model"),
    ("evaluate", ["reward.safety=-1"], "reward.safety"),
    ("evaluate", ["search.decision=best"], "search.decision"),
    ("evaluate", ["method=mcts", "search.simulations=1000000000"], "search.simulations"),
    ("evaluate", ["motion.mpc.solver=nope"], "motion.mpc.solver"),
    ("evaluate", ["motion.prediction=oracle"], "motion.prediction"),
    ("evaluate", ["motion.lattice.fallback_decels=[1.0]"], "motion.lattice.fallback_decels"),
    ("evaluate", ["seed=-2"], "seed"),
    ("evaluate", ["-m", "seed=0,1", "env.vehicles_count=1,-3"], "env.vehicles_count"),
    ("evaluate", ["hydra.run.dir="], "hydra.run.dir"),
    ("evaluate", ["hydra.run.dir={file}"], "is a file"),
    ("evaluate", ["hydra.run.dir={file}/below"], "is a file"),
    (
        "evaluate",
        [
            "env.backend=torch",
            "eval.closed_loop=false",
            "method=random",
            "eval.episodes=2000000000",
        ],
        "eval.episodes",
    ),
    # bida.evaluate: checkpoints
    ("evaluate", ["method=sac", "checkpoint=/nonexistent"], "/nonexistent"),
    ("evaluate", ["method=sac", "checkpoint={empty}"], "no checkpoint"),
    ("evaluate", ["method=sac", "env=intersection", "checkpoint={truncated}"], "unreadable"),
    ("evaluate", ["method=sac", "env=intersection", "checkpoint={no_meta}"], "lacks algo"),
    ("evaluate", ["method=sac", "env=intersection", "checkpoint={flipped}"], "corrupt"),
    ("evaluate", ["method=sac", "env=highway", "checkpoint={smoke}"], "env=intersection"),
    ("evaluate", ["method=bida", "env=highway", "checkpoint={smoke}"], "env=intersection"),
    # bida.train
    ("train", ["algo.batch_size=1000000"], "algo.batch_size"),
    ("train", ["algo.buffer_size=0"], "algo.buffer_size"),
    ("train", ["algo.lr=inf"], "algo.lr"),
    ("train", ["algo.lr=0"], "algo.lr"),
    ("train", ["algo=ppo", "algo.minibatch_size=0"], "algo.minibatch_size"),
    ("train", ["algo=ppo", "algo.epochs=-1"], "algo.epochs"),
    ("train", ["algo=ppo", "+algo.epoch=3"], "algo.epoch"),
    ("train", ["algo=trpo", "algo.critic_epochs=0"], "algo.critic_epochs"),
    ("train", ["algo=trpo", "algo.gae_lambda=2"], "algo.gae_lambda"),
    ("train", ["algo.hidden_sizes=[]"], "algo.hidden_sizes"),
    ("train", ["algo.buffer_size=10000000000"], "algo.buffer_size"),
    ("train", ["train.world_batch=1000000000"], "train.world_batch"),
    ("train", ["train.checkpoint_every=0"], "train.checkpoint_every"),
    ("train", ["runtime.threads=0"], "runtime.threads"),
    ("evaluate", ["runtime.threads=-2"], "runtime.threads"),
    ("train", ["train=smoke", "hydra.run.dir={smoke}"], "train.resume"),
    ("train", [*SMOKE_T, "seed=3", "train.resume=true", "hydra.run.dir={smoke}"], "seed"),
    ("train", [*SMOKE_T, "algo=ppo", "train.resume=true", "hydra.run.dir={smoke}"], "ppo"),
    # bida.report / bida.compare
    ("report", ["{missing}"], "no directory"),
    ("report", ["{empty}"], "no episodes.csv"),
    ("report", ["{bad_json}"], "results.json"),
    ("report", ["{no_columns}"], "episodes.csv"),
    ("report", ["{not_utf8}"], "episodes.csv"),
    ("report", ["{truncated_csv}"], "episodes.csv"),
    ("report", [], "dir"),
    ("compare", ["{empty}"], "no episodes.csv"),
    ("compare", ["{no_columns}"], "episodes.csv"),
    # bida.plot
    ("plot", ["curves", "{empty}"], "no training runs"),
    ("plot", ["curves", "{empty}", "--bins", "-3"], "--bins"),
    ("plot", ["curves", "{empty}", "--bins", "many"], "--bins"),
    ("plot", ["scene", "--out", "{tmp}/x.png", "env=nope"], "env"),
    ("plot", ["nothing"], "invalid choice"),
    # bida.motion
    ("motion", ["closed-loop", "--episodes", "0"], "--episodes"),
    ("motion", ["closed-loop", "--scenario", "roundabout"], "--scenario"),
    ("motion", ["lane-change", "--motion", "lattice.nope=1"], "lattice.nope"),
    # bida.recording
    ("recording", ["--out", "{tmp}/r.rrd", "method=rule"], "method"),
    ("recording", ["--out", "{tmp}/r.rrd", "--decisions", "0"], "--decisions"),
    ("recording", ["--out", "{tmp}/r.rrd", "env.lanes=abc"], "env.lanes"),
    ("recording", [], "--out"),
    # bida.view
    ("view", ["{tmp}/nope.rrd"], "no recording"),
    ("view", ["{file}"], "not a Rerun recording"),
    # bida.audit
    ("audit", ["--checkpoint", "{empty}"], "no checkpoint"),
    ("audit", ["--checkpoint", "{smoke}", "--scenes", "0"], "--scenes"),
    ("audit", ["--checkpoint", "{smoke}", "--model", "oracle"], "--model"),
]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, smoke_run) -> dict[str, str]:
    """The files and dirs the cases point at: each broken in its own way."""
    root = tmp_path_factory.mktemp("inputs")
    (root / "empty").mkdir()
    (root / "file").write_text("not a directory\n")
    smoke = root / "smoke"
    shutil.copytree(smoke_run, smoke)
    truncated = root / "truncated" / "checkpoints"
    shutil.copytree(smoke / "checkpoints", truncated)
    last = truncated / "last.pt"
    last.write_bytes(last.read_bytes()[:1000])
    no_meta = root / "no_meta" / "checkpoints"
    shutil.copytree(smoke / "checkpoints", no_meta)
    (no_meta / "meta.json").write_text("{}")
    flipped = root / "flipped" / "checkpoints"
    shutil.copytree(smoke / "checkpoints", flipped)
    _zero_weights(flipped / "last.pt")
    for name, files in {
        "bad_json": {"results.json": "{bad"},
        "no_columns": {"episodes.csv": "method,seed\nrule,0\n"},
        "truncated_csv": {"episodes.csv": "scenario,vehicles_count,method,outcome,invasive"},
    }.items():
        (root / name).mkdir()
        for file, text in files.items():
            (root / name / file).write_text(text)
    (root / "not_utf8").mkdir()
    (root / "not_utf8" / "episodes.csv").write_bytes(b"\xff\xfe\x00bad")
    places = {
        name: str(root / name)
        for name in ("empty", "file", "smoke", "bad_json", "no_columns", "truncated_csv")
    }
    places.update(
        truncated=str(root / "truncated"),
        no_meta=str(root / "no_meta"),
        flipped=str(root / "flipped"),
        not_utf8=str(root / "not_utf8"),
        missing=str(root / "missing"),
        tmp=str(root),
    )
    return places


def _zero_weights(path: Path) -> None:
    """16 bytes zeroed in the middle of the checkpoint's largest tensor, the archive intact."""
    with zipfile.ZipFile(path) as archive:  # torch.save's records are stored, not compressed
        record = max(archive.infolist(), key=lambda info: info.file_size)
    raw = bytearray(path.read_bytes())
    lengths = int.from_bytes(raw[record.header_offset + 26 : record.header_offset + 30], "little")
    start = record.header_offset + 30 + (lengths & 0xFFFF) + (lengths >> 16)
    middle = start + record.file_size // 2
    raw[middle : middle + 16] = bytes(16)
    path.write_bytes(bytes(raw))


def run_main(cli: str, args: list[str], monkeypatch, tmp_path) -> SystemExit:
    """Run a CLI's ``main`` in this process as ``python -m <module> <args>``."""
    module = importlib.import_module(MODULES[cli])
    if cli in ("evaluate", "train") and not any(a.startswith("hydra.run.dir") for a in args):
        args = [*args, f"hydra.run.dir={tmp_path / 'run'}"]
    if cli == "evaluate":
        flags = [a for a in args if a.startswith("-")]  # Hydra's flags go first
        args = [*flags, *EVAL, *(a for a in args if not a.startswith("-"))]
    monkeypatch.setattr(sys, "argv", [MODULES[cli], *args])
    with pytest.raises(SystemExit) as exit_:
        if cli in ("evaluate", "train", "plot", "audit"):
            module.main()
        else:
            module.main(args)
    return exit_.value


def test_at_least_sixty_cases_over_every_cli():
    assert len(CASES) >= 60
    assert {cli for cli, _, _ in CASES} == set(MODULES)


@pytest.mark.parametrize(("cli", "args", "named"), CASES, ids=lambda v: str(v)[:60])
def test_bad_input_ends_with_one_line_naming_it(
    cli, args, named, inputs, monkeypatch, tmp_path, capsys
):
    args = [a.format(**inputs) for a in args]
    named = named.format(**inputs)
    exit_ = run_main(cli, args, monkeypatch, tmp_path)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert exit_.code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    assert named in lines[0], lines[0]
    assert not (tmp_path / "run" / "episodes.csv").exists()


def test_a_refused_run_leaves_the_run_dirs_record_alone(inputs, tmp_path, monkeypatch, capsys):
    """Training into a finished run without ``train.resume``: its ``.hydra/config.yaml`` (what
    ``bida.plot curves`` labels it by) and its checkpoint stay as they were."""
    run = tmp_path / "owned"
    args = ["train=smoke", "train.steps=50", "env=intersection", f"hydra.run.dir={run}"]
    monkeypatch.setattr(sys, "argv", ["bida.train", *args])
    importlib.import_module("bida.train").main()
    record = (run / ".hydra" / "config.yaml").read_text()
    assert "name: intersection" in record
    checkpoint = (run / "checkpoints" / "last.pt").read_bytes()
    refused = run_main("train", [*args[:2], "env=highway", args[3]], monkeypatch, tmp_path)
    assert refused.code == 2 and "train.resume" in capsys.readouterr().err
    assert (run / ".hydra" / "config.yaml").read_text() == record
    other_seed = run_main("train", [*args, "seed=5", "train.resume=true"], monkeypatch, tmp_path)
    assert other_seed.code == 2 and "seed" in capsys.readouterr().err
    assert (run / ".hydra" / "config.yaml").read_text() == record
    assert (run / "checkpoints" / "last.pt").read_bytes() == checkpoint


def test_the_good_input_beside_the_bad_is_good(inputs, tmp_path):
    """The cases' checkpoint is sound: it loads for its scenario and resumes with its seed."""
    run = tmp_path / "copy"
    shutil.copytree(inputs["smoke"], run)
    policy, _ = load_agent(run, env="intersection", algo="sac")
    assert policy is not None
    overrides = [*SMOKE_T, "train.steps=100", "train.resume=true"]
    assert train(compose(overrides, "training"), run).step == 100


def test_a_search_tree_too_large_for_memory_names_its_key():
    """Checked before the tree's tensors are allocated: one root whose state has 10^7 floats,
    10 001 nodes, would need ~400 GB."""
    from tensordict import TensorDict

    from bida.errors import ConfigError
    from bida.search.tree import Tree

    root = TensorDict({"x": torch.zeros(1, 10_000_000)}, batch_size=[1])
    with pytest.raises(ConfigError) as error:
        Tree.empty(root, 10_001, 5, torch.float32)
    assert error.value.key == "search.simulations" and "GiB" in error.value.message
    small = TensorDict({"x": torch.zeros(1, 4)}, batch_size=[1])
    assert Tree.empty(small, 101, 5, torch.float32).n_nodes.item() == 1
