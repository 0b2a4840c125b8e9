"""Atomic checkpoints that load with ``weights_only=True``.

``checkpoints/last.pt`` holds tensors and plain Python values only (no pickled objects);
``checkpoints/meta.json`` says how to rebuild the networks. Each is written to a temporary file
in the same folder, flushed to disk, then renamed over the old one, so a kill at any moment
leaves the previous checkpoint intact.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch

CHECKPOINT = "last.pt"
META = "meta.json"


class CheckpointError(RuntimeError):
    """A checkpoint is missing, truncated or not one of ours."""


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_checkpoint(folder: Path, payload: dict[str, Any], meta: dict[str, Any]) -> None:
    """Write `payload` (tensors, dicts, lists, numbers, strings) and `meta` (JSON) atomically."""
    folder.mkdir(parents=True, exist_ok=True)
    _atomic_write(folder / CHECKPOINT, lambda f: torch.save(payload, f))
    _atomic_write(folder / META, lambda f: f.write(json.dumps(meta, indent=2).encode()))


def read_checkpoint(folder: Path, device: str = "cpu") -> dict[str, Any]:
    """The payload of ``folder/last.pt`` with its ``meta``; a clear error if it is unusable."""
    path = folder / CHECKPOINT
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        payload = torch.load(path, map_location=device, weights_only=True)
        meta = json.loads((folder / META).read_text())
    except Exception as error:  # noqa: BLE001 - any failure here means the file is unusable
        raise CheckpointError(
            f"checkpoint {path} is unreadable (corrupt, truncated or not a bida checkpoint): "
            f"{type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''}"
        ) from error
    if not isinstance(payload, dict) or "export" not in payload or "step" not in payload:
        raise CheckpointError(f"checkpoint {path} is not a bida checkpoint (missing fields)")
    payload["meta"] = meta
    return payload
