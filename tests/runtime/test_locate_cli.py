"""harvest locate end to end on tiny synthetic RGB-D data, and its hostile inputs (issue 22)."""

import json

import cv2
import numpy as np
import pytest

from harvest.datasets.seg_dataset import polygon_masks
from harvest.datasets.synth import generate
from harvest.datasets.yolo import read_label_file
from tests.harvest_cli import run_harvest

SIZE = (128, 96)


@pytest.fixture(scope="module")
def rgbd(tmp_path_factory):
    root = tmp_path_factory.mktemp("rgbd")
    exact = root / "exact"
    generate("fault", exact, train=0, val=4, size=SIZE, seed=3, depth=True, depth_noise=False, approach=2)
    noisy = root / "noisy"
    generate("fault", noisy, train=0, val=6, size=SIZE, seed=3, depth=True, approach=2)
    return exact, noisy


def locate(data, out, split="val", extra=()):
    return run_harvest("locate", "--camera", data / "camera.yaml", "--depth", data / "depth" / split, "--data", data,
                       "--split", split, "--labels", "--out", out, *extra, check=False)


def records(out):
    return [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]


def test_exact_planar_depth_reproduces_analytic_deprojection_and_hand_eye(rgbd, tmp_path):
    data = rgbd[0]
    proc = locate(data, tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    cam = __import__("yaml").safe_load((data / "camera.yaml").read_text())
    t = np.array(cam["T_arm_camera"])
    truth = {json.loads(l)["image"]: json.loads(l) for l in (data / "truth" / "val.jsonl").read_text().splitlines()}
    checked = 0
    for record in records(tmp_path / "out"):
        stem = record["frame"].rsplit(".", 1)[0]
        rows, _ = read_label_file(data / "labels" / "val" / f"{stem}.txt", ["strawberry", "hand"])
        fruits = iter(record["fruits"])
        for k, polygon in enumerate(rows.polygons):
            # float32 vertices, as the trainer's loader scales them (float64 flips a few edge pixels)
            mask = polygon_masks([polygon * np.array(SIZE, np.float32)], SIZE[1], SIZE[0])[0].astype(bool)
            ys, xs = np.nonzero(mask)
            z = truth[stem]["instances"][k]["depth_mm"]  # the instance's plane
            cam_pt = [(xs.mean() - cam["cx"]) * z / cam["fx"], (ys.mean() - cam["cy"]) * z / cam["fy"], z]
            arm = t[:3, :3] @ cam_pt + t[:3, 3]
            got = next(fruits) if rows.classes[k] == 0 else record["gripper"]
            assert np.abs(np.subtract(got["arm_mm"], arm)).max() <= 1.0, (stem, k)
            checked += 1
    assert checked >= 10


def test_default_noise_median_error_at_most_5_mm(rgbd, tmp_path):
    data = rgbd[1]
    for split in ("val", "test"):
        proc = locate(data, tmp_path / split, split, ("--truth", data / "truth" / f"{split}.jsonl"))
        assert proc.returncode == 0, proc.stderr
        truth = json.loads((tmp_path / split / "summary.json").read_text())["truth"]
        lo, hi = truth["depth_range_mm"]
        assert 300 <= lo and hi <= (600 if split == "val" else 650)  # approach: the gripper may sit behind its fruit
        # a located pixel more than 3 px from the true visible centroid (a thin fruit whose label
        # polygon differs from its mask) stays unpaired; rare
        assert truth["instances_unpaired"] <= max(1, 0.05 * (truth["instances_paired"] + truth["instances_unpaired"]))
        assert truth["point_error_mm"]["median"] <= 5.0, truth
        # tracking is scored on the approach sequences only; label boxes on a static scene keep their ids
        tracking = truth["tracking"]
        assert tracking is None if split == "val" else (tracking["frames"] == 12 and tracking["gt"] >= 24
                                                         and tracking["id_switches"] == 0 and tracking["fn"] == 0)
    assert truth["decisions"] > 0 and truth["decision_agreement"] >= 0.8


def test_approach_sequences_have_offsets_on_both_sides_of_the_tolerance(rgbd, tmp_path):
    proc = locate(rgbd[0], tmp_path / "a", "test")
    assert proc.returncode == 0, proc.stderr
    decided = [r["compensate"] for r in records(tmp_path / "a") if r["compensate"] is not None]
    assert True in decided and False in decided
    # one gripper track and a target in every frame of a sequence; ids restart per sequence
    assert all(r["target"] is not None and r["gripper"]["track"] == 1 for r in records(tmp_path / "a"))


def _copy(data, tmp_path):
    import shutil

    dst = tmp_path / "copy"
    shutil.copytree(data, dst)
    return dst


@pytest.mark.parametrize("key, value", [("fx", 0), ("focal", 3.0),
                                        ("T_arm_camera", [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])])
def test_bad_camera_yaml_is_one_error_line(rgbd, tmp_path, key, value):
    import yaml

    cam = yaml.safe_load((rgbd[0] / "camera.yaml").read_text())
    cam[key] = value
    bad = tmp_path / "camera.yaml"
    bad.write_text(yaml.safe_dump(cam))
    proc = run_harvest("locate", "--camera", bad, "--depth", rgbd[0] / "depth" / "val", "--data", rgbd[0],
                       "--labels", "--out", tmp_path / "out", check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and key in lines[0] and "camera.yaml" in lines[0]
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("make", ["8bit", "rgb", "size"])
def test_hostile_depth_is_one_error_line_naming_the_file(rgbd, tmp_path, make):
    data = _copy(rgbd[0], tmp_path)
    target = data / "depth" / "val" / "000001.png"
    depth = cv2.imread(str(target), cv2.IMREAD_UNCHANGED)
    bad = {"8bit": (depth // 4).astype(np.uint8), "rgb": np.dstack([depth] * 3),
           "size": cv2.resize(depth, (64, 48), interpolation=cv2.INTER_NEAREST)}[make]
    cv2.imwrite(str(target), bad)
    proc = locate(data, tmp_path / "out")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "000001.png" in lines[0], proc.stderr


def test_all_zero_depth_and_missing_depth_are_per_frame_no_points(rgbd, tmp_path):
    data = _copy(rgbd[0], tmp_path)
    cv2.imwrite(str(data / "depth" / "val" / "000000.png"), np.zeros((SIZE[1], SIZE[0]), np.uint16))
    (data / "depth" / "val" / "000002.png").unlink()
    proc = locate(data, tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    by_frame = {r["frame"]: r for r in records(tmp_path / "out")}
    for name in ("000000.jpg", "000002.jpg"):
        r = by_frame[name]
        assert all(f["arm_mm"] is None for f in r["fruits"]) and r["target"] is None and r["error_mm"] is None
    assert any(f["arm_mm"] is not None for f in by_frame["000001.jpg"]["fruits"])
    warnings = [l for l in proc.stderr.splitlines() if l.startswith("warning:")]
    assert len(warnings) == 1 and "000002.png" in warnings[0]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["counts"]["no_depth_file"] == 1


def test_non_empty_out_is_refused(rgbd, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    proc = locate(rgbd[0], out)
    assert proc.returncode == 2 and "not empty" in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
