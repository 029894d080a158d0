"""Inputs of the importers, written by the tests themselves: a COCO file and instance-ID PNGs.

Both are 96 × 64 (W × H) images small enough to train on in seconds.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from harvest.datasets.rle import mask_to_counts, rle_encode

W, H = 96, 64
COCO_CATEGORIES = [{"id": 1, "name": "b_green"}, {"id": 2, "name": "b_half_ripened"},
                   {"id": 3, "name": "b_fully_ripened"}, {"id": 4, "name": "gripper"}]
RIPENESS_MAP = "b_green=0.0,b_half_ripened=0.5,b_fully_ripened=1.0"
CLASSES = "b_green=strawberry,b_half_ripened=strawberry,b_fully_ripened=strawberry,gripper=hand"


def disk(cx: float, cy: float, r: float) -> np.ndarray:
    yy, xx = np.mgrid[0:H, 0:W]
    return (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 <= r * r


def rect(x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    m = np.zeros((H, W), bool)
    m[y0:y1, x0:x1] = True
    return m


def _write_png(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", image)
    assert ok
    path.write_bytes(buf.tobytes())


def _paint(masks: list[np.ndarray], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.full((H, W, 3), 50, np.uint8)
    img[:] += rng.integers(0, 20, (H, W, 1), dtype=np.uint8)
    for m in masks:
        img[m] = rng.integers(80, 255, 3)
    return img


def write_coco(root: Path) -> dict:
    """``root/images/*.png`` + ``root/instances.json``: polygons (one and two parts), compressed and
    uncompressed RLE, an iscrowd RLE, a ripeness attribute and a background image.

    Returns:
        the facts the tests check: per image, the masks of the kept instances and their ripeness.
    """
    square = [[10, 10, 30, 10, 30, 30, 10, 30]]
    two_parts = [[40, 10, 50, 10, 50, 20, 40, 20], [60, 30, 75, 30, 75, 45, 60, 45]]
    round_mask = disk(30, 40, 12)
    box_mask = rect(60, 5, 80, 25)
    crowd_mask = rect(5, 50, 40, 60)
    images = [{"id": 1, "file_name": "img1.png", "width": W, "height": H},
              {"id": 2, "file_name": "sub/img2.png", "width": W, "height": H},
              {"id": 3, "file_name": "img3.png", "width": W, "height": H},
              {"id": 4, "file_name": "bg.png", "width": W, "height": H}]
    uncompressed = {"size": [H, W], "counts": [int(v) for v in mask_to_counts(box_mask)]}
    annotations = [
        {"id": 1, "image_id": 1, "category_id": 3, "iscrowd": 0, "segmentation": square, "bbox": [10, 10, 20, 20]},
        {"id": 2, "image_id": 1, "category_id": 1, "iscrowd": 0, "segmentation": two_parts},
        {"id": 3, "image_id": 2, "category_id": 2, "iscrowd": 0, "segmentation": rle_encode(round_mask)},
        {"id": 4, "image_id": 2, "category_id": 4, "iscrowd": 0, "segmentation": uncompressed},
        {"id": 5, "image_id": 2, "category_id": 1, "iscrowd": 1, "segmentation": rle_encode(crowd_mask)},
        {"id": 6, "image_id": 3, "category_id": 3, "iscrowd": 0, "attributes": {"ripeness": 0.9},
         "segmentation": [[20, 20, 70, 20, 70, 50, 20, 50]]},
    ]
    poly_mask = rect(10, 10, 30, 30)
    two_mask = rect(40, 10, 50, 20) | rect(60, 30, 75, 45)
    big_mask = rect(20, 20, 70, 50)
    _write_png(root / "images" / "img1.png", _paint([poly_mask, two_mask], 1))
    _write_png(root / "images" / "sub" / "img2.png", _paint([round_mask, box_mask, crowd_mask], 2))
    _write_png(root / "images" / "img3.png", _paint([big_mask], 3))
    _write_png(root / "images" / "bg.png", _paint([], 4))
    (root / "instances.json").write_text(json.dumps({"images": images, "annotations": annotations,
                                                     "categories": COCO_CATEGORIES}))
    return {"img1": [(0, 1.0, poly_mask), (0, 0.0, two_mask)],
            "img2": [(0, 0.5, round_mask), (1, None, box_mask)],
            "img3": [(0, 0.9, big_mask)], "bg": []}


def write_instance_pngs(root: Path) -> dict:
    """``root/img/*.png`` + ``root/label/*.png`` (StrawDI_Db1 style: pixel value = instance id,
    0 background; ids 1-99 strawberries, 100-199 the gripper).

    m1: strawberry 1 partly hidden behind the gripper 100 (occluded: its visible part only);
    m2: strawberry 5 cut in two by the gripper's finger 101 (a split instance, two parts);
    m3: strawberry 7 with a hole (a leaf, id 0, inside it) and strawberry 8 beside it.

    Returns:
        per image stem, the (class, visible mask) of every instance.
    """
    labels = {}
    ids = np.zeros((H, W), np.uint16)
    berry = disk(35, 32, 18)
    hand = rect(40, 0, 70, 40)
    ids[berry] = 1
    ids[hand] = 100
    labels["m1"] = (ids, {1: (0, berry & ~hand), 100: (1, hand)})
    ids = np.zeros((H, W), np.uint16)
    berry = disk(48, 32, 20)
    finger = rect(44, 0, 52, 64)
    ids[berry] = 5
    ids[finger] = 101
    labels["m2"] = (ids, {5: (0, berry & ~finger), 101: (1, finger)})
    ids = np.zeros((H, W), np.uint16)
    ring = disk(30, 32, 18) & ~disk(30, 32, 6)
    other = disk(75, 20, 10)
    ids[ring] = 7
    ids[other] = 8
    labels["m3"] = (ids, {7: (0, ring), 8: (0, other)})
    facts = {}
    for k, (stem, (ids, instances)) in enumerate(labels.items()):
        _write_png(root / "label" / f"{stem}.png", ids.astype(np.uint8))
        _write_png(root / "img" / f"{stem}.png", _paint([m for _, m in instances.values()], 10 + k))
        facts[stem] = list(instances.values())
    return facts
