"""Relative error compensation (SPEC §3): move the gripper by the target–gripper error.

SRR-Net sees the strawberry and the gripper in one image; with depth and the hand–eye
transform both become 3-D points in the arm frame (millimetres): the picking point
``p = (xp, yp, zp)`` and the end-effector ``e = (xe, ye, ze)``. The error ``Δ = p − e`` is
compensated in x and y only (the gripper is raised above the fruit's centre on purpose, so z
keeps the picking point's value)::

    xc = xp + kx·Δx        yc = yp + ky·Δy        zc = zp

Compensation triggers when the error exceeds the tolerance ``T`` (strictly: ``|Δ| > T``):
``trigger="any"`` moves both axes when either exceeds T (the paper's text and Table 2),
``trigger="per_axis"`` moves each axis only when its own error exceeds T (the paper's
equations). Results are rounded half up to whole millimetres, ``floor(v + 0.5)``, as Table 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Optional, Sequence, Tuple

Point3 = Tuple[float, float, float]

TRIGGERS = ("any", "per_axis")


def round_half_up(value: float) -> int:
    """Round to the nearest integer, halves upwards: 223.5 → 224, −2.5 → −2 (``floor(v + 0.5)``)."""
    return int(math.floor(value + 0.5))


@dataclass(frozen=True)
class Compensation:
    """The outcome of one compensation check.

    Attributes:
        point: the compensated picking point (mm, arm frame), or ``None`` when no
            compensation is needed (every checked axis within tolerance).
        error: ``p − e`` per axis (mm), z included for the record although it is never used.
        axes: which of (x, y) were moved.
    """

    point: Optional[Point3]
    error: Point3
    axes: Tuple[bool, bool]

    @property
    def compensated(self) -> bool:
        return self.point is not None


def _as_point(value: Sequence[float], name: str) -> Point3:
    try:
        x, y, z = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be three numbers (x, y, z) in mm, got {value!r}") from None
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise ValueError(f"{name} must be finite, got {(x, y, z)!r}")
    return (x, y, z)


def compensate(pick: Sequence[float], effector: Sequence[float], tolerance_mm: float = 10.0,
               kx: float = 1.0, ky: float = 0.5, trigger: str = "any",
               round_mm: bool = True) -> Compensation:
    """Compensate the picking point for the target–gripper error.

    Args:
        pick: picking point ``(xp, yp, zp)`` in mm (arm frame).
        effector: end-effector position ``(xe, ye, ze)`` in mm (arm frame).
        tolerance_mm: error the soft gripper absorbs; only ``|Δ| > tolerance_mm`` triggers.
        kx, ky: gains on the x and y error (dimensionless).
        trigger: ``"any"`` (both axes move when either exceeds the tolerance) or
            ``"per_axis"`` (each axis on its own).
        round_mm: round the result half up to whole mm (Table 2 does).

    Returns:
        A :class:`Compensation`; its ``point`` is ``None`` when nothing needs moving.

    Raises:
        ValueError: on non-finite coordinates or an unknown ``trigger``.
    """
    if trigger not in TRIGGERS:
        raise ValueError(f"trigger must be one of {TRIGGERS}, got {trigger!r}")
    p = _as_point(pick, "pick")
    e = _as_point(effector, "effector")
    error = (p[0] - e[0], p[1] - e[1], p[2] - e[2])
    over = (abs(error[0]) > tolerance_mm, abs(error[1]) > tolerance_mm)
    if trigger == "any":
        axes = (over[0] or over[1],) * 2
    else:
        axes = over
    if not any(axes):
        return Compensation(point=None, error=error, axes=(False, False))
    x = p[0] + kx * error[0] if axes[0] else p[0]
    y = p[1] + ky * error[1] if axes[1] else p[1]
    z = p[2]
    if round_mm:
        point: Point3 = (round_half_up(x), round_half_up(y), round_half_up(z))
    else:
        point = (x, y, z)
    return Compensation(point=point, error=error, axes=axes)


def error_stats(values: Iterable[Optional[float]]) -> Tuple[float, float, int]:
    """Table 2's statistics of signed errors: ``(MAE, SD, n)``.

    MAE is the mean of ``|e|`` over the values present (``None``/NaN are skipped: trials
    without a measurement); SD is the sample standard deviation (ddof = 1) of the signed
    values. Either is NaN when too few values are present (MAE: 0, SD: fewer than 2).
    """
    kept = [float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    n = len(kept)
    if n == 0:
        return math.nan, math.nan, 0
    mae = sum(abs(v) for v in kept) / n
    if n < 2:
        return mae, math.nan, n
    mean = sum(kept) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in kept) / (n - 1))
    return mae, sd, n
