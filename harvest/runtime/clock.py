"""Clocks: the controller never calls ``time`` directly, so tests and the simulator inject time.

A clock has ``now() -> float`` (seconds, monotonic) and ``sleep(seconds)``. The robot uses
:class:`SystemClock`; tests and the simulator use :class:`ManualClock`, whose ``sleep`` only
moves the reading forward (nothing ever waits).
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on a monotonic time line."""

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` pass."""


class SystemClock:
    """Wall time (``time.monotonic`` / ``time.sleep``) for a real robot."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class ManualClock:
    """A clock that moves only when told: ``sleep``/``advance`` add seconds to the reading."""

    def __init__(self, start: float = 0.0):
        self._t = float(start)

    def now(self) -> float:
        return self._t

    def sleep(self, seconds: float) -> None:
        self.advance(seconds)

    def advance(self, seconds: float) -> None:
        if seconds < 0:
            raise ValueError(f"time cannot go backwards (advance by {seconds} s)")
        self._t += float(seconds)
