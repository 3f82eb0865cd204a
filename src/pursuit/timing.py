"""Per-stage wall-clock accounting of the training iteration (for benchmarks)."""

from __future__ import annotations

import time
from collections import defaultdict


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
