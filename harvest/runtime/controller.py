"""The harvesting-cycle state machine with its recovery paths (SPEC §1, §3–§5).

One call of :meth:`CycleController.run_cycle` drives a :class:`Robot` through one cycle:

    inflate_approach → compensation (wait ≤ 1.0 s for target + gripper, re-approach at most
    once) → swallow → deflate (grasp check: abort on empty / misgrasp) → snap_off (slip check:
    abort on slipped, at most one retract + re-inflate + secondary snap-off on slipping) →
    descend → place → home

Abort paths release the gripper (re-inflate), descend and go home, skipping snap-off and/or
placing. A perception callable that fails in any way is "no signal" and the paper's default
path continues; a robot action that raises ends the cycle through a logged safe transition
(release, home). The controller never raises for either, and the last robot call of every
cycle is ``home`` (retried ``home_retries`` times).

Time is measured on an injected clock and charged to the stage in progress, so the eight
stage times partition the cycle: they sum to ``total_s`` by construction.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Protocol

from harvest.runtime.clock import Clock
from harvest.runtime.compensation import Point3, compensate
from harvest.runtime.monitors import (ABORT_EMPTY, ABORT_MISGRASP, ABORT_SLIPPED, REGRASP, GraspMonitor,
                                      SlipMonitor)
from harvest.runtime.perception import Perception, Sensor, to_class, to_point

log = logging.getLogger("harvest.runtime")

STAGES = ("inflate_approach", "compensation", "swallow", "deflate", "snap_off", "descend", "place", "home")

HARVESTED = "harvested"
ABORT_OUTCOMES = {ABORT_EMPTY: "aborted_empty", ABORT_MISGRASP: "aborted_misgrasp",
                  ABORT_SLIPPED: "aborted_slipped"}
ABORTED_ROBOT_ERROR = "aborted_robot_error"
SKIPPED_UNRIPE = "skipped_unripe"
SKIPPED_NO_TARGET = "skipped_no_target"


class Robot(Protocol):
    """What the controller needs from an arm + soft gripper. Every call blocks until done.

    ``deflate`` and ``snap_off`` are watched: the robot calls ``should_stop()`` once per
    control tick (about once per micro-camera frame) and stops the motion at once when it
    returns True. ``place`` may return a string naming what was actually placed when the
    robot can tell (a simulator can: ``"fruit_dropped"``, ``"empty_placement"``,
    ``"unripe_harvested"``); ``None`` means "harvested" as far as the robot knows.
    Any exception is a failed action.
    """

    def inflate_approach(self, point: Point3) -> None: ...
    def re_approach(self, point: Point3) -> None: ...
    def swallow(self) -> None: ...
    def deflate(self, should_stop: Callable[[], bool]) -> None: ...
    def snap_off(self, should_stop: Callable[[], bool]) -> None: ...
    def retract_reinflate(self) -> None: ...
    def descend(self) -> None: ...
    def place(self) -> Optional[str]: ...
    def home(self) -> None: ...


@dataclass(frozen=True)
class ControllerSettings:
    """Rules and limits of the cycle (see ``configs/harvestflex.yaml`` for the reasons).

    Lengths in mm, times in s.
    """

    tolerance_mm: float = 10.0
    kx: float = 1.0
    ky: float = 0.5
    trigger: str = "any"
    signal_timeout_s: float = 1.0
    poll_period_s: float = 0.033
    position_deadline_s: float = 0.5
    frame_deadline_s: float = 0.2
    stale_after_s: float = 0.3
    grasp_consecutive: int = 2
    slip_consecutive: int = 2
    ripeness_threshold: float = 0.8
    home_retries: int = 2


@dataclass
class CycleRecord:
    """What happened in one cycle.

    Attributes:
        scenario: the caller's label for the cycle (a simulator's ground truth; "" otherwise).
        outcome: ``harvested``, ``aborted_empty|misgrasp|slipped``, ``aborted_robot_error``,
            ``skipped_unripe``, ``skipped_no_target``, or what the robot reported placing (e.g. ``fruit_dropped``).
        path: robot actions in the order called (``snap_off_secondary`` for the second one).
        stages: seconds per stage, keys ``STAGES``; 0.0 for a skipped stage.
        compensated: whether the gripper re-approached a compensated point.
        regrasps: secondary snap-offs performed (0 or 1).
        ended_at_home: the final ``home`` call succeeded.
        events: human-readable log of decisions and failures.
    """

    scenario: str = ""
    outcome: str = ""
    path: List[str] = field(default_factory=list)
    stages: Dict[str, float] = field(default_factory=lambda: {s: 0.0 for s in STAGES})
    compensated: bool = False
    regrasps: int = 0
    ended_at_home: bool = False
    events: List[str] = field(default_factory=list)

    @property
    def total_s(self) -> float:
        """Cycle time (s): the sum of the stage times."""
        return sum(self.stages.values())

    @property
    def aborted(self) -> bool:
        return self.outcome.startswith("aborted")


class _ActionFailed(Exception):
    def __init__(self, action: str, cause: BaseException):
        super().__init__(f"{action} failed: {type(cause).__name__}: {cause}")
        self.action = action


class _Timer:
    """Charges elapsed clock time to the stage in progress."""

    def __init__(self, clock: Clock, stages: Dict[str, float]):
        self.clock = clock
        self.stages = stages
        self.stage = STAGES[0]
        self.last = clock.now()

    def enter(self, stage: str) -> None:
        self.charge()
        self.stage = stage

    def charge(self) -> None:
        now = self.clock.now()
        # a clock that steps backwards must not produce negative stage times
        self.stages[self.stage] += max(0.0, now - self.last)
        self.last = now


class CycleController:
    """Runs harvesting cycles on ``robot`` with ``perception``, timing on ``clock``."""

    def __init__(self, robot: Robot, perception: Perception, clock: Clock,
                 settings: ControllerSettings = ControllerSettings()):
        self.robot = robot
        self.perception = perception
        self.clock = clock
        self.settings = settings

    # -- helpers ---------------------------------------------------------------------------

    def _sensor(self, name: str, fn, convert, deadline: float) -> Sensor:
        return Sensor(name, fn, convert, self.clock, deadline, self.settings.stale_after_s)

    def _act(self, record: CycleRecord, action: str, *args):
        record.path.append(action)
        method = getattr(self.robot, action.replace("_secondary", ""))
        try:
            return method(*args)
        except Exception as exc:
            raise _ActionFailed(action, exc) from exc

    def _wait_for_signal(self, record: CycleRecord):
        """Poll target and gripper until both are seen or the timeout passes; (p, e) or None."""
        s = self.settings
        target = self._sensor("target", self.perception.target, to_point, s.position_deadline_s)
        gripper = self._sensor("gripper", self.perception.gripper, to_point, s.position_deadline_s)
        start = self.clock.now()
        pick = effector = None
        # bounded even if a broken clock never advances
        max_polls = int(math.ceil(s.signal_timeout_s / max(s.poll_period_s, 1e-6))) + 1
        for _ in range(max_polls):
            p, e = target.read(), gripper.read()
            if self.clock.now() - start > s.signal_timeout_s:
                break  # the answer came after the window closed
            pick = p.value if p.ok else pick
            effector = e.value if e.ok else effector
            if pick is not None and effector is not None:
                return pick, effector
            if self.clock.now() - start + s.poll_period_s > s.signal_timeout_s:
                break
            self.clock.sleep(s.poll_period_s)
        record.events.append(f"no compensation signal within {s.signal_timeout_s:g} s "
                             f"(target {'seen' if pick else 'not seen'}, gripper {'seen' if effector else 'not seen'}); "
                             "going on uncompensated")
        return None

    def _watcher(self, sensor: Sensor, monitor, stop_on) -> Callable[[], bool]:
        def should_stop() -> bool:
            if monitor.decision in stop_on:
                return True
            signal = sensor.read()
            if signal.status == "repeat":
                return False  # the same frame again is not a second frame
            return monitor.update(signal.value) in stop_on
        return should_stop

    def _go_home(self, record: CycleRecord, timer: _Timer) -> None:
        timer.enter("home")
        for attempt in range(1 + max(0, self.settings.home_retries)):
            try:
                self._act(record, "home")
                record.ended_at_home = True
                return
            except _ActionFailed as exc:
                record.events.append(f"{exc} (attempt {attempt + 1})")
                log.error("%s (attempt %d)", exc, attempt + 1)
        record.events.append("could not reach home; operator needed")

    # -- the cycle -------------------------------------------------------------------------

    def run_cycle(self, pick: Point3, ripeness: Optional[float] = None, scenario: str = "") -> CycleRecord:
        """Harvest the fruit at ``pick`` (mm, arm frame); never raises for robot or perception faults.

        Args:
            pick: the picking point chosen from SRR-Net's detections.
            ripeness: its ripeness score, if known; below ``ripeness_threshold`` the fruit is
                skipped (the robot only goes home).
            scenario: label copied into the record (the simulator passes its ground truth).
        """
        record = CycleRecord(scenario=scenario)
        timer = _Timer(self.clock, record.stages)
        point = to_point(pick)
        if point is None or (ripeness is not None and not ripeness >= self.settings.ripeness_threshold):
            # nothing to pick: an unusable point or an unripe fruit; the robot only goes home
            record.events.append(f"skipped: picking point {pick!r}, ripeness {ripeness!r} "
                                 f"(threshold {self.settings.ripeness_threshold:g})")
            record.outcome = SKIPPED_UNRIPE if point is not None else SKIPPED_NO_TARGET
            self._go_home(record, timer)
            return self._finish(record, timer)
        try:
            record.outcome = self._harvest(record, timer, point)
        except _ActionFailed as exc:
            record.events.append(f"{exc}; safe transition: release and go home")
            log.error("%s; releasing and going home", exc)
            record.outcome = ABORTED_ROBOT_ERROR
            timer.enter("home")
            if "swallow" in record.path:  # the gripper may hold a fruit: open it first
                try:
                    self._act(record, "retract_reinflate")
                except _ActionFailed as again:
                    record.events.append(f"{again}; going home anyway")
        if not record.ended_at_home:
            self._go_home(record, timer)
        return self._finish(record, timer)

    def _finish(self, record: CycleRecord, timer: _Timer) -> CycleRecord:
        timer.charge()
        return record

    def _harvest(self, record: CycleRecord, timer: _Timer, point: Point3) -> str:
        """The normal path with its recovery branches; returns the outcome (home excluded)."""
        s = self.settings
        timer.enter("inflate_approach")
        self._act(record, "inflate_approach", point)

        timer.enter("compensation")
        signal = self._wait_for_signal(record)
        if signal is not None:
            result = compensate(signal[0], signal[1], s.tolerance_mm, s.kx, s.ky, s.trigger)
            if result.compensated:
                record.events.append(f"error {tuple(round(v, 1) for v in result.error[:2])} mm over "
                                     f"{s.tolerance_mm:g} mm: re-approach {result.point}")
                record.compensated = True
                self._act(record, "re_approach", result.point)

        timer.enter("swallow")
        self._act(record, "swallow")

        timer.enter("deflate")
        grasp = GraspMonitor(s.grasp_consecutive)
        grasp_sensor = self._sensor("grasp", self.perception.grasp, to_class, s.frame_deadline_s)
        self._act(record, "deflate", self._watcher(grasp_sensor, grasp, (ABORT_EMPTY, ABORT_MISGRASP)))
        if grasp.aborted:
            record.events.append(f"grasp check: {grasp.decision} after {grasp.frames} frames")
            self._act(record, "retract_reinflate")
            timer.enter("descend")
            self._act(record, "descend")
            return ABORT_OUTCOMES[grasp.decision]

        timer.enter("snap_off")
        slip = SlipMonitor(s.slip_consecutive)
        slip_sensor = self._sensor("slip", self.perception.slip, to_class, s.frame_deadline_s)
        watch = self._watcher(slip_sensor, slip, (REGRASP, ABORT_SLIPPED))
        self._act(record, "snap_off", watch)
        if slip.decision == REGRASP:
            record.events.append(f"slip check: slipping after {slip.frames} frames; secondary snap-off")
            self._act(record, "retract_reinflate")
            slip.start_secondary()
            record.regrasps = 1
            self._act(record, "snap_off_secondary", watch)
        if slip.decision == ABORT_SLIPPED:
            record.events.append(f"slip check: slipped after {slip.frames} frames")
            self._act(record, "retract_reinflate")
            timer.enter("descend")
            self._act(record, "descend")
            return ABORT_OUTCOMES[ABORT_SLIPPED]

        timer.enter("descend")
        self._act(record, "descend")
        timer.enter("place")
        placed = self._act(record, "place")
        return placed if isinstance(placed, str) and placed else HARVESTED
