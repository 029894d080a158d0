"""The ByteTrack-style tracker on hand-built sequences (harvest/runtime/tracker.py)."""

import numpy as np

from harvest.runtime.tracker import ByteTracker, greedy_match, iou_matrix


def box(cx, cy, w=20.0, h=24.0):
    return [cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]


def test_iou_and_greedy_match():
    iou = iou_matrix([box(10, 10), box(50, 50)], [box(50, 51), box(10, 10), box(200, 200)])
    assert np.isclose(iou[0, 1], 1.0) and iou[0, 2] == 0.0
    assert greedy_match(iou, 0.2) == [(0, 1), (1, 0)]


def test_id_survives_a_two_frame_miss():
    tracker = ByteTracker(max_missed=2)
    ids = []
    for t in range(8):
        if t in (3, 4):  # the detector misses the fruit twice
            ids.append(tracker.update(np.zeros((0, 4)), np.zeros(0)))
        else:
            ids.append(tracker.update([box(40 + 3 * t, 50)], [0.9]))
    assert ids[3] == ids[4] == []
    assert {i[0] for i in ids if i} == {1}  # moving at 3 px/frame, re-found with the same ID


def test_track_dropped_after_max_missed():
    tracker = ByteTracker(max_missed=1)
    assert tracker.update([box(40, 50)], [0.9]) == [1]
    tracker.update(np.zeros((0, 4)), np.zeros(0))
    tracker.update(np.zeros((0, 4)), np.zeros(0))
    assert tracker.update([box(40, 50)], [0.9]) == [2]


def test_crossing_objects_keep_ids():
    tracker = ByteTracker()
    history = []
    for t in range(12):  # two fruit crossing horizontally at 6 px/frame, overlapping mid-way
        a, b = box(20 + 6 * t, 50), box(86 - 6 * t, 54)
        history.append(tracker.update([a, b], [0.9, 0.85]))
    assert all(h == [1, 2] for h in history), history


def test_low_score_second_stage_recovers_the_track():
    tracker = ByteTracker(high_score=0.5, low_score=0.1)
    assert tracker.update([box(40, 50)], [0.9]) == [1]
    assert tracker.update([box(42, 50)], [0.3]) == [1]  # occluded: score drops, ID kept by stage 2
    assert tracker.update([box(44, 50)], [0.9]) == [1]
    # a low-score detection never starts a track, nor matches far away
    assert tracker.update([box(44, 50), box(200, 200)], [0.9, 0.3]) == [1, None]


def test_low_score_alone_without_second_stage_would_lose_it():
    tracker = ByteTracker(high_score=0.5, low_score=0.5)  # second stage off: 0.3 is below low_score
    tracker.update([box(40, 50)], [0.9])
    assert tracker.update([box(42, 50)], [0.3]) == [None]
