"""Networks shipped with the package, one SAC run per scenario, so that ``method=bida`` and
``method=sac`` run on a fresh machine without training (``checkpoint`` left unset).

``bida/pretrained/<scenario>/checkpoints/`` is a checkpoint like a training run's, cut to what
:func:`~bida.rl.agent.load_agent` reads (the exported policy and value networks, no optimiser
or replay buffer), verified by its digest and loaded with ``weights_only=True``; its
``meta.json`` says which run and command made it. ``python -m bida.rl.pretrained <run dir>``
writes one from a training run.
"""

from __future__ import annotations

from pathlib import Path

from bida.cli import Parser, one_line_errors
from bida.errors import ConfigError
from bida.rl.checkpoint import read_checkpoint, write_checkpoint

PRETRAINED = Path(__file__).resolve().parent.parent / "pretrained"
"""Where the shipped networks live: ``<scenario>/checkpoints/{last.pt,meta.json}``."""


SAFE_LANE_CHANGES = "safe_lane_changes"
"""The variant trained with ``env.ego_safe_lane_changes=true``: ``<scenario>_safe_lane_changes``."""


def shipped_run(env: str, variant: str | None = None) -> Path:
    """The shipped run dir of scenario `env` (`variant`: the networks trained in another MDP,
    e.g. :data:`SAFE_LANE_CHANGES`); a ConfigError naming ``checkpoint`` if none is."""
    name = env if variant is None else f"{env}_{variant}"
    run = PRETRAINED / name
    if not (run / "checkpoints" / "last.pt").is_file():
        raise ConfigError("checkpoint", f"no networks are shipped as {name}: train a run")
    return run


def networks_run(checkpoint: str | Path | None, env: str, variant: str | None = None) -> Path:
    """`checkpoint`, or the shipped run of `env` (and `variant`) where it is unset."""
    return Path(checkpoint) if checkpoint else shipped_run(env, variant)


def write_pretrained(run_dir: Path, command: str, out: Path | None = None) -> Path:
    """The networks of training run `run_dir` as a shipped checkpoint in `out` (by default
    ``bida/pretrained/<its scenario>``), with the `command` that trained them in its meta."""
    ckpt = read_checkpoint(run_dir / "checkpoints")
    meta = {**ckpt.pop("meta"), "command": command}
    payload = {key: ckpt[key] for key in ("step", "episodes", "export")}
    folder = (out or PRETRAINED / meta["env"]) / "checkpoints"
    write_checkpoint(folder, payload, meta)
    return folder


@one_line_errors
def main(argv: list[str] | None = None) -> None:
    parser = Parser(prog="python -m bida.rl.pretrained", description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path, help="a training run dir (with checkpoints/)")
    parser.add_argument("--command", required=True, help="the command that trained the run")
    parser.add_argument("--out", type=Path, help="default: bida/pretrained/<its scenario>")
    args = parser.parse_args(argv)
    print(f"wrote {write_pretrained(args.run_dir, args.command, args.out)}")


if __name__ == "__main__":
    main()
