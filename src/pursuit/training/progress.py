"""What long work shares: a progress line with its rate and ETA, and a clean stop on a signal
(training, several seeds at once, ``pursuit reproduce``)."""

from __future__ import annotations

import math
import signal
import sys
import threading
import time


def eta(seconds: float) -> str:
    """``HH:MM:SS``, or ``?`` for an unknown (infinite) time."""
    return time.strftime("%H:%M:%S", time.gmtime(seconds)) if math.isfinite(seconds) else "?"


class Progress:
    """A one-line progress report on stderr: it/s, ETA and the current MAE."""

    def __init__(self, total: int, start: int, stream=None, every: float = 0.5, unit: str = "it/s"):
        self.total, self.start, self.unit = total, start, unit
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.every = every if self.tty else 30.0
        self.t0 = self.last = time.perf_counter()

    def rate(self, k: int) -> float:
        dt = time.perf_counter() - self.t0
        return (k - self.start) / dt if dt > 0 else 0.0

    def __call__(self, k: int, mae_fn, force: bool = False) -> None:
        """Print if due; ``mae_fn()`` gives the current (pan, tilt) MAE, computed only then."""
        now = time.perf_counter()
        if not force and now - self.last < self.every:
            return
        self.last = now
        mae = mae_fn()
        rate = self.rate(k)
        eta_s = eta((self.total - k) / rate if rate > 0 else math.inf)
        line = (f"iter {k:>9,}/{self.total:,} {100 * k / max(self.total, 1):5.1f}% | "
                f"{rate:7.0f} {self.unit} | ETA {eta_s} | MAE pan {mae[0]:5.2f} tilt {mae[1]:5.2f} deg/s")
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        if force and self.tty:
            self.stream.write("\n")
        self.stream.flush()


class StopOnSignal:
    """SIGINT and SIGTERM set :attr:`stop` (the loops finish the iteration, save and stop: never
    half an update saved) and call ``on_signal`` if given (``pursuit reproduce`` passes the
    signal on to its training processes); the previous handlers come back on exit. Outside
    the main thread signals cannot be caught and nothing is installed."""

    def __init__(self, on_signal=None):
        self.on_signal = on_signal

    def __enter__(self):
        self.stop = False
        self.old = {}
        if _main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                self.old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        self.stop = True
        if self.on_signal is not None:
            self.on_signal()

    def __exit__(self, *exc):
        for sig, handler in self.old.items():
            signal.signal(sig, handler)
        return False


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()
