"""SIGINT and SIGTERM as a request to stop: the handler only notes the signal, the run stops at its next step.

Why not Python's default KeyboardInterrupt: raised while a numba kernel or Exudyn's C++ solver runs, it
surfaces as a numba ``SystemError`` or a solver failure, and summary.json loses the cause. Here the
orchestrator reads ``PENDING.signal_name`` once per communication step and raises ``Interrupted`` from
plain Python, so the CSV is closed, the terrain saved and summary.json says ``interrupted``. A second
signal before the run has acted on the first raises KeyboardInterrupt at once, so a hung run can still be
stopped; once the run is saving its results, further signals are only noted.

A wall-clock time limit (``time_limit``, a sweep case's) stops the runs of one thread the same way: a timer
notes the limit for that thread, and the orchestrator's once-per-step check raises ``TimeLimitExceeded``;
``stop_thread`` is the general form (a sweep stops its cancelled cases with it). Per thread, because a Dask
worker may run several cases at once.
"""
from __future__ import annotations

import contextlib
import signal
import threading
from typing import Callable

from .errors import Interrupted, TimeLimitExceeded

HANDLED = (signal.SIGINT, signal.SIGTERM)


class _Pending:
    """The signal the handler noted (None: none yet) and its exit code, 128 + its number."""

    signal_name: str | None = None
    exit_code: int = 0
    stopping = False  # the run has acted on the signal and is saving its results

    def __init__(self):
        # thread ident -> the error its runs stop with, given the time: a time limit reached, a cancelled case
        self.thread_stops: dict[int, Callable[[float], Interrupted]] = {}

    def raise_if_stopping(self, t_s: float) -> None:
        """Called at a step once a signal was noted or some thread asked to stop (the orchestrator checks both
        attributes inline, every step): raises the signal's Interrupted, or this thread's own stop."""
        if self.signal_name is not None:
            raise self.stop(t_s)
        stop = self.thread_stops.get(threading.get_ident())
        if stop is not None:
            raise stop(t_s)

    def stop_thread(self, thread: int, error: Callable[[float], Interrupted]) -> None:
        """Runs in ``thread`` stop at their next step with ``error(t_s)`` (until that thread's block clears it)."""
        self.thread_stops[thread] = error

    def note(self, signum, frame) -> None:
        """The handler: the first signal is noted; a second one stops at once, unless the run is already
        saving its results (interrupting that would lose them; it takes a moment)."""
        second = self.signal_name is not None
        self._record(signum)
        if second and not self.stopping:
            raise KeyboardInterrupt(self.signal_name)

    def stop(self, t_s: float) -> Interrupted:
        """The run acts on the noted signal at t_s: the error to raise; later signals are only noted."""
        self.stopping = True
        return self.error(t_s)

    def _record(self, signum) -> None:
        self.signal_name, self.exit_code = signal.Signals(signum).name, 128 + signum

    def error(self, t_s: float | None = None) -> Interrupted:
        """The noted signal as an error (only once one was noted)."""
        return Interrupted(self.signal_name, self.exit_code, t_s)

    def clear(self) -> None:
        self.signal_name, self.exit_code, self.stopping = None, 0, False


PENDING = _Pending()


@contextlib.contextmanager
def stop_on_signals():
    """Within the block, SIGINT and SIGTERM set ``PENDING``; afterwards the previous handlers come back and the
    noted signal is forgotten (a later run in the same process must not stop on it)."""
    previous = {s: signal.signal(s, PENDING.note) for s in HANDLED}
    PENDING.clear()
    try:
        yield PENDING
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        PENDING.clear()


@contextlib.contextmanager
def time_limit(seconds: float | None):
    """Runs in this thread stop with TimeLimitExceeded at their first step after ``seconds`` of wall time
    (None: no limit). A step blocked inside a slave or the solver ends first: the check is between steps."""
    if seconds is None:
        yield
        return
    thread = threading.get_ident()
    try:
        with call_after(seconds, PENDING.stop_thread, thread, lambda t_s: TimeLimitExceeded(seconds, t_s)):
            yield
    finally:
        PENDING.thread_stops.pop(thread, None)


@contextlib.contextmanager
def call_after(seconds: float, function, *args):
    """``function(*args)`` on a daemon timer thread after ``seconds`` of wall time, unless the block ends first."""
    timer = threading.Timer(seconds, function, args)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
