"""FaultData-like images: the arm's RGB camera looking at a table-top strawberry bed.

A scene: greenhouse background (canopy, gutter, aisle) drawn at quarter resolution and
upsampled (cheap depth-of-field), leaves behind, trusses of hanging fruit with peduncles and
calyces, leaves in front, and in about half of the images the soft pneumatic gripper (``hand``)
under a fruit, sometimes already enclosing its lower part. Labels are the visible polygons
after occlusion (see :mod:`harvest.datasets.synth.scene`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from harvest.datasets.synth.common import LIGHTING_NAMES, apply_camera, smooth_noise
from harvest.datasets.synth.scene import Instance, Patch, Polygons, render_layers
from harvest.datasets.synth.strawberry import calyx_polygons, sample_fruit, side_view_patch

STRAWBERRY, HAND = 0, 1
HAND_RIPENESS = 2.0  # placeholder for classes without ripeness (SPEC §6)
DEFAULT_SIZE = (640, 480)
LIGHTING_WEIGHTS = (0.35, 0.25, 0.2, 0.2)  # day, overcast, led, night
HAND_PROBABILITY = 0.5


@dataclass
class FaultImage:
    """One rendered arm-camera image: (H, W, 3) uint8 RGB, its visible instances, its lighting."""

    image: np.ndarray
    instances: list[Instance]
    lighting: str


def _green(rng: np.random.Generator, dark: float = 1.0) -> tuple[int, int, int]:
    rgb = np.array([rng.uniform(35, 85), rng.uniform(85, 150), rng.uniform(20, 55)]) * dark
    return tuple(int(c) for c in np.clip(rgb, 0, 255))


def _background(rng: np.random.Generator, width: int, height: int, lighting: str, gutter_y: float) -> np.ndarray:
    """Greenhouse backdrop at quarter resolution, upsampled: canopy, gutter, aisle. (H, W, 3) uint8."""
    w, h = max(width // 4, 16), max(height // 4, 12)
    sky = {"day": (200, 210, 215), "overcast": (175, 180, 186), "led": (165, 135, 170), "night": (18, 20, 28)}[lighting]
    img = np.empty((h, w, 3), np.float32)
    img[:] = np.array(sky, np.float32) * rng.uniform(0.85, 1.1)
    gy = int(gutter_y * h)
    canopy = np.array(_green(rng, 0.7), np.float32)
    img[: gy + 1] = img[: gy + 1] * 0.35 + canopy * 0.65
    band = int(rng.uniform(0.08, 0.2) * h)
    plastic = rng.uniform(200, 235) if rng.random() < 0.6 else rng.uniform(25, 60)  # white or black film
    img[gy:gy + band] = plastic
    floor = np.array([rng.uniform(60, 110), rng.uniform(60, 100), rng.uniform(50, 80)], np.float32)
    far = img[gy + band:]
    far[:] = far * 0.3 + floor * 0.7
    # distant plants of the next row and canopy clutter
    for _ in range(int(rng.integers(10, 25))):
        cx, cy = rng.uniform(0, w), rng.uniform(0, gy + band * 0.5) if rng.random() < 0.7 else rng.uniform(gy, h)
        axes = (int(rng.uniform(2, w / 7)), int(rng.uniform(1, h / 9)))
        cv2.ellipse(img, (int(cx), int(cy)), axes, rng.uniform(0, 180), 0, 360, _green(rng, rng.uniform(0.4, 1.0)), -1)
    img *= (0.75 + 0.5 * smooth_noise(rng, w, h, 6))[..., None]
    if lighting == "night":
        img *= 0.35  # the arm's lamp lights the foreground; the far scene stays dark
    small = np.clip(img, 0, 255).astype(np.uint8)
    return cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR)


def _leaflet(rng: np.random.Generator, base: np.ndarray, angle: float, length: float, rgb) -> Polygons:
    """One serrated, half-shaded leaflet from ``base`` towards ``angle``; length in pixels."""
    n = 26
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    teeth = 1.0 + 0.08 * (np.arange(n) % 2)
    lx = (np.cos(t) * 0.5 + 0.5) * length * teeth
    ly = np.sin(t) * length * rng.uniform(0.28, 0.4) * teeth
    ca, sa = np.cos(angle), np.sin(angle)
    pts = np.stack([base[0] + lx * ca - ly * sa, base[1] + lx * sa + ly * ca], -1)
    dark = tuple(int(c * rng.uniform(0.65, 0.85)) for c in rgb)
    half = np.concatenate([pts[: n // 2 + 1], pts[:1]])  # one side of the midrib is in shade
    tip = np.array([base[0] + length * ca, base[1] + length * sa])
    vein = tuple(int(min(255, c * 1.25)) for c in rgb)
    return Polygons(items=[(np.round(pts).astype(np.int32), rgb), (np.round(half).astype(np.int32), dark)],
                    lines=[(np.round(np.stack([base, tip])).astype(np.int32), vein, 1)])


def _leaf(rng: np.random.Generator, base: np.ndarray, size: float, dark: float) -> list[Polygons]:
    """A trifoliate strawberry leaf: three leaflets fanning out from the petiole's end."""
    angle = rng.uniform(0, 2 * np.pi)
    rgb = _green(rng, dark)
    return [_leaflet(rng, base, angle + off, size * scale, rgb)
            for off, scale in ((-0.85, 0.85), (0.0, 1.0), (0.85, 0.85))]


def _curve(p0: np.ndarray, p1: np.ndarray, sag: float, n: int = 8) -> np.ndarray:
    """A gently bent stem from p0 to p1 (quadratic Bézier, sideways bend ``sag`` px) → (n, 2) int32."""
    mid = (p0 + p1) / 2 + np.array([sag, 0.0])
    t = np.linspace(0, 1, n)[:, None]
    return np.round((1 - t) ** 2 * p0 + 2 * (1 - t) * t * mid + t ** 2 * p1).astype(np.int32)


def gripper_patch(rng: np.random.Generator, centre_x: float, top_y: float, width: float,
                  image_height: int) -> Patch:
    """The soft pneumatic gripper seen from the side: rounded silicone fingers, a dark base ring
    and the aluminium mount going down out of the picture.

    Args:
        centre_x, top_y: image position (pixels) of the middle of the fingers' tips.
        width: outer width of the finger assembly, pixels.
        image_height: the mount is drawn down to the image bottom.
    """
    n_fingers = int(rng.integers(3, 5))
    finger_len = width * rng.uniform(0.75, 1.1)
    base_h = width * rng.uniform(0.18, 0.28)
    tube_w = width * rng.uniform(0.3, 0.42)
    pad = int(width * 0.1) + 2
    pw = int(width) + 2 * pad
    ph = max(int(image_height - top_y + pad + width * 0.1), int(finger_len + base_h) + pad)
    label = np.zeros((ph, pw), np.uint8)
    fw = width / n_fingers
    for k in range(n_fingers):
        x_a = pad + k * fw
        tip = pad + width * rng.uniform(0.0, 0.08)
        r = fw / 2
        cv2.ellipse(label, (int(x_a + r), int(tip + r)), (int(r), int(r * rng.uniform(0.75, 1.0))), 0, 180, 360, k + 1, -1)
        cv2.rectangle(label, (int(x_a), int(tip + r)), (int(x_a + fw), int(pad + finger_len)), k + 1, -1)
    y_base = int(pad + finger_len)
    cv2.rectangle(label, (int(pad - width * 0.04), y_base), (int(pad + width * 1.04), int(y_base + base_h)), 10, -1)
    cx = pad + width / 2
    cv2.rectangle(label, (int(cx - tube_w / 2), int(y_base + base_h)), (int(cx + tube_w / 2), ph - 1), 11, -1)
    tilt = float(rng.normal(0, 8))
    if abs(tilt) > 1.0:
        rot = cv2.getRotationMatrix2D((cx, float(pad + finger_len)), tilt, 1.0)
        label = cv2.warpAffine(label, rot, (pw, ph), flags=cv2.INTER_NEAREST)
    silicone = np.array([rng.uniform(195, 235)] * 3, np.float32) * rng.uniform(0.94, 1.04, 3).astype(np.float32)
    base_rgb = np.array([rng.uniform(40, 75)] * 3, np.float32)
    tube_rgb = np.array([rng.uniform(150, 190)] * 3, np.float32) * np.array([0.98, 1.0, 1.03], np.float32)
    light_x = rng.uniform(-0.6, 0.6)

    def colour() -> np.ndarray:
        xs = np.arange(pw, dtype=np.float32)[None, :]
        ys = np.arange(ph, dtype=np.float32)[:, None]
        u = np.clip((xs - cx) / (width / 2), -1, 1)
        body = 0.62 + 0.45 * np.sqrt(1 - u * u) - 0.12 * u * light_x
        uf = np.clip(((xs - pad) % fw) / fw * 2 - 1, -1, 1)
        lobe = 0.78 + 0.28 * np.sqrt(1 - uf * uf)
        down = 1.0 - 0.15 * np.clip((ys - pad) / max(finger_len, 1), 0, 1)
        out = np.empty((ph, pw, 3), np.float32)
        fingers = (label >= 1) & (label <= 9)
        out[:] = silicone
        out *= (body * lobe * down)[..., None]
        ut = np.clip((xs - cx) / (tube_w / 2), -1, 1)
        metal = 0.7 + 0.5 * np.exp(-((ut - 0.3) ** 2) / 0.05)  # brushed-aluminium highlight
        out[label == 10] = (base_rgb * np.broadcast_to(body, (ph, pw))[..., None])[label == 10]
        out[label == 11] = (tube_rgb * np.broadcast_to(metal, (ph, pw))[..., None])[label == 11]
        out[~fingers & (label < 10)] = 0
        return out

    x0 = int(round(centre_x - pw / 2))
    y0 = int(round(top_y - pad))
    return Patch(x0, y0, label > 0, colour, HAND, HAND_RIPENESS)


@dataclass
class FaultScene:
    """The layers of one arm-camera scene before drawing: backdrop, layers (back to front), the
    fruit (in the order of their layers), whether a gripper is wanted, the lighting."""

    background: np.ndarray
    layers: list
    fruits: list
    with_hand: bool
    lighting: str
    scale: float


def render_fault_image(rng: np.random.Generator, size: tuple[int, int] = DEFAULT_SIZE,
                       lighting: str | None = None, with_hand: bool | None = None) -> FaultImage:
    """Render one arm-camera image with its visible strawberry and hand instances.

    Args:
        rng: the image's random stream.
        size: (width, height) in pixels.
        lighting: one of day|overcast|led|night, or None to draw one.
        with_hand: force the gripper in or out of the picture (None: about half the images).
    """
    scene = fault_scene(rng, size, lighting, with_hand)
    layers = scene.layers
    if scene.with_hand and scene.fruits:
        target = scene.fruits[int(rng.integers(len(scene.fruits)))]
        tip_x = target.top[0] + np.cos(target.angle) * target.length
        cover = rng.uniform(0.35, 1.4)  # < 1: the fingers already enclose the fruit's lower part
        layers = layers + [gripper_patch(rng, tip_x + rng.normal(0, 0.3) * target.half_width,
                                         target.top[1] + cover * target.length,
                                         2 * target.half_width * rng.uniform(1.15, 1.7), size[1])]
    canvas, instances = render_layers(layers, scene.background)
    image = apply_camera(canvas, rng, scene.lighting)
    return FaultImage(image, instances, scene.lighting)


def fault_scene(rng: np.random.Generator, size: tuple[int, int] = DEFAULT_SIZE,
                lighting: str | None = None, with_hand: bool | None = None) -> FaultScene:
    """The scene of :func:`render_fault_image` without its gripper (same random draws, in order)."""
    width, height = size
    scale = min(width / 640.0, height / 480.0)
    if lighting is None:
        lighting = LIGHTING_NAMES[int(rng.choice(len(LIGHTING_NAMES), p=LIGHTING_WEIGHTS))]
    if with_hand is None:
        with_hand = bool(rng.random() < HAND_PROBABILITY)
    gutter_y = rng.uniform(0.1, 0.4)
    background = _background(rng, width, height, lighting, gutter_y)
    layers: list = []
    for _ in range(int(rng.integers(4, 10))):  # leaves behind the fruit
        base = np.array([rng.uniform(0, width), rng.uniform(0, (gutter_y + 0.15) * height)])
        layers.extend(_leaf(rng, base, rng.uniform(50, 120) * scale, rng.uniform(0.6, 1.0)))
    light = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.8, 0.1), 0.8], np.float32)
    light /= np.linalg.norm(light)
    fruit_layers: list = []
    fruits = []
    group = 0
    for _ in range(int(rng.integers(1, 4))):  # trusses
        junction = np.array([rng.uniform(0.1, 0.9) * width, (gutter_y + rng.uniform(-0.08, 0.1)) * height])
        for _ in range(int(rng.integers(1, 5))):
            length = rng.uniform(40, 125) * scale
            top = junction + np.array([rng.normal(0, 0.1) * width, rng.uniform(0.03, 0.25) * height])
            fruit = sample_fruit(rng, (float(top[0]), float(top[1])), length)
            stem = _curve(junction, top, rng.normal(0, 15) * scale)
            stem_rgb = (int(rng.uniform(70, 110)), int(rng.uniform(110, 140)), int(rng.uniform(40, 70)))
            x0, y0, mask, colour = side_view_patch(fruit, light)
            depth = rng.random()
            fruit_layers.append((depth, [
                Polygons(items=[], lines=[(stem, stem_rgb, max(2, int(round(3 * scale))))]),
                Patch(x0, y0, mask, colour, STRAWBERRY, round(fruit.ripeness, 3), group=group),
                Polygons(items=calyx_polygons(fruit, rng), group=group)]))
            fruits.append(fruit)
            group += 1
    fruit_layers.sort(key=lambda item: item[0])  # far to near
    for _, items in fruit_layers:
        layers.extend(items)
    for _ in range(int(rng.integers(0, 4))):  # leaves in front, partly hiding fruit
        base = np.array([rng.uniform(0, width), rng.uniform(0.1, 0.9) * height])
        for leaflet in _leaf(rng, base, rng.uniform(35, 90) * scale, rng.uniform(0.8, 1.15)):
            if rng.random() < 0.6:
                layers.append(leaflet)
    return FaultScene(background, layers, fruits, with_hand, lighting, scale)
