"""Grasp and slip monitors: streams of per-frame classes in, decisions out (SPEC §4–§5).

Both feed every frame through a :class:`StabilityFilter` (k consecutive equal frames), so a
decision never rests on fewer than k frames. Abort decisions latch: once made, the monitor
keeps reporting them. Frames are class ids or probability vectors (see ``to_class``);
``None`` means no signal and breaks the consecutive run.

Grasp check (deflating stage), classes 0 ripe held, 1 empty, 2 unripe held:
    stable 1 → ``abort_empty``; stable 2 → ``abort_misgrasp``; stable 0 → ``ok`` (go on).

Slip check (snap-off stage), classes 0 normal, 1 slipping, 2 slipped:
    stable 2 → ``abort``; stable 1 → ``regrasp`` (retract, re-inflate, secondary snap-off),
    only during the first snap-off; stable 0 → ``ok``. During the secondary snap-off only
    ``slipped`` is acted on, so at most one secondary snap-off happens per cycle.
"""

from __future__ import annotations

from typing import Any, Optional

from harvest.runtime.perception import to_class
from harvest.runtime.stability import StabilityFilter

GRASP_RIPE, GRASP_EMPTY, GRASP_UNRIPE = 0, 1, 2
SLIP_NORMAL, SLIP_SLIPPING, SLIP_SLIPPED = 0, 1, 2

WATCHING = "watching"  # no stable class yet
OK = "ok"              # the latest stable class needs no action
ABORT_EMPTY = "abort_empty"
ABORT_MISGRASP = "abort_misgrasp"
ABORT_SLIPPED = "abort_slipped"
REGRASP = "regrasp"


class GraspMonitor:
    """Deflating-stage grasp check. ``update(frame)`` returns the decision after that frame.

    Args:
        k: consecutive equal frames needed for a decision (paper: 2).
    """

    def __init__(self, k: int = 2):
        self._filter = StabilityFilter(k)
        self.decision = WATCHING
        self.frames = 0

    @property
    def aborted(self) -> bool:
        return self.decision in (ABORT_EMPTY, ABORT_MISGRASP)

    def update(self, frame: Any) -> str:
        """Feed one frame (class, probabilities or ``None``); return ``decision``."""
        self.frames += 1
        stable = self._filter.update(to_class(frame))
        if self.aborted:
            return self.decision
        if stable == GRASP_EMPTY:
            self.decision = ABORT_EMPTY
        elif stable == GRASP_UNRIPE:
            self.decision = ABORT_MISGRASP
        elif stable == GRASP_RIPE:
            self.decision = OK
        return self.decision


class SlipMonitor:
    """Snap-off-stage slip check over the first and (at most one) secondary snap-off.

    Args:
        k: consecutive equal frames needed for a decision (paper: 2).

    ``update(frame)`` returns the decision after that frame. After a ``regrasp`` decision the
    controller retracts, re-inflates and calls :meth:`start_secondary`; from then on only
    ``slipped`` is acted on and ``regrasp`` is never returned again.
    """

    def __init__(self, k: int = 2):
        self._filter = StabilityFilter(k)
        self.decision = WATCHING
        self.secondary = False
        self.regrasps = 0
        self.frames = 0

    def start_secondary(self) -> None:
        """Enter the secondary snap-off: a fresh run of frames, only ``slipped`` acted on."""
        if self.secondary:
            raise RuntimeError("a cycle has at most one secondary snap-off")
        if self.decision != REGRASP:
            raise RuntimeError("a secondary snap-off follows a regrasp decision only")
        self.secondary = True
        self.decision = WATCHING
        self._filter.reset()

    def update(self, frame: Any) -> str:
        """Feed one frame (class, probabilities or ``None``); return ``decision``."""
        self.frames += 1
        stable = self._filter.update(to_class(frame))
        if self.decision in (ABORT_SLIPPED, REGRASP):
            return self.decision  # latched until the controller acts (regrasp) or forever (abort)
        if stable == SLIP_SLIPPED:
            self.decision = ABORT_SLIPPED
        elif stable == SLIP_SLIPPING and not self.secondary:
            self.decision = REGRASP
            self.regrasps += 1
        elif stable == SLIP_NORMAL:
            self.decision = OK
        return self.decision
