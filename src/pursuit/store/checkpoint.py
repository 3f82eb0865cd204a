"""Checkpoint files: a nested state dict as one ``.npz`` with a JSON skeleton.

Arrays are stored as ``.npz`` members; everything else (scalars, generator
states, lists) goes into a JSON document held in the member ``__state__``. No
pickle is involved, so loading a checkpoint never executes code. A SHA-256 of
the document and of every array is stored beside them and checked on load, so
a truncated or altered file is detected, not half-read. Writes are atomic: a
temporary file in the same folder, fsync, then ``os.replace``; with
``keep_previous`` the file being replaced survives as ``NAME.prev.npz``, and
``NAME.npz`` exists at every instant (the old file, then the new one).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

FORMAT = "pursuit-checkpoint"
VERSION = 2
READABLE = (1, 2)  # version 1 had no checksum


MODEL_FILES = ("model.npz", "checkpoint.npz")   # a run directory's model files, the final one first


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


def _digest(doc: bytes, arrays: dict) -> str:
    h = hashlib.sha256(doc)
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(key.encode())
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def previous(path: str | Path) -> Path:
    """Where :func:`save` with ``keep_previous`` keeps the file it replaces."""
    path = Path(path)
    return path.with_name(path.stem + ".prev" + path.suffix)


def save(path: str | Path, state: dict, keep_previous: bool = False) -> None:
    """Write ``state`` to ``path`` atomically (and keep the replaced file as ``.prev``)."""
    path = Path(path)
    arrays: dict = {}
    skeleton = _flatten(state, arrays, "")
    doc = json.dumps({"format": FORMAT, "version": VERSION, "state": skeleton}).encode()
    buf = io.BytesIO()
    np.savez(buf, __state__=np.frombuffer(doc, np.uint8),
             __sha256__=np.frombuffer(_digest(doc, arrays).encode(), np.uint8), **arrays)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(buf.getbuffer())
        f.flush()
        os.fsync(f.fileno())
    if keep_previous and path.exists():
        _keep(path, previous(path))
    os.replace(tmp, path)
    _sync_dir(path.parent)


def _keep(path: Path, prev: Path) -> None:
    """Make ``prev`` the file now at ``path`` while ``path`` stays in place: a hard link
    renamed over ``prev`` (both atomic), so a reader never finds ``path`` missing; a copy
    where the file system has no hard links."""
    link = prev.with_name(prev.name + ".tmp")
    link.unlink(missing_ok=True)
    try:
        os.link(path, link)
    except OSError:
        import shutil

        shutil.copyfile(path, link)
    os.replace(link, prev)


def _sync_dir(folder: Path) -> None:
    """Make renames in ``folder`` durable."""
    try:
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


def write_json(path: str | Path, obj, indent: int | None = None) -> None:
    """``obj`` as JSON in ``path``, atomically: a temporary file beside it, then a rename
    (a reader sees the old file or the new one, never half of one)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=indent) + ("\n" if indent is not None else ""))
    tmp.replace(path)


def read_cached(path: str | Path, key):
    """The value that :func:`write_json` saved in ``path`` as ``{"key": key, "value": ...}``,
    wrapped as ``(value,)``; None if the file is missing, damaged or saved under another key
    (``key`` as JSON reads it back: lists, not tuples)."""
    try:
        saved = json.loads(Path(path).read_text())
        return (saved["value"],) if saved["key"] == key else None
    except (OSError, ValueError, KeyError, TypeError):
        return None                                   # recompute a missing, damaged or partial file


def iteration(path: str | Path) -> int | None:
    """The iteration of the state in ``path``, or None if there is none (or it is unreadable)."""
    path = Path(path)
    try:
        return int(load(path)["iteration"]) if path.is_file() else None
    except CheckpointError:
        return None


def load(path: str | Path) -> dict:
    """Read a checkpoint written by :func:`save`; CheckpointError if it is not one or is damaged."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"checkpoint {path} is corrupt or not a pursuit checkpoint (not an .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        raw = arrays.pop("__state__").tobytes()
        digest = arrays.pop("__sha256__", None)
        doc = json.loads(raw.decode())
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"checkpoint {path} is corrupt or not a pursuit checkpoint ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a pursuit checkpoint")
    if doc.get("version") not in READABLE:
        raise CheckpointError(f"checkpoint {path} has format version {doc.get('version')}; "
                              f"this pursuit reads versions {', '.join(map(str, READABLE))}")
    if doc["version"] >= 2 and (digest is None or digest.tobytes().decode() != _digest(raw, arrays)):
        raise CheckpointError(f"checkpoint {path} is corrupt (checksum mismatch)")
    try:
        return _unflatten(doc["state"], arrays)
    except (KeyError, TypeError) as exc:
        raise CheckpointError(f"checkpoint {path} is corrupt ({exc})") from None
