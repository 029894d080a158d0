"""The one record that flows from files to models."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Sample:
    """One labelled image of FaultData / SnapData (or a plain ultralytics YOLO-seg dataset).

    Attributes:
        image: (H, W, 3) uint8, RGB.
        polygons: one (K_i, 2) float32 array per instance, vertices in pixels (x, y).
        boxes: (N, 4) float32, xyxy in pixels, the tight box of each polygon.
        classes: (N,) int64 class ids into the dataset's ``names``.
        ripeness: (N,) float32 in [0, 1.1]; NaN where unknown (plain YOLO-seg rows, ``hand``).
        path: the image file it came from ('' for synthetic mosaics).
    """

    image: np.ndarray
    polygons: list[np.ndarray] = field(default_factory=list)
    boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), np.float32))
    classes: np.ndarray = field(default_factory=lambda: np.zeros((0,), np.int64))
    ripeness: np.ndarray = field(default_factory=lambda: np.zeros((0,), np.float32))
    path: str = ""

    def __len__(self) -> int:
        return int(self.classes.shape[0])
