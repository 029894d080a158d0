"""The 3-D point of one instance from its mask and the aligned depth image (SPEC §3.1 Decision).

Rule: the centroid pixel of the instance mask (``(u, v)`` = mean column, mean row of its pixels)
is deprojected with the pinhole model at the **median valid depth** inside the mask eroded once
(3×3; 0 in the depth image = no measurement). Erosion drops the mask's edge pixels, where an RGB-D
camera mixes the object's depth with the background's (flying pixels) or reports holes; when the
eroded mask is empty (a thin or tiny instance) the whole mask is used. No valid depth at all →
``None``: no point, no signal (the controller goes on uncompensated after its 1.0 s window).
``use="box"`` takes the box centre as the pixel instead (depth still from the mask, or from the
box when there is no mask).

Depth images: 16-bit, single channel, the frame's size (aligned to the colour image), in units of
``camera.depth_scale_mm``. Anything else (8-bit, 3 channels, another size) is a ``HarvestError``
naming the file: such a file is not an aligned depth image and no frame of it can be trusted. An
all-zero depth image is legitimate (the sensor saw nothing in range): every instance of that frame
has no point.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from harvest.errors import HarvestError
from harvest.runtime.camera import Camera

POINT_FROM = ("centroid", "box")


@dataclass(frozen=True)
class InstancePoint:
    """Where an instance is: its pixel ``(u, v)``, depth (mm) and point in camera and arm frame (mm)."""

    pixel: tuple[float, float]
    depth_mm: float
    camera_mm: np.ndarray  # (3,)
    arm_mm: np.ndarray  # (3,)


def check_depth(depth: np.ndarray, frame_size: tuple[int, int], where) -> np.ndarray:
    """Validate a decoded depth image against its frame's ``(H, W)``; returns it as (H, W) uint16.

    Raises:
        HarvestError: naming ``where`` when the image is not 16-bit single-channel or not the frame's size.
    """
    if depth is None:
        raise HarvestError("cannot decode the depth image; write it as a 16-bit single-channel PNG", where)
    if depth.dtype != np.uint16:
        raise HarvestError(f"depth image is {depth.dtype} ({depth.dtype.itemsize * 8}-bit), not 16-bit: an 8-bit "
                           "or colourised depth has lost its millimetres; save the raw z16 depth as a 16-bit PNG",
                           where)
    if depth.ndim != 2:
        raise HarvestError(f"depth image has {depth.shape[2] if depth.ndim == 3 else '?'} channels, not 1; "
                           "save the raw z16 depth as a single-channel 16-bit PNG", where)
    if tuple(depth.shape) != tuple(frame_size):
        h, w = frame_size
        raise HarvestError(f"depth image is {depth.shape[1]}x{depth.shape[0]} but its frame is {w}x{h}; align the "
                           "depth to the colour image (RealSense rs.align to color) before saving", where)
    return depth


def read_depth(path: str | Path, frame_size: tuple[int, int]) -> np.ndarray:
    """Read and validate a 16-bit depth PNG (see :func:`check_depth`); returns (H, W) uint16."""
    import cv2

    path = Path(path)
    data = np.fromfile(str(path), np.uint8) if path.is_file() else None
    if data is None:
        raise HarvestError("depth file not found", path)
    depth = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    return check_depth(depth, frame_size, path)


def median_depth(mask: np.ndarray, depth: np.ndarray) -> Optional[float]:
    """Median of the non-zero depth units inside ``mask`` eroded once (3×3), else inside ``mask``;
    ``None`` when there is no valid depth. ``mask``: (H, W) bool; ``depth``: (H, W) uint16."""
    import cv2

    eroded = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=1).astype(bool)
    region = eroded if eroded.any() else mask
    values = depth[region]
    values = values[values > 0]
    if values.size == 0:
        return None
    return float(np.median(values))


def instance_point(camera: Camera, depth: np.ndarray, mask: Optional[np.ndarray] = None,
                   box: Optional[Sequence[float]] = None, use: str = "centroid") -> Optional[InstancePoint]:
    """The point of one instance (module docstring), or ``None`` when it has no valid depth.

    Args:
        camera: intrinsics, depth scale, hand–eye transform.
        depth: (H, W) uint16 aligned depth (checked by :func:`check_depth`).
        mask: (H, W) bool instance mask (None for a box-only detector).
        box: (4,) xyxy pixels; needed for ``use="box"`` or without a mask.
        use: ``centroid`` (mask centroid; SPEC Decision) or ``box`` (box centre).
    """
    if use not in POINT_FROM:
        raise ValueError(f"use must be one of {POINT_FROM}, got {use!r}")
    h, w = depth.shape
    if mask is None:
        if box is None:
            raise ValueError("an instance needs a mask or a box")
        x1, y1, x2, y2 = (float(v) for v in box)
        mask = np.zeros((h, w), bool)
        mask[max(int(np.floor(y1)), 0):max(int(np.ceil(y2)), 0), max(int(np.floor(x1)), 0):max(int(np.ceil(x2)), 0)] = True
    if not mask.any():
        return None
    if use == "box":
        if box is None:
            raise ValueError("use='box' needs the box")
        x1, y1, x2, y2 = (float(v) for v in box)
        u, v = (x1 + x2) / 2 - 0.5, (y1 + y2) / 2 - 0.5  # box edges are pixel corners; pixel centres are integers
    else:
        rows, cols = np.nonzero(mask)
        u, v = float(cols.mean()), float(rows.mean())
    units = median_depth(mask, depth)
    if units is None:
        return None
    z = units * camera.depth_scale_mm
    cam = camera.deproject(u, v, z)
    return InstancePoint((u, v), z, cam, camera.to_arm(cam))
