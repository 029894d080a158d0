"""The time-stability rule: a class counts only after k consecutive equal frames (SPEC §4–§5).

A single frame of a classifier is noisy; the paper acts on a class only when the same class
was output for two consecutive frames. A frame without a usable output (``None``: the
classifier raised, returned NaN, was late or stale) breaks the run, so "consecutive" always
means consecutive frames that were actually seen.
"""

from __future__ import annotations

from typing import Optional


class StabilityFilter:
    """Reports a class once it has been seen on ``k`` consecutive frames.

    Args:
        k: how many consecutive equal frames make a class stable (``k >= 1``).

    ``update(label)`` returns ``label`` while the current run of equal labels is at least
    ``k`` long, and ``None`` otherwise; ``None`` as input ends the run.
    """

    def __init__(self, k: int = 2):
        if int(k) < 1:
            raise ValueError(f"k must be >= 1, got {k}")
        self.k = int(k)
        self._label: Optional[int] = None
        self._run = 0

    @property
    def run_length(self) -> int:
        """Length of the current run of equal labels (0 after a missing frame)."""
        return self._run

    def reset(self) -> None:
        self._label = None
        self._run = 0

    def update(self, label: Optional[int]) -> Optional[int]:
        """Feed one frame's class (or ``None`` for no signal); return the stable class or ``None``."""
        if label is None:
            self.reset()
            return None
        if label == self._label:
            self._run += 1
        else:
            self._label = label
            self._run = 1
        return self._label if self._run >= self.k else None
