"""A minimal progress line for long work, written to stderr."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

ProgressFn = Callable[[float], None]


class ProgressLine:
    """Callable taking a fraction in [0, 1]; redraws ``label [#####     ]  50%  3.2 s``
    at most every ``interval`` seconds, and once more (with a newline) at 1.0.

    On a terminal the line is redrawn in place; into a file or pipe (logs, CI) it writes a
    new line at most every ``log_interval`` seconds instead, so logs stay readable.
    """

    def __init__(
        self, label: str, *, width: int = 30, interval: float = 0.2, log_interval: float = 5.0, stream=None
    ) -> None:
        self.label, self.width = label, width
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = interval if self.tty else log_interval
        self._t0 = time.perf_counter()
        self._last = -1.0
        self._done = False

    def __call__(self, fraction: float) -> None:
        now = time.perf_counter()
        if self._done or (fraction < 1.0 and now - self._last < self.interval):
            return
        self._last = now
        fraction = min(max(fraction, 0.0), 1.0)
        filled = round(fraction * self.width)
        bar = "#" * filled + " " * (self.width - filled)
        start, end = ("\r", "\n" if fraction >= 1.0 else "") if self.tty else ("", "\n")
        self.stream.write(f"{start}{self.label} [{bar}] {100 * fraction:5.1f}%  {now - self._t0:6.1f} s{end}")
        self.stream.flush()
        self._done = fraction >= 1.0


def resolve(progress: bool | ProgressFn | None, label: str) -> ProgressFn | None:
    """``True`` → a :class:`ProgressLine`; a callable is used as is; ``None``/``False`` → none."""
    if progress is True:
        return ProgressLine(label)
    if callable(progress):
        return progress
    return None
