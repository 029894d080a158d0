"""Geometric and colour transforms for SRR-Net training; pure numpy + OpenCV.

Every transform takes and returns a :class:`Sample` (image RGB uint8, polygons in pixels) and keeps
polygons, boxes, classes and ripeness aligned: polygons are moved exactly (vertex by vertex), then
clipped to the image; an instance whose visible polygon vanishes (fewer than 3 vertices or less
than ``min_area`` px²) is dropped together with its class and ripeness; boxes are always recomputed
as the tight box of the clipped polygon. Randomness comes only from the numpy ``Generator`` passed
in, so a seed fixes the result.

Pixel convention: pixel (i, j) covers [j, j+1) × [i, i+1); a horizontal flip maps x → W − x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from harvest.datasets.sample import Sample

PAD_VALUE = 114  # grey border, the YOLO convention (neither fruit red nor leaf green)

# Defaults of the ``augment:`` block of configs/srrnet.yaml (the YAML carries the reasons).
AUGMENT_DEFAULTS: dict[str, float] = {
    "mosaic": 1.0,      # probability of a 4-image mosaic
    "degrees": 0.0,     # max rotation, degrees
    "translate": 0.1,   # max shift, fraction of the output size
    "scale": 0.5,       # scale gain range 1 ± scale
    "shear": 0.0,       # max shear, degrees
    "fliplr": 0.5,      # probability of a horizontal flip
    "flipud": 0.0,      # probability of a vertical flip
    "hsv_h": 0.0,       # hue jitter, fraction of the hue circle: OFF, ripeness is read from colour
    "hsv_s": 0.7,       # saturation gain range 1 ± hsv_s
    "hsv_v": 0.4,       # brightness gain range 1 ± hsv_v
    "min_area": 8.0,    # px²; smaller visible remnants are dropped
}


# ------------------------------------------------------------------------------------ geometry
def polygon_area(poly: np.ndarray) -> float:
    """Shoelace area of a (K, 2) polygon, px² (absolute)."""
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0].astype(np.float64), poly[:, 1].astype(np.float64)
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)


def clip_polygon(poly: np.ndarray, width: float, height: float) -> np.ndarray:
    """Clip a (K, 2) polygon (convex or not) to [0, width] × [0, height] (Sutherland–Hodgman).

    Returns:
        (M, 2) float32, possibly with M < 3 when nothing is left.
    """
    pts = np.asarray(poly, np.float64).reshape(-1, 2)
    if len(pts) and pts.min() >= 0 and pts[:, 0].max() <= width and pts[:, 1].max() <= height:
        return pts.astype(np.float32)  # the common case: nothing to clip
    # each clipping edge: (axis, bound, sign) keeps points with sign * (p[axis] - bound) >= 0
    for axis, bound, sign in ((0, 0.0, 1.0), (0, float(width), -1.0), (1, 0.0, 1.0), (1, float(height), -1.0)):
        if len(pts) == 0:
            break
        prev = np.roll(pts, 1, axis=0)
        cur_in = sign * (pts[:, axis] - bound) >= 0
        prev_in = sign * (prev[:, axis] - bound) >= 0
        cross = cur_in != prev_in
        denom = np.where(cross, pts[:, axis] - prev[:, axis], 1.0)
        t = (bound - prev[:, axis]) / denom
        inter = prev + t[:, None] * (pts - prev)
        inter[:, axis] = bound
        # per input vertex, in order: the crossing point (if the edge crosses), then the vertex (if inside)
        both = np.stack([inter, pts], axis=1).reshape(-1, 2)
        keep = np.stack([cross, cur_in], axis=1).reshape(-1)
        pts = both[keep]
    return pts.astype(np.float32).reshape(-1, 2)


def tight_boxes(polygons: list[np.ndarray]) -> np.ndarray:
    """(N, 4) float32 xyxy: the tight box of each (K, 2) polygon."""
    if not polygons:
        return np.zeros((0, 4), np.float32)
    return np.stack([np.concatenate([p.min(0), p.max(0)]) for p in polygons]).astype(np.float32)


def with_polygons(sample: Sample, image: np.ndarray, polygons: list[np.ndarray],
                  min_area: float = 0.0) -> Sample:
    """A new Sample with ``image`` and the moved ``polygons`` (one per instance of ``sample``):
    clipped to the image, vanished instances dropped with their class and ripeness, boxes recomputed."""
    h, w = image.shape[:2]
    keep, kept = [], []
    for i, poly in enumerate(polygons):
        clipped = clip_polygon(poly, w, h)
        if len(clipped) >= 3 and polygon_area(clipped) > max(min_area, 1e-6):
            keep.append(i)
            kept.append(clipped)
    idx = np.asarray(keep, np.int64)
    return Sample(image=image, polygons=kept, boxes=tight_boxes(kept),
                  classes=sample.classes[idx] if len(idx) else np.zeros(0, np.int64),
                  ripeness=sample.ripeness[idx] if len(idx) else np.zeros(0, np.float32),
                  path=sample.path)


# ------------------------------------------------------------------------------------ letterbox
@dataclass(frozen=True)
class LetterboxParams:
    """How an image was letterboxed: ``x' = x * scale[0] + pad[0]``, ``y' = y * scale[1] + pad[1]``.

    Attributes:
        scale: (sx, sy) resized / original size per axis (equal up to the rounding of the new size).
        pad: (left, top) border in pixels of the output.
        orig_size: (H, W) of the original image.
        size: (H, W) of the output.
    """

    scale: tuple[float, float]
    pad: tuple[int, int]
    orig_size: tuple[int, int]
    size: tuple[int, int]


def letterbox_params(orig_size: tuple[int, int], size: int | tuple[int, int]) -> LetterboxParams:
    """Fit (H, W) ``orig_size`` into ``size`` (S or (H, W)) keeping the aspect ratio, border centred."""
    out_h, out_w = (size, size) if isinstance(size, int) else size
    h, w = orig_size
    r = min(out_w / w, out_h / h)
    new_w, new_h = max(1, round(w * r)), max(1, round(h * r))
    return LetterboxParams((new_w / w, new_h / h), ((out_w - new_w) // 2, (out_h - new_h) // 2), (h, w),
                           (out_h, out_w))


def letterbox(sample: Sample, size: int | tuple[int, int]) -> tuple[Sample, LetterboxParams]:
    """Resize keeping the aspect ratio and pad to ``size`` with grey; returns the new Sample and params."""
    params = letterbox_params(sample.image.shape[:2], size)
    out_h, out_w = params.size
    new_w = round(sample.image.shape[1] * params.scale[0])
    new_h = round(sample.image.shape[0] * params.scale[1])
    interp = cv2.INTER_AREA if params.scale[0] < 1 else cv2.INTER_LINEAR
    resized = cv2.resize(sample.image, (new_w, new_h), interpolation=interp)
    canvas = np.full((out_h, out_w, 3), PAD_VALUE, np.uint8)
    left, top = params.pad
    canvas[top:top + new_h, left:left + new_w] = resized
    polys = [letterbox_points(p, params) for p in sample.polygons]
    return with_polygons(sample, canvas, polys), params


def letterbox_points(points: np.ndarray, params: LetterboxParams) -> np.ndarray:
    """(K, 2) original pixels → letterboxed pixels."""
    scale = np.asarray(params.scale, np.float64)
    return (np.asarray(points, np.float64) * scale + np.asarray(params.pad, np.float64)).astype(np.float32)


def unletterbox_points(points: np.ndarray, params: LetterboxParams) -> np.ndarray:
    """(K, 2) letterboxed pixels → original pixels (exact inverse of :func:`letterbox_points`)."""
    scale = np.asarray(params.scale, np.float64)
    return ((np.asarray(points, np.float64) - np.asarray(params.pad, np.float64)) / scale).astype(np.float32)


def unletterbox_boxes(boxes: np.ndarray, params: LetterboxParams) -> np.ndarray:
    """(N, 4) xyxy letterboxed pixels → original pixels."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    return unletterbox_points(boxes.reshape(-1, 2), params).reshape(-1, 4)


# ------------------------------------------------------------------------------------ flips
def flip_lr(sample: Sample) -> Sample:
    """Mirror left ↔ right."""
    w = sample.image.shape[1]
    polys = [np.stack([w - p[:, 0], p[:, 1]], 1) for p in sample.polygons]
    return with_polygons(sample, np.ascontiguousarray(sample.image[:, ::-1]), polys)


def flip_ud(sample: Sample) -> Sample:
    """Mirror top ↔ bottom."""
    h = sample.image.shape[0]
    polys = [np.stack([p[:, 0], h - p[:, 1]], 1) for p in sample.polygons]
    return with_polygons(sample, np.ascontiguousarray(sample.image[::-1]), polys)


# ------------------------------------------------------------------------------------ affine
def random_affine(sample: Sample, size: int, rng: np.random.Generator, degrees: float = 0.0,
                  translate: float = 0.1, scale: float = 0.5, shear: float = 0.0,
                  min_area: float = 8.0) -> Sample:
    """Rotate/scale/shear about the input's centre, place it at the output's centre, shift, crop to
    ``size`` × ``size``. Applied to the 2S × 2S mosaic at scale 1 this is its central S × S crop."""
    h, w = sample.image.shape[:2]
    centre = np.array([[1, 0, -w / 2], [0, 1, -h / 2], [0, 0, 1]], np.float64)
    angle = math.radians(rng.uniform(-degrees, degrees))
    gain = rng.uniform(1 - scale, 1 + scale)
    rot = np.array([[math.cos(angle) * gain, -math.sin(angle) * gain, 0],
                    [math.sin(angle) * gain, math.cos(angle) * gain, 0], [0, 0, 1]], np.float64)
    sx = math.tan(math.radians(rng.uniform(-shear, shear)))
    sy = math.tan(math.radians(rng.uniform(-shear, shear)))
    shear_m = np.array([[1, sx, 0], [sy, 1, 0], [0, 0, 1]], np.float64)
    tx = size / 2 + rng.uniform(-translate, translate) * size
    ty = size / 2 + rng.uniform(-translate, translate) * size
    move = np.array([[1, 0, tx], [0, 1, ty], [0, 0, 1]], np.float64)
    m = move @ shear_m @ rot @ centre
    image = cv2.warpAffine(sample.image, m[:2], (size, size), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=(PAD_VALUE,) * 3)
    polys = [(np.c_[p.astype(np.float64), np.ones(len(p))] @ m[:2].T) for p in sample.polygons]
    return with_polygons(sample, image, polys, min_area)


# ------------------------------------------------------------------------------------ mosaic
def mosaic(samples: list[Sample], size: int, rng: np.random.Generator) -> Sample:
    """Four images, each resized to long side ``size``, around a random centre of a 2S × 2S canvas.

    Image 0 fills the top-left quadrant up to the centre, 1 top-right, 2 bottom-left, 3 bottom-right.
    Returns a 2S × 2S Sample (follow with :func:`random_affine` to get S × S).
    """
    if len(samples) != 4:
        raise ValueError("mosaic needs exactly 4 samples")
    s2 = 2 * size
    xc = int(rng.uniform(0.5 * size, 1.5 * size))
    yc = int(rng.uniform(0.5 * size, 1.5 * size))
    canvas = np.full((s2, s2, 3), PAD_VALUE, np.uint8)
    polys, classes, ripeness = [], [], []
    for k, s in enumerate(samples):
        h0, w0 = s.image.shape[:2]
        r = size / max(h0, w0)
        w, h = max(1, round(w0 * r)), max(1, round(h0 * r))
        img = cv2.resize(s.image, (w, h), interpolation=cv2.INTER_AREA if r < 1 else cv2.INTER_LINEAR)
        x0 = xc - w if k in (0, 2) else xc  # top-left corner of the placed image on the canvas
        y0 = yc - h if k in (0, 1) else yc
        cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x0 + w, s2), min(y0 + h, s2)
        canvas[cy0:cy1, cx0:cx1] = img[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
        sx, sy = w / w0, h / h0
        for p in s.polygons:
            # clip to the part of the image actually pasted, so nothing leaks into a neighbour
            q = p.astype(np.float64) * (sx, sy) + (x0, y0)
            q = clip_polygon(q - (cx0, cy0), cx1 - cx0, cy1 - cy0).astype(np.float64) + (cx0, cy0)
            polys.append(q)
        classes.append(s.classes)
        ripeness.append(s.ripeness)
    merged = Sample(image=canvas, classes=np.concatenate(classes).astype(np.int64),
                    ripeness=np.concatenate(ripeness).astype(np.float32), path="")
    return with_polygons(merged, canvas, polys)


# ------------------------------------------------------------------------------------ colour
def hsv_jitter(sample: Sample, rng: np.random.Generator, hue: float = 0.0, saturation: float = 0.7,
               value: float = 0.4) -> Sample:
    """Random hue shift (± ``hue`` of the circle) and saturation / brightness gains (1 ± gain).

    Hue is off by default: ripeness is regressed from colour, and a hue shift turns a red fruit
    orange, i.e. changes its label. Geometry is untouched.
    """
    if hue == 0 and saturation == 0 and value == 0:
        return sample
    shift = rng.uniform(-hue, hue) * 180.0
    gains = 1.0 + rng.uniform(-1, 1, 2) * np.array([saturation, value])
    hsv = cv2.cvtColor(sample.image, cv2.COLOR_RGB2HSV)
    lut = np.arange(256, dtype=np.float64)
    lut_h = np.mod(np.round(lut + shift), 180).astype(np.uint8)
    lut_s = np.clip(np.round(lut * gains[0]), 0, 255).astype(np.uint8)
    lut_v = np.clip(np.round(lut * gains[1]), 0, 255).astype(np.uint8)
    hsv = cv2.merge((cv2.LUT(hsv[..., 0], lut_h), cv2.LUT(hsv[..., 1], lut_s), cv2.LUT(hsv[..., 2], lut_v)))
    image = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    return Sample(image=image, polygons=sample.polygons, boxes=sample.boxes, classes=sample.classes,
                  ripeness=sample.ripeness, path=sample.path)


# ------------------------------------------------------------------------------------ pipeline
def augment(load: Callable[[int], Sample], index: int, num_items: int, size: int,
            cfg: dict, rng: np.random.Generator) -> Sample:
    """The training pipeline: (mosaic of ``index`` and 3 random others | letterbox) → random affine
    → HSV → flips. ``load(i)`` returns the original Sample of item ``i``; ``cfg`` uses the keys of
    ``AUGMENT_DEFAULTS`` (missing keys take the defaults).

    Returns:
        a ``size`` × ``size`` Sample.
    """
    c = {**AUGMENT_DEFAULTS, **cfg}
    if rng.random() < c["mosaic"]:
        others = rng.integers(0, num_items, 3)
        sample = mosaic([load(index)] + [load(int(i)) for i in others], size, rng)
    else:
        sample, _ = letterbox(load(index), size)
    sample = random_affine(sample, size, rng, c["degrees"], c["translate"], c["scale"], c["shear"],
                           c["min_area"])
    sample = hsv_jitter(sample, rng, c["hsv_h"], c["hsv_s"], c["hsv_v"])
    if rng.random() < c["fliplr"]:
        sample = flip_lr(sample)
    if rng.random() < c["flipud"]:
        sample = flip_ud(sample)
    return sample
