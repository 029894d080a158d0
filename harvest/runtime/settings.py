"""Typed, validated views of ``configs/harvestflex.yaml`` for the controller and the simulator.

``load_config("harvestflex", overrides)`` gives a nested dict with the right types; this module
checks what types cannot (positive times, rows of probabilities that sum to 1, known trigger
modes) and turns it into :class:`ControllerSettings` and :class:`SimSettings`. Every problem is a
``HarvestError`` naming the key and the fix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Tuple

from harvest.errors import HarvestError
from harvest.runtime.compensation import TRIGGERS
from harvest.runtime.controller import ControllerSettings

SOURCE = "configs/harvestflex.yaml (or --set)"
SCENARIOS = ("normal", "misaligned", "misaligned_slipping", "empty_grasp", "misgrasp", "slipping", "slipped")
GRASP_ROWS = ("ripe", "empty", "unripe")
SLIP_ROWS = ("normal", "slipping", "slipped")
STAGE_TIMES = ("inflate_approach", "swallow", "deflate", "snap_off", "descend", "place", "home", "re_approach")
FAULT_TIMES = ("deflate_empty", "deflate_misgrasp", "snap_off_slipped", "snap_off_secondary")


def _fail(key: str, message: str) -> HarvestError:
    return HarvestError(f"{key}: {message}", SOURCE)


def _number(cfg: dict, key: str, low: float = 0.0, strictly: bool = False) -> float:
    value = _get(cfg, key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(key, f"expected a number, got {value!r}")
    if value < low or (strictly and value == low):
        raise _fail(key, f"must be {'>' if strictly else '>='} {low:g}, got {value!r}")
    return float(value)


def _get(cfg: dict, key: str):
    node = cfg
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise _fail(key, "missing; restore it from the packaged configs/harvestflex.yaml")
        node = node[part]
    return node


def _pair(cfg: dict, key: str) -> Tuple[float, float]:
    value = _get(cfg, key)
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
            or min(value) < 0):
        raise _fail(key, f"expected [mean, sd] in seconds, both >= 0, e.g. [1.25, 0.10]; got {value!r}")
    return float(value[0]), float(value[1])


def _int_range(cfg: dict, key: str) -> Tuple[int, int]:
    value = _get(cfg, key)
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
            or value[0] < 0 or value[1] < value[0]):
        raise _fail(key, f"expected [low, high] whole frames with 0 <= low <= high, e.g. [0, 12]; got {value!r}")
    return int(value[0]), int(value[1])


def _row(cfg: dict, key: str) -> List[float]:
    value = _get(cfg, key)
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
                       for v in value)):
        raise _fail(key, f"expected three probabilities [p0, p1, p2], got {value!r}")
    if abs(sum(value) - 1.0) > 1e-6:
        raise _fail(key, f"probabilities must sum to 1, got {value!r} (sum {sum(value):.6g})")
    return [float(v) for v in value]


def controller_settings(cfg: dict) -> ControllerSettings:
    """The controller's rules and limits from the ``compensation``, ``controller`` and ``monitors`` keys."""
    trigger = _get(cfg, "compensation.trigger")
    if trigger not in TRIGGERS:
        raise _fail("compensation.trigger", f"must be one of {', '.join(TRIGGERS)}, got {trigger!r}")
    k_grasp = _get(cfg, "monitors.grasp_consecutive")
    k_slip = _get(cfg, "monitors.slip_consecutive")
    for key, k in (("monitors.grasp_consecutive", k_grasp), ("monitors.slip_consecutive", k_slip)):
        if not isinstance(k, int) or isinstance(k, bool) or k < 1:
            raise _fail(key, f"must be a whole number of frames >= 1, got {k!r}")
    retries = _get(cfg, "controller.home_retries")
    if not isinstance(retries, int) or isinstance(retries, bool) or retries < 0:
        raise _fail("controller.home_retries", f"must be a whole number >= 0, got {retries!r}")
    return ControllerSettings(
        tolerance_mm=_number(cfg, "compensation.tolerance_mm"),
        kx=_number(cfg, "compensation.kx", -math.inf),
        ky=_number(cfg, "compensation.ky", -math.inf),
        trigger=trigger,
        signal_timeout_s=_number(cfg, "compensation.signal_timeout_s"),
        poll_period_s=_number(cfg, "compensation.poll_period_s", strictly=True),
        position_deadline_s=_number(cfg, "controller.position_deadline_s", strictly=True),
        frame_deadline_s=_number(cfg, "controller.frame_deadline_s", strictly=True),
        stale_after_s=_number(cfg, "controller.stale_after_s", strictly=True),
        grasp_consecutive=k_grasp,
        slip_consecutive=k_slip,
        ripeness_threshold=_number(cfg, "monitors.ripeness_threshold", -math.inf),
        home_retries=retries,
    )


@dataclass(frozen=True)
class SimSettings:
    """Everything the simulated world needs (units as in the YAML: s, mm, frames, fractions)."""

    timing: Dict[str, Tuple[float, float]]
    fault_timing: Dict[str, Tuple[float, float]]
    latency_median_s: float
    latency_mean_s: float
    never_seen_rate: float
    scenario_weights: Dict[str, float]
    grasp_frame_period_s: float
    slip_frame_period_s: float
    slip_onset_frames: Tuple[int, int]
    slipping_frames: Tuple[int, int]
    slipped_onset_frames: Tuple[int, int]
    aligned_error_mm: float
    miss_if_uncompensated: bool
    frame_dropout: float
    grasp_confusion: Tuple[List[float], ...]
    slip_confusion: Tuple[List[float], ...]


def _fraction(cfg: dict, key: str) -> float:
    value = _number(cfg, key)
    if value > 1:
        raise _fail(key, f"must be a fraction in [0, 1], got {value!r}")
    return value


def sim_settings(cfg: dict) -> SimSettings:
    """The simulator's settings from the ``timing`` … ``confusion`` keys."""
    weights = {name: _number(cfg, f"scenarios.{name}") for name in SCENARIOS}
    if sum(weights.values()) <= 0:
        raise _fail("scenarios", "at least one scenario weight must be > 0")
    median = _number(cfg, "signal.latency_median_s", strictly=True)
    mean = _number(cfg, "signal.latency_mean_s", strictly=True)
    if mean < median:
        raise _fail("signal.latency_mean_s", f"a log-normal's mean is at least its median ({median:g} s); got {mean:g}")
    miss = _get(cfg, "sim.miss_if_uncompensated")
    if not isinstance(miss, bool):
        raise _fail("sim.miss_if_uncompensated", f"expected true or false, got {miss!r}")
    return SimSettings(
        timing={k: _pair(cfg, f"timing.{k}") for k in STAGE_TIMES},
        fault_timing={k: _pair(cfg, f"fault_timing.{k}") for k in FAULT_TIMES},
        latency_median_s=median,
        latency_mean_s=mean,
        never_seen_rate=_fraction(cfg, "signal.never_seen_rate"),
        scenario_weights=weights,
        grasp_frame_period_s=_number(cfg, "sim.grasp_frame_period_s", strictly=True),
        slip_frame_period_s=_number(cfg, "sim.slip_frame_period_s", strictly=True),
        slip_onset_frames=_int_range(cfg, "sim.slip_onset_frames"),
        slipping_frames=_int_range(cfg, "sim.slipping_frames"),
        slipped_onset_frames=_int_range(cfg, "sim.slipped_onset_frames"),
        aligned_error_mm=_number(cfg, "sim.aligned_error_mm"),
        miss_if_uncompensated=miss,
        frame_dropout=_fraction(cfg, "sim.frame_dropout"),
        grasp_confusion=tuple(_row(cfg, f"confusion.grasp.{r}") for r in GRASP_ROWS),
        slip_confusion=tuple(_row(cfg, f"confusion.slip.{r}") for r in SLIP_ROWS),
    )
