"""SIGINT/SIGTERM as a flag: long-running commands and nodes stop at their next turn, never mid-write."""

from __future__ import annotations

import signal
from types import FrameType
from typing import Any


class StopFlag:
    """Context manager: while installed, SIGINT and SIGTERM set :attr:`reason` ('SIGINT'/'SIGTERM')
    instead of raising; the previous handlers are restored on exit."""

    def __init__(self) -> None:
        self.reason = ""
        self._previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.reason = signal.Signals(signum).name

    def __enter__(self) -> StopFlag:
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous[signum] = signal.signal(signum, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)
