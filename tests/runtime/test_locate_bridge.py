"""The bridge (harvest/runtime/locate.py): target choice, error, decision and the controller readings."""

import numpy as np

from harvest.runtime.camera import camera_from_dict
from harvest.runtime.locate import FrameDetections, LocateSettings, Locator, PerceptionSource
from harvest.runtime.perception import Reading

# camera = arm frame (identity), f 100 px, centre (50, 50): pixel (u, v) at depth z is ((u-50)z/100, (v-50)z/100, z)
CAM = camera_from_dict({"fx": 100.0, "fy": 100.0, "cx": 50.0, "cy": 50.0, "depth_scale_mm": 1.0,
                        "T_arm_camera": np.eye(4).tolist()})


def square(cx, cy, half=3):
    mask = np.zeros((100, 100), bool)
    mask[cy - half:cy + half + 1, cx - half:cx + half + 1] = True
    return mask, [cx - half, cy - half, cx + half + 1, cy + half + 1]


def frame(items):
    """items: (class, centre x, centre y, ripeness, score)."""
    masks, boxes = zip(*(square(x, y) for _, x, y, _, _ in items))
    return FrameDetections(np.array(boxes, float), np.array([c for c, *_ in items]), np.array([s for *_, s in items]),
                           np.array(masks), np.array([r for _, _, _, r, _ in items], float))


DEPTH = np.full((100, 100), 400, np.uint16)
# arm z = camera z here (identity): "minimal height" is the smallest z. Give fruit A the nearer depth.
DEPTH[10:30, 10:30] = 300


def test_min_height_target_error_and_decision():
    loc = Locator(CAM)
    # A at (20, 20) z 300 ripe; B at (70, 20) z 400 ripe; C unripe at (20, 70); gripper at (22, 80) z 400
    det = frame([(0, 20, 20, 0.9, 0.9), (0, 70, 20, 0.95, 0.9), (0, 20, 70, 0.3, 0.9), (1, 22, 80, np.nan, 0.8)])
    rec = loc.step(det, DEPTH)
    assert [f["track"] for f in rec["fruits"]] == [1, 2, None]
    assert rec["target"] == 1  # z 300 < 400
    p = np.array(rec["fruits"][0]["arm_mm"])
    e = np.array(rec["gripper"]["arm_mm"])
    assert np.allclose(p, [-90, -90, 300]) and np.allclose(e, [-112, 120, 400])
    assert np.allclose(rec["error_mm"], p - e)
    assert rec["compensate"] is True and rec["compensated_mm"] == [-90 + 22, -90 + 0.5 * -210, 300]


def test_nearest_order_and_the_lock():
    loc = Locator(CAM, LocateSettings(order="nearest"))
    det = frame([(0, 20, 20, 0.9, 0.9), (0, 70, 20, 0.95, 0.9), (1, 72, 60, np.nan, 0.8)])
    assert loc.step(det, DEPTH)["target"] == 2  # B is nearer to the gripper in x-y
    det = frame([(0, 20, 20, 0.9, 0.9), (0, 70, 20, 0.95, 0.9), (1, 22, 60, np.nan, 0.8)])
    assert loc.step(det, DEPTH)["target"] == 2  # locked while track 2 lives, even if A is nearer now


def test_perception_source_gives_stamped_readings_from_one_frame():
    frames = iter([(None, DEPTH, 1.0), (None, DEPTH, 1.1)])
    det = frame([(0, 20, 20, 0.9, 0.9), (1, 22, 80, np.nan, 0.8)])
    src = PerceptionSource(lambda: next(frames, None), lambda rgb: det, Locator(CAM))
    t, g = src.target(), src.gripper()
    assert isinstance(t, Reading) and t.stamp == g.stamp == 1.0
    assert np.allclose(t.value, [-90, -90, 300])
    assert src.target().stamp == 1.1  # a second target() is the next frame
    src.gripper()
    assert src.target() is None  # no frame ready: no signal


def test_no_gripper_or_no_depth_means_no_error():
    loc = Locator(CAM)
    rec = loc.step(frame([(0, 20, 20, 0.9, 0.9)]), DEPTH)
    assert rec["target"] == 1 and rec["error_mm"] is None and rec["compensate"] is None
    rec = loc.step(frame([(0, 20, 20, 0.9, 0.9), (1, 22, 80, np.nan, 0.8)]), None)
    assert rec["target"] is None and rec["gripper"]["arm_mm"] is None


def test_lock_survives_two_misses_then_moves_on():
    loc = Locator(CAM, LocateSettings(lock_missed=2))
    both = frame([(0, 20, 20, 0.9, 0.9), (0, 70, 20, 0.95, 0.9)])
    only_b = frame([(0, 70, 20, 0.95, 0.9)])
    assert loc.step(both, DEPTH)["target"] == 1
    assert [loc.step(only_b, DEPTH)["target"] for _ in range(3)] == [None, None, 2]
