"""An evaluation's run directory: its episodes keyed on the config that produced them.

Rows of several methods, densities and seeds may share a run dir (``episodes.csv``); every
other setting (scenario parameters, reward, search, motion, backend, closed loop, which
networks) is recorded in ``evaluation.json`` by the first run and must match in every later
one, or the run stops with one line naming the keys that differ. A run replaces only its own
rows (its method, density and seeds), holds a lock on the directory while it writes, and
writes each file to a uniquely named temporary file that is then renamed over the old one.
"""

from __future__ import annotations

import csv
import dataclasses
import fcntl
import hashlib
import json
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from omegaconf import DictConfig, OmegaConf

from bida.errors import ConfigError
from bida.files import atomic_write

EPISODES = "episodes.csv"
SETTINGS = "evaluation.json"
LOCK = ".evaluate.lock"

FREE_KEYS = ("method", "env.vehicles_count", "eval.seed", "eval.episodes", "eval.progress")
"""Keys whose rows may coexist in one run dir (``eval.resume``, recording and the training
logger change no row)."""
IGNORED_KEYS = ("eval.resume", "record", "logger")


def settings(cfg: DictConfig) -> dict[str, Any]:
    """The settings a run dir's rows must share: the resolved config without the free keys,
    the checkpoint as the SHA-256 of its file (a path can move, the networks cannot change)."""
    flat = _flatten(OmegaConf.to_container(cfg, resolve=True))
    skipped = (*FREE_KEYS, *IGNORED_KEYS)
    kept = {
        k: v for k, v in flat.items() if not any(k == s or k.startswith(f"{s}.") for s in skipped)
    }
    if cfg.checkpoint:
        path = Path(cfg.checkpoint) / "checkpoints" / "last.pt"
        kept["checkpoint"] = _sha256(path) if path.is_file() else str(cfg.checkpoint)
    return kept


def _flatten(node: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(node, dict):
        out: dict[str, Any] = {}
        for key, value in node.items():
            out.update(_flatten(value, f"{prefix}{key}."))
        return out
    return {prefix[:-1]: node}


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return f"sha256:{h.hexdigest()}"


class ResultsDir:
    """An evaluation's hold on its run dir (see the module docstring); open it with
    :func:`open_results_dir`."""

    def __init__(self, path: Path, row_type: type, key: Callable[[Any], tuple]) -> None:
        self.path, self.row_type, self.key = path, row_type, key
        self.kept: list = []  # rows of other methods, densities or seeds

    def read_rows(self) -> list:
        """The rows of ``episodes.csv`` (none if it does not exist yet)."""
        path = self.path / EPISODES
        if not path.exists():
            return []
        kinds = {f.name: f.type for f in dataclasses.fields(self.row_type)}
        cast = {"int": int, "float": float, "str": str}
        try:
            with path.open(newline="") as f:
                return [
                    self.row_type(**{k: cast[kinds[k]](v) for k, v in raw.items()})
                    for raw in csv.DictReader(f)
                ]
        except (KeyError, TypeError, ValueError, UnicodeDecodeError) as error:
            raise ConfigError(
                "hydra.run.dir",
                f"{path} is not a bida episodes file ({type(error).__name__}: {error}); "
                "evaluate into another run dir",
            ) from None

    def claim(self, ours: Callable[[Any], bool]) -> dict[tuple, Any]:
        """Take the rows for which `ours` holds for this run (returned, by key); the rest are
        kept as they are in every later :meth:`write`."""
        rows = self.read_rows()
        self.kept = [r for r in rows if not ours(r)]
        return {self.key(r): r for r in rows if ours(r)}

    def write(self, rows: list, summarize: Callable[[list], list[dict]]) -> list[dict]:
        """``episodes.csv`` (the kept rows and `rows`) and ``results.json`` (their summaries)."""
        every = sorted([*self.kept, *rows], key=self.key)
        fields = [f.name for f in dataclasses.fields(self.row_type)]

        def episodes(f: IO[str]) -> None:
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            writer.writerows(dataclasses.asdict(r) for r in every)

        atomic_write(self.path / EPISODES, episodes)
        summaries = summarize(every)
        atomic_write(self.path / "results.json", lambda f: f.write(json.dumps(summaries, indent=2)))
        return summaries


@contextmanager
def open_results_dir(
    path: Path, cfg: DictConfig, row_type: type, key: Callable[[Any], tuple]
) -> Iterator[ResultsDir]:
    """Lock `path` for this run and check that its rows were evaluated with `cfg`'s settings;
    a clear :class:`ConfigError` if another run holds it or a setting differs."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        lock = (path / LOCK).open("a+")
    except OSError as error:
        raise ConfigError("hydra.run.dir", f"cannot write into {path}: {error.strerror}") from None
    with lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.seek(0)
            holder = lock.read().strip() or "?"
            raise ConfigError(
                "hydra.run.dir",
                f"{path} is in use by another evaluation (pid {holder}): wait for it to end "
                "or evaluate into another hydra.run.dir",
            ) from None
        lock.seek(0)
        lock.truncate()
        lock.write(str(os.getpid()))
        lock.flush()
        _check_settings(path, settings(cfg))
        yield ResultsDir(path, row_type, key)


def _check_settings(path: Path, current: dict[str, Any]) -> None:
    """Record `current` in a run dir without rows; in one with rows, require the recorded ones."""
    recorded_path = path / SETTINGS
    has_rows = (path / EPISODES).exists()
    if not recorded_path.exists() or not has_rows:
        if has_rows:
            raise ConfigError(
                "hydra.run.dir",
                f"{path} holds episodes without {SETTINGS} (the settings they were evaluated "
                "with): evaluate into another hydra.run.dir",
            )
        atomic_write(recorded_path, lambda f: f.write(json.dumps(current, indent=2)))
        return
    try:
        recorded = json.loads(recorded_path.read_text())
    except (ValueError, UnicodeDecodeError):
        raise ConfigError("hydra.run.dir", f"{recorded_path} is not readable JSON") from None
    keys = recorded.keys() | current.keys()
    differ = sorted(k for k in keys if json.dumps(recorded.get(k)) != json.dumps(current.get(k)))
    if differ:
        shown = ", ".join(
            f"{k} ({recorded.get(k)!r} there, {current.get(k)!r} now)" for k in differ[:4]
        )
        more = f" and {len(differ) - 4} more" if len(differ) > 4 else ""
        raise ConfigError(
            differ[0],
            f"{path} holds episodes evaluated with other settings: {shown}{more}; use the same "
            "settings or another hydra.run.dir",
        )
