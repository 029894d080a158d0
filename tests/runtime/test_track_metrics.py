"""Tracking scores (harvest/track_metrics.py) on hand-built sequences, and through locate --truth (issue 22)."""

import json

import pytest

from harvest.locate import compare_with_truth
from harvest.runtime.locate import LocateSettings
from harvest.track_metrics import Box, tracking_scores


def box(x, y, w=10):
    return (x, y, x + w, y + w)


def one_switch_sequence():
    """Objects A (moving right) and B (still), 6 frames. B's track is 7 throughout; A's track is 1 in
    frames 0-2 and 2 in frames 3-5 (the tracker lost it and started a new id): one ID switch."""
    frames = []
    for k in range(6):
        truth = [Box("A", 0, box(10 + 2 * k, 10)), Box("B", 0, box(60, 60))]
        tracks = [Box(1 if k < 3 else 2, 0, box(10 + 2 * k + 1, 10)), Box(7, 0, box(60, 61))]
        frames.append((truth, tracks))
    return frames


def test_one_deliberate_id_switch():
    s = tracking_scores([one_switch_sequence()])
    assert s["id_switches"] == 1 and s["id_switches_per_100_frames"] == pytest.approx(100 / 6)
    assert (s["gt"], s["matches"], s["fn"], s["fp"]) == (12, 12, 0, 0)
    assert s["mota"] == pytest.approx(1 - 1 / 12)
    # IDF1: A pairs with track 1 (3 frames) or 2 (3 frames), B with 7 (6): IDTP 9 of 12 + 12
    assert s["idtp"] == 9 and s["idf1"] == pytest.approx(18 / 24)


def test_swapped_ids_count_two_switches_and_class_and_iou_gate_matches():
    a, b = box(0, 0), box(50, 0)
    frames = [([Box("A", 0, a), Box("B", 0, b)], [Box(1, 0, a), Box(2, 0, b)]),
              ([Box("A", 0, a), Box("B", 0, b)], [Box(2, 0, a), Box(1, 0, b)])]  # the two ids swap
    assert tracking_scores([frames])["id_switches"] == 2
    # another class, or IoU < 0.5 (10x10 boxes shifted by 4 px: IoU 60/140), is no match: FN + FP
    s = tracking_scores([[([Box("A", 0, a)], [Box(1, 1, a)])], [([Box("A", 0, a)], [Box(1, 0, box(4, 0))])]])
    assert (s["matches"], s["fn"], s["fp"], s["mota"]) == (0, 2, 2, -1.0)


def test_a_correspondence_is_kept_while_it_still_matches():
    """CLEAR-MOT continuity: A was matched to track 1; in the next frame track 1 still overlaps A with
    IoU 0.54 while a new track 2 fits it exactly — A stays with 1 (no switch), 2 is a false positive."""
    a = box(0, 0)
    frames = [([Box("A", 0, a)], [Box(1, 0, box(3, 0))]),
              ([Box("A", 0, a)], [Box(1, 0, box(3, 0)), Box(2, 0, a)])]
    s = tracking_scores([frames])
    assert (s["id_switches"], s["matches"], s["fp"]) == (0, 2, 1)


def test_ids_are_local_to_a_sequence():
    seq = [([Box("A", 0, box(0, 0))], [Box(1, 0, box(0, 0))])] * 3
    other = [([Box("A", 0, box(0, 0))], [Box(5, 0, box(0, 0))])] * 3  # same names, another scene
    s = tracking_scores([seq, other])
    assert s["id_switches"] == 0 and s["idf1"] == 1.0 and s["mota"] == 1.0


def test_locate_truth_reports_the_switch(tmp_path):
    """compare_with_truth on a hand-written frames.jsonl / truth.jsonl: fruit A's track changes id."""
    truth, frames = [], []
    for k in range(4):
        stem = f"seq0000_f{k:03d}"
        inst = [{"cls": 0, "ripeness": 0.95, "layer": 3, "pixel": [15.0, 15.0], "box": [10, 10, 20, 20],
                 "depth_mm": 400.0, "arm_mm": [0.0, 0.0, 400.0]},
                {"cls": 0, "ripeness": 0.2, "layer": 4, "pixel": [45.0, 15.0], "box": [40, 10, 50, 20],
                 "depth_mm": 400.0, "arm_mm": [30.0, 0.0, 400.0]},  # unripe: not a tracking object
                {"cls": 1, "ripeness": None, "layer": 9, "pixel": [15.0, 45.0], "box": [10, 40, 20, 50],
                 "depth_mm": 400.0, "arm_mm": [0.0, 30.0, 400.0]}]
        truth.append({"image": stem, "instances": inst, "sequence": 0})
        fruit = {"track": 1 if k < 2 else 3, "ripeness": 0.95, "ripe": True, "score": 1.0, "box": [10, 10, 20, 20],
                 "pixel": [15.0, 15.0], "camera_mm": [0, 0, 400], "arm_mm": [0.0, 0.0, 400.0]}
        unripe = dict(fruit, track=None, ripeness=0.2, ripe=False, box=[40, 10, 50, 20], pixel=[45.0, 15.0],
                      arm_mm=[30.0, 0.0, 400.0])
        grip = {"track": 1, "score": 0.9, "box": [10, 40, 20, 50], "pixel": [15.0, 45.0], "camera_mm": [0, 30, 400],
                "arm_mm": [0.0, 30.0, 400.0]}
        frames.append({"frame": f"{stem}.jpg", "fruits": [fruit, unripe], "gripper": grip, "target": fruit["track"],
                       "error_mm": [0.0, -30.0, 0.0], "compensate": True, "compensated_mm": [0, -15, 400]})
    (tmp_path / "t.jsonl").write_text("".join(json.dumps(r) + "\n" for r in truth))
    (tmp_path / "f.jsonl").write_text("".join(json.dumps(r) + "\n" for r in frames))
    t = compare_with_truth(tmp_path / "f.jsonl", tmp_path / "t.jsonl", LocateSettings())["tracking"]
    assert (t["frames"], t["gt"], t["id_switches"], t["fn"], t["fp"]) == (4, 8, 1, 0, 0)
    assert t["id_switches_per_100_frames"] == 25.0 and t["mota"] == pytest.approx(1 - 1 / 8)
    assert t["idf1"] == pytest.approx(2 * 6 / 16)
    # frames outside a sequence (independent scenes) are not scored for tracking
    for r in truth:
        del r["sequence"]
    (tmp_path / "t.jsonl").write_text("".join(json.dumps(r) + "\n" for r in truth))
    assert compare_with_truth(tmp_path / "f.jsonl", tmp_path / "t.jsonl", LocateSettings())["tracking"] is None


def test_locate_truth_pairs_by_box_and_scores_decisions_away_from_the_tolerance(tmp_path):
    """A located gripper 5 px from its true centroid but on its box (IoU 0.82) is paired; a decision
    whose true Δ is 1 mm from T is scored in the overall agreement only."""
    def frame(stem, hand_shift, true_dx):
        truth = {"image": stem, "instances": [
            {"cls": 0, "ripeness": 0.95, "layer": 1, "pixel": [15.0, 15.0], "box": [0, 0, 30, 30], "depth_mm": 400.0,
             "arm_mm": [true_dx, 0.0, 400.0]},
            {"cls": 1, "ripeness": None, "layer": 2, "pixel": [15.0, 55.0], "box": [0, 40, 30, 70], "depth_mm": 400.0,
             "arm_mm": [0.0, 0.0, 400.0]}]}
        fruit = {"track": 1, "ripeness": 0.95, "ripe": True, "score": 1.0, "box": [0, 0, 30, 30], "pixel": [15.0, 15.0],
                 "camera_mm": [0, 0, 400], "arm_mm": [true_dx, 0.0, 400.0]}
        grip = {"track": 1, "score": 0.9, "box": [hand_shift, 40, 30 + hand_shift, 70], "pixel": [15.0 + hand_shift, 55.0],
                "camera_mm": [0, 0, 400], "arm_mm": [0.0, 0.0, 400.0]}
        # the located decision is always "compensate"; the truth says so only for Δx > 10 mm
        return truth, {"frame": f"{stem}.jpg", "fruits": [fruit], "gripper": grip, "target": 1,
                       "error_mm": [true_dx, 0.0, 0.0], "compensate": True, "compensated_mm": [0, 0, 400]}
    pairs = [frame("a", 5, 20.0), frame("b", 5, 9.0), frame("c", 0, 2.0)]
    (tmp_path / "t.jsonl").write_text("".join(json.dumps(t) + "\n" for t, _ in pairs))
    (tmp_path / "f.jsonl").write_text("".join(json.dumps(f) + "\n" for _, f in pairs))
    t = compare_with_truth(tmp_path / "f.jsonl", tmp_path / "t.jsonl", LocateSettings())
    assert (t["instances_paired"], t["instances_unpaired"]) == (6, 0)
    assert (t["decisions"], t["decision_agreement"]) == (3, pytest.approx(1 / 3))
    # frame b (true max |Δ| = 9, 1 mm from T) is left out of the margin-filtered agreement
    assert (t["decisions_away_from_tolerance"], t["decision_agreement_away_from_tolerance"]) == (2, 0.5)
