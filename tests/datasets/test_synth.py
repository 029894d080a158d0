"""Synthetic data: formats, determinism, labels that agree with the rendered pixels, slip balance."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.synth import generate, render_fault_image, simulate_episode, window_labels
from harvest.datasets.polygons import mask_to_polygon
from harvest.datasets.synth.common import rasterize_polygon
from harvest.datasets.synth.episodes import FEATURE_SIZE, episode_features, features_from_masks, render_snap_episode
from harvest.datasets.synth.micro import EMPTY, RIPE, UNRIPE, _grasp_frame, micro_masks
from harvest.datasets.synth.scene import Patch, render_layers
from harvest.errors import HarvestError

SMALL = {"fault": "128x96", "grasp": "64x48", "snap": "96x72", "slip": "80x60"}


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / max(float((a | b).sum()), 1.0)


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _parse_rows(path: Path) -> list[tuple[int, float, np.ndarray]]:
    """A tiny independent reader of FaultData/SnapData rows: cls, ripeness, (K, 2) normalised."""
    rows = []
    for line in path.read_text().splitlines():
        values = line.split()
        assert len(values) % 2 == 0, f"{path}: a row needs cls + ripeness + x/y pairs: {line[:60]}"
        rows.append((int(values[0]), float(values[1]), np.array(values[2:], float).reshape(-1, 2)))
    return rows


@pytest.mark.parametrize("kind", ["fault", "grasp", "snap", "slip"])
def test_same_seed_writes_byte_identical_files(tmp_path, kind):
    a = generate(kind, tmp_path / "a", 3, 2, SMALL[kind], seed=7)
    generate(kind, tmp_path / "b", 3, 2, SMALL[kind], seed=7)
    generate(kind, tmp_path / "c", 3, 2, SMALL[kind], seed=8)
    fa, fb, fc = (_files(tmp_path / d) for d in "abc")
    assert fa == fb
    assert fa.keys() == fc.keys() and fa != fc
    assert a["files"] >= len(fa)


def test_fault_polygons_agree_with_visible_masks():
    for seed in range(6):
        for size in ((128, 96), (320, 240)):
            result = render_fault_image(np.random.default_rng(seed), size)
            assert result.image.shape == (size[1], size[0], 3) and result.image.dtype == np.uint8
            for inst in result.instances:
                mask = inst.full_mask(*size)
                assert _iou(rasterize_polygon(inst.polygon, *size), mask) >= 0.9
                # what a loader reads back from the normalised label row
                back = inst.polygon / np.array(size) * np.array(size)
                assert _iou(rasterize_polygon(back, *size), mask) >= 0.9


def test_hidden_instances_are_neither_labelled_nor_drawn():
    background = np.zeros((40, 40, 3), np.uint8)
    back_mask = np.zeros((20, 20), bool)
    back_mask[2:18, 2:18] = True
    front_mask = np.ones((30, 30), bool)
    red = lambda: np.full((20, 20, 3), (200, 0, 0), np.float32)  # noqa: E731
    grey = lambda: np.full((30, 30, 3), (128, 128, 128), np.float32)  # noqa: E731
    layers = [Patch(5, 5, back_mask, red, cls=0, ripeness=1.0), Patch(7, 6, front_mask, grey, cls=1, ripeness=2.0)]
    image, instances = render_layers(layers, background)
    assert [i.cls for i in instances] == [1]  # the fruit is ~3 % visible: dropped
    assert not (image[..., 0] == 200).any()  # and not a single red pixel is left unlabelled


def test_mask_to_polygon_merges_pieces_and_keeps_holes():
    two = np.zeros((40, 60), bool)
    two[5:20, 5:20] = True
    two[22:35, 35:55] = True
    poly = mask_to_polygon(two)
    assert _iou(rasterize_polygon(poly, 60, 40), two) >= 0.9
    ring = np.zeros((60, 60), bool)
    cv2.circle(ring.view(np.uint8), (30, 30), 25, 1, -1)
    cv2.circle(ring.view(np.uint8), (30, 30), 12, 0, -1)
    filled = rasterize_polygon(mask_to_polygon(ring), 60, 60)
    assert not filled[30, 30] and _iou(filled, ring) >= 0.9


def test_fault_layout_and_rows(tmp_path):
    summary = generate("fault", tmp_path / "f", 4, 2, "160x120", seed=1)
    root = tmp_path / "f"
    yaml_text = (root / "data.yaml").read_text()
    assert "train: images/train" in yaml_text and "0: strawberry" in yaml_text and "1: hand" in yaml_text
    n_hand = 0
    for split, n in (("train", 4), ("val", 2)):
        images = sorted((root / "images" / split).glob("*.jpg"))
        assert len(images) == n
        for img_path in images:
            image = cv2.imread(str(img_path))
            assert image.shape == (120, 160, 3)
            for cls, ripeness, poly in _parse_rows(root / "labels" / split / f"{img_path.stem}.txt"):
                assert cls in (0, 1) and len(poly) >= 3
                assert (poly >= 0).all() and (poly <= 1).all()
                assert ripeness == 2.0 if cls == 1 else 0.0 <= ripeness <= 1.1
                n_hand += cls == 1
    assert n_hand == summary["splits"]["train"]["hand"] + summary["splits"]["val"]["hand"]


def test_grasp_layout_and_class_content(tmp_path):
    summary = generate("grasp", tmp_path / "g", 9, 4, "64x48", seed=2)
    for split, n in (("train", 9), ("val", 4)):
        found = sorted((tmp_path / "g" / split).glob("*/*.jpg"))
        assert len(found) == n
        assert {p.parent.name for p in found} == {"0_ripe", "1_empty", "2_unripe"}
        assert cv2.imread(str(found[0])).shape == (48, 64, 3)
    assert summary["splits"]["train"]["0_ripe"] == 3
    partly = 0
    for k in range(40):
        for cls in (RIPE, EMPTY, UNRIPE):
            scene, frame = _grasp_frame(cls, np.random.default_rng([k, cls]))
            fruit, background, _, _ = micro_masks(scene, frame, (64, 48))
            if cls == EMPTY:
                assert not fruit.any()  # 1 only if the fruit is completely absent
            else:
                share = fruit.sum() / (fruit.sum() + background.sum())
                assert share >= (0.1 if cls == RIPE else 0.25)
                assert (scene.ripeness >= 0.45) if cls == RIPE else (scene.ripeness < 0.4)
                partly += cls == RIPE and share < 0.8
    assert partly >= 3  # boundary cases: fruit only partly inside still class 0


def test_snap_layout_states_and_masks(tmp_path):
    generate("snap", tmp_path / "s", 30, 12, "96x72", seed=3)
    root = tmp_path / "s"
    assert "1: background" in (root / "data.yaml").read_text()
    with open(root / "states.csv", newline="") as fh:
        states = list(csv.DictReader(fh))
    assert list(states[0]) == ["sequence", "frame", "split", "image", "state"]
    assert len(states) == 42
    by_seq: dict[str, list[int]] = {}
    for row in states:
        m = re.fullmatch(r"images/(train|val)/seq(\d{4})_f(\d{3})\.jpg", row["image"])
        assert m and m.group(1) == row["split"]
        assert int(m.group(2)) == int(row["sequence"]) and int(m.group(3)) == int(row["frame"])
        assert (root / row["image"]).is_file()
        by_seq.setdefault(row["sequence"], []).append(int(row["state"]))
        for cls, ripeness, _ in _parse_rows(root / "labels" / row["split"] / (Path(row["image"]).stem + ".txt")):
            assert cls in (0, 1) and (ripeness == 2.0) == (cls == 1)
    for seq in by_seq.values():
        assert seq == sorted(seq)  # normal → slipping → slipped, never back
    with open(root / "slip.csv", newline="") as fh:
        slip_rows = list(csv.DictReader(fh))
    assert [int(r["label"]) for r in slip_rows] == [int(r["state"]) for r in states]


def test_snap_polygons_agree_with_masks_including_ring_background():
    """Polygon and mask differ only along the outline. A thin crescent of background (the fruit
    shifted to one side of the opening) is a few pixels wide at 160x120, so its IoU can drop well
    below 0.9 from outline pixels alone; compact regions must still reach 0.9."""
    size = (160, 120)
    for seed in (4, 28):
        episode = simulate_episode(np.random.default_rng(seed), kind="slip")
        for image, fruit, background in render_snap_episode(episode, size, np.random.default_rng(0)):
            assert image.shape == (120, 160, 3)
            for mask in (fruit, background):
                if mask.sum() >= 30:
                    traced = rasterize_polygon(mask_to_polygon(mask), *size)
                    outline = mask & ~cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
                    assert (traced ^ mask).sum() <= 1.5 * outline.sum()
                    if mask.sum() >= 6 * outline.sum():
                        assert _iou(traced, mask) >= 0.9


def test_slip_csv_shares_sum_to_one_and_balance_is_paperlike(tmp_path):
    generate("slip", tmp_path / "p", 100, 40, seed=5)
    with open(tmp_path / "p" / "slip.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["sequence", "frame", "strawberry_area", "gripper_area", "background_area",
                             "w", "h", "x", "y", "label"]
    seqs: dict[int, list[int]] = {}
    for r in rows:
        shares = [float(r[k]) for k in ("strawberry_area", "gripper_area", "background_area")]
        assert abs(sum(shares) - 1.0) < 1e-5 and min(shares) >= 0.0
        if float(r["strawberry_area"]) == 0.0:
            assert all(float(r[k]) == 0.0 for k in "whxy")
        seqs.setdefault(int(r["sequence"]), []).append(int(r["label"]))
    assert len(seqs) == 140
    windows = np.concatenate([window_labels(np.array(s)) for s in seqs.values()])
    share = np.bincount(windows, minlength=3) / len(windows)
    paper = np.array([719, 157, 1962]) / 2838
    assert np.all(np.abs(share - paper) < np.array([0.08, 0.03, 0.08])), share
    assert share[1] < share[0] < share[2]  # slipping is the rare class


def test_slip_fast_path_matches_features_of_rendered_snap_frames():
    episode = simulate_episode(np.random.default_rng(6), kind="slip")
    fast = episode_features(episode, FEATURE_SIZE)
    full = np.array([features_from_masks(f, b) for _, f, b in render_snap_episode(episode, (320, 240),
                                                                                np.random.default_rng(0))])
    assert np.abs(fast - full).max() < 0.03


def test_slipping_onset_is_subtle():
    """The first slipping frame changes the fruit's area less than the episode's later slide."""
    first_steps, full_slides = [], []
    for k in range(30):
        ep = simulate_episode(np.random.default_rng([9, k]), kind="slip")
        feats = episode_features(ep, (80, 60))
        onset = int(np.argmax(ep.states == 1))
        first_steps.append(abs(feats[onset, 0] - feats[onset - 1, 0]))
        full_slides.append(abs(feats[-1, 0] - feats[onset - 1, 0]))
    assert np.median(first_steps) < 0.35 * np.median(full_slides)


def _centre_shift(episode, a: int, b: int) -> float:
    """Distance the fruit centre moved from frame a to frame b, as a fraction of the opening."""
    fa, fb = episode.frames[a], episode.frames[b]
    return float(np.hypot(fb.fruit_dx - fa.fruit_dx, fb.fruit_dy - fa.fruit_dy) / episode.frames[0].opening)


def test_slip_is_heralded_by_a_creep_labelled_normal():
    """2-5 frames before the slide the fruit creeps away (still normal): its visible area shrinks
    over the last normal frames, which it does not do in episodes that never slip."""
    creep_change, normal_change = [], []
    for k in range(40):
        ep = simulate_episode(np.random.default_rng([10, k]), kind="slip")
        onset = int(np.argmax(ep.states == 1))
        assert 2 <= onset - ep.precursor <= 5 and (ep.states[:onset] == 0).all()
        area = episode_features(ep, (80, 60))[:, 0]
        creep_change.append(area[onset - 1] - area[ep.precursor - 1 if ep.precursor else 0])
        calm = simulate_episode(np.random.default_rng([11, k]), kind="normal")
        assert calm.precursor == len(calm.frames)  # an episode that never slips never creeps
        calm_area = episode_features(calm, (80, 60))[:, 0]
        normal_change.append(calm_area[8] - calm_area[4])
    assert np.mean(np.array(creep_change) < 0) >= 0.85  # shrinks in (nearly) every episode
    assert np.median(creep_change) < -3 * np.median(np.abs(normal_change))


def test_creep_is_no_bigger_than_normal_motion_and_speeds_up():
    """The creep is a subtle cue: over the 4 frames before the slide the centre typically moves
    about as far as the largest normal wobbles (~99th percentile of normal 4-frame motion), not
    several times further, and its steps grow towards the slide."""
    creep, normal = [], []
    for k in range(150):
        ep = simulate_episode(np.random.default_rng([12, k]), kind="slip", length=24)
        onset = int(np.argmax(ep.states == 1))
        creep.append(_centre_shift(ep, onset - 5, onset - 1))
        calm = simulate_episode(np.random.default_rng([13, k]), kind="normal", length=24)
        normal += [_centre_shift(calm, t - 4, t) for t in range(4, 24)]
    assert np.median(creep) < 1.2 * np.percentile(normal, 99)
    assert np.median(creep) > np.percentile(normal, 90)  # but it is there
    from harvest.datasets.synth.episodes import _creep

    distance = [_creep(f, 3, 8, 0.01, 2.5) for f in range(2, 10)]  # creep over frames 3..7
    steps = np.diff(distance)
    assert distance[0] == 0 and (np.diff(steps[:5]) > 0).all()  # accelerates towards the onset
    assert steps[4] == pytest.approx(0.01) and (steps[5:] == 0).all()  # last step = speed, then held


def _normal_vs_slipping_windows(seed: int, episodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Windows labelled normal (0) or slipping (1) as (N, 34) motion features (frame-to-frame
    differences and the change over the window) and (N,) labels."""
    x, y = [], []
    for k in range(episodes):
        ep = simulate_episode(np.random.default_rng([seed, k]), kind=("normal", "slip")[k % 2])
        features = episode_features(ep, (80, 60))
        for t, label in enumerate(window_labels(ep.states)):
            if label < 2:
                w = features[t:t + 5]
                x.append(np.concatenate([np.diff(w, axis=0).ravel(), w[-1] - w[0]]))
                y.append(label)
    return np.array(x), np.array(y)


def test_slipping_windows_are_predictable_but_not_trivially():
    """A linear model on the window's motion tells "slipping in the next 3 frames" from "normal"
    on unseen episodes (without the creep it scored AUC 0.54, chance), but not perfectly: the
    creep's and the slide's lengths stay uncertain and wobbles look like a creep's start."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.metrics import roc_auc_score

    x_fit, y_fit = _normal_vs_slipping_windows(20, 120)
    x_test, y_test = _normal_vs_slipping_windows(21, 120)
    model = LogisticRegression(max_iter=2000, C=10.0).fit(x_fit, y_fit)
    auc = roc_auc_score(y_test, model.predict_proba(x_test)[:, 1])
    assert 0.75 <= auc <= 0.97, auc


@pytest.mark.slow
def test_lstm_reaches_the_issue_target_on_synthetic_slipdata(tmp_path):
    """Issue 5: the paper's LSTM on paper-sized synthetic SlipData, sequence-level split, reaches
    macro-F1 >= 0.8 (0.87 / 0.83 measured for seeds 0 / 1) — and not ~1.0 (the cue is subtle)."""
    import torch

    from harvest.classifiers.train_slip import train_slip

    torch.set_num_threads(1)
    generate("slip", tmp_path / "slip", seed=0)
    result = train_slip(tmp_path / "slip", out=tmp_path / "run", seed=0, log=lambda *_: None)
    assert 0.8 <= result["best_fitness"] <= 0.97, result["metrics"]


def test_slipped_frames_are_not_frozen():
    """After the fruit has gone the relieved walls still move: features are not a constant vector."""
    for k in range(20):
        ep = simulate_episode(np.random.default_rng([14, k]), kind="slipped", length=16)
        gone = episode_features(ep, (80, 60))[ep.states == 2]
        assert len(gone) >= 10
        assert gone[:, 1].std() > 1e-3  # the gripper's share keeps changing


def test_generate_rejects_bad_requests(tmp_path):
    with pytest.raises(HarvestError, match="unknown synthetic"):
        generate("faults", tmp_path / "x", 1, 1)
    with pytest.raises(HarvestError, match="--size"):
        generate("fault", tmp_path / "x", 1, 1, size="big")
    with pytest.raises(HarvestError, match="nothing to generate"):
        generate("fault", tmp_path / "x", 0, 0)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("x")
    with pytest.raises(HarvestError, match="not empty"):
        generate("grasp", tmp_path / "full", 1, 1, "64")


def test_cli_synth_then_check(tmp_path):
    runner = CliRunner()
    out = tmp_path / "fault"
    result = runner.invoke(app, ["data", "synth", "fault", "--out", str(out), "--train", "2", "--val", "1",
                                 "--size", "96x72", "--seed", "3"])
    assert result.exit_code == 0, result.output
    assert "strawberry" in result.output and len(list(out.rglob("*.jpg"))) == 3
    checked = runner.invoke(app, ["data", "check", str(out), "--strict"])
    assert checked.exit_code == 0, checked.output
    bad = runner.invoke(app, ["data", "synth", "nope", "--out", str(tmp_path / "n")])
    assert bad.exit_code == 2 and "error:" in bad.output
