"""Issue 7's runtime faults, across many cycles of ONE controller (a stateful hypothesis test).

tests/runtime/test_controller.py drives single cycles (a fresh controller each) through faults.
Here one controller, robot and clock live through a whole sequence of cycles, as on the robot:
every step is a cycle with its own faults — perception that raises, hangs past its deadline,
returns NaN, garbage (10**400, strings, wrong shapes), stale or repeated frames; robot actions
that fail, home included — or a clean cycle. The invariants: the process stays alive (no
exception leaves ``run_cycle``), every cycle ends at home unless home itself failed every try,
an abort never places, and a clean cycle after any history of faults takes the paper's normal
path (no state leaks from one cycle into the next).
"""

from __future__ import annotations

import math

import hypothesis.strategies as st
from hypothesis import settings
from hypothesis.stateful import RuleBasedStateMachine, invariant, rule

from harvest.runtime.clock import ManualClock
from harvest.runtime.controller import STAGES, ControllerSettings, CycleController
from harvest.runtime.perception import Perception, Reading
from scripted_robot import DURATION as MOVES, TICKS as WATCHED, ScriptedRobot

ACTIONS = [*MOVES, *WATCHED]
NORMAL_PATH = ["inflate_approach", "swallow", "deflate", "snap_off", "descend", "place", "home"]
PICK = (500.0, 230.0, 700.0)
ALIGNED = (500.0, 230.0, 700.0)  # the gripper where the target is: no compensation


class Script:
    """A perception callable replaying the current cycle's items; past the end, ``default`` forever."""

    def __init__(self, clock: ManualClock):
        self.clock = clock
        self.items: list = []
        self.default = None

    def load(self, items, default) -> None:
        self.items, self.default = list(items), default

    def __call__(self):
        item = self.items.pop(0) if self.items else self.default
        now = self.clock.now()
        if item == "raise":
            raise RuntimeError("model crashed")
        if item == "hang":  # longer than any deadline: the answer must be ignored
            self.clock.advance(2.0)
            return 0
        if item == "stale":
            return Reading(0, now - 5.0)
        if item == "bad_stamp":
            return Reading(0, 10**400)
        if item == "huge":
            return 10**400
        if item == "text":
            return "slipped"
        return Reading(item, now) if isinstance(item, int) else item


frame = st.one_of(st.integers(0, 2), st.lists(st.floats(0, 1), min_size=3, max_size=3),
                  st.sampled_from([None, math.nan, 5, -1, [1, 2], "raise", "hang", "stale", "bad_stamp", "huge",
                                   "text"]))
position = st.one_of(st.sampled_from(["raise", "hang", None, "text", "huge", (math.nan, 0.0, 0.0), (1.0, 2.0)]),
                     st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(0, 1e3)))
failures = st.lists(st.tuples(st.sampled_from(ACTIONS), st.integers(1, 3)), max_size=3)


class ControllerUnderFaults(RuleBasedStateMachine):
    def __init__(self):
        super().__init__()
        self.clock = ManualClock(1000.0)
        self.robot = ScriptedRobot(self.clock)
        self.grasp, self.slip = Script(self.clock), Script(self.clock)
        self.target, self.gripper = Script(self.clock), Script(self.clock)
        perception = Perception(target=self.target, gripper=self.gripper, grasp=self.grasp, slip=self.slip)
        self.controller = CycleController(self.robot, perception, self.clock, ControllerSettings())
        self.records: list = []
        self.last_now = self.clock.now()

    def _run(self, fail, grasp, slip, target, gripper, grasp_default=0, slip_default=0):
        self.robot.new_cycle(fail)
        self.grasp.load(grasp, grasp_default)
        self.slip.load(slip, slip_default)
        self.target.load([target], target)
        self.gripper.load([gripper], gripper)
        start = self.clock.now()
        record = self.controller.run_cycle(PICK)  # must not raise, whatever happens
        self.records.append(record)
        home_always_failed = all(("home", k) in set(fail) for k in range(1, 4))
        assert record.ended_at_home != home_always_failed
        if not home_always_failed:
            assert self.robot.calls[-1] == "home" and record.path[-1] == "home"
        if record.outcome.startswith("aborted") and record.outcome != "aborted_robot_error":
            assert "place" not in record.path and record.stages["place"] == 0
        assert self.robot.calls.count("re_approach") <= 1 and record.regrasps <= 1
        assert set(record.stages) == set(STAGES) and all(v >= 0 for v in record.stages.values())
        assert math.isclose(record.total_s, self.clock.now() - start, abs_tol=1e-9)
        return record

    @rule(fail=failures, grasp=st.lists(frame, max_size=12), slip=st.lists(frame, max_size=30),
          target_reads=position, gripper_reads=position)
    def faulty_cycle(self, fail, grasp, slip, target_reads, gripper_reads):
        self._run(fail, grasp, slip, target_reads, gripper_reads)

    @rule(grasp_default=st.sampled_from(["raise", "hang", None, math.nan, "huge", "stale"]),
          slip_default=st.sampled_from(["raise", "hang", None, math.nan, "bad_stamp", "text"]))
    def perception_dead_all_cycle(self, grasp_default, slip_default):
        # no usable frame at all: no decision can be made, so the cycle takes the default path
        record = self._run([], [], [], "raise", "hang", grasp_default, slip_default)
        assert record.outcome == "harvested" and record.path == NORMAL_PATH

    @rule()
    def home_fails_every_time(self):
        record = self._run([("home", k) for k in range(1, 4)], [], [], ALIGNED, ALIGNED)
        assert not record.ended_at_home and "could not reach home; operator needed" in record.events

    @rule()
    def clean_cycle(self):
        record = self._run([], [], [], PICK, ALIGNED)
        assert record.outcome == "harvested" and record.path == NORMAL_PATH and not record.compensated

    @invariant()
    def time_only_moves_forward(self):
        assert self.clock.now() >= self.last_now
        self.last_now = self.clock.now()


ControllerUnderFaults.TestCase.settings = settings(max_examples=40, stateful_step_count=12, deadline=None)
TestControllerUnderFaults = ControllerUnderFaults.TestCase
