"""The runner's clock: wall time on hardware; the evaluate stage passes the simulator's."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float: ...

    def wait(self, dt: float) -> None: ...


class WallClock:
    """Hardware: monotonic time, sleeping to the next tick."""

    def __init__(self) -> None:
        self._next = None

    def now(self) -> float:
        return time.monotonic()

    def wait(self, dt: float) -> None:
        t = time.monotonic()
        self._next = (self._next or t) + dt
        if self._next > t:
            time.sleep(self._next - t)
        else:
            self._next = t
