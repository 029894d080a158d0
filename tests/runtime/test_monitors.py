"""Stability filter and monitors: unit cases and hypothesis properties (SPEC §4-§5)."""

import math

import hypothesis.strategies as st
from hypothesis import given, settings
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from harvest.runtime.monitors import (ABORT_EMPTY, ABORT_MISGRASP, ABORT_SLIPPED, OK, REGRASP, WATCHING,
                                      GraspMonitor, SlipMonitor)
from harvest.runtime.perception import to_class
from harvest.runtime.stability import StabilityFilter

# one frame: a class, a probability vector, or something unusable (no signal)
probs = st.lists(st.floats(0, 1), min_size=3, max_size=3)
junk = st.sampled_from([None, math.nan, 7, -1, "x", [0.2, math.nan, 0.1], [0.5, 0.5], True, 1.5])
frames = st.one_of(st.integers(0, 2), probs, junk)


def _runs_before(labels, index, k):
    """Whether labels[index-k+1 .. index] are k equal, usable classes."""
    if index + 1 < k:
        return False
    window = labels[index - k + 1:index + 1]
    return window[0] is not None and all(v == window[0] for v in window)


def test_stability_needs_k_equal_frames():
    f = StabilityFilter(2)
    assert [f.update(x) for x in [1, 2, 2, 2, None, 2, 0, 0]] == [None, None, 2, 2, None, None, None, 0]


def test_to_class_reads_classes_and_probabilities():
    assert to_class(2) == 2 and to_class([0.1, 0.7, 0.2]) == 1 and to_class((0.5, 0.5, 0.0)) == 0
    assert to_class(None) is None and to_class(math.nan) is None and to_class([1, 0]) is None
    assert to_class(3) is None and to_class(True) is None


@given(st.lists(frames, max_size=40), st.integers(1, 4))
def test_stability_filter_property(stream, k):
    f = StabilityFilter(k)
    labels = [to_class(x) for x in stream]
    for i, label in enumerate(labels):
        out = f.update(label)
        assert (out is not None) == _runs_before(labels, i, k)
        if out is not None:
            assert out == label


def test_grasp_monitor_rules():
    m = GraspMonitor(2)
    assert [m.update(x) for x in [1, 2, 0, 0]] == [WATCHING, WATCHING, WATCHING, OK]
    assert m.update(2) == OK and m.update([0.1, 0.1, 0.8]) == ABORT_MISGRASP
    assert m.update(0) == ABORT_MISGRASP and m.update(0) == ABORT_MISGRASP  # latched
    assert GraspMonitor(2).update(1) == WATCHING
    m = GraspMonitor(2)
    m.update(1)
    assert m.update(1) == ABORT_EMPTY


@given(st.lists(frames, max_size=40), st.integers(1, 3))
def test_grasp_monitor_aborts_exactly_at_the_first_stable_error(stream, k):
    m = GraspMonitor(k)
    labels = [to_class(x) for x in stream]
    first = next((i for i in range(len(labels)) if labels[i] in (1, 2) and _runs_before(labels, i, k)), None)
    for i, frame in enumerate(stream):
        decision = m.update(frame)
        if first is None or i < first:
            assert decision in (WATCHING, OK)
        else:
            assert decision == (ABORT_EMPTY if labels[first] == 1 else ABORT_MISGRASP)


def test_slip_monitor_rules():
    m = SlipMonitor(2)
    assert [m.update(x) for x in [0, 0, 1, 1]] == [WATCHING, OK, OK, REGRASP]
    m.start_secondary()
    assert [m.update(x) for x in [1, 1, 1, 0, 0, 2, 2]] == [WATCHING, WATCHING, WATCHING, WATCHING, OK, OK,
                                                          ABORT_SLIPPED]
    assert m.regrasps == 1


class SlipMonitorMachine(RuleBasedStateMachine):
    """Arbitrary frame streams with a regrasp whenever the monitor asks for one."""

    def __init__(self):
        super().__init__()
        self.k = 2
        self.monitor = SlipMonitor(self.k)
        self.labels = []  # labels since the last (re)start of the stream
        self.regrasp_requests = 0

    @rule(frame=frames)
    def feed(self, frame):
        before = self.monitor.decision
        decision = self.monitor.update(frame)
        self.labels.append(to_class(frame))
        if before in (REGRASP, ABORT_SLIPPED):
            assert decision == before  # latched
            return
        stable = _runs_before(self.labels, len(self.labels) - 1, self.k)
        if decision != before and decision in (REGRASP, ABORT_SLIPPED):
            assert stable, "a decision needs k consecutive equal frames"
            assert self.labels[-1] == (1 if decision == REGRASP else 2)
        if self.monitor.secondary:
            assert decision != REGRASP, "only slipped is acted on in the secondary snap-off"
        if decision == REGRASP:
            self.regrasp_requests += 1

    @precondition(lambda self: self.monitor.decision == REGRASP and not self.monitor.secondary)
    @rule()
    def regrasp(self):
        self.monitor.start_secondary()
        self.labels = []

    @invariant()
    def at_most_one_secondary(self):
        assert self.monitor.regrasps <= 1


TestSlipMonitorMachine = SlipMonitorMachine.TestCase
TestSlipMonitorMachine.settings = settings(max_examples=60, stateful_step_count=40, deadline=None)
