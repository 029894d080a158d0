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

from harvest.datasets.polygons import mask_to_polygon

# An instance is labelled (and drawn) only if at least this share of its body is visible ...
MIN_VISIBLE_FRACTION = 0.15
# ... and at least this share of the image (0.02 % = 61 px at 640×480), and MIN_VISIBLE_PIXELS.
MIN_VISIBLE_SHARE = 2e-4
MIN_VISIBLE_PIXELS = 24  # below this an instance is a few pixels of colour, not a learnable object
MIN_POLYGON_IOU = 0.9  # the label polygon, filled, must reproduce the visible mask this well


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
    layer: int = -1  # index of its layer in the scene (stable across frames of one scene)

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
    min_px = max(MIN_VISIBLE_PIXELS, MIN_VISIBLE_SHARE * width * height)
    hidden: set[int] = set()  # layer indices of dropped instances
    # Masks only, repeated until stable: drop instances that occlusion leaves mostly hidden or
    # whose visible part no polygon can describe (IoU < MIN_POLYGON_IOU: a few scattered
    # crumbs). Dropping one only uncovers pixels of others, so this ends in a few rounds.
    for _ in range(len(layers) + 1):
        hidden_groups = {layers[i].group for i in hidden if layers[i].group >= 0}
        kept = [(i, l) for i, l in enumerate(layers)
                if (isinstance(l, Patch) and i not in hidden) or (isinstance(l, Polygons) and l.group not in hidden_groups)]
        owner = np.zeros((height, width), np.int16)
        for i, layer in kept:
            if isinstance(layer, Polygons):
                _draw_polygons(layer, owner, None)
                continue
            clip = _clip(layer.x0, layer.y0, *layer.mask.shape, width, height)
            if clip is not None:
                owner[clip[0]][layer.mask[clip[1]]] = i + 1
        counts = np.bincount(owner.ravel(), minlength=len(layers) + 1)
        newly = {i for i, l in kept if isinstance(l, Patch)
                 and (counts[i + 1] < min_px or counts[i + 1] < MIN_VISIBLE_FRACTION * max(int(l.mask.sum()), 1))}
        if newly:
            hidden |= newly
            continue
        instances = []
        for i, layer in kept:
            if not isinstance(layer, Patch):
                continue
            img_sl = _clip(layer.x0, layer.y0, *layer.mask.shape, width, height)[0]
            visible = owner[img_sl] == i + 1
            poly = mask_to_polygon(visible)
            x0, y0 = img_sl[1].start, img_sl[0].start
            if poly is None or _polygon_iou(poly, visible) < MIN_POLYGON_IOU:
                newly.add(i)
                continue
            instances.append(Instance(layer.cls, layer.ripeness, poly + np.array([x0, y0], np.int32), x0, y0, visible,
                                      layer=i))
        if not newly:
            break
        hidden |= newly
    canvas = background.copy()
    for i, layer in kept:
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
    return canvas, instances


def _polygon_iou(polygon: np.ndarray, mask: np.ndarray) -> float:
    """IoU of a polygon (pixel indices in the mask's frame) rasterised by cv2.fillPoly vs the mask."""
    filled = np.zeros(mask.shape, np.uint8)
    cv2.fillPoly(filled, [polygon.reshape(-1, 1, 2)], 1)
    filled = filled.astype(bool)
    return float((filled & mask).sum()) / max(float((filled | mask).sum()), 1.0)
