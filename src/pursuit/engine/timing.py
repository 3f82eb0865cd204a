"""Per-stage wall-clock accounting of the training iteration (for benchmarks), and the
libraries' thread pools held at one thread while the model runs."""

from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager

import cv2
from threadpoolctl import threadpool_limits


@contextmanager
def single_threaded_libraries():
    """BLAS and OpenCV at one thread each, restored on exit.

    The model's matrices and images are small: a library's second thread costs a
    wake-up per call and, spinning between calls, takes the core from the
    model's own second thread (measured on 2 cores: OpenCV's two ``pyrDown``
    calls of an iteration 55 us with its default pool, 12 us with one thread;
    a spinning BLAS thread halves the compiled kernels' speed).
    """
    # every BLAS the kernels call must be loaded before it is limited: numba's np.dot calls
    # SciPy's OpenBLAS, which threadpoolctl cannot see (nor limit) until it is loaded; left at
    # two threads it halves the compiled kernels' speed and more (measured 104 against 1,431 it/s)
    import scipy.linalg.cython_blas  # noqa: F401

    old = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with threadpool_limits(1):
            yield
    finally:
        cv2.setNumThreads(old)


class StageTimer:
    """Accumulates the time between successive :meth:`lap` calls under stage names."""

    def __init__(self):
        self.totals: dict[str, float] = defaultdict(float)
        self.t = time.perf_counter()

    def start(self) -> None:
        self.t = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.totals[stage] += now - self.t
        self.t = now
