"""The RGB-D camera model: intrinsics, lens distortion, depth units and the hand–eye transform (SPEC §3.1).

``camera.yaml`` (every key has a unit; see :data:`KEYS` for the reasons)::

    fx: 386.0                 # px, focal length along x
    fy: 386.0                 # px, focal length along y
    cx: 320.0                 # px, principal point x (column)
    cy: 240.0                 # px, principal point y (row)
    distortion: [0, 0, 0, 0, 0]   # optional Brown–Conrady k1 k2 p1 p2 k3 (OpenCV order); absent = none
    depth_scale_mm: 1.0       # mm per unit of the 16-bit depth PNG (RealSense default: 1 unit = 1 mm)
    T_arm_camera:             # 4x4 row-major, maps camera-frame points (mm) to the arm frame (mm)
      - [1, 0, 0, 0]
      - [0, 0, 1, 100]
      - [0, -1, 0, 800]
      - [0, 0, 0, 1]

Camera frame: x right, y down, z along the optical axis (OpenCV/RealSense). Arm frame: whatever
the hand–eye calibration gives; the compensation (SPEC §3) uses its x and y and ignores z (up).
Loading validates everything: an unknown key, a wrong shape, a non-positive focal length or a
rotation that is not rigid (``R·Rᵀ ≠ I`` or ``det R ≠ 1`` within 1e-3) is a ``HarvestError`` naming
the key. numpy + OpenCV only (torch-free, like all of ``harvest.runtime``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from harvest.errors import HarvestError

# key → (required, unit and reason): the schema and the documentation in one place
KEYS = {
    "fx": (True, "px; focal length along x (from the camera's factory intrinsics or a calibration)"),
    "fy": (True, "px; focal length along y"),
    "cx": (True, "px; principal point column"),
    "cy": (True, "px; principal point row"),
    "distortion": (False, "Brown–Conrady [k1, k2, p1, p2, k3] (OpenCV order); the pixel is undistorted "
                          "before deprojection; absent = a distortion-free (rectified) image"),
    "depth_scale_mm": (True, "mm per depth-PNG unit; a 16-bit PNG of RealSense z16 at 1 mm/unit is 1.0"),
    "T_arm_camera": (True, "4x4 row-major, camera → arm frame, mm (hand–eye calibration)"),
}
RIGID_TOLERANCE = 1e-3  # R·Rᵀ = I and det R = 1 within this (a calibration written with 4-6 decimals passes)


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics (px), optional distortion, depth scale (mm/unit) and ``T_arm_camera`` (mm)."""

    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale_mm: float
    T_arm_camera: np.ndarray  # (4, 4) float64
    distortion: Optional[np.ndarray] = None  # (5,) float64 or None

    def undistort(self, u: float, v: float) -> tuple[float, float]:
        """The ideal (distortion-free) pixel of observed pixel ``(u, v)``; identity without distortion."""
        if self.distortion is None or not np.any(self.distortion):
            return float(u), float(v)
        import cv2

        k = np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], np.float64)
        pts = np.array([[[u, v]]], np.float64)
        out = cv2.undistortPoints(pts, k, self.distortion, P=k)
        return float(out[0, 0, 0]), float(out[0, 0, 1])

    def deproject(self, u: float, v: float, z_mm: float) -> np.ndarray:
        """Camera-frame point (mm) of pixel ``(u, v)`` at depth ``z_mm`` (along the optical axis)."""
        iu, iv = self.undistort(u, v)
        return np.array([(iu - self.cx) * z_mm / self.fx, (iv - self.cy) * z_mm / self.fy, z_mm], np.float64)

    def project(self, point_camera: Sequence[float]) -> tuple[float, float]:
        """Pixel of a camera-frame point (mm), without distortion (for drawing and synthesis)."""
        x, y, z = (float(c) for c in point_camera)
        return self.fx * x / z + self.cx, self.fy * y / z + self.cy

    def to_arm(self, point_camera: Sequence[float]) -> np.ndarray:
        """Arm-frame point (mm) of a camera-frame point (mm): ``T_arm_camera · [x, y, z, 1]``."""
        p = np.append(np.asarray(point_camera, np.float64), 1.0)
        return (self.T_arm_camera @ p)[:3]

    def to_dict(self) -> dict:
        out = {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
               "depth_scale_mm": self.depth_scale_mm,
               "T_arm_camera": [[float(v) for v in row] for row in self.T_arm_camera]}
        if self.distortion is not None:
            out["distortion"] = [float(v) for v in self.distortion]
        return out


def _number(raw: dict, key: str, where, positive: bool = False) -> float:
    value = raw[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise HarvestError(f"{key}: expected a number ({KEYS[key][1]}), got {value!r}", where)
    if positive and value <= 0:
        raise HarvestError(f"{key}: must be > 0 ({KEYS[key][1]}), got {value!r}", where)
    return float(value)


def _matrix(value, key: str, shape: tuple, where) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != shape or not np.all(np.isfinite(arr)):
        got = "non-numeric" if arr is None else f"shape {arr.shape}"
        raise HarvestError(f"{key}: expected {' x '.join(map(str, shape))} finite numbers ({KEYS[key][1]}), "
                           f"got {got}", where)
    return arr


def camera_from_dict(raw, where: str | Path | None = None) -> Camera:
    """Validate a camera mapping (as read from ``camera.yaml``) and build the :class:`Camera`.

    Raises:
        HarvestError: naming the key: unknown, missing, not a number, non-positive focal length
            or depth scale, wrong shape, non-rigid rotation or a last row other than [0, 0, 0, 1].
    """
    if not isinstance(raw, dict):
        raise HarvestError(f"a camera file must be a mapping with keys {', '.join(KEYS)}", where)
    unknown = [k for k in raw if k not in KEYS]
    if unknown:
        raise HarvestError(f"unknown key '{unknown[0]}'; valid keys: {', '.join(KEYS)}", where)
    missing = [k for k, (required, _) in KEYS.items() if required and k not in raw]
    if missing:
        raise HarvestError(f"{missing[0]}: missing ({KEYS[missing[0]][1]})", where)
    fx, fy = _number(raw, "fx", where, True), _number(raw, "fy", where, True)
    cx, cy = _number(raw, "cx", where), _number(raw, "cy", where)
    scale = _number(raw, "depth_scale_mm", where, True)
    distortion = None
    if raw.get("distortion") is not None:
        distortion = _matrix(raw["distortion"], "distortion", (5,), where)
    t = _matrix(raw["T_arm_camera"], "T_arm_camera", (4, 4), where)
    if not np.allclose(t[3], [0, 0, 0, 1], atol=1e-9):
        raise HarvestError(f"T_arm_camera: the last row must be [0, 0, 0, 1], got {t[3].tolist()}", where)
    r = t[:3, :3]
    orth = float(np.abs(r @ r.T - np.eye(3)).max())
    det = float(np.linalg.det(r))
    if orth > RIGID_TOLERANCE or abs(det - 1.0) > RIGID_TOLERANCE:
        raise HarvestError(f"T_arm_camera: the rotation is not rigid (max |R·Rt - I| = {orth:.2g}, det R = "
                           f"{det:.4g}; need a rotation with det +1 within {RIGID_TOLERANCE:g}); "
                           "re-export the hand-eye calibration", where)
    return Camera(fx, fy, cx, cy, scale, t, distortion)


def load_camera(path: str | Path) -> Camera:
    """Read and validate ``camera.yaml`` (``yaml.safe_load``)."""
    import yaml

    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise HarvestError("camera file not found; give --camera CAMERA.yaml (keys: "
                           f"{', '.join(KEYS)})", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise HarvestError(f"cannot read the camera file ({exc})", path) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise HarvestError(f"not valid YAML ({getattr(exc, 'problem', exc)}); fix the syntax", path,
                           mark.line + 1 if mark is not None else None) from None
    return camera_from_dict(raw, path)


def camera_yaml(camera: Camera) -> str:
    """``camera.yaml`` text for ``camera`` with a comment per key (unit and reason)."""
    data = camera.to_dict()
    lines = ["# RGB-D camera model for 'harvest locate' (harvest/runtime/camera.py)"]
    for key in KEYS:
        if key not in data:
            continue
        lines.append(f"# {key}: {KEYS[key][1]}")
        value = data[key]
        if key == "T_arm_camera":
            lines.append(f"{key}:")
            lines += [f"  - [{', '.join(repr(float(v)) for v in row)}]" for row in value]
        elif isinstance(value, list):
            lines.append(f"{key}: [{', '.join(repr(float(v)) for v in value)}]")
        else:
            lines.append(f"{key}: {value!r}")
    return "\n".join(lines) + "\n"
