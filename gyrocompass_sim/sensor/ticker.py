"""The grid ticker: which ticks a clock reading calls for (ROS-free).

The sensor ticks on the grid k·period of its clock. A caller (the live node under ``use_sim_time``,
the offline replay) reads its clock and asks :meth:`GridTicker.due` for the grid points passed since
the last call: one for a steady clock, several for a coarse clock step or a caller catching up, at most
``max_ticks``; the older ones of a larger jump are skipped (integrated over by the next tick, not
published) and counted. A clock that jumped back restarts the grid there.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class GridTicker:
    """Grid points of period ``period_ns`` due at each clock reading.

    Attributes:
        period_ns: the grid period [ns] (1/rate_hz).
        max_ticks: most grid points returned by one call (None: no limit).
        skipped: grid points skipped so far (beyond ``max_ticks``).
        most: most grid points returned by one call so far.
    """

    period_ns: int
    max_ticks: int | None = None
    skipped: int = 0
    most: int = 0
    next_ns: int | None = None

    def due(self, now_ns: int, inclusive: bool = True) -> tuple[list[int], int]:
        """The grid points at or before ``now_ns`` (before it unless ``inclusive``) not yet ticked, and
        how many older ones were skipped by this call."""
        period = self.period_ns
        last = now_ns // period * period
        if not inclusive and last == now_ns:
            last -= period
        if self.next_ns is None or last < self.next_ns - period:
            self.next_ns = last  # the first call, or the clock jumped back
        count = (last - self.next_ns) // period + 1
        if count <= 0:
            return [], 0
        skipped = 0
        if self.max_ticks is not None and count > self.max_ticks:
            skipped = count - self.max_ticks
            self.skipped += skipped
            self.next_ns += skipped * period
            count = self.max_ticks
        self.most = max(self.most, int(count))
        ticks = [self.next_ns + k * period for k in range(count)]
        self.next_ns = ticks[-1] + period
        return ticks, skipped

    def start_at(self, first_ns: int) -> None:
        """Start the grid at the first grid point at or after ``first_ns``."""
        self.next_ns = -(-first_ns // self.period_ns) * self.period_ns

    def set_period(self, period_ns: int) -> None:
        """Change the period; the new grid continues after the last ticked point."""
        if self.next_ns is not None:
            last_ticked = self.next_ns - self.period_ns
            self.next_ns = (last_ticked // period_ns + 1) * period_ns
        self.period_ns = period_ns
