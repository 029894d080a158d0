"""Camera model validation and the instance point rule (harvest/runtime/camera.py, points.py)."""

import math

import cv2
import numpy as np
import pytest

from harvest.errors import HarvestError
from harvest.runtime.camera import camera_from_dict, camera_yaml, load_camera
from harvest.runtime.points import check_depth, instance_point, read_depth

T = [[1, 0, 0, 10], [0, 0, 1, 100], [0, -1, 0, 800], [0, 0, 0, 1]]


def raw(**changes):
    out = {"fx": 100.0, "fy": 110.0, "cx": 63.5, "cy": 47.5, "depth_scale_mm": 1.0, "T_arm_camera": T}
    out.update(changes)
    return {k: v for k, v in out.items() if v is not None}


@pytest.mark.parametrize("changes, key", [
    ({"fx": 0}, "fx"), ({"fy": -3}, "fy"), ({"depth_scale_mm": 0}, "depth_scale_mm"),
    ({"T_arm_camera": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "T_arm_camera"),
    ({"T_arm_camera": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "T_arm_camera"),  # scaled
    ({"T_arm_camera": [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "T_arm_camera"),  # mirror
    ({"distortion": [0.1, 0.0]}, "distortion"), ({"focal": 3}, "focal"), ({"cx": None}, "cx"),
    ({"fx": "wide"}, "fx"),
])
def test_bad_camera_names_the_key(changes, key):
    with pytest.raises(HarvestError, match=key):
        camera_from_dict(raw(**changes), "camera.yaml")


def test_camera_yaml_round_trip_and_transform(tmp_path):
    cam = camera_from_dict(raw(distortion=[0, 0, 0, 0, 0]))
    path = tmp_path / "camera.yaml"
    path.write_text(camera_yaml(cam))
    back = load_camera(path)
    assert back.fx == 100.0 and np.array_equal(back.T_arm_camera, cam.T_arm_camera)
    p = back.deproject(63.5 + 50, 47.5 - 22, 400.0)  # analytic pinhole
    assert np.allclose(p, [200.0, -80.0, 400.0])
    assert np.allclose(back.to_arm(p), [210.0, 500.0, 880.0])


def test_distortion_is_undone_by_undistort_points():
    cam = camera_from_dict(raw(distortion=[-0.2, 0.05, 0.001, -0.001, 0.0]))
    k = np.array([[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]])
    truth = np.array([[[0.3, -0.2, 1.0]]])
    observed, _ = cv2.projectPoints(truth, np.zeros(3), np.zeros(3), k, cam.distortion)
    p = cam.deproject(*observed[0, 0], 500.0)
    assert np.allclose(p, [150.0, -100.0, 500.0], atol=0.05)


def test_point_is_median_of_eroded_mask_at_the_centroid():
    cam = camera_from_dict(raw())
    depth = np.full((96, 128), 700, np.uint16)
    mask = np.zeros((96, 128), bool)
    mask[20:31, 40:61] = True  # centroid (50, 25)
    depth[21:30, 41:60] = 400
    depth[20, 40:61] = 0  # a hole row on the edge, and flying pixels (700) on the border: eroded away
    point = instance_point(cam, depth, mask)
    assert point.pixel == (50.0, 25.0) and point.depth_mm == 400.0
    assert np.allclose(point.camera_mm, [(50 - 63.5) * 4, (25 - 47.5) * 400 / 110, 400])
    small = np.zeros((96, 128), bool)
    small[60:65, 60:65] = True  # 5x5: 16 edge pixels (flying, 700) outnumber the 9 inside (400)
    depth[61:64, 61:64] = 400
    assert instance_point(cam, depth, small).depth_mm == 400.0
    box_point = instance_point(cam, depth, mask, box=[40, 20, 61, 31], use="box")
    assert box_point.pixel == (50.0, 25.0)


def test_no_valid_depth_is_no_point_and_thin_masks_use_the_whole_mask():
    cam = camera_from_dict(raw())
    mask = np.zeros((96, 128), bool)
    mask[10, 10:20] = True  # one row: erodes to nothing
    assert instance_point(cam, np.zeros((96, 128), np.uint16), mask) is None
    depth = np.full((96, 128), 333, np.uint16)
    assert instance_point(cam, depth, mask).depth_mm == 333.0


@pytest.mark.parametrize("image, words", [
    (np.zeros((96, 128), np.uint8), "16-bit"), (np.zeros((96, 128, 3), np.uint16), "channels"),
    (np.zeros((48, 64), np.uint16), "64x48"),
])
def test_depth_that_is_not_aligned_16_bit_is_refused(tmp_path, image, words):
    path = tmp_path / "d.png"
    cv2.imwrite(str(path), image)
    with pytest.raises(HarvestError, match=words) as info:
        read_depth(path, (96, 128))
    assert "d.png" in str(info.value)
    assert check_depth(np.zeros((96, 128), np.uint16), (96, 128), "x").shape == (96, 128)
