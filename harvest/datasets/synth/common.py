"""Shared pieces of the synthetic generators: seeding, sizes, label tracing, camera effects, writing.

Everything here is deterministic given its inputs: a generator's random stream is derived from
``(seed, kind, split, index)`` only, so the same seed writes byte-identical files in any order
and on any number of processes.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from harvest.errors import HarvestError

KINDS = ("fault", "grasp", "snap", "slip")
SPLITS = ("train", "val")
JPEG_QUALITY = 92  # like a camera driver's default; fixed so files are byte-identical per seed



def image_rng(seed: int, kind: str, split: str, index: int) -> np.random.Generator:
    """The random stream of one image (or one sequence): independent of generation order."""
    return np.random.default_rng([int(seed), KINDS.index(kind), SPLITS.index(split), int(index)])


def parse_size(size, default: tuple[int, int]) -> tuple[int, int]:
    """``None`` | ``S`` | ``"S"`` | ``"WxH"`` | ``(W, H)`` → ``(width, height)`` in pixels.

    ``S`` alone keeps the default aspect ratio (4:3 for 640×480): width S, height S·H/W.
    """
    if size is None:
        return default
    if isinstance(size, (tuple, list)) and len(size) == 2:
        w, h = int(size[0]), int(size[1])
    else:
        text = str(size).strip().lower()
        try:
            if "x" in text:
                w_text, h_text = text.split("x", 1)
                w, h = int(w_text), int(h_text)
            else:
                w = int(text)
                h = int(round(w * default[1] / default[0]))
        except ValueError:
            raise HarvestError(f"--size '{size}' is not a size; give S (e.g. 640) or WxH (e.g. 640x480)") from None
    if w < 32 or h < 32 or w > 4096 or h > 4096:
        raise HarvestError(f"--size {w}x{h} is outside 32..4096 pixels per side; pick e.g. 640x480 or 128x96")
    return w, h


# ---------------------------------------------------------------------------------------------
# labels: visible mask → one polygon (tracing lives in harvest.datasets.polygons, shared with the importers)
# ---------------------------------------------------------------------------------------------

def rasterize_polygon(polygon: np.ndarray, width: int, height: int) -> np.ndarray:
    """(K, 2) pixel-index vertices → (H, W) bool mask, the way labels are read back (cv2.fillPoly)."""
    out = np.zeros((height, width), np.uint8)
    cv2.fillPoly(out, [np.round(polygon).astype(np.int32).reshape(-1, 1, 2)], 1)
    return out.astype(bool)


def label_row(cls: int, ripeness: float, polygon: np.ndarray, width: int, height: int) -> str:
    """One label line ``<cls> <ripeness> x1 y1 ...`` with vertices normalised by the image size.

    Vertices are pixel indices divided by (W, H): multiplying back by (W, H) and filling with
    cv2.fillPoly recovers the traced mask.
    """
    norm = polygon.astype(np.float64) / np.array([width, height], np.float64)
    coords = " ".join(f"{v:.5f}" for v in np.clip(norm, 0.0, 1.0).reshape(-1))
    return f"{cls} {ripeness:.3f} {coords}"


# ---------------------------------------------------------------------------------------------
# camera: lighting, blur, noise, encoding
# ---------------------------------------------------------------------------------------------

# name → (per-channel RGB gain range, exposure range, gamma range, contrast range)
LIGHTING = {
    "day": ((1.00, 0.98, 0.90), (1.00, 1.15), (0.95, 1.05), (1.00, 1.15)),
    "overcast": ((0.94, 0.98, 1.06), (0.80, 0.95), (1.00, 1.15), (0.75, 0.90)),
    "led": ((1.10, 0.82, 1.12), (0.85, 1.05), (0.95, 1.10), (0.90, 1.05)),  # red+blue grow light
    "night": ((0.90, 0.95, 1.10), (0.45, 0.70), (1.10, 1.35), (0.90, 1.10)),
}
LIGHTING_NAMES = tuple(LIGHTING)


@lru_cache(maxsize=8)
def _vignette(width: int, height: int, strength_key: int) -> np.ndarray:
    """(H, W, 3) uint8 radial falloff (255 = none); cached per size and strength bucket (0..10)."""
    strength = strength_key / 10.0
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    r2 = ((xs - width / 2) / (width / 2)) ** 2 + ((ys - height / 2) / (height / 2)) ** 2
    fall = 1.0 - strength * np.clip(r2 / 2.0, 0, 1) ** 0.8
    return np.repeat(np.round(fall * 255).astype(np.uint8)[..., None], 3, axis=2)


@lru_cache(maxsize=4)
def _noise_bank(width: int, height: int) -> np.ndarray:
    """Fixed unit Gaussian noise, (H+32, W+32, 3) float32, sampled once per size (fixed seed)."""
    return np.random.default_rng(20260101).standard_normal((height + 32, width + 32, 3), np.float32)


def apply_camera(image: np.ndarray, rng: np.random.Generator, lighting: str,
                 noise_sigma: tuple[float, float] = (1.5, 7.0), blur_prob: float = 0.35,
                 vignette: float | None = None) -> np.ndarray:
    """Colour cast, contrast, exposure, gamma, vignette, blur and sensor noise of a real camera.

    All on uint8 with OpenCV (a per-channel look-up table for the tone curve), so a 640×480
    frame costs a few milliseconds.

    Args:
        image: (H, W, 3) uint8 RGB, the scene as lit by neutral light.
        lighting: one of LIGHTING_NAMES; its RGB gains shift colour, so ripeness must be read
            relative to the scene, not from absolute hue.
        noise_sigma: range of the noise SD in 8-bit levels (night doubles it: high ISO).
        vignette: falloff strength 0..1 at the corners (None: drawn; strong at night).

    Returns:
        (H, W, 3) uint8 RGB.
    """
    height, width = image.shape[:2]
    gains, exposure, gamma, contrast = LIGHTING[lighting]
    gain = np.array(gains, np.float64) * rng.uniform(0.95, 1.05, 3) * rng.uniform(*exposure)
    c = rng.uniform(*contrast)
    g = rng.uniform(*gamma)
    levels = np.arange(256, dtype=np.float64)[:, None] / 255.0
    curve = np.clip(((levels - 0.5) * c + 0.5) * gain[None, :], 0.0, 1.0) ** g
    img = cv2.LUT(np.ascontiguousarray(image), np.round(curve * 255).astype(np.uint8).reshape(1, 256, 3))
    if vignette is None:
        vignette = 0.75 if lighting == "night" else rng.uniform(0.0, 0.35)
    key = int(round(np.clip(vignette, 0, 1) * 10))
    if key:
        img = cv2.multiply(img, _vignette(width, height, key), scale=1.0 / 255.0)
    if rng.random() < blur_prob:
        if rng.random() < 0.5:  # defocus
            k = 2 * int(rng.integers(1, 3)) + 1
            img = cv2.GaussianBlur(img, (k, k), 0)
        else:  # motion of the arm during exposure
            length = int(rng.integers(3, max(4, width // 64)))
            kernel = np.zeros((length, length), np.float32)
            kernel[length // 2, :] = 1.0 / length
            rot = cv2.getRotationMatrix2D((length / 2 - 0.5, length / 2 - 0.5), float(rng.uniform(0, 180)), 1.0)
            kernel = cv2.warpAffine(kernel, rot, (length, length))
            kernel /= max(float(kernel.sum()), 1e-6)
            img = cv2.filter2D(img, -1, kernel)
    sigma = rng.uniform(*noise_sigma) * (2.0 if lighting == "night" else 1.0)
    oy, ox = (int(v) for v in rng.integers(0, 32, 2))
    noise = _noise_bank(width, height)[oy:oy + height, ox:ox + width]
    return cv2.addWeighted(img, 1.0, noise, float(sigma), 0.0, dtype=cv2.CV_8U)


def write_jpeg(path: Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image as JPEG at JPEG_QUALITY (cv2's encoder is deterministic)."""
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise HarvestError("could not encode a JPEG image; check the OpenCV installation", path=path)
    path.write_bytes(buf.tobytes())


def smooth_noise(rng: np.random.Generator, width: int, height: int, cells: int, channels: int = 1) -> np.ndarray:
    """Smooth random field in [0, 1]: a ``cells``-wide grid upsampled bicubically, (H, W[, C]) float32."""
    gw = max(2, cells)
    gh = max(2, int(round(cells * height / width)))
    grid = rng.random((gh, gw, channels) if channels > 1 else (gh, gw)).astype(np.float32)
    return np.clip(cv2.resize(grid, (width, height), interpolation=cv2.INTER_CUBIC), 0.0, 1.0)
