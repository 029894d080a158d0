"""A simulated HarvestFlex cycle: robot, world and classifiers, driven by the real controller.

The controller under test is exactly the one a robot runs; only its surroundings are
simulated, on a :class:`ManualClock` (nothing waits):

- :class:`SimScenario` is one cycle's ground truth: the scenario name, the picking point and
  gripper offset (from Table 2's trials), when a fruit starts slipping, and whether the
  gripper was compensated / is in its secondary snap-off.
- :class:`SimRobot` moves the clock by stage durations drawn from the paper's distributions
  (normal, truncated at 0). An aborted stage lasts the fault-path table's time, or as long as
  the frames before the decision took if that is longer.
- Perception is per frame. The plug for classifiers is two callables::

      grasp_frame(scenario: SimScenario, frame_index: int, rng) -> class | probabilities
      slip_frame(scenario: SimScenario, frame_index: int, rng) -> class | probabilities

  ``frame_index`` counts from 0 within the stage (``scenario.secondary`` tells the secondary
  snap-off apart); ``rng`` is a ``numpy.random.Generator``. The defaults,
  :class:`ConfusionFrames`, sample a predicted class from a confusion-matrix row given the
  true class (``scenario.grasp_truth()`` / ``scenario.slip_truth(frame_index)``). A real
  model plugs in by returning its output for a frame of the same kind (e.g. a recorded
  micro-camera sequence of that scenario).
- The compensation signal: by default the scenario's exact picking point and gripper position,
  visible after a drawn latency. ``approach`` (an :data:`ApproachFn`, e.g.
  :class:`harvest.locate.RenderedApproach`) replaces both readings by measured ones: rendered
  RGB-D approach frames through a detector, the tracker and the camera model (the same latency
  gates when the first frame is seen). None keeps the default.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Any, Callable, List, Optional, Sequence

import numpy as np

from harvest.reference import table2_rows
from harvest.runtime.clock import ManualClock
from harvest.runtime.controller import ControllerSettings, CycleController, CycleRecord
from harvest.runtime.monitors import GRASP_EMPTY, GRASP_RIPE, GRASP_UNRIPE, SLIP_NORMAL, SLIP_SLIPPED, SLIP_SLIPPING
from harvest.runtime.perception import Perception, Reading
from harvest.runtime.settings import SCENARIOS, SimSettings

FrameFn = Callable[["SimScenario", int, np.random.Generator], Any]
# (scenario, rng, seen: () -> bool, now: () -> s) -> (target(), gripper()) callables returning Reading | None
ApproachFn = Callable[["SimScenario", np.random.Generator, Callable[[], bool], Callable[[], float]], tuple]

MISALIGNED = ("misaligned", "misaligned_slipping")
SLIPPING = ("slipping", "misaligned_slipping")


def draw(rng: np.random.Generator, mean_sd: Sequence[float]) -> float:
    """One duration (s) from a normal ``[mean, sd]`` truncated at 0 (redrawn, not clipped)."""
    mean, sd = mean_sd
    if sd <= 0:
        return max(0.0, float(mean))
    for _ in range(100):
        value = rng.normal(mean, sd)
        if value >= 0:
            return float(value)
    return 0.0  # a mean far below 0: the truncated mass sits at 0


@dataclass
class SimScenario:
    """Ground truth of one simulated cycle (positions in mm, arm frame; frames within a stage)."""

    name: str
    pick: tuple
    effector: tuple
    latency_s: float            # when both target and gripper become visible after the approach
    slip_onset: int             # first frame of trouble in the first snap-off
    slip_length: int            # frames a slipping fruit stays before it has slipped out
    miss_if_uncompensated: bool = True
    compensated: bool = False
    secondary: bool = False
    regrasp_frame: Optional[int] = None  # frame of the first snap-off at which it was cut short

    @property
    def misaligned(self) -> bool:
        return self.name in MISALIGNED

    def grasp_truth(self) -> int:
        """True class for the grasp check: 0 ripe held, 1 empty, 2 unripe held."""
        if self.name == "empty_grasp" or (self.misaligned and not self.compensated and self.miss_if_uncompensated):
            return GRASP_EMPTY
        return GRASP_UNRIPE if self.name == "misgrasp" else GRASP_RIPE

    def slip_truth(self, frame_index: int) -> int:
        """True slip state at ``frame_index`` of the current snap-off: 0 normal, 1 slipping, 2 slipped."""
        if self.grasp_truth() == GRASP_EMPTY:
            return SLIP_SLIPPED  # nothing in the gripper looks like a fruit that has gone
        if self.secondary:  # the re-grasp holds the fruit, unless it had already slipped out
            lost = self.regrasp_frame is not None and self._first_truth(self.regrasp_frame) == SLIP_SLIPPED
            return SLIP_SLIPPED if lost else SLIP_NORMAL
        return self._first_truth(frame_index)

    def _first_truth(self, frame_index: int) -> int:
        if self.name in SLIPPING and frame_index >= self.slip_onset:
            return SLIP_SLIPPING if frame_index < self.slip_onset + self.slip_length else SLIP_SLIPPED
        if self.name == "slipped" and frame_index >= self.slip_onset:
            return SLIP_SLIPPED
        return SLIP_NORMAL


class ConfusionFrames:
    """Per-frame classifier outputs sampled from a confusion matrix (rows = true class)."""

    def __init__(self, matrix: Sequence[Sequence[float]], truth: Callable[[SimScenario, int], int],
                 dropout: float = 0.0):
        self.matrix = np.asarray(matrix, dtype=float)
        self._cumulative = [list(np.cumsum(row / row.sum())) for row in self.matrix]
        self.truth = truth
        self.dropout = dropout

    def __call__(self, scenario: SimScenario, frame_index: int, rng: np.random.Generator) -> Optional[int]:
        if self.dropout and rng.random() < self.dropout:
            return None
        cumulative = self._cumulative[self.truth(scenario, frame_index)]
        # inverse-CDF sampling: rng.choice(p=...) is ~20x slower per call
        return min(bisect.bisect_right(cumulative, rng.random()), len(cumulative) - 1)


class SimRobot:
    """A robot whose motions take simulated time and whose watched stages emit camera frames."""

    def __init__(self, clock: ManualClock, world: SimScenario, sim: SimSettings, rng: np.random.Generator):
        self.clock = clock
        self.world = world
        self.sim = sim
        self.rng = rng
        self.frame_index = -1
        self.approach_done_at = math.inf
        self._release_s = 0.0  # rest of an aborted stage's fault-path time, spent re-inflating
        self._next_snap_s: Optional[float] = None
        self.frame_index_first: Optional[int] = None  # last frame of the first snap-off

    def _move(self, stage: str) -> None:
        self.clock.advance(draw(self.rng, self.sim.timing[stage]))

    def _watched(self, duration: float, period: float, should_stop) -> Optional[float]:
        """Run a stage of ``duration`` s with a frame every ``period`` s; the stop time or None."""
        frames = int(math.floor(duration / period + 1e-9))
        start = self.clock.now()
        self.frame_index = -1
        for i in range(frames):
            self.clock.advance(start + (i + 1) * period - self.clock.now())
            self.frame_index = i
            if should_stop():
                return self.clock.now() - start
        self.clock.advance(max(0.0, start + duration - self.clock.now()))
        return None

    def inflate_approach(self, point) -> None:
        self._move("inflate_approach")
        self.approach_done_at = self.clock.now()

    def re_approach(self, point) -> None:
        self._move("re_approach")
        self.world.compensated = True

    def swallow(self) -> None:
        self._move("swallow")

    def deflate(self, should_stop) -> None:
        stopped = self._watched(draw(self.rng, self.sim.timing["deflate"]), self.sim.grasp_frame_period_s,
                                should_stop)
        if stopped is not None:
            path = "deflate_empty" if self.world.grasp_truth() == GRASP_EMPTY else "deflate_misgrasp"
            self._release_s = max(0.0, draw(self.rng, self.sim.fault_timing[path]) - stopped)

    def snap_off(self, should_stop) -> None:
        if self.frame_index_first is not None:
            # the second call is the secondary snap-off, after a retract + re-inflate
            self.world.secondary = True
            duration = self._next_snap_s if self._next_snap_s is not None else draw(self.rng, self.sim.timing["snap_off"])
            self._next_snap_s = None
            stopped = self._watched(duration, self.sim.slip_frame_period_s, should_stop)
            if stopped is not None:
                self._release_s = max(0.0, draw(self.rng, self.sim.fault_timing["snap_off_slipped"]) - stopped)
            return
        stopped = self._watched(draw(self.rng, self.sim.timing["snap_off"]), self.sim.slip_frame_period_s, should_stop)
        self.frame_index_first = self.frame_index
        self.world.regrasp_frame = self.frame_index
        if stopped is None:
            return
        if self.world.slip_truth(self.frame_index) == SLIP_SLIPPED:
            self._release_s = max(0.0, draw(self.rng, self.sim.fault_timing["snap_off_slipped"]) - stopped)
        else:  # a fruit still held and sliding: the stage becomes retract + re-inflate + secondary snap-off
            self._next_snap_s = draw(self.rng, self.sim.timing["snap_off"])
            total = draw(self.rng, self.sim.fault_timing["snap_off_secondary"])
            self._release_s = max(0.0, total - stopped - self._next_snap_s)

    def retract_reinflate(self) -> None:
        self.clock.advance(self._release_s)
        self._release_s = 0.0

    def descend(self) -> None:
        self._move("descend")

    def place(self) -> Optional[str]:
        self._move("place")
        if self.world.grasp_truth() == GRASP_EMPTY:
            return "empty_placement"
        state = self.world.slip_truth(self.frame_index)
        if state == SLIP_SLIPPED:
            return "empty_placement"
        if state == SLIP_SLIPPING:
            return "fruit_dropped"
        return "unripe_harvested" if self.world.grasp_truth() == GRASP_UNRIPE else "harvested"

    def home(self) -> None:
        self._move("home")


def _latency(sim: SimSettings, rng: np.random.Generator) -> float:
    """Signal latency (s): log-normal with the paper's median and mean; inf when never seen."""
    if sim.never_seen_rate and rng.random() < sim.never_seen_rate:
        return math.inf
    mu = math.log(sim.latency_median_s)
    sigma = math.sqrt(2.0 * math.log(sim.latency_mean_s / sim.latency_median_s))
    return float(rng.lognormal(mu, sigma))


def make_scenario(name: str, sim: SimSettings, controller: ControllerSettings,
                  rng: np.random.Generator) -> SimScenario:
    """Draw one cycle's ground truth for scenario ``name``."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)}")
    trials = table2_rows()
    if name in MISALIGNED:  # the gripper sits where one of Table 2's compensated trials had it
        row = trials[int(rng.choice([i for i, r in enumerate(trials) if r["xc"] is not None]))]
        pick = (row["xs"], row["ys"], row["zs"])
        effector = (row["xe"], row["ye"], row["ze"])
    else:
        row = trials[int(rng.integers(len(trials)))]
        pick = (row["xs"], row["ys"], row["zs"])
        bound = min(sim.aligned_error_mm, controller.tolerance_mm)
        dx, dy = rng.uniform(-bound, bound, size=2)
        effector = (pick[0] - dx, pick[1] - dy, row["ze"])
    if name == "slipped":
        onset = int(rng.integers(sim.slipped_onset_frames[0], sim.slipped_onset_frames[1] + 1))
    else:
        onset = int(rng.integers(sim.slip_onset_frames[0], sim.slip_onset_frames[1] + 1))
    length = int(rng.integers(sim.slipping_frames[0], sim.slipping_frames[1] + 1))
    return SimScenario(name=name, pick=pick, effector=effector, latency_s=_latency(sim, rng),
                       slip_onset=onset, slip_length=length, miss_if_uncompensated=sim.miss_if_uncompensated)


def default_frames(sim: SimSettings):
    """The confusion-matrix classifiers of the config: ``(grasp_frame, slip_frame)``."""
    grasp = ConfusionFrames(sim.grasp_confusion, lambda s, i: s.grasp_truth(), sim.frame_dropout)
    slip = ConfusionFrames(sim.slip_confusion, lambda s, i: s.slip_truth(i), sim.frame_dropout)
    return grasp, slip


def run_simulated_cycle(name: str, sim: SimSettings, controller: ControllerSettings, rng: np.random.Generator,
                        grasp_frame: Optional[FrameFn] = None, slip_frame: Optional[FrameFn] = None,
                        approach: Optional[ApproachFn] = None) -> CycleRecord:
    """Simulate one cycle of scenario ``name`` through the real :class:`CycleController`."""
    default_grasp, default_slip = default_frames(sim)
    grasp_frame = grasp_frame or default_grasp
    slip_frame = slip_frame or default_slip
    clock = ManualClock()
    world = make_scenario(name, sim, controller, rng)
    robot = SimRobot(clock, world, sim, rng)

    def visible(point):
        def read():
            if clock.now() - robot.approach_done_at < world.latency_s:
                return None  # not detected yet
            return Reading(point, clock.now())
        return read

    def frames(fn: FrameFn):
        return lambda: Reading(fn(world, robot.frame_index, rng), clock.now())

    if approach is None:
        target, gripper = visible(world.pick), visible(world.effector)
    else:
        target, gripper = approach(world, rng, lambda: clock.now() - robot.approach_done_at >= world.latency_s,
                                   clock.now)
    perception = Perception(target=target, gripper=gripper, grasp=frames(grasp_frame), slip=frames(slip_frame))
    return CycleController(robot, perception, clock, controller).run_cycle(world.pick, scenario=name)


def draw_scenarios(sim: SimSettings, cycles: int, rng: np.random.Generator) -> List[str]:
    """``cycles`` scenario names drawn with the configured (normalised) weights."""
    names = list(sim.scenario_weights)
    weights = np.array([sim.scenario_weights[n] for n in names], dtype=float)
    picks = rng.choice(len(names), size=cycles, p=weights / weights.sum())
    return [names[int(i)] for i in picks]


def simulate(sim: SimSettings, controller: ControllerSettings, cycles: int, seed: int,
             scenarios: Optional[Sequence[str]] = None, grasp_frame: Optional[FrameFn] = None,
             slip_frame: Optional[FrameFn] = None, approach: Optional[ApproachFn] = None) -> List[CycleRecord]:
    """Simulate ``cycles`` cycles (scenarios drawn by weight unless given), reproducible by ``seed``."""
    rng = np.random.default_rng(seed)
    names = list(scenarios) if scenarios is not None else draw_scenarios(sim, cycles, rng)
    return [run_simulated_cycle(n, sim, controller, rng, grasp_frame, slip_frame, approach) for n in names]
