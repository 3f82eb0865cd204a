"""Print the environment that makes this machine compute like another CPU, for ``env``.

The tests marked ``rounding`` (two code paths compared to a tolerance, or a bit-for-bit
claim) pass or fail with how the CPU rounds: OpenBLAS picks its kernels by CPU, numba
compiles for the host. CI runs them a second time under another CPU's kernels, so that a
comparison that holds only on the CPU it was written on fails here too:

* an AVX-512 host (OpenBLAS's SkylakeX / Cooperlake / SapphireRapids kernels) takes
  ``OPENBLAS_CORETYPE=Haswell`` and ``NUMBA_CPU_NAME=haswell``: AVX2 with FMA, what AMD
  EPYC and most other x86-64 machines run (this reproduces, on a Xeon, a failure first
  seen on an EPYC);
* an AVX2 host takes ``Sandybridge`` / ``sandybridge``: AVX without FMA, so other vector
  widths and no fused multiply-adds;
* a knob the machine already sets is left as it is (some machines set
  ``OPENBLAS_CORETYPE`` because older OpenBLAS builds fail on their CPU), and one with no
  other CPU to offer is left out; with neither, the line is empty and says why on stderr.
"""

import os
import sys

import numpy  # noqa: F401  (loads NumPy's OpenBLAS, for threadpoolctl to see)
import threadpoolctl

AVX512 = {"skylakex", "cooperlake", "sapphirerapids"}


def cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def main() -> None:
    flags = cpu_flags()
    blas = {i.get("architecture", "").lower() for i in threadpoolctl.threadpool_info()
            if i.get("internal_api") == "openblas"}
    knobs, notes = [], []
    if "OPENBLAS_CORETYPE" in os.environ:
        notes.append(f"OPENBLAS_CORETYPE={os.environ['OPENBLAS_CORETYPE']} is set by this machine: kept")
    elif blas & AVX512:
        knobs.append("OPENBLAS_CORETYPE=Haswell")
    elif "avx" in flags:
        knobs.append("OPENBLAS_CORETYPE=Sandybridge")
    else:
        notes.append(f"OpenBLAS runs {sorted(blas)} kernels: no other to choose")
    if "NUMBA_CPU_NAME" in os.environ:
        notes.append(f"NUMBA_CPU_NAME={os.environ['NUMBA_CPU_NAME']} is set: kept")
    elif "avx512f" in flags:
        knobs.append("NUMBA_CPU_NAME=haswell")
    elif "avx2" in flags:
        knobs.append("NUMBA_CPU_NAME=sandybridge")
    else:
        notes.append("no AVX2 on this CPU: numba keeps the host's code generation")
    for note in notes:
        print(f"other_cpu: {note}", file=sys.stderr)
    print(" ".join(knobs))


if __name__ == "__main__":
    main()
