"""A Roboflow-shaped YOLO-seg export built in the test (no downloaded data).

Roboflow's "YOLOv8 / YOLO11" export looks like this (names as Roboflow spells them, plain
``<cls> <polygon>`` rows without ripeness, stems ``<source>_jpg.rf.<hash>``)::

    data.yaml       train: ../train/images  val: ../valid/images  test: ../test/images  nc: 2  names: [...]
    train/images/berry0_jpg.rf.<hash>.jpg   train/labels/berry0_jpg.rf.<hash>.txt
    valid/images/...                        valid/labels/...
    test/images/...                         test/labels/...
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np

ROBOFLOW_YAML = """train: ../train/images
val: ../valid/images
test: ../test/images

nc: 2
names: ['hand', 'strawberry']

roboflow:
  workspace: orchard-lab
  project: strawberry-seg
  version: 3
  license: CC BY 4.0
  url: https://universe.roboflow.com/orchard-lab/strawberry-seg/dataset/3
"""


def rf_stem(source: str, index: int) -> str:
    return f"{source}_jpg.rf.{hashlib.md5(f'{source}{index}'.encode()).hexdigest()}"


def berry_polygon(i: int, size: int = 64) -> np.ndarray:
    """An 8-point polygon (pixels) of a berry; moves with ``i``."""
    angles = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    cx, cy, r = 20 + 3 * (i % 5), 24 + 2 * (i % 3), 10
    return np.stack([cx + r * np.cos(angles), cy + r * np.sin(angles)], 1)


def hand_polygon(size: int = 64) -> np.ndarray:
    return np.array([[40, 36], [60, 36], [60, 62], [40, 62]], np.float64)


def write_image(path: Path, polygons: list[np.ndarray], size: int = 64, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    img = np.full((size, size, 3), 30, np.uint8) + rng.integers(0, 20, (size, size, 3), dtype=np.uint8)
    for k, poly in enumerate(polygons):
        colour = (40, 40, 220) if k == 0 else (200, 120, 40)
        cv2.fillPoly(img, [np.round(poly).astype(np.int32).reshape(-1, 1, 2)], colour)
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), img)


def yolo_row(cls: int, polygon: np.ndarray, size: int = 64, ripeness: float | None = None) -> str:
    values = [str(cls)] + ([f"{ripeness:g}"] if ripeness is not None else [])
    return " ".join(values + [f"{v:.6f}" for v in (polygon / size).reshape(-1)])


def make_roboflow_export(root: Path, counts=(("train", 4), ("valid", 2), ("test", 1)), size: int = 64) -> Path:
    """Write a Roboflow-shaped YOLO-seg export under ``root``; returns ``root``.

    Class ids follow Roboflow's alphabetical names: 0 hand, 1 strawberry. Every image holds one
    strawberry and one hand.
    """
    for split, n in counts:
        for i in range(n):
            stem = rf_stem(f"{split}{i}", i)
            berry, hand = berry_polygon(i, size), hand_polygon(size)
            write_image(root / split / "images" / f"{stem}.jpg", [berry, hand], size, seed=i)
            label = root / split / "labels" / f"{stem}.txt"
            label.parent.mkdir(parents=True, exist_ok=True)
            label.write_text(yolo_row(1, berry, size) + "\n" + yolo_row(0, hand, size) + "\n")
    (root / "data.yaml").write_text(ROBOFLOW_YAML)
    return root
