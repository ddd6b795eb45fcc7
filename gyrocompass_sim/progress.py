"""A progress line for long command-line work: shown on a terminal, silent when piped."""

from __future__ import annotations

import sys
import time
from types import TracebackType
from typing import TextIO


class Progress:
    """Context manager printing ``label: 42% (elapsed, eta)`` on ``stream`` if it is a TTY."""

    def __init__(self, label: str, stream: TextIO | None = None, min_interval: float = 0.2) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval = min_interval
        self._start = time.monotonic()
        self._last = 0.0

    def __enter__(self) -> Progress:
        self._start = time.monotonic()
        return self

    def update(self, fraction: float) -> None:
        """Report the done fraction in [0, 1]."""
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < self.min_interval and fraction < 1.0:
            return
        self._last = now
        elapsed = now - self._start
        eta = elapsed * (1.0 - fraction) / fraction if fraction > 0 else float("nan")
        self.stream.write(
            f"\r{self.label}: {100 * fraction:5.1f}%  elapsed {elapsed:6.1f} s  eta {eta:6.1f} s"
        )
        self.stream.flush()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
