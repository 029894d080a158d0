"""Layered drawing with occlusion: the z-ordered scene model behind every synthetic label.

A scene is a back-to-front list of layers. Unlabelled layers (leaves, stems, calyces) are
polygons painted in one colour; labelled layers (fruit, gripper) are patches with a body mask
and a lazily computed colour. Drawing paints the image and an ``owner`` map (H, W) int16 of
which labelled instance each pixel shows (0 = none), so each instance's *visible* mask is
``owner == id`` after occlusion. Instances that end up mostly hidden are removed from the
scene before the image is painted, so every fruit pixel in an image belongs to a label.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import cv2
import numpy as np

from harvest.datasets.synth.common import mask_to_polygon

# An instance is labelled (and drawn) only if at least this share of its body is visible ...
MIN_VISIBLE_FRACTION = 0.15
# ... and at least this share of the image (0.02 % = 61 px at 640×480; at least 8 px).
MIN_VISIBLE_SHARE = 2e-4


@dataclass
class Patch:
    """A labelled layer: (h, w) bool mask at image offset (x0, y0) and its colour function."""

    x0: int
    y0: int
    mask: np.ndarray
    colour: Callable[[], np.ndarray]  # () -> (h, w, 3) float32 RGB 0..255
    cls: int
    ripeness: float
    group: int = -1  # unlabelled layers with the same group are dropped with this instance


@dataclass
class Polygons:
    """An unlabelled layer: filled polygons, one RGB colour each."""

    items: list[tuple[np.ndarray, tuple[int, int, int]]]
    group: int = -1
    lines: list[tuple[np.ndarray, tuple[int, int, int], int]] = field(default_factory=list)  # polylines


@dataclass
class Instance:
    """A labelled, visible instance after occlusion.

    Attributes:
        cls: class id.
        ripeness: label value (2 for classes without ripeness).
        polygon: (K, 2) int32 vertices in image pixels (pixel indices).
        x0, y0, mask: the visible mask (h, w) bool placed at image offset (x0, y0).
    """

    cls: int
    ripeness: float
    polygon: np.ndarray
    x0: int
    y0: int
    mask: np.ndarray

    def full_mask(self, width: int, height: int) -> np.ndarray:
        """The visible mask as an (H, W) bool image."""
        out = np.zeros((height, width), bool)
        h, w = self.mask.shape
        out[self.y0:self.y0 + h, self.x0:self.x0 + w] = self.mask
        return out


def _clip(x0: int, y0: int, h: int, w: int, width: int, height: int):
    """Image and patch slices of a patch placed at (x0, y0), or None when fully outside."""
    ix0, iy0, ix1, iy1 = max(x0, 0), max(y0, 0), min(x0 + w, width), min(y0 + h, height)
    if ix0 >= ix1 or iy0 >= iy1:
        return None
    return (slice(iy0, iy1), slice(ix0, ix1)), (slice(iy0 - y0, iy1 - y0), slice(ix0 - x0, ix1 - x0))


def _draw_polygons(layer: Polygons, owner: np.ndarray, canvas: np.ndarray | None) -> None:
    for pts, rgb in layer.items:
        p = [pts.reshape(-1, 1, 2)]
        cv2.fillPoly(owner, p, 0)
        if canvas is not None:
            cv2.fillPoly(canvas, p, rgb)
    for pts, rgb, thickness in layer.lines:
        p = [pts.reshape(-1, 1, 2)]
        cv2.polylines(owner, p, False, 0, thickness)
        if canvas is not None:
            cv2.polylines(canvas, p, False, rgb, thickness)


def render_layers(layers: list, background: np.ndarray) -> tuple[np.ndarray, list[Instance]]:
    """Compose layers back to front onto ``background`` and trace the visible instances.

    Args:
        layers: Patch / Polygons objects, back to front.
        background: (H, W, 3) uint8 RGB, not modified.

    Returns:
        (image, instances): the (H, W, 3) uint8 image and the labelled instances, in layer
        order, each with its visible polygon.
    """
    height, width = background.shape[:2]
    owner = np.zeros((height, width), np.int16)
    patches = [(i, l) for i, l in enumerate(layers) if isinstance(l, Patch)]
    full_area = {}
    # pass 1: masks only, to find the instances occlusion leaves mostly hidden
    for i, layer in enumerate(layers):
        if isinstance(layer, Polygons):
            _draw_polygons(layer, owner, None)
            continue
        clip = _clip(layer.x0, layer.y0, *layer.mask.shape, width, height)
        full_area[i] = int(layer.mask.sum())
        if clip is not None:
            owner[clip[0]][layer.mask[clip[1]]] = i + 1
    counts = np.bincount(owner.ravel(), minlength=len(layers) + 1)
    min_px = max(8, MIN_VISIBLE_SHARE * width * height)
    hidden_groups = set()
    keep = []
    for i, layer in patches:
        visible = int(counts[i + 1])
        if visible < min_px or visible < MIN_VISIBLE_FRACTION * max(full_area[i], 1):
            if layer.group >= 0:
                hidden_groups.add(layer.group)
        else:
            keep.append(i)
    kept_layers = [(i, l) for i, l in enumerate(layers)
                   if (isinstance(l, Patch) and i in keep)
                   or (isinstance(l, Polygons) and l.group not in hidden_groups)]
    # pass 2: paint
    canvas = background.copy()
    owner[:] = 0
    for i, layer in kept_layers:
        if isinstance(layer, Polygons):
            _draw_polygons(layer, owner, canvas)
            continue
        clip = _clip(layer.x0, layer.y0, *layer.mask.shape, width, height)
        if clip is None:
            continue
        img_sl, patch_sl = clip
        m = layer.mask[patch_sl]
        rgb = np.clip(layer.colour()[patch_sl], 0, 255).astype(np.uint8)
        canvas[img_sl][m] = rgb[m]
        owner[img_sl][m] = i + 1
    instances = []
    for i, layer in kept_layers:
        if not isinstance(layer, Patch):
            continue
        clip = _clip(layer.x0, layer.y0, *layer.mask.shape, width, height)
        img_sl = clip[0]
        visible = owner[img_sl] == i + 1
        poly = mask_to_polygon(visible)
        if poly is None:
            continue
        x0, y0 = img_sl[1].start, img_sl[0].start
        instances.append(Instance(layer.cls, layer.ripeness, poly + np.array([x0, y0], np.int32), x0, y0, visible))
    return canvas, instances
