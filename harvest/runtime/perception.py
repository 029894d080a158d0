"""How perception plugs into the runtime: plain callables, read defensively.

The controller takes four zero-argument callables (see :class:`Perception`):

- ``target() -> (x, y, z)`` picking point in mm, arm frame (SRR-Net + depth + hand–eye);
- ``gripper() -> (x, y, z)`` end-effector position in mm, same frame;
- ``grasp() -> class | probabilities`` one micro-camera frame in the deflating stage,
  class 0 ripe held, 1 empty, 2 unripe held (or a length-3 probability vector);
- ``slip() -> class | probabilities`` one frame in the snap-off stage, class 0 normal,
  1 slipping, 2 slipped.

Each may return the value itself or a :class:`Reading` carrying the capture time, which lets
the controller reject stale and repeated frames. Anything unusable counts as *no signal*:
an exception, ``None``, NaN, a wrong shape, a call that took longer than its deadline on
the controller's clock, a frame older than the staleness limit, or the same frame again.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Callable, Optional

from harvest.runtime.clock import Clock

log = logging.getLogger("harvest.runtime")

NUM_CLASSES = 3


@dataclass(frozen=True)
class Reading:
    """A perception output with the clock time (s) at which its frame was captured."""

    value: Any
    stamp: Optional[float] = None


@dataclass(frozen=True)
class Signal:
    """One read of a sensor: ``value`` is ``None`` unless ``status == "ok"``.

    ``status`` is one of ``ok``, ``missing`` (returned None), ``error`` (raised),
    ``invalid`` (NaN or wrong shape), ``late`` (took longer than the deadline),
    ``stale`` (frame older than the staleness limit) or ``repeat`` (same frame as last time).
    """

    value: Any
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def to_class(value: Any, num_classes: int = NUM_CLASSES) -> Optional[int]:
    """A frame's class from an integer class or a probability/score vector; ``None`` if unusable.

    Vectors must have ``num_classes`` finite entries; the largest wins (first on ties).
    """
    if value is None or isinstance(value, bool):
        return None
    # numpy arrays of any shape define __index__ (raising unless 0-d): only scalars go this way
    if isinstance(value, (int, float)) or _is_numpy_scalar(value) or (
            hasattr(value, "__index__") and getattr(value, "shape", ()) == ()):
        number = float(value)
        if not math.isfinite(number) or not number.is_integer():
            return None
        label = int(number)
        return label if 0 <= label < num_classes else None
    try:
        scores = [float(v) for v in value]
    except (TypeError, ValueError):
        return None
    if len(scores) != num_classes or not all(math.isfinite(s) for s in scores):
        return None
    return max(range(num_classes), key=lambda i: (scores[i], -i))


def _is_numpy_scalar(value: Any) -> bool:
    return hasattr(value, "dtype") and getattr(value, "shape", None) == ()


def to_point(value: Any) -> Optional[tuple]:
    """A 3-D point ``(x, y, z)`` in mm from any length-3 sequence of finite numbers, else ``None``."""
    if value is None:
        return None
    try:
        coords = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        return None
    if len(coords) != 3 or not all(math.isfinite(c) for c in coords):
        return None
    return coords


class Sensor:
    """Wraps one perception callable with a deadline, a staleness limit and repeat detection.

    Args:
        name: for log lines.
        fn: the zero-argument perception callable.
        convert: turns the raw value into the usable one, ``None`` when unusable.
        clock: the controller's clock; a call's duration is measured on it.
        deadline_s: a call taking longer than this (s) is "late": its answer is ignored.
        stale_after_s: a :class:`Reading` captured longer ago than this (s) is "stale".
    """

    def __init__(self, name: str, fn: Optional[Callable[[], Any]], convert: Callable[[Any], Any],
                 clock: Clock, deadline_s: float, stale_after_s: float):
        self.name = name
        self.fn = fn
        self.convert = convert
        self.clock = clock
        self.deadline_s = deadline_s
        self.stale_after_s = stale_after_s
        self._last_stamp: Optional[float] = None
        self._warned = False

    def read(self) -> Signal:
        if self.fn is None:
            return Signal(None, "missing")
        start = self.clock.now()
        try:
            raw = self.fn()
        except Exception as exc:  # a broken model must not stop the robot: treat as no signal
            # warn once per sensor; polling would otherwise repeat the same line 30 times a second
            level = logging.DEBUG if self._warned else logging.WARNING
            self._warned = True
            log.log(level, "%s perception raised %s: %s; treating as no signal", self.name, type(exc).__name__, exc)
            return Signal(None, "error")
        finished = self.clock.now()
        if finished - start > self.deadline_s:
            return Signal(None, "late")
        stamp = None
        if isinstance(raw, Reading):
            stamp, raw = raw.stamp, raw.value
        if stamp is not None:
            if isinstance(stamp, bool) or not isinstance(stamp, (int, float)):
                return Signal(None, "invalid")
            try:  # an int beyond float range (10**400) overflows here; it is no time either
                stamp = float(stamp)
            except OverflowError:
                return Signal(None, "invalid")
            if not math.isfinite(stamp):
                return Signal(None, "invalid")
            if self._last_stamp is not None and stamp <= self._last_stamp:
                return Signal(None, "repeat")
            self._last_stamp = float(stamp)
            if finished - stamp > self.stale_after_s:
                return Signal(None, "stale")
        if raw is None:
            return Signal(None, "missing")
        try:
            value = self.convert(raw)
        except Exception:  # noqa: BLE001 - a value that breaks conversion (10**400, a raising __float__) is no signal
            value = None
        if value is None:
            return Signal(None, "invalid")
        return Signal(value, "ok")


@dataclass
class Perception:
    """The perception callables the controller reads; any may be ``None`` (never a signal)."""

    target: Optional[Callable[[], Any]] = None
    gripper: Optional[Callable[[], Any]] = None
    grasp: Optional[Callable[[], Any]] = None
    slip: Optional[Callable[[], Any]] = None


def with_deadline(fn: Callable[[], Any], seconds: float) -> Callable[[], Any]:
    """Wrap a real perception callable so a hung call returns ``None`` after ``seconds`` of wall time.

    The controller measures each call on its clock and ignores late answers, but a synchronous
    call that never returns would stall it; this runs ``fn`` on a worker thread instead (the hung
    call is abandoned, a fresh worker serves the next one). For robots, not for simulations.
    """
    from concurrent.futures import ThreadPoolExecutor
    from concurrent.futures import TimeoutError as FutureTimeout

    state = {"pool": ThreadPoolExecutor(max_workers=1)}

    def call():
        future = state["pool"].submit(fn)
        try:
            return future.result(timeout=seconds)
        except FutureTimeout:
            log.warning("perception call exceeded %.3f s; treating as no signal", seconds)
            state["pool"].shutdown(wait=False)
            state["pool"] = ThreadPoolExecutor(max_workers=1)
            return None

    return call
