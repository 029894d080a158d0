"""Tiny YOLO-seg datasets drawn with OpenCV (a few 96 × 64 images), built per test in tmp_path."""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np
import pytest

NAMES = ["strawberry", "hand"]


def draw_image(path: Path, polygons_px: list[np.ndarray], size=(64, 96), seed=0) -> None:
    """Write a (H, W) = ``size`` image with each polygon filled in a different colour (BGR on disk)."""
    rng = np.random.default_rng(seed)
    img = np.full((*size, 3), 40, np.uint8)
    for poly in polygons_px:
        colour = tuple(int(c) for c in rng.integers(60, 255, 3))
        cv2.fillPoly(img, [np.round(poly).astype(np.int32).reshape(-1, 1, 2)], colour)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(path.suffix, img)
    assert ok
    path.write_bytes(buf.tobytes())


def row(cls: int, polygon_px: np.ndarray, size=(64, 96), ripeness: float | None = None) -> str:
    h, w = size
    coords = (polygon_px / np.array([w, h])).reshape(-1)
    values = [str(cls)] + ([f"{ripeness:g}"] if ripeness is not None else []) + [f"{v:.6f}" for v in coords]
    return " ".join(values)


def make_dataset(root: Path, n_train: int = 3, n_val: int = 2, fmt: str = ".png") -> Path:
    """A dataset with a strawberry (with ripeness) and a hand (placeholder 2) per image, plus one
    background image (no label file) in train. Returns the data YAML."""
    root.mkdir(parents=True, exist_ok=True)
    for split, n in (("train", n_train), ("val", n_val)):
        for i in range(n):
            berry = np.array([[10 + i, 10], [40 + i, 12], [35, 40], [12, 38]], np.float64)
            hand = np.array([[60, 20], [90, 20], [90, 60], [60, 60]], np.float64)
            stem = f"{split}_{i}"
            draw_image(root / "images" / split / f"{stem}{fmt}", [berry, hand], seed=i)
            label = root / "labels" / split / f"{stem}.txt"
            label.parent.mkdir(parents=True, exist_ok=True)
            label.write_text(row(0, berry, ripeness=0.2 + 0.1 * i) + "\n" + row(1, hand, ripeness=2) + "\n")
    draw_image(root / "images" / "train" / f"background{fmt}", [], seed=9)
    (root / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\nnames:\n  0: strawberry\n  1: hand\n")
    return root / "data.yaml"


def tree_hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def dataset(tmp_path) -> Path:
    return make_dataset(tmp_path / "ds")


@pytest.fixture(autouse=True)
def _private_cache_dir(tmp_path, monkeypatch):
    # the user-cache fallback must never touch the real home directory in tests
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg-cache"))
