"""``python -m bida.view <file.rrd>``: open a recorded episode in the Rerun viewer."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from bida.cli import Parser

RRD_MAGIC = b"RRF"
"""The first bytes of every Rerun recording."""


def viewer_command(path: Path) -> list[str]:
    """The command that opens `path` in the viewer (the ``rerun`` next to this Python first)."""
    if not path.is_file():
        raise FileNotFoundError(f"no recording {path} (write one with bida.recording)")
    with path.open("rb") as f:
        if f.read(3) != RRD_MAGIC:
            raise FileNotFoundError(f"{path} is not a Rerun recording (.rrd)")
    beside = Path(sys.executable).with_name("rerun")
    rerun = str(beside) if beside.exists() else shutil.which("rerun")
    if rerun is None:
        raise FileNotFoundError("no rerun viewer found (pip install rerun-sdk)")
    return [rerun, str(path)]


def main(argv: list[str] | None = None) -> None:
    parser = Parser(prog="python -m bida.view", description=__doc__.splitlines()[0])
    parser.add_argument("file", type=Path, help="an .rrd written by bida.recording")
    args = parser.parse_args(argv)
    try:
        command = viewer_command(args.file)
    except FileNotFoundError as error:
        parser.exit(2, f"error: {error}\n")
    raise SystemExit(subprocess.call(command))


if __name__ == "__main__":
    main()
