"""Aligned synthetic depth for FaultData-like frames, the camera file, and the ground-truth 3-D points
(``harvest data synth fault --depth [--approach N]``; read by ``harvest locate``).

The depth scene is layered and planar, so every number has an analytic answer: a tilted background
plane 700–850 mm away (the canopy), and every labelled instance on its own fronto-parallel plane at a
whole number of millimetres — fruit at 350–600 mm, nearer fruit drawn later (the renderer's
occlusion order), the gripper a few mm in front of the fruit it approaches. Sensor effects after
RealSense D455-like stereo (baseline 95 mm): Gaussian noise of SD ``z² · σd / (f · B)`` (σd =
0.08 px of disparity at the 640-px focal length; about 0.8 mm at 600 mm: it grows with distance²),
holes (0) on half of the pixels along depth edges and "flying pixels" (a mix of the two depths) on
the rest. ``noise=False`` leaves the planes exact: no noise, no holes, no flying pixels.

Ground truth per instance (``truth/<split>.jsonl``, one line per image, instances in label-row
order): the centroid pixel of its *visible* mask (the renderer's, before polygon tracing), that
mask's box (xyxy px, end exclusive), its layer (the instance's identity across the frames of an
approach sequence), its plane depth and the deprojected point in the camera and the arm frame (mm).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from harvest.runtime.camera import Camera, camera_from_dict

BASELINE_MM = 95.0  # D455 stereo baseline
DISPARITY_SD_PX = 0.08  # subpixel disparity noise at the 640-px-wide focal length
FRUIT_DEPTH_MM = (350, 600)
BACKGROUND_MM = (700.0, 850.0)
TILT_DEG = 20.0  # camera pitched down towards the bed


def synthetic_camera(size: tuple[int, int]) -> Camera:
    """A D455-like colour camera of ``(W, H)`` px, pitched down 20° and mounted 150 mm behind and 900 mm
    above the arm origin. Arm frame: x right, y forward, z up (mm)."""
    width, height = size
    f = 0.6 * width  # 384 px at 640: the D455's colour focal length at 640x480, rounded
    t = np.radians(TILT_DEG)
    c, s = np.cos(t), np.sin(t)
    rotation = np.array([[1, 0, 0], [0, -s, c], [0, -c, -s]])  # columns: camera x, y, z in the arm frame
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = [0.0, -150.0, 900.0]
    return camera_from_dict({"fx": f, "fy": f, "cx": (width - 1) / 2, "cy": (height - 1) / 2,
                             "depth_scale_mm": 1.0, "T_arm_camera": transform.tolist()})


def instance_depths(rng: np.random.Generator, instances) -> dict[int, int]:
    """Layer index → plane depth (whole mm): fruit far-to-near in layer order, the hand in front of
    the fruit nearest to it in the image."""
    fruit = [inst for inst in instances if inst.cls == 0]
    values = sorted((int(v) for v in rng.integers(FRUIT_DEPTH_MM[0], FRUIT_DEPTH_MM[1] + 1, len(fruit))), reverse=True)
    depths = {inst.layer: z for inst, z in zip(fruit, values)}
    for inst in instances:
        if inst.cls != 0:
            depths[inst.layer] = (min(values) if values else FRUIT_DEPTH_MM[0]) - int(rng.integers(5, 30))
    return depths


def render_depth(instances, depths: dict[int, int], size: tuple[int, int], camera: Camera,
                 rng: np.random.Generator, noise: bool = True) -> np.ndarray:
    """(H, W) uint16 depth in mm (``camera.depth_scale_mm`` = 1) of the layered scene."""
    width, height = size
    rows = np.arange(height, dtype=np.float64)[:, None]
    z = np.repeat(BACKGROUND_MM[1] - (BACKGROUND_MM[1] - BACKGROUND_MM[0]) * rows / max(height - 1, 1), width, 1)
    owner = np.zeros((height, width), np.int32)
    for k, inst in enumerate(instances, 1):
        mask = inst.full_mask(width, height)
        z[mask] = depths[inst.layer]
        owner[mask] = k
    if noise:
        f640 = camera.fx * 640.0 / width
        z = z + rng.standard_normal(z.shape) * (z ** 2 * DISPARITY_SD_PX / (f640 * BASELINE_MM))
        kernel = np.ones((3, 3), np.uint8)
        edge = (cv2.dilate(owner.astype(np.float32), kernel) != cv2.erode(owner.astype(np.float32), kernel))
        holes = edge & (rng.random(edge.shape) < 0.5)
        flying = edge & ~holes
        far = cv2.dilate(z.astype(np.float32), kernel)
        mix = rng.random(edge.shape)
        z = np.where(flying, mix * z + (1 - mix) * far, z)
        z[holes] = 0
    return np.clip(np.round(z / camera.depth_scale_mm), 0, 65535).astype(np.uint16)


def truth_record(name: str, instances, depths: dict[int, int], size: tuple[int, int], camera: Camera) -> dict:
    """The ground-truth line of one image (module docstring)."""
    width, height = size
    items = []
    for inst in instances:
        rows, cols = np.nonzero(inst.full_mask(width, height))
        u, v = float(cols.mean()), float(rows.mean())
        zmm = float(depths[inst.layer])
        cam = camera.deproject(u, v, zmm)
        items.append({"cls": int(inst.cls), "ripeness": None if inst.cls != 0 else float(inst.ripeness),
                      "layer": int(inst.layer), "pixel": [round(u, 4), round(v, 4)],
                      "box": [int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1],
                      "depth_mm": zmm,
                      "camera_mm": [round(float(c), 4) for c in cam],
                      "arm_mm": [round(float(c), 4) for c in camera.to_arm(cam)]})
    return {"image": name, "instances": items}


def write_png16(path: Path, depth: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", depth)
    if not ok:
        raise RuntimeError(f"could not encode {path}")
    path.write_bytes(buf.tobytes())


def depth_rng(seed: int, split: str, index: int) -> np.random.Generator:
    """The depth stream of one image: separate from the colour stream, so colour files stay byte-identical."""
    return np.random.default_rng([int(seed), 1000, {"train": 0, "val": 1, "test": 2}[split], int(index)])


def write_json_lines(path: Path, records: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


# offsets (mm, arm x and y) the gripper approaches with, cycled over sequences: |Δ| below and above the
# 10 mm tolerance alternate
APPROACH_OFFSETS_MM = ((4.0, -3.0), (18.0, 4.0), (-5.0, 6.0), (-6.0, -22.0), (2.0, 8.0), (-25.0, 12.0))
APPROACH_FRAMES = 6


class GripperOffImage(ValueError):
    """An approach scene whose gripper, placed at the designed offset, falls outside the image."""


def approach_sequence(rng: np.random.Generator, size: tuple[int, int], camera: Camera, offset_mm: tuple[float, float],
                      frames: int = APPROACH_FRAMES, noise: bool = True):
    """Frames of the gripper rising under one ripe fruit, its centre held at ``offset_mm`` (arm x, y)
    from the fruit's point, i.e. ``Δ = p − e ≈ offset``. Yields ``(image, instances, depths, depth)``.

    Raises:
        GripperOffImage: the scene leaves no room for the gripper at that offset (draw another one).
    """
    from harvest.datasets.synth.common import apply_camera
    from harvest.datasets.synth.fault import gripper_patch, fault_scene
    from harvest.datasets.synth.scene import render_layers

    width, height = size
    scene = fault_scene(rng, size, with_hand=False)
    while not scene.fruits:
        scene = fault_scene(rng, size, with_hand=False)
    _, instances = render_layers(scene.layers, scene.background)
    fruit_instances = [inst for inst in instances if inst.cls == 0]
    depths = instance_depths(rng, instances)
    if not fruit_instances:
        return
    # the lowest fruit in the image is the one approached; it is made ripe
    target = max(fruit_instances, key=lambda inst: float(np.nonzero(inst.full_mask(width, height))[0].mean()))
    scene.layers[target.layer].ripeness = max(float(scene.layers[target.layer].ripeness), 0.95)
    rows, cols = np.nonzero(target.full_mask(width, height))
    z_fruit = depths[target.layer]
    p = camera.to_arm(camera.deproject(float(cols.mean()), float(rows.mean()), z_fruit))
    hand_width = max(cols.max() - cols.min() + 1, 6) * 1.3
    shape_state = rng.bit_generator.state  # every frame draws the same gripper
    colour_rng = rng
    t_arm = camera.T_arm_camera
    for k in range(frames):
        cover = 2.2 - 1.5 * k / max(frames - 1, 1)  # from well below the fruit up to enclosing its lower part
        top_y = float(rows.max()) - (rows.max() - rows.min()) * (1 - cover)
        shape = np.random.default_rng()
        shape.bit_generator.state = shape_state
        patch = gripper_patch(shape, float(cols.mean()), top_y, hand_width, height)
        for _ in range(2):  # place the patch so its visible centroid sits at the wanted arm x, y
            py0, px0 = max(patch.y0, 0), max(patch.x0, 0)
            sub = patch.mask[py0 - patch.y0:height - patch.y0, px0 - patch.x0:width - patch.x0]
            pr, pc = np.nonzero(sub)
            if not pr.size:
                raise GripperOffImage("the gripper patch left the image; draw another scene")
            u_e, v_e = pc.mean() + px0, pr.mean() + py0
            # arm y of a camera point at depth Z on row v: Z·(R[1,1]·(v−cy)/fy + R[1,2]) + t_y
            r = t_arm[1, 1] * (v_e - camera.cy) / camera.fy + t_arm[1, 2]
            z_hand = int(round((p[1] - offset_mm[1] - t_arm[1, 3]) / r))
            want_u = camera.cx + (p[0] - offset_mm[0] - t_arm[0, 3]) * camera.fx / z_hand
            patch.x0 += int(round(want_u - u_e))
        layers = scene.layers + [patch]
        canvas, frame_instances = render_layers(layers, scene.background)
        frame_depths = {**depths, len(layers) - 1: z_hand}
        image = apply_camera(canvas, colour_rng, scene.lighting)
        depth = render_depth(frame_instances, frame_depths, size, camera, rng, noise)
        yield image, frame_instances, frame_depths, depth
