"""The machine and software that produced a run, recorded in its directory.

What is bit for bit, and where:

* **On one machine with the same package versions**, the same configuration and
  seed give the same run, bit for bit: the same seed twice, a run resumed after a
  kill against the uninterrupted one, ``--seeds`` against ``--seed`` with one
  thread per run (the same instructions run twice).
* **Across machines**, runs agree to rounding, not to the bit: OpenBLAS picks its
  kernels by CPU (AVX2 and AVX-512 kernels sum in other orders), numba compiles
  for the host, and NumPy's own SIMD loops differ by CPU. Rounding differences
  grow along a training run (an atom that matching pursuit picks on one machine
  and not on the other moves another basis), so two machines train two runs of
  the same model, statistically alike, not the same numbers.
* **Two code paths on one machine** (one thread against two, a fused kernel
  against separate calls) are tested to a stated tolerance: they are different
  compilations of the same formulas.

A run directory keeps ``environment.json``: the CPU (model name and flags, the
code numba generates for), the BLAS libraries (version and the kernels they
run), the package versions and the knobs that change them. A resume on another
machine or other versions appends the new one and says so, since the resumed
run is then not bit for bit what an uninterrupted one would have been.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from . import checkpoint

FILE = "environment.json"
KNOBS = ("OPENBLAS_CORETYPE", "NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "NPY_DISABLE_CPU_FEATURES")


def _cpu() -> dict:
    model, flags = "", ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and not model:
                    model = value.strip()
                elif key in ("flags", "Features") and not flags:
                    flags = " ".join(sorted(value.split()))
    except OSError:                       # not Linux
        pass
    import llvmlite.binding as llvm
    import numba

    return {"model": model or platform.processor() or platform.machine(), "flags": flags,
            "numba_target": numba.config.CPU_NAME or llvm.get_host_cpu_name()}


def _blas() -> list[dict]:
    import numpy  # noqa: F401  (NumPy's BLAS, and SciPy's, which numba's kernels call)
    import scipy.linalg.cython_blas  # noqa: F401
    from threadpoolctl import threadpool_info

    return sorted(({"library": Path(i["filepath"]).name, "version": i.get("version"),
                    "kernels": i.get("architecture")}
                   for i in threadpool_info() if i.get("user_api") == "blas"),
                  key=lambda d: d["library"])


def _packages() -> dict:
    import cv2
    import llvmlite
    import numba
    import numpy
    import scipy

    from ..version import __version__

    return {"python": platform.python_version(), "pursuit": __version__, "numpy": numpy.__version__,
            "scipy": scipy.__version__, "numba": numba.__version__, "llvmlite": llvmlite.__version__,
            "opencv": cv2.__version__}


def _commit() -> dict | None:
    """The git commit of the source this package runs from, and whether its tracked files differ
    from it; None outside a git checkout (an installed wheel) or without git."""
    source = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(source), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return None
        status = subprocess.run(["git", "-C", str(source), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head.stdout.strip(), "modified": bool(status.stdout.strip())}


def environment() -> dict:
    """This process's machine and software: what decides whether two runs can be equal bit for bit,
    and the source's git commit where it runs from a checkout (provenance only: :func:`differences`
    leaves it out)."""
    return {"cpu": _cpu(), "blas": _blas(), "packages": _packages(),
            "knobs": {k: os.environ[k] for k in KNOBS if k in os.environ},
            "platform": platform.platform(), "source": _commit()}


def differences(a: dict, b: dict) -> list[str]:
    """What differs between two :func:`environment` records that bears on the arithmetic
    (the platform string, the kernel's version say, does not)."""
    out = []
    ca, cb = a.get("cpu", {}), b.get("cpu", {})
    if ca.get("model") != cb.get("model"):
        out.append(f"CPU {ca.get('model')} -> {cb.get('model')}")
    elif ca.get("flags") != cb.get("flags"):
        out.append("CPU flags")
    if ca.get("numba_target") != cb.get("numba_target"):
        out.append(f"numba target {ca.get('numba_target')} -> {cb.get('numba_target')}")
    if a.get("blas") != b.get("blas"):
        out.append("BLAS " + ", ".join(f"{d['version']} {d['kernels']}" for d in a.get("blas", [])) + " -> "
                   + ", ".join(f"{d['version']} {d['kernels']}" for d in b.get("blas", [])))
    pa, pb = a.get("packages", {}), b.get("packages", {})
    out += [f"{k} {pa.get(k)} -> {pb.get(k)}" for k in sorted(set(pa) | set(pb)) if pa.get(k) != pb.get(k)]
    if a.get("knobs", {}) != b.get("knobs", {}):
        out.append(f"environment {a.get('knobs', {})} -> {b.get('knobs', {})}")
    return out


def record(out: Path, iteration: int, resumed: bool, branched_from: Path | None = None) -> list[str]:
    """Write this process's environment into ``out/environment.json`` as the run's first entry,
    or, on a resume, compare it with the last entry and append it if it differs. Returns the
    differences (empty: the resumed run is bit for bit the uninterrupted one, as far as the
    machine goes). A missing or unreadable record (an older run) is started afresh. A branch
    (``pursuit train --from``) names the model it started from, so its earlier snapshots can be found."""
    path = Path(out) / FILE
    now = dict(environment(), from_iteration=int(iteration), started=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    if branched_from is not None:
        now["branched_from"] = str(Path(branched_from).resolve())
    entries: list[dict] = []
    if resumed and path.exists():
        try:
            entries = list(json.loads(path.read_text())["runs"])
        except (OSError, ValueError, KeyError, TypeError):
            entries = []
    changed = differences(entries[-1], now) if entries else []
    if entries and not changed:
        return []
    entries.append(now)
    checkpoint.write_json(path, {"runs": entries}, indent=1)
    return changed


def warn_if_changed(out: Path, changed: list[str], stream=None) -> None:
    if changed:
        print(f"note: {out} was trained so far on another machine or other versions ({'; '.join(changed)}): "
              f"the resumed run is the same model, not bit for bit the uninterrupted one "
              f"({FILE} keeps both)", file=stream or sys.stderr)
