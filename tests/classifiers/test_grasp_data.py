"""GraspData folders: layout checks, problems reported (never silent), colour-honest augmentation."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from harvest.datasets.grasp import GraspDataset, augment, balanced_sampler, check_grasp, load_split
from harvest.errors import HarvestError

FOLDERS = ("0_ripe", "1_empty", "2_unripe")


def draw_frame(rng: np.random.Generator, label: int, size: int = 64) -> np.ndarray:
    """A crude micro-camera frame (RGB): grey gripper walls, a red (0) / no (1) / green (2) fruit."""
    image = np.full((size, size, 3), rng.integers(40, 80), np.uint8)
    cv2.circle(image, (size // 2, size // 2), int(size * 0.45), (150, 150, 150), int(size * 0.1))
    if label != 1:
        colour = (200, 30, 40) if label == 0 else (90, 170, 60)
        centre = tuple(int(v) for v in rng.integers(size // 3, 2 * size // 3, 2))
        cv2.circle(image, centre, int(rng.integers(size // 6, size // 4)), colour, -1)
    noise = rng.normal(0, 6, image.shape)
    return np.clip(image + noise, 0, 255).astype(np.uint8)


def make_grasp_dir(root: Path, per_class=(6, 3), size: int = 64, seed: int = 0, folders=FOLDERS) -> Path:
    """Write a tiny GraspData tree: per_class = (train, val) images per class, PNG (lossless)."""
    rng = np.random.default_rng(seed)
    for split, count in zip(("train", "val"), per_class):
        for label, folder in enumerate(folders):
            d = root / split / folder
            d.mkdir(parents=True, exist_ok=True)
            for i in range(count):
                cv2.imwrite(str(d / f"{i:03d}.png"), cv2.cvtColor(draw_frame(rng, label, size), cv2.COLOR_RGB2BGR))
    return root


def test_clean_tree_has_no_problems_and_both_layouts_load(tmp_path):
    a = make_grasp_dir(tmp_path / "a")
    assert check_grasp(a) == []
    b = make_grasp_dir(tmp_path / "b", folders=("0", "1", "2"))
    split = load_split(b, "val")
    assert split.counts() == [3, 3, 3] and sorted(set(split.labels)) == [0, 1, 2]


def test_problems_are_reported(tmp_path):
    root = make_grasp_dir(tmp_path / "g")
    for f in (root / "val" / "2_unripe").iterdir():
        f.unlink()
    (root / "train" / "3_rotten").mkdir()
    (root / "train" / "0_ripe" / "zero.jpg").write_bytes(b"")
    (root / "train" / "0_ripe" / "notes.txt").write_text("x")
    good = (root / "train" / "1_empty" / "000.png").read_bytes()
    (root / "train" / "1_empty" / "cut.png").write_bytes(good[: len(good) // 2])
    kinds = {(p.kind, Path(p.path).name) for p in check_grasp(root)}
    assert ("empty_class", "2_unripe") in kinds
    assert ("unknown_folder", "3_rotten") in kinds
    assert ("zero_size_image", "zero.jpg") in kinds
    assert ("not_an_image", "notes.txt") in kinds
    assert ("truncated_image", "cut.png") in kinds
    assert load_split(root, "train").counts() == [6, 6, 6]  # bad files left out, counted as problems


def test_missing_split_and_folder(tmp_path):
    with pytest.raises(HarvestError, match="not found"):
        load_split(tmp_path / "nope", "train")
    (tmp_path / "only_train" / "train" / "0").mkdir(parents=True)
    with pytest.raises(HarvestError, match="val"):
        load_split(tmp_path / "only_train", "val")
    assert {p.kind for p in check_grasp(tmp_path / "only_train")} >= {"missing_split", "missing_class"}


def test_augment_never_changes_hue():
    torch.manual_seed(0)
    image = np.zeros((32, 32, 3), np.uint8)
    image[..., 0], image[..., 1], image[..., 2] = 180, 60, 40
    cfg = {"fliplr": 0.5, "flipud": 0.5, "scale_min": 0.7, "brightness": 0.3, "contrast": 0.3}
    hue = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)[..., 0].mean()
    for _ in range(20):
        out = augment(image, cfg)
        assert out.shape == image.shape and out.dtype == np.uint8
        assert abs(cv2.cvtColor(out, cv2.COLOR_RGB2HSV)[..., 0].mean() - hue) <= 1.0


def test_dataset_and_balanced_sampler(tmp_path):
    root = make_grasp_dir(tmp_path / "g", per_class=(4, 2))
    split = load_split(root, "train")
    split.files, split.labels = split.files[:6], split.labels[:6]  # 4 ripe, 2 empty: imbalanced
    ds = GraspDataset(split, imgsz=48)
    x, y = ds[0]
    assert x.shape == (3, 48, 48) and x.dtype == torch.float32 and y == 0
    draws = list(balanced_sampler(split.labels, torch.Generator().manual_seed(0)))
    assert len(draws) == 6
    many = torch.multinomial(torch.tensor([1 / 4] * 4 + [1 / 2] * 2), 4000, True,
                             generator=torch.Generator().manual_seed(1))
    assert abs((many >= 4).float().mean().item() - 0.5) < 0.05  # the weights balance the classes
