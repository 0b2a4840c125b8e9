"""Atomic checkpoints that load with ``weights_only=True``.

``checkpoints/last.pt`` holds tensors and plain Python values only (no pickled objects);
``checkpoints/meta.json`` says how to rebuild the networks. Each is written to a temporary file
in the same folder, flushed to disk, then renamed over the old one, so a kill at any moment
leaves the previous checkpoint intact. The payload carries a SHA-256 digest of its own values
(``digest``), checked on every load: bytes changed inside a tensor are an error, not weights.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path
from typing import Any

import torch

from bida.errors import InputError
from bida.files import atomic_write

CHECKPOINT = "last.pt"
META = "meta.json"
DIGEST = "digest"
META_KEYS = ("algo", "env", "seed", "step", "obs_shape", "n_actions", "hidden_sizes", "value_kind")
"""What every ``meta.json`` says (the run and how to rebuild its networks)."""

log = logging.getLogger(__name__)


class CheckpointError(InputError):
    """A checkpoint is missing, truncated or not one of ours."""


def digest(value: Any) -> str:
    """SHA-256 over `value`'s tensors (dtype, shape, bytes) and plain values, keys in order."""
    h = hashlib.sha256()

    def feed(v: Any) -> None:
        if isinstance(v, torch.Tensor):
            t = v.detach().cpu().clone(memory_format=torch.contiguous_format)  # plain strides
            h.update(f"T{t.dtype}{tuple(t.shape)}".encode())
            h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
        elif isinstance(v, dict):
            for key in sorted(v, key=str):
                h.update(f"K{key!r}".encode())
                feed(v[key])
        elif isinstance(v, list | tuple):
            h.update(f"L{len(v)}".encode())
            for item in v:
                feed(item)
        else:
            h.update(f"V{v!r}".encode())

    feed(value)
    return h.hexdigest()


def write_checkpoint(folder: Path, payload: dict[str, Any], meta: dict[str, Any]) -> None:
    """Write `payload` (tensors, dicts, lists, numbers, strings) with its digest, and `meta`
    (JSON), atomically."""
    folder.mkdir(parents=True, exist_ok=True)
    signed = {**payload, DIGEST: digest(payload)}
    atomic_write(folder / CHECKPOINT, lambda f: torch.save(signed, f), binary=True)
    atomic_write(folder / META, lambda f: f.write(json.dumps(meta, indent=2)))


def read_meta(folder: Path) -> dict[str, Any]:
    """``folder/meta.json`` alone: how the networks were trained, without reading weights."""
    try:
        meta = json.loads((folder / META).read_text())
    except (OSError, ValueError) as error:
        raise CheckpointError(f"{folder / META} is unreadable: {error}") from error
    if not isinstance(meta, dict):
        raise CheckpointError(f"{folder / META} is not a bida checkpoint's meta")
    return meta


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
    missing = [k for k in META_KEYS if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise CheckpointError(f"{folder / META} lacks {', '.join(missing)}: not a bida checkpoint")
    stored = payload.pop(DIGEST, None)
    if stored is None:
        log.warning("checkpoint %s has no digest (written before digests): not verified", path)
    elif stored != digest(payload):
        raise CheckpointError(
            f"checkpoint {path} is corrupt: its values do not match the digest written with them"
        )
    payload["meta"] = meta
    return payload
