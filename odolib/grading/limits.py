"""Per-check time limit.

A student's endless loop must fail one check with a clear message instead of stalling the
notebook until nbgrader's cell timeout kills the kernel. The limit uses ``SIGALRM`` (POSIX, main
thread), which interrupts Python code between bytecodes; a single long call into compiled code
(one huge numpy operation) is interrupted when it returns. Where no alarm signal exists (Windows,
or a check run from a thread) the check runs without a limit and the cell timeout remains the
backstop.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time

__all__ = ["CheckTimeout", "time_limit", "limits_available"]


class CheckTimeout(BaseException):
    """Raised inside the student's function when its time is up.

    A ``BaseException`` (like ``KeyboardInterrupt``) so that ``except Exception:`` in student code
    does not swallow it.
    """


def limits_available() -> bool:
    """True where the time limit can be enforced (POSIX, main thread)."""
    return hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def time_limit(seconds: float | None):
    """Raise CheckTimeout in the block after ``seconds`` of wall time (no limit if None)."""
    if seconds is None or not limits_available():
        yield
        return
    if seconds <= 0:
        raise CheckTimeout()

    def _on_alarm(signum, frame):
        raise CheckTimeout()

    previous = signal.signal(signal.SIGALRM, _on_alarm)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


class Budget:
    """A time budget shared by several calls of the student's function within one check."""

    def __init__(self, seconds: float | None):
        self.seconds = seconds
        self.used = 0.0

    @property
    def remaining(self) -> float | None:
        return None if self.seconds is None else self.seconds - self.used

    @contextlib.contextmanager
    def run(self):
        start = time.perf_counter()
        try:
            with time_limit(self.remaining):
                yield
        finally:
            self.used += time.perf_counter() - start
