"""Our AP agrees with pycocotools' COCOeval (bbox and segm) on random-but-realistic inputs.

pycocotools is a dev extra; the test is skipped without it. Scenes: strawberries (small
ellipses) and a hand (a big quadrilateral) per image; predictions jitter the ground truth,
miss some, duplicate some, and add false positives, with scores loosely tied to quality.
"""

import contextlib
import io

import numpy as np
import pytest

from harvest.srrnet.metrics import DetectionEvaluator
from harvest.datasets.rle import polygons_to_mask, rle_encode

pytest.importorskip("pycocotools")
from pycocotools.coco import COCO  # noqa: E402
from pycocotools.cocoeval import COCOeval  # noqa: E402

NAMES = ["strawberry", "hand"]
HW = (96, 128)


def _ellipse(rng, cx, cy, rx, ry, k=12):
    angles = np.linspace(0, 2 * np.pi, k, endpoint=False)
    pts = np.stack([cx + rx * np.cos(angles), cy + ry * np.sin(angles)], 1)
    return np.clip(pts + rng.normal(0, 0.4, pts.shape), 0, [HW[1], HW[0]])


def _instance(rng, cls):
    if cls == 0:
        return _ellipse(rng, rng.uniform(10, 118), rng.uniform(10, 86), rng.uniform(4, 14), rng.uniform(5, 16))
    x0, y0 = rng.uniform(0, 60), rng.uniform(0, 40)
    w, h = rng.uniform(30, 60), rng.uniform(25, 50)
    return np.array([[x0, y0], [x0 + w, y0 + rng.uniform(-3, 3)], [x0 + w, y0 + h], [x0 + rng.uniform(0, 5), y0 + h]])


def _box(poly):
    return np.array([poly[:, 0].min(), poly[:, 1].min(), poly[:, 0].max(), poly[:, 1].max()])


def _scene(rng, num_images=24):
    images = []
    for _ in range(num_images):
        classes = [0] * int(rng.integers(0, 6)) + [1] * int(rng.integers(0, 2))
        gt_polys = [_instance(rng, c) for c in classes]
        preds = []  # (poly, cls, score)
        for poly, c in zip(gt_polys, classes):
            if rng.random() < 0.15:
                continue  # missed
            scale = rng.normal(1.0, 0.08)
            centre = poly.mean(0)
            jittered = centre + (poly - centre) * scale + rng.normal(0, 1.5, 2)
            quality = 1 - abs(scale - 1)
            preds.append((jittered, c, float(np.clip(quality * rng.uniform(0.5, 1.0), 0.01, 1))))
            if rng.random() < 0.1:  # duplicate
                preds.append((jittered + rng.normal(0, 2, 2), c, float(rng.uniform(0.05, 0.6))))
        for _ in range(int(rng.integers(0, 3))):  # false positives
            c = int(rng.integers(0, 2))
            preds.append((_instance(rng, c), c, float(rng.uniform(0.01, 0.7))))
        images.append((gt_polys, classes, preds))
    return images


def _ours(images):
    ev = DetectionEvaluator(2, NAMES)
    for i, (gt_polys, classes, preds) in enumerate(images):
        gt = {"boxes": np.array([_box(p) for p in gt_polys]).reshape(-1, 4), "classes": np.array(classes, int),
              "polygons": gt_polys, "hw": HW}
        pred = {"boxes": np.array([_box(p) for p, _, _ in preds]).reshape(-1, 4),
                "classes": np.array([c for _, c, _ in preds], int),
                "scores": np.array([s for _, _, s in preds]),
                "polygons": [p for p, _, _ in preds]}
        ev.add(i, gt, pred)
    return ev.compute()


def _cocoeval(images, iou_type):
    """Per-class (mAP50_95, mAP50) from COCOeval; masks passed as RLE of the same rasterisation."""
    gt = {"images": [{"id": i, "height": HW[0], "width": HW[1]} for i in range(len(images))],
          "categories": [{"id": k, "name": n} for k, n in enumerate(NAMES)], "annotations": []}
    results = []
    for i, (gt_polys, classes, preds) in enumerate(images):
        for poly, c in zip(gt_polys, classes):
            x0, y0, x1, y1 = _box(poly)
            mask = polygons_to_mask(poly, *HW)
            gt["annotations"].append({"id": len(gt["annotations"]) + 1, "image_id": i, "category_id": c,
                                      "bbox": [x0, y0, x1 - x0, y1 - y0], "area": float(mask.sum()),
                                      "iscrowd": 0, "segmentation": rle_encode(mask)})
        for poly, c, score in preds:
            x0, y0, x1, y1 = _box(poly)
            results.append({"image_id": i, "category_id": c, "bbox": [x0, y0, x1 - x0, y1 - y0],
                            "score": score, "segmentation": rle_encode(polygons_to_mask(poly, *HW))})
    with contextlib.redirect_stdout(io.StringIO()):
        coco_gt = COCO()
        coco_gt.dataset = gt
        coco_gt.createIndex()
        coco_dt = coco_gt.loadRes(results)
        ev = COCOeval(coco_gt, coco_dt, iou_type)
        ev.evaluate()
        ev.accumulate()
    precision = ev.eval["precision"]  # (T, R, K, A, M); area 'all' = 0, maxDets 100 = -1
    out = {}
    for k, name in enumerate(NAMES):
        p = precision[:, :, k, 0, -1]
        out[name] = (float(p[p > -1].mean()), float(precision[0, :, k, 0, -1].mean()))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_box_and_mask_ap_agree_with_cocoeval(seed):
    images = _scene(np.random.default_rng(seed))
    ours = _ours(images)
    for iou_type, kind in (("bbox", "box"), ("segm", "mask")):
        reference = _cocoeval(images, iou_type)
        for name in NAMES:
            ap, ap50 = reference[name]
            # the contract is 0.02; the matching and interpolation are the same as
            # COCOeval's, so the numbers agree to rounding
            assert ours[name][kind]["mAP50_95"] == pytest.approx(ap, abs=0.02), (kind, name)
            assert ours[name][kind]["mAP50"] == pytest.approx(ap50, abs=0.02), (kind, name)
            assert ours[name][kind]["mAP50_95"] == pytest.approx(ap, abs=1e-9), (kind, name)
            assert ours[name][kind]["mAP50"] == pytest.approx(ap50, abs=1e-9), (kind, name)
    # the scenes are realistic, not degenerate: AP strictly between 0 and 1
    assert 0.2 < ours["all"]["box"]["mAP50_95"] < 0.95
