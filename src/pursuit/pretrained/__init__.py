"""The bundled model: the default configuration trained to its full length (seed 0), with its slip sense.

::

    from pursuit import Controller
    ctrl = Controller.load("pretrained")

    pursuit test pretrained
    pursuit track --synthetic --run pretrained --out demo.mp4
    pursuit pretrained                    # where it is, how it was made, what it measured
    pursuit pretrained --copy runs/mine   # a run directory of your own, to calibrate or train on

The name ``pretrained`` stands for the bundled model wherever a run directory or a
model file is taken (:func:`pursuit.protocol.controller.resolve`). A file or
directory of yours named ``pretrained`` in the working directory is taken
instead, with a warning that names both. The bundled file is read-only:
``pursuit calibrate`` works on a copy.

Beside the model lie its provenance (``provenance.json``: configuration, seed,
commit, file digest and its test results on the held-out protocol), the run's
``config.toml``, ``environment.json`` and ``metrics.csv``.
``benchmarks/make_pretrained.py`` regenerates all of them.
"""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

from ..store.checkpoint import MODEL_FILES, CheckpointError

NAME = "pretrained"
DIRECTORY = Path(__file__).resolve().parent
MODEL = DIRECTORY / "model.npz"
PROVENANCE = DIRECTORY / "provenance.json"
FILES = ("model.npz", "provenance.json", "config.toml", "environment.json", "metrics.csv")


class PretrainedError(CheckpointError):
    """The bundled model is missing or is asked to be written."""


def model_file() -> Path:
    """The bundled model file (a :class:`PretrainedError` where the package was installed without it)."""
    if not MODEL.is_file():
        raise PretrainedError(f"the bundled pretrained model {MODEL} is missing from this installation "
                              "(reinstall pursuit, or regenerate it: benchmarks/make_pretrained.py)")
    return MODEL


def provenance() -> dict:
    """How the bundled model was made and what it measured (``provenance.json``)."""
    model_file()
    return json.loads(PROVENANCE.read_text())


def is_bundled(path: str | Path) -> bool:
    """Whether ``path`` is the bundled model's file or directory."""
    try:
        p = Path(path).resolve()
    except OSError:
        return False
    return p == DIRECTORY or p.parent == DIRECTORY


def locate(path: str | Path) -> Path | None:
    """The bundled model's file where ``path`` is the name ``pretrained`` and nothing of that
    name lies in the working directory; None otherwise. A user's ``pretrained`` is taken,
    with a warning that says so."""
    if str(path) != NAME:
        return None
    if Path(path).exists():
        warnings.warn(f"'{NAME}' is taken as {Path(path).resolve()}, yours; the bundled model is "
                      f"{MODEL} (give that path to use it)", UserWarning, stacklevel=3)
        return None
    return model_file()


def check_writable(path: str | Path) -> None:
    """A one-line :class:`PretrainedError` where ``path`` is the bundled model."""
    if is_bundled(path):
        raise PretrainedError(f"the bundled pretrained model is read-only ({MODEL}): copy it with "
                              "`pursuit pretrained --copy DIR` (or pursuit.pretrained.copy_to) and write the copy")


def copy_to(out: str | Path) -> Path:
    """Copy the bundled model and its provenance into the run directory ``out`` (created; a
    :class:`PretrainedError` where it already holds a model, which is never overwritten).
    Returns the copied model file."""
    out = Path(out)
    src = model_file()
    if out.exists() and not out.is_dir():
        raise PretrainedError(f"{out} is a file: give a new directory")
    if any((out / name).exists() for name in MODEL_FILES):
        raise PretrainedError(f"{out} already holds a model: give a new directory")
    out.mkdir(parents=True, exist_ok=True)
    for name in FILES:
        if (DIRECTORY / name).is_file():
            shutil.copyfile(DIRECTORY / name, out / name)
    return out / src.name
