"""The micro camera at the gripper base, looking up into the soft gripper (GraspData, SnapData).

What it sees, from near to far: the gripper's inner walls (translucent silicone chambers that
bulge inwards, lit through the silicone, brightest at the rim of the opening), through the
opening the fruit from below (tip first), and beyond the fruit the scene outside (greenhouse
roof, sky, leaves, stems) — SnapData's ``background`` class. Geometry is in units of the image
height so the same frame renders at any size (SlipData's fast path uses small masks).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from harvest.datasets.synth.common import LIGHTING_NAMES, apply_camera, smooth_noise
from harvest.datasets.synth.strawberry import bottom_view_patch, ripeness_rgb

GRASP_CLASSES = ("0_ripe", "1_empty", "2_unripe")
RIPE, EMPTY, UNRIPE = 0, 1, 2
DEFAULT_SIZE = (640, 480)
LIGHTING_WEIGHTS = (0.35, 0.25, 0.2, 0.2)


@dataclass
class MicroScene:
    """What stays fixed over one grasp image or one snap-off episode.

    Attributes:
        centre: gripper axis in the image, (x / W, y / H).
        lobes, phase, lobe_depth: number of air chambers, their angular offset (rad) and how far
            they bulge into the opening (fraction of its radius).
        wall_rgb: silicone colour (3,) 0..255.
        lighting: one of day|overcast|led|night.
        backdrop_seed, backdrop_kind: the scene outside the opening ("roof", "leaves", "sky").
        light: (3,) unit light direction on the fruit (z towards the camera).
        ripeness, gradient, tint, squash, angle: the fruit's colour and silhouette (see
            :func:`harvest.datasets.synth.strawberry.bottom_view_patch`).
        intrusions: leaves/stems crossing the opening beyond the fruit, as
            (kind, x, y, size, angle) in image-height units.
    """

    centre: tuple[float, float]
    lobes: int
    phase: float
    lobe_depth: float
    wall_rgb: np.ndarray
    lighting: str
    backdrop_seed: int
    backdrop_kind: str
    light: np.ndarray
    ripeness: float
    gradient: float
    tint: np.ndarray
    squash: float
    angle: float
    intrusions: tuple = ()


@dataclass
class MicroFrame:
    """What changes from frame to frame, in image-height units relative to the gripper axis.

    Attributes:
        opening: radius of the opening between the chambers (deflating shrinks it).
        fruit_dx, fruit_dy: fruit centre offset from the axis.
        fruit_r: apparent fruit radius; 0 = no fruit in view.
    """

    opening: float
    fruit_dx: float = 0.0
    fruit_dy: float = 0.0
    fruit_r: float = 0.0


def sample_scene(rng: np.random.Generator, ripeness: float = 1.0, lighting: str | None = None) -> MicroScene:
    """A random gripper/camera/backdrop setting holding a fruit of the given ripeness."""
    if lighting is None:
        lighting = LIGHTING_NAMES[int(rng.choice(len(LIGHTING_NAMES), p=LIGHTING_WEIGHTS))]
    light = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 0.85], np.float32)
    intrusions = []
    for _ in range(int(rng.poisson(0.7))):
        kind = "leaf" if rng.random() < 0.5 else "stem"
        intrusions.append((kind, float(rng.normal(0, 0.15)), float(rng.normal(0, 0.15)),
                           float(rng.uniform(0.08, 0.3)), float(rng.uniform(0, np.pi))))
    tone = rng.uniform(185, 240)
    return MicroScene(
        centre=(float(0.5 + rng.normal(0, 0.03)), float(0.5 + rng.normal(0, 0.04))),
        lobes=int(rng.integers(3, 5)), phase=float(rng.uniform(0, 2 * np.pi)),
        lobe_depth=float(rng.uniform(0.12, 0.3)),
        wall_rgb=np.array([tone, tone, tone], np.float32) * rng.uniform(0.93, 1.05, 3).astype(np.float32),
        lighting=lighting, backdrop_seed=int(rng.integers(2 ** 31)),
        backdrop_kind=("roof", "leaves", "sky")[int(rng.integers(3))],
        light=light / np.linalg.norm(light), ripeness=float(ripeness),
        gradient=float(rng.uniform(0.0, 0.45)), tint=rng.uniform(0.92, 1.08, 3).astype(np.float32),
        squash=float(rng.uniform(0.8, 1.0)), angle=float(rng.uniform(0, np.pi)), intrusions=tuple(intrusions))


def _polar(scene: MicroScene, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(rho in image-height units, theta in rad), both (H, W) float32, around the gripper axis."""
    xs = (np.arange(width, dtype=np.float32) - scene.centre[0] * width) / height
    ys = (np.arange(height, dtype=np.float32) - scene.centre[1] * height) / height
    dx, dy = np.broadcast_arrays(xs[None, :], ys[:, None])
    return np.sqrt(dx * dx + dy * dy), np.arctan2(dy, dx)


def _rim(scene: MicroScene, frame: MicroFrame, theta: np.ndarray) -> np.ndarray:
    """Opening boundary radius per angle: smallest in front of each chamber's bulge."""
    bulge = 0.5 * (1.0 + np.cos(scene.lobes * (theta - scene.phase)))
    return frame.opening * (1.0 - scene.lobe_depth * bulge)


def _fruit_patch(scene: MicroScene, frame: MicroFrame, width: int, height: int):
    """(x0, y0, mask, colour) of the fruit silhouette in the image, or None when no fruit."""
    radius = frame.fruit_r * height
    if radius < 0.75:
        return None
    mask, colour = bottom_view_patch(radius, scene.ripeness, scene.gradient, scene.tint, scene.light,
                                     scene.squash, scene.angle)
    half = mask.shape[0] // 2
    cx = scene.centre[0] * width + frame.fruit_dx * height
    cy = scene.centre[1] * height + frame.fruit_dy * height
    return int(round(cx)) - half, int(round(cy)) - half, mask, colour


def _paste_bounds(x0: int, y0: int, h: int, w: int, width: int, height: int):
    ix0, iy0, ix1, iy1 = max(x0, 0), max(y0, 0), min(x0 + w, width), min(y0 + h, height)
    if ix0 >= ix1 or iy0 >= iy1:
        return None
    return (slice(iy0, iy1), slice(ix0, ix1)), (slice(iy0 - y0, iy1 - y0), slice(ix0 - x0, ix1 - x0))


def micro_masks(scene: MicroScene, frame: MicroFrame, size: tuple[int, int]):
    """Ground-truth masks of one frame without colour (fast: SlipData's features).

    Returns:
        (fruit, background, fruit_patch): (H, W) bool visible fruit (fruit ∩ opening), (H, W)
        bool visible scene outside the gripper (opening minus fruit), and the fruit patch
        tuple used for painting (or None).
    """
    width, height = size
    rho, theta = _polar(scene, width, height)
    opening = rho < _rim(scene, frame, theta)
    fruit = np.zeros((height, width), bool)
    patch = _fruit_patch(scene, frame, width, height)
    if patch is not None:
        x0, y0, mask, _ = patch
        bounds = _paste_bounds(x0, y0, *mask.shape, width, height)
        if bounds is not None:
            fruit[bounds[0]] = mask[bounds[1]]
    fruit &= opening
    return fruit, opening & ~fruit, patch, (rho, theta)


def _backdrop(scene: MicroScene, width: int, height: int) -> np.ndarray:
    """The out-of-focus scene beyond the opening, (H, W, 3) float32 0..255, from its own seed."""
    rng = np.random.default_rng(scene.backdrop_seed)
    w, h = max(width // 8, 8), max(height // 8, 6)
    sky = {"day": 235.0, "overcast": 215.0, "led": 200.0, "night": 25.0}[scene.lighting]
    img = np.empty((h, w, 3), np.float32)
    img[:] = sky * np.array([0.97, 1.0, 1.04], np.float32)
    if scene.backdrop_kind == "roof":  # greenhouse roof bars, out of focus
        for _ in range(int(rng.integers(2, 6))):
            p0 = (int(rng.uniform(0, w)), 0)
            p1 = (int(rng.uniform(0, w)), h)
            cv2.line(img, p0, p1, (sky * 0.45,) * 3, int(rng.integers(1, 3)))
    if scene.backdrop_kind in ("leaves", "roof"):
        for _ in range(int(rng.integers(3, 12))):
            green = (rng.uniform(40, 90), rng.uniform(90, 150), rng.uniform(30, 60))
            cv2.ellipse(img, (int(rng.uniform(0, w)), int(rng.uniform(0, h))),
                        (int(rng.uniform(2, w / 4)), int(rng.uniform(1, h / 5))), rng.uniform(0, 180), 0, 360,
                        tuple(float(c) * (0.4 if scene.lighting == "night" else 1.0) for c in green), -1)
    img *= (0.8 + 0.35 * smooth_noise(rng, w, h, 4))[..., None]
    img = cv2.GaussianBlur(img, (0, 0), 0.8)  # far beyond the focus of a 3 mm lens
    return cv2.resize(img, (width, height), interpolation=cv2.INTER_CUBIC)


def _walls(scene: MicroScene, frame: MicroFrame, rho: np.ndarray, theta: np.ndarray,
           rim: np.ndarray, fruit_share: float) -> np.ndarray:
    """Silicone chamber walls lit through the silicone, (H, W, 3) float32 0..255."""
    far = float(rho.max()) + 1e-3
    t = np.clip((rho - rim) / np.maximum(far - rim, 1e-3), 0.0, 1.0)
    if scene.lighting == "night":  # lit by the camera's own LED: bright near the lens
        bright = 0.25 + 0.55 * t
    else:  # daylight through the silicone: brightest at the rim
        bright = 1.0 - 0.68 * t ** 0.7
    wave = np.cos(scene.lobes * (theta - scene.phase))
    bright = bright * (0.86 + 0.14 * wave) * (1.0 - 0.35 * np.exp(-(1.0 + wave) * 10.0))
    bright *= 1.0 + 0.04 * np.sin(37.0 * theta + 9.0 * t)  # wrinkles of the soft chambers
    out = scene.wall_rgb[None, None, :] * bright[..., None]
    if fruit_share > 0:  # a held fruit tints the translucent rim with its colour
        glow = (0.3 * fruit_share) * np.exp(-t * 6.0)
        tint = ripeness_rgb(np.float32(scene.ripeness)) * 1.1
        out += (tint[None, None, :] - out) * glow[..., None]
    return out


def _draw_intrusions(scene: MicroScene, canvas: np.ndarray, width: int, height: int) -> None:
    """Leaves and stems hanging across the opening beyond the fruit (part of the background)."""
    dim = 0.35 if scene.lighting == "night" else 1.0
    for kind, x, y, size, angle in scene.intrusions:
        cx = int(scene.centre[0] * width + x * height)
        cy = int(scene.centre[1] * height + y * height)
        if kind == "leaf":
            colour = tuple(float(c) * dim for c in (60, 125, 45))
            cv2.ellipse(canvas, (cx, cy), (int(size * height), int(size * height * 0.4)), np.degrees(angle),
                        0, 360, colour, -1)
        else:
            colour = tuple(float(c) * dim for c in (95, 130, 60))
            dx, dy = np.cos(angle) * size * height * 2, np.sin(angle) * size * height * 2
            cv2.line(canvas, (int(cx - dx), int(cy - dy)), (int(cx + dx), int(cy + dy)), colour,
                     max(1, int(0.015 * height)))


def render_micro_frame(scene: MicroScene, frame: MicroFrame, size: tuple[int, int],
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Paint one micro-camera frame.

    Args:
        scene, frame: what is seen (see MicroScene / MicroFrame).
        size: (width, height) in pixels.
        rng: draws this frame's camera noise and blur only (geometry is in ``frame``).

    Returns:
        (image, fruit, background): (H, W, 3) uint8 RGB and the (H, W) bool ground-truth masks
        of the visible strawberry and of the scene outside the gripper.
    """
    width, height = size
    fruit, background, patch, (rho, theta) = micro_masks(scene, frame, size)
    rim = _rim(scene, frame, theta)
    opening = fruit | background
    share = float(fruit.sum()) / max(float(opening.sum()), 1.0)
    canvas = _walls(scene, frame, rho, theta, rim, share)
    back = _backdrop(scene, width, height)
    _draw_intrusions(scene, back, width, height)
    canvas[background] = back[background]
    if patch is not None and fruit.any():
        x0, y0, mask, colour = patch
        img_sl, patch_sl = _paste_bounds(x0, y0, *mask.shape, width, height)
        rgb = colour()[patch_sl]
        sub = fruit[img_sl]
        canvas[img_sl][sub] = rgb[sub]
    image = np.clip(canvas, 0, 255).astype(np.uint8)
    image = apply_camera(image, rng, scene.lighting, blur_prob=0.4)
    return image, fruit, background


def _grasp_frame(cls: int, rng: np.random.Generator) -> tuple[MicroScene, MicroFrame]:
    """Scene and frame of one deflating-stage image of class ``cls`` (SPEC §4 labelling rule).

    Class 0 holds a ripe or turning fruit (ripeness 0.45..1.1), fully or only partly inside the
    opening (partly inside still counts as 0); class 2 a definitely unripe one (0..0.35) that
    covers at least a quarter of the opening; class 1 shows no fruit at all.
    """
    if cls == RIPE:
        ripeness = rng.uniform(0.85, 1.1) if rng.random() < 0.7 else rng.uniform(0.45, 0.85)
    elif cls == UNRIPE:
        ripeness = rng.uniform(0.0, 0.35)
    else:
        ripeness = 0.0
    scene = sample_scene(rng, ripeness)
    opening = float(rng.uniform(0.16, 0.36))
    if cls == EMPTY:
        return scene, MicroFrame(opening)
    min_share = 0.1 if cls == RIPE else 0.25
    partly = rng.random() < 0.35
    for _ in range(30):
        if partly:
            direction = rng.uniform(0, 2 * np.pi)
            offset = opening * rng.uniform(0.6, 1.3)
            radius = opening * rng.uniform(0.6, 1.2)
        else:
            direction = rng.uniform(0, 2 * np.pi)
            offset = opening * rng.uniform(0.0, 0.25)
            radius = opening * rng.uniform(0.75, 1.5)
        frame = MicroFrame(opening, offset * np.cos(direction), offset * np.sin(direction), radius)
        fruit, background, _, _ = micro_masks(scene, frame, (64, 48))
        share = fruit.sum() / max(fruit.sum() + background.sum(), 1)
        if share >= min_share:
            return scene, frame
    return scene, MicroFrame(opening, 0.0, 0.0, opening * 1.2)


def render_grasp_frame(cls: int, rng: np.random.Generator, size: tuple[int, int] = DEFAULT_SIZE) -> np.ndarray:
    """One GraspData image: the micro camera during deflating, of class 0 ripe, 1 empty, 2 unripe.

    Returns:
        (H, W, 3) uint8 RGB.
    """
    if cls not in (RIPE, EMPTY, UNRIPE):
        raise ValueError(f"grasp class must be 0, 1 or 2, got {cls}")
    scene, frame = _grasp_frame(cls, rng)
    image, _, _ = render_micro_frame(scene, frame, size, rng)
    return image
