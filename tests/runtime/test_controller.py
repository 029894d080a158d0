"""The cycle controller against scripted robots and perception: cases and hypothesis properties."""

import math

import hypothesis.strategies as st
import pytest
from hypothesis import given, settings

from harvest.runtime.clock import ManualClock
from harvest.runtime.controller import STAGES, ControllerSettings, CycleController
from harvest.runtime.perception import Perception, Reading, to_class
from scripted_robot import ScriptedRobot

class Stream:
    """A perception callable replaying a script; 'raise', 'hang', 'stale', 'repeat' are faults."""

    def __init__(self, clock, items, default=None):
        self.clock = clock
        self.items = list(items)
        self.default = default
        self.seen = []  # what the controller could use, in order (None for a fault)
        self.last_stamp = None

    def __call__(self):
        item = self.items.pop(0) if self.items else self.default
        now = self.clock.now()
        if item == "raise":
            self.seen.append(None)
            raise RuntimeError("model crashed")
        if item == "hang":
            self.clock.advance(3.0)
            self.seen.append(None)
            return 0
        if item == "stale":
            self.seen.append(None)
            return Reading(0, now - 5.0 if self.last_stamp is None else max(self.last_stamp + 1e-6, now - 5.0))
        if item == "repeat" and self.last_stamp is not None:
            return Reading(0, self.last_stamp)  # not a new frame: neither counted nor breaking the run
        if item == "repeat":
            item = None
        self.seen.append(to_class(item))
        self.last_stamp = now
        return Reading(item, now)


def make(clock, grasp=(), slip=(), target=(0.0, 0.0, 700.0), gripper=(0.0, 0.0, 650.0), fail=(), cfg=None,
         place_result=None):
    robot = ScriptedRobot(clock, fail, place_result)
    g, s = Stream(clock, grasp), Stream(clock, slip)
    perception = Perception(target=target if callable(target) else (lambda: target),
                            gripper=gripper if callable(gripper) else (lambda: gripper), grasp=g, slip=s)
    return CycleController(robot, perception, clock, cfg or ControllerSettings()), robot, g, s


def test_normal_cycle_takes_the_paper_path():
    clock = ManualClock()
    ctl, robot, _, _ = make(clock, grasp=[0, 0], slip=[0, 0])
    record = ctl.run_cycle((0, 0, 700))
    assert record.outcome == "harvested" and not record.compensated and record.regrasps == 0
    assert record.path == ["inflate_approach", "swallow", "deflate", "snap_off", "descend", "place", "home"]
    assert record.total_s == pytest.approx(clock.now())
    assert record.stages["deflate"] == pytest.approx(1.0) and record.stages["place"] == pytest.approx(4.36)


def test_misaligned_cycle_re_approaches_once():
    clock = ManualClock()
    ctl, robot, _, _ = make(clock, target=(709, 221, 706), gripper=(686, 225, 647))
    record = ctl.run_cycle((709, 221, 706))
    assert record.compensated and robot.calls.count("re_approach") == 1
    assert record.stages["compensation"] == pytest.approx(0.41)


def test_grasp_abort_skips_snap_off_and_placing():
    clock = ManualClock()
    ctl, robot, _, _ = make(clock, grasp=[0, 1, 1])
    record = ctl.run_cycle((0, 0, 700))
    assert record.outcome == "aborted_empty"
    assert record.path == ["inflate_approach", "swallow", "deflate", "retract_reinflate", "descend", "home"]
    assert record.stages["snap_off"] == 0 and record.stages["place"] == 0
    assert record.stages["deflate"] == pytest.approx(0.3 + 0.2)  # 3 frames, then re-inflate


def test_misgrasp_from_probabilities():
    clock = ManualClock()
    ctl, _, _, _ = make(clock, grasp=[[0.1, 0.1, 0.8], [0.2, 0.1, 0.7]])
    assert ctl.run_cycle((0, 0, 700)).outcome == "aborted_misgrasp"


def test_slipping_gets_one_secondary_snap_off_then_harvest():
    clock = ManualClock()
    ctl, robot, _, _ = make(clock, slip=[0, 1, 1] + [1] * 30)  # keeps "slipping" in the secondary: ignored
    record = ctl.run_cycle((0, 0, 700))
    assert record.regrasps == 1 and record.outcome == "harvested"
    assert robot.calls.count("snap_off") == 2 and "snap_off_secondary" in record.path


def test_slipped_in_secondary_aborts():
    clock = ManualClock()
    ctl, robot, _, _ = make(clock, slip=[1, 1, 2, 2])
    record = ctl.run_cycle((0, 0, 700))
    assert record.regrasps == 1 and record.outcome == "aborted_slipped" and "place" not in record.path


def test_compensation_signal_never_seen_goes_on_after_one_second():
    clock = ManualClock()
    ctl, robot, _, _ = make(clock, target=lambda: None, gripper=(686, 225, 647))
    record = ctl.run_cycle((709, 221, 706))
    assert not record.compensated and record.outcome == "harvested"
    assert 0.9 < record.stages["compensation"] <= 1.0 + 1e-9
    assert any("no compensation signal" in e for e in record.events)


@pytest.mark.parametrize("fault", ["raise", "nan", "hang", "stale"])
def test_target_faults_are_no_signal(fault):
    clock = ManualClock()

    def target():
        if fault == "raise":
            raise OSError("camera unplugged")
        if fault == "nan":
            return (math.nan, 1.0, 2.0)
        if fault == "hang":
            clock.advance(3.0)
            return (709, 221, 706)
        return Reading((709, 221, 706), clock.now() - 10.0)

    ctl, robot, _, _ = make(clock, target=target, gripper=(686, 225, 647))
    record = ctl.run_cycle((709, 221, 706))
    assert not record.compensated and record.outcome == "harvested" and record.ended_at_home


def test_signal_seen_late_in_window_still_compensates():
    clock = ManualClock()
    start = {}

    def target():
        start.setdefault("t", clock.now())
        return (709, 221, 706) if clock.now() - start["t"] >= 0.5 else None

    ctl, robot, _, _ = make(clock, target=target, gripper=(686, 225, 647))
    record = ctl.run_cycle((709, 221, 706))
    assert record.compensated and record.stages["compensation"] == pytest.approx(0.5 + 0.033 * 0 + 0.41, abs=0.04)


@pytest.mark.parametrize("action", ["inflate_approach", "swallow", "deflate", "snap_off", "descend", "place"])
def test_robot_failure_is_a_safe_transition(action):
    clock = ManualClock()
    ctl, robot, _, _ = make(clock, fail=[(action, 1)])
    record = ctl.run_cycle((0, 0, 700))
    assert record.outcome == "aborted_robot_error" and record.ended_at_home
    assert robot.calls[-1] == "home"
    if action not in ("inflate_approach",):
        assert "retract_reinflate" in robot.calls  # released before going home
    assert record.total_s == pytest.approx(clock.now())


def test_home_is_retried():
    clock = ManualClock()
    ctl, robot, _, _ = make(clock, fail=[("home", 1), ("home", 2)])
    record = ctl.run_cycle((0, 0, 700))
    assert record.ended_at_home and robot.calls.count("home") == 3


def test_home_failing_every_time_is_reported_not_raised():
    clock = ManualClock()
    ctl, robot, _, _ = make(clock, fail=[("home", i) for i in range(1, 10)])
    record = ctl.run_cycle((0, 0, 700))
    assert not record.ended_at_home and robot.calls[-1] == "home"


def test_unripe_or_invalid_target_is_skipped():
    clock = ManualClock()
    ctl, robot, _, _ = make(clock)
    assert ctl.run_cycle((0, 0, 700), ripeness=0.5).outcome == "skipped_unripe"
    assert ctl.run_cycle((math.nan, 0, 0)).outcome == "skipped_no_target"
    assert robot.calls == ["home", "home"]


def test_robot_reported_placement_becomes_the_outcome():
    clock = ManualClock()
    ctl, _, _, _ = make(clock, place_result="fruit_dropped")
    assert ctl.run_cycle((0, 0, 700)).outcome == "fruit_dropped"


# -- properties -------------------------------------------------------------------------------

frame = st.one_of(st.integers(0, 2), st.lists(st.floats(0, 1), min_size=3, max_size=3),
                  st.sampled_from([None, math.nan, "raise", "hang", "stale", "repeat", 5]))
position = st.sampled_from(["aligned", "misaligned", "none", "raise", "nan", "hang"])
ACTIONS = ["inflate_approach", "re_approach", "swallow", "deflate", "snap_off", "retract_reinflate", "descend",
           "place", "home"]


def _position(clock, kind, point):
    def read():
        if kind == "raise":
            raise RuntimeError("no depth")
        if kind == "nan":
            return (math.nan, math.nan, math.nan)
        if kind == "none":
            return None
        if kind == "hang":
            clock.advance(2.0)
        return point
    return read


def _has_run(seen, label, k):
    run = 0
    for value in seen:
        run = run + 1 if value == label else 0
        if run >= k:
            return True
    return False


@settings(max_examples=150, deadline=None)
@given(grasp=st.lists(frame, max_size=12), slip=st.lists(frame, max_size=45), target=position,
       gripper=position, fail=st.lists(st.tuples(st.sampled_from(ACTIONS), st.integers(1, 2)), max_size=2),
       k=st.integers(1, 3))
def test_cycle_invariants(grasp, slip, target, gripper, fail, k):
    clock = ManualClock(100.0)
    offset = {"aligned": (0.0, 0.0, 650.0), "misaligned": (-20.0, 12.0, 650.0)}
    pick = (500.0, 230.0, 700.0)
    gripper_point = tuple(p + o for p, o in zip(pick, offset.get(gripper, (0.0, 0.0, 650.0))))
    cfg = ControllerSettings(grasp_consecutive=k, slip_consecutive=k)
    ctl, robot, g, s = make(clock, grasp, slip, target=_position(clock, target, pick),
                            gripper=_position(clock, gripper, gripper_point), fail=fail, cfg=cfg)
    record = ctl.run_cycle(pick)

    # ends at home (home may fail at most twice here, within the retries)
    assert robot.calls[-1] == "home" and record.path[-1] == "home" and record.ended_at_home
    # no placing after an abort; an abort skips placing
    if record.outcome in ("aborted_empty", "aborted_misgrasp", "aborted_slipped"):
        assert "place" not in record.path and record.stages["place"] == 0
    if record.outcome == "aborted_robot_error":  # only the failed action itself may have been a place
        assert record.path.count("place") <= int(("place", 1) in fail)
    # at most one compensation and one secondary snap-off
    assert robot.calls.count("re_approach") <= 1 and record.path.count("snap_off_secondary") <= 1
    assert robot.calls.count("snap_off") <= 2 and record.regrasps == record.path.count("snap_off_secondary")
    # decisions rest on k consecutive equal usable frames
    if record.outcome == "aborted_empty":
        assert _has_run(g.seen, 1, k)
    if record.outcome == "aborted_misgrasp":
        assert _has_run(g.seen, 2, k)
    if record.regrasps:
        assert _has_run(s.seen, 1, k)
    if record.outcome == "aborted_slipped":
        assert _has_run(s.seen, 2, k)
    # stage seconds partition the cycle
    assert set(record.stages) == set(STAGES) and all(v >= 0 for v in record.stages.values())
    assert record.total_s == pytest.approx(clock.now() - 100.0)
    # waiting for the signal never exceeds the 1 s cap (plus one hung call)
    hung = 2.0 * [target, gripper].count("hang")  # a synchronous call cannot be cut short
    wait = record.stages["compensation"] - (0.41 if "re_approach" in robot.calls else 0.0)
    assert wait <= 1.0 + hung + 1e-9
    # compensation only from real signals of both
    if record.compensated:
        assert target in ("aligned", "misaligned", "hang") and gripper == "misaligned"


def test_with_deadline_abandons_a_hung_call():
    import threading

    from harvest.runtime.perception import with_deadline

    release = threading.Event()
    calls = []

    def model():
        calls.append(1)
        if len(calls) == 1:
            release.wait(5.0)  # hangs until released
        return 1

    wrapped = with_deadline(model, 0.05)
    assert wrapped() is None and wrapped() == 1
    release.set()
