"""Checkpoint files: a nested state dict as one ``.npz`` with a JSON skeleton.

Arrays are stored as ``.npz`` members; everything else (scalars, generator
states, lists) goes into a JSON document held in the member ``__state__``. No
pickle is involved, so loading a checkpoint never executes code. Writes are
atomic: a temporary file in the same folder, fsync, then ``os.replace``.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

FORMAT = "pursuit-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be read (the message names the file)."""


def _flatten(obj, arrays: dict, path: str):
    if isinstance(obj, np.ndarray):
        key = f"a{len(arrays)}"
        arrays[key] = obj
        return {"__array__": key}
    if isinstance(obj, dict):
        return {"__dict__": {str(k): _flatten(v, arrays, f"{path}/{k}") for k, v in obj.items()}}
    if isinstance(obj, (list, tuple)):
        return [_flatten(v, arrays, f"{path}/{i}") for i, v in enumerate(obj)]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _unflatten(obj, arrays):
    if isinstance(obj, dict):
        if "__array__" in obj:
            return arrays[obj["__array__"]]
        return {k: _unflatten(v, arrays) for k, v in obj["__dict__"].items()}
    if isinstance(obj, list):
        return [_unflatten(v, arrays) for v in obj]
    return obj


def save(path: str | Path, state: dict) -> None:
    """Write ``state`` to ``path`` atomically."""
    path = Path(path)
    arrays: dict = {}
    skeleton = _flatten(state, arrays, "")
    doc = json.dumps({"format": FORMAT, "version": VERSION, "state": skeleton})
    buf = io.BytesIO()
    np.savez(buf, __state__=np.frombuffer(doc.encode(), np.uint8), **arrays)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(buf.getbuffer())
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    try:  # make the rename itself durable
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


def load(path: str | Path) -> dict:
    """Read a checkpoint written by :func:`save`; CheckpointError if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        doc = json.loads(arrays.pop("__state__").tobytes().decode())
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"checkpoint {path} is corrupt or not a pursuit checkpoint ({exc})") from None
    if doc.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a pursuit checkpoint")
    if doc.get("version") != VERSION:
        raise CheckpointError(f"checkpoint {path} has format version {doc.get('version')}, "
                              f"this pursuit reads version {VERSION}")
    return _unflatten(doc["state"], arrays)
