"""A strawberry drawn procedurally: body outline, shading, seeds, calyx, colour by ripeness.

Two views share the colour model: the arm camera sees the fruit from the side
(:func:`side_view_patch`), the micro camera at the gripper base sees it from below, tip first
(:func:`bottom_view_patch`). Ripening runs from the tip to the shoulders, as in real fruit, so a
turning fruit is red at the tip and white/green near the calyx.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# ripeness → RGB under neutral light: green, light green, white, blush, pink-red, red, deep red
_RIPENESS_STOPS = np.array([0.00, 0.20, 0.40, 0.55, 0.70, 0.85, 1.00, 1.10], np.float32)
_RIPENESS_RGB = np.array([
    (86, 150, 60), (150, 185, 90), (228, 226, 182), (240, 190, 160),
    (236, 112, 96), (214, 42, 42), (186, 20, 30), (122, 10, 22)], np.float32)

RIPENESS_MAX = 1.1


def ripeness_rgb(ripeness: np.ndarray) -> np.ndarray:
    """Ripeness in [0, 1.1] (any shape S) → (S..., 3) float32 RGB in 0..255 under neutral light."""
    r = np.clip(np.asarray(ripeness, np.float32), 0.0, RIPENESS_MAX)
    return np.stack([np.interp(r, _RIPENESS_STOPS, _RIPENESS_RGB[:, c]) for c in range(3)], -1).astype(np.float32)


def sample_ripeness(rng: np.random.Generator) -> float:
    """Ripeness of a fruit on a table-top bed: many ripe, many green, fewer turning in between."""
    u = rng.random()
    if u < 0.4:
        return float(rng.uniform(0.85, RIPENESS_MAX))
    if u < 0.7:
        return float(rng.uniform(0.0, 0.35))
    return float(rng.uniform(0.35, 0.85))


@dataclass
class Fruit:
    """One fruit as seen from the side (image pixels, radians).

    Attributes:
        top: (x, y) of the calyx attachment point.
        length: calyx-to-tip length along the axis, pixels (already foreshortened).
        half_width: half of the widest body width, pixels.
        angle: axis direction from calyx to tip (pi/2 = hanging straight down).
        shoulder: profile exponent near the calyx (small = broad rounded shoulders).
        taper: profile exponent near the tip (large = pointed, conical; small = blunt, round).
        ripeness: 0 (green) .. 1.1 (deep red), the label value.
        gradient: tip-to-shoulder ripening spread (0 = uniform colour).
        tint: (3,) per-channel cultivar/surface colour factor around 1.
    """

    top: tuple[float, float]
    length: float
    half_width: float
    angle: float
    shoulder: float
    taper: float
    ripeness: float
    gradient: float
    tint: np.ndarray

    def outline(self, n: int = 24) -> np.ndarray:
        """(2n, 2) float32 outline points (x, y) in image pixels, for bounding boxes."""
        a = np.linspace(0.0, 1.0, n, dtype=np.float32)
        p = self.profile(a) * self.half_width
        ax, ay = np.cos(self.angle), np.sin(self.angle)
        left = np.stack([self.top[0] + a * self.length * ax - p * ay, self.top[1] + a * self.length * ay + p * ax], -1)
        right = np.stack([self.top[0] + a * self.length * ax + p * ay, self.top[1] + a * self.length * ay - p * ax], -1)
        return np.concatenate([left, right[::-1]]).astype(np.float32)

    def profile(self, a: np.ndarray) -> np.ndarray:
        """Half-width (in units of half_width) at axial position a in [0, 1] (0 = calyx, 1 = tip)."""
        a = np.clip(a, 0.0, 1.0)
        peak_at = self.shoulder / (self.shoulder + self.taper)
        peak = peak_at ** self.shoulder * (1 - peak_at) ** self.taper
        return (a ** self.shoulder * (1.0 - a) ** self.taper) / peak


def sample_fruit(rng: np.random.Generator, top: tuple[float, float], length: float) -> Fruit:
    """A random fruit hanging from ``top`` with body ``length`` pixels (before foreshortening)."""
    view = rng.uniform(0.65, 1.0)  # < 1: axis tilted towards the camera, body looks shorter
    return Fruit(
        top=top,
        length=float(length * view),
        half_width=float(length * rng.uniform(0.36, 0.50)),
        angle=float(np.pi / 2 + rng.normal(0.0, 0.35)),
        shoulder=float(rng.uniform(0.28, 0.5)),
        taper=float(rng.uniform(0.75, 1.35)),
        ripeness=sample_ripeness(rng),
        gradient=float(rng.uniform(0.0, 0.45)),
        tint=rng.uniform(0.92, 1.08, 3).astype(np.float32),
    )


def _seed_texture(a: np.ndarray, phi: np.ndarray, rows: float, cols: float) -> tuple[np.ndarray, np.ndarray]:
    """Achene lattice in surface coordinates → (seed, dimple) float32 weights in [0, 1]."""
    fa = a * rows
    row = np.floor(fa)
    fb = phi * cols + 0.5 * (row % 2)
    da = fa - row - 0.5
    db = fb - np.floor(fb) - 0.5
    d2 = da * da + db * db
    seed = np.clip(1.0 - d2 / 0.05, 0.0, 1.0)
    dimple = np.clip(1.0 - d2 / 0.16, 0.0, 1.0)
    return seed, dimple


def _colour_surface(ripeness_local: np.ndarray, tint: np.ndarray, shade: np.ndarray, spec: np.ndarray,
                    seed: np.ndarray, dimple: np.ndarray, ripeness: float) -> np.ndarray:
    """Shaded RGB float32 (..., 3) from local ripeness, shading, highlight and seed weights."""
    base = ripeness_rgb(ripeness_local) * tint
    base *= (1.0 - 0.25 * dimple)[..., None]
    seed_rgb = ripeness_rgb(np.float32(0.2)) * 0.4 + np.array([200, 170, 70], np.float32) * 0.6
    if ripeness > 0.8:
        seed_rgb = np.array([215, 170, 60], np.float32) * (1.2 - 0.3 * (ripeness - 0.8))
    base += (seed_rgb - base) * (0.85 * seed)[..., None]
    rgb = base * shade[..., None] + (spec * 235.0)[..., None]
    return rgb


def side_view_patch(fruit: Fruit, light: np.ndarray) -> tuple[int, int, np.ndarray, callable]:
    """Rasterise a fruit seen from the side.

    Args:
        fruit: its geometry and colour.
        light: (3,) unit light direction (x right, y down, z towards the camera).

    Returns:
        (x0, y0, mask, colour): the patch's top-left pixel in the image, its (h, w) bool body
        mask, and a function returning its (h, w, 3) float32 RGB (computed only for fruit that
        end up visible).
    """
    pts = fruit.outline()
    x0, y0 = np.floor(pts.min(0)).astype(int) - 1
    x1, y1 = np.ceil(pts.max(0)).astype(int) + 2
    ys, xs = np.mgrid[y0:y1, x0:x1].astype(np.float32)
    dx, dy = xs - fruit.top[0], ys - fruit.top[1]
    ax, ay = np.float32(np.cos(fruit.angle)), np.float32(np.sin(fruit.angle))
    a = (dx * ax + dy * ay) / fruit.length
    b = (-dx * ay + dy * ax) / fruit.half_width
    prof = fruit.profile(a)
    mask = (a >= 0.0) & (a <= 1.0) & (np.abs(b) < prof)

    def colour() -> np.ndarray:
        u = np.clip(b / np.maximum(prof, 1e-3), -1.0, 1.0)
        nz = np.sqrt(np.maximum(1.0 - u * u, 0.0))
        axial = (a - 0.45) * 0.8  # the body turns away from the camera near calyx and tip
        nx = u * -ay + axial * ax
        ny = u * ax + axial * ay
        norm = np.sqrt(nx * nx + ny * ny + nz * nz) + 1e-6
        ndl = (nx * light[0] + ny * light[1] + nz * light[2]) / norm
        shade = 0.38 + 0.72 * np.clip(ndl, 0.0, 1.0)
        half = light + np.array([0, 0, 1], np.float32)
        half /= np.linalg.norm(half)
        ndh = np.clip((nx * half[0] + ny * half[1] + nz * half[2]) / norm, 0.0, 1.0)
        gloss = 0.25 + 0.45 * min(fruit.ripeness, 1.0)  # ripe fruit are glossier
        spec = gloss * ndh ** 28
        phi = np.arcsin(u) / np.pi
        rows = max(fruit.length / 5.5, 3.0)
        cols = max(fruit.half_width * 2.2 / 5.5, 3.0)
        seed, dimple = _seed_texture(a, phi, rows, cols)
        seed *= nz > 0.25
        local = fruit.ripeness + fruit.gradient * (a - 0.55) * 2.0 * (1.0 - abs(fruit.ripeness - 0.6) / 0.6)
        return _colour_surface(local, fruit.tint, shade.astype(np.float32), spec.astype(np.float32),
                               seed, dimple, fruit.ripeness)

    return int(x0), int(y0), mask, colour


def calyx_polygons(fruit: Fruit, rng: np.random.Generator) -> list[tuple[np.ndarray, tuple[int, int, int]]]:
    """Sepals around the calyx point: (K, 2) int32 polygons with an RGB colour each."""
    out = []
    back = fruit.angle + np.pi
    n = int(rng.integers(5, 9))
    base_rgb = np.array([rng.uniform(50, 85), rng.uniform(115, 150), rng.uniform(35, 60)])
    tx, ty = fruit.top
    for k in range(n):
        side = 1 if k % 2 else -1
        phi = back + side * rng.uniform(0.5, 2.3)
        length = fruit.half_width * rng.uniform(0.55, 1.05)
        width = fruit.half_width * rng.uniform(0.10, 0.2)
        dx, dy = np.cos(phi), np.sin(phi)
        px, py = -dy, dx
        pts = np.array([
            (tx - px * width * 0.5, ty - py * width * 0.5),
            (tx + dx * length * 0.5 - px * width, ty + dy * length * 0.5 - py * width),
            (tx + dx * length, ty + dy * length),
            (tx + dx * length * 0.5 + px * width, ty + dy * length * 0.5 + py * width),
            (tx + px * width * 0.5, ty + py * width * 0.5),
        ])
        rgb = np.clip(base_rgb * rng.uniform(0.75, 1.15), 0, 255)
        out.append((np.round(pts).astype(np.int32), tuple(int(c) for c in rgb)))
    return out


def bottom_view_patch(radius: float, ripeness: float, gradient: float, tint: np.ndarray,
                      light: np.ndarray, squash: float = 1.0, angle: float = 0.0) -> tuple[np.ndarray, callable]:
    """A fruit seen from below, tip towards the camera, centred in a square patch.

    The tip is the ripest part, so with ``gradient`` > 0 the centre is redder than the rim.

    Args:
        radius: apparent radius in pixels (the shoulders' silhouette).
        squash: minor/major axis ratio of the silhouette (fruit tilted in the gripper).
        angle: orientation of the major axis, radians.

    Returns:
        (mask, colour): (S, S) bool silhouette with S = 2·ceil(radius) + 3 (the patch centre is
        the fruit's centre) and a function returning its (S, S, 3) float32 RGB.
    """
    half = int(np.ceil(radius)) + 1
    ys, xs = np.mgrid[-half:half + 1, -half:half + 1].astype(np.float32)
    ca, sa = np.float32(np.cos(angle)), np.float32(np.sin(angle))
    radius = max(float(radius), 0.5)
    u = (xs * ca + ys * sa) / radius
    v = (-xs * sa + ys * ca) / (radius * squash)
    rho = np.sqrt(u * u + v * v)
    # slightly lobed silhouette: real fruit are not round from below
    theta = np.arctan2(v, u)
    edge = 1.0 + 0.04 * np.cos(3 * theta + 1.3) + 0.03 * np.cos(5 * theta)
    mask = rho < edge

    def colour() -> np.ndarray:
        r = np.clip(rho / edge, 0.0, 1.0)
        nz = np.sqrt(np.maximum(1.0 - r * r, 0.0))
        inv = r / np.maximum(rho, 1e-3)
        ndl = u * inv * light[0] + v * inv * light[1] + nz * light[2]
        shade = (0.35 + 0.75 * np.clip(ndl, 0.0, 1.0)).astype(np.float32)
        spec = (0.3 + 0.35 * min(ripeness, 1.0)) * np.clip(ndl, 0.0, 1.0) ** 30
        # achenes spiral out from the tip: rings in r, columns in angle
        seed, dimple = _seed_texture(r, theta / (2 * np.pi), max(radius / 6.0, 3.0), max(radius / 2.0, 6.0))
        seed *= (r > 0.08) & (nz > 0.2)
        local = ripeness + gradient * (0.45 - r) * 2.0 * (1.0 - abs(ripeness - 0.6) / 0.6)
        return _colour_surface(local, tint, shade, spec.astype(np.float32), seed, dimple, ripeness)

    return mask, colour
