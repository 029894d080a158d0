"""COCO results files (``PRED.json``): read and validate them, write them from detections.

A COCO results file is a JSON list with one object per predicted instance::

    {"image_id": "img_0001",          # the image file's stem (an int is matched to a numeric stem)
     "category_id": 1,                # class id + 1 (see below); --category-offset reads other files
     "bbox": [x, y, w, h],            # pixels, top-left corner and size
     "score": 0.87,                   # confidence in [0, 1]
     "segmentation": {...} | [[...]], # optional: RLE {"size": [H, W], "counts": str | list} or polygons
     "ripeness": 0.91}                # optional: SRR-Net's ripeness score; null = none

**The toolkit's one COCO id convention** (every COCO file it writes or reads by default:
``harvest data export-coco``, ``harvest predict --save-coco``, ``harvest eval detections``):

- ``image_id`` is the image file's stem, a string (``"img_0001"`` for ``img_0001.jpg``); two
  images of one split with the same stem are refused. :func:`coco_image_id`.
- ``category_id`` is the class id + 1 (``CATEGORY_OFFSET``): ids start at 1 as in COCO, ``names[0]``
  is category 1. :func:`coco_category_id`.

So pycocotools' ``COCOeval`` scores a ``predict --save-coco`` file against the ``export-coco``
file of the same split directly. Files with 0-based ids (earlier harvest builds wrote them)
are read with ``--category-offset 0``: class id = category_id − offset.

Either every entry has a ``segmentation`` or none has (boxes only); a mixed file is an error,
because mask AP over a subset of the predictions would be meaningless.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harvest.errors import HarvestError
from harvest.datasets.images import pixel_limit
from harvest.engine.jsontext import parse_json
from harvest.datasets.rle import polygons_to_mask, rle_decode, rle_encode, rle_runs

CATEGORY_OFFSET = 1  # COCO category_id = class id + 1 (module docstring: the one convention)
ENTRY_KEYS = ("image_id", "category_id", "bbox", "score")
OPTIONAL_KEYS = ("segmentation", "ripeness")


def coco_image_id(image: str | Path) -> str:
    """The COCO ``image_id`` of an image file (or of a stem): the file's stem, as a string."""
    return Path(image).stem if isinstance(image, Path) else str(image)


def coco_category_id(class_id: int) -> int:
    """The COCO ``category_id`` of a class id: ``class_id + CATEGORY_OFFSET`` (COCO numbers from 1)."""
    return int(class_id) + CATEGORY_OFFSET


@dataclass
class ImagePredictions:
    """The predictions of one image, in file order.

    Attributes:
        boxes: (M, 4) float64 xyxy pixels.  scores: (M,) float64.
        category_ids: (M,) int64 as written in the file (before any offset).
        ripeness: (M,) float64, NaN where absent.
        segmentations: M raw COCO segmentations (RLE dict or polygon list), or [] for boxes only.
        entries: (M,) int64, each prediction's 0-based index in the file (for messages).
    """

    boxes: np.ndarray
    scores: np.ndarray
    category_ids: np.ndarray
    ripeness: np.ndarray
    segmentations: list
    entries: np.ndarray


@dataclass
class CocoResults:
    """A validated COCO results file, grouped by image.

    Attributes:
        path: the file read.
        images: image_id (str or int, as written) → :class:`ImagePredictions`.
        has_segmentation: whether the entries carry masks.
        count: number of entries.
    """

    path: Path
    images: dict = field(default_factory=dict)
    has_segmentation: bool = False
    count: int = 0


def read_coco_results(path: str | Path) -> CocoResults:
    """Read and validate a COCO results file.

    Raises:
        HarvestError: missing/unreadable file, invalid JSON (with its line), not a list, or an
            entry with a missing or malformed field; messages name the file and the 0-based
            entry index and say what the field must be.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise HarvestError("predictions file not found; pass a COCO results JSON (e.g. from "
                           "'harvest predict srrnet --save-coco')", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise HarvestError(f"cannot read predictions file ({getattr(exc, 'strerror', None) or exc})", path) from None
    raw = parse_json(text, path)
    if isinstance(raw, dict) and "annotations" in raw:
        raise HarvestError("this is a COCO dataset file (it has 'annotations'); pass a COCO results list "
                           "[{image_id, category_id, bbox, score}, ...]", path)
    if not isinstance(raw, list):
        raise HarvestError("a COCO results file must be a JSON list of {image_id, category_id, bbox, score} "
                           "objects", path)
    grouped: dict = {}
    with_seg = None
    for index, entry in enumerate(raw):
        parsed = _parse_entry(entry, index, path)
        has = parsed["segmentation"] is not None
        if with_seg is None:
            with_seg = has
        elif has != with_seg:
            first = "has a segmentation" if with_seg else "has none"
            raise HarvestError(f"entry {index}: {'has no' if not has else 'has a'} 'segmentation' but entry 0 "
                               f"{first}; give every entry a segmentation or none", path)
        grouped.setdefault(parsed["image_id"], []).append(parsed)
    results = CocoResults(path, {}, bool(with_seg), len(raw))
    for image_id, items in grouped.items():
        results.images[image_id] = ImagePredictions(
            boxes=np.array([it["box"] for it in items], np.float64).reshape(-1, 4),
            scores=np.array([it["score"] for it in items], np.float64),
            category_ids=np.array([it["category_id"] for it in items], np.int64),
            ripeness=np.array([it["ripeness"] for it in items], np.float64),
            segmentations=[it["segmentation"] for it in items] if with_seg else [],
            entries=np.array([it["index"] for it in items], np.int64),
        )
    return results


def _parse_entry(entry, index: int, path: Path) -> dict:
    """Validate one results entry; return its fields normalised (box as xyxy)."""
    def fail(message: str):
        raise HarvestError(f"entry {index}: {message}", path)

    if not isinstance(entry, dict):
        fail(f"must be an object with {', '.join(ENTRY_KEYS)}, got {type(entry).__name__}")
    missing = [k for k in ENTRY_KEYS if k not in entry]
    if missing:
        fail(f"missing {', '.join(repr(k) for k in missing)}; every entry needs {', '.join(ENTRY_KEYS)}")
    image_id = entry["image_id"]
    if isinstance(image_id, bool) or not isinstance(image_id, (str, int)) or image_id == "":
        fail("'image_id' must be the image file's stem (a string such as \"img_0001\")")
    category_id = entry["category_id"]
    if isinstance(category_id, float) and category_id.is_integer():
        category_id = int(category_id)
    if isinstance(category_id, bool) or not isinstance(category_id, int):
        fail(f"'category_id' must be an integer class id, got {category_id!r}")
    bbox = entry["bbox"]
    if not (isinstance(bbox, list) and len(bbox) == 4 and all(_finite(v) for v in bbox)):
        fail(f"'bbox' must be [x, y, width, height] with 4 finite numbers in pixels, got {_short(bbox)}")
    x, y, w, h = (float(v) for v in bbox)
    if w < 0 or h < 0:
        fail(f"'bbox' width and height must be >= 0, got {_short(bbox)} (is it [x1, y1, x2, y2]? "
             "COCO boxes are [x, y, width, height])")
    score = entry["score"]
    if not _finite(score) or not 0.0 <= float(score) <= 1.0:
        fail(f"'score' must be a confidence in [0, 1], got {_short(score)}")
    ripeness = entry.get("ripeness")
    if ripeness is not None and not _finite(ripeness):
        fail(f"'ripeness' must be a finite number or null, got {_short(ripeness)}")
    segmentation = entry.get("segmentation")
    if segmentation is not None:
        _check_segmentation(segmentation, fail)
    return {"index": index, "image_id": image_id, "category_id": category_id, "box": [x, y, x + w, y + h],
            "score": float(score), "ripeness": float("nan") if ripeness is None else float(ripeness),
            "segmentation": segmentation}


def _check_segmentation(segmentation, fail) -> None:
    if isinstance(segmentation, dict):
        try:
            height, width, _ = rle_runs(segmentation)  # validated without decoding the mask
        except ValueError as exc:
            fail(f"'segmentation' is not a valid RLE ({exc})")
        if height * width > pixel_limit():
            fail(f"'segmentation' RLE size {height}x{width} is larger than any image harvest reads "
                 f"({pixel_limit()} pixels); masks must be at the image's resolution")
        return
    if isinstance(segmentation, list):
        parts = segmentation if segmentation and isinstance(segmentation[0], list) else [segmentation]
        for part in parts:
            if not (isinstance(part, list) and all(_finite(v) for v in part)):
                fail("'segmentation' polygons must be lists of finite numbers [x1, y1, x2, y2, ...] in pixels")
            if len(part) % 2 or len(part) < 6:
                fail(f"'segmentation' polygon has {len(part)} numbers; it needs an even count of at least 6 "
                     "(3 or more x, y vertices)")
        return
    fail("'segmentation' must be an RLE object {size, counts} or a list of polygons [[x1, y1, ...], ...]")


def segmentation_to_mask(segmentation, hw: tuple[int, int], path: str | Path, index: int) -> np.ndarray:
    """Decode one validated COCO segmentation to an (H, W) bool mask at the image's size.

    Raises:
        HarvestError: an RLE whose size differs from the image's (names file and entry).
    """
    height, width = int(hw[0]), int(hw[1])
    if isinstance(segmentation, dict):
        size = [int(v) for v in segmentation["size"]]
        if size != [height, width]:
            raise HarvestError(f"entry {index}: RLE size {size} differs from the image's size [{height}, {width}] "
                               "([height, width]); masks must be at the original image resolution", path)
        return rle_decode(segmentation)
    parts = segmentation if segmentation and isinstance(segmentation[0], list) else [segmentation]
    return polygons_to_mask([np.asarray(p, np.float64).reshape(-1, 2) for p in parts], height, width)


def detections_to_coco(image_id: str, boxes, scores, classes, masks=None, ripeness=None,
                       category_offset: int = CATEGORY_OFFSET) -> list[dict]:
    """COCO results entries for one image's detections (what ``predict --save-coco`` writes).

    Args:
        image_id: the image file's stem.
        boxes: (M, 4) xyxy pixels.  scores: (M,) in [0, 1].  classes: (M,) int class ids.
        masks: optional (M, H, W) bool full-resolution masks → compressed RLE segmentations.
        ripeness: optional (M,) ripeness scores (NaN → no ``ripeness`` key).
        category_offset: added to class ids (default ``CATEGORY_OFFSET``, the toolkit's convention).

    Returns:
        M dicts with image_id, category_id, bbox [x, y, w, h], score (+ segmentation, ripeness).
    """
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    scores = np.asarray(scores, np.float64).reshape(-1)
    classes = np.asarray(classes, np.int64).reshape(-1)
    out = []
    for i in range(boxes.shape[0]):
        x0, y0, x1, y1 = (round(float(v), 2) for v in boxes[i])
        entry = {"image_id": coco_image_id(image_id), "category_id": int(classes[i]) + int(category_offset),
                 "bbox": [x0, y0, round(x1 - x0, 2), round(y1 - y0, 2)], "score": round(float(scores[i]), 5)}
        if masks is not None:
            entry["segmentation"] = rle_encode(np.asarray(masks[i], bool))
        if ripeness is not None and math.isfinite(float(ripeness[i])):
            entry["ripeness"] = round(float(ripeness[i]), 4)
        out.append(entry)
    return out


def write_coco_results(path: str | Path, entries: list[dict]) -> Path:
    """Write a COCO results list as JSON (atomically: a crash never leaves half a file)."""
    from harvest.engine.durable import durable_write_text as atomic_write_text

    path = Path(path)
    atomic_write_text(path, json.dumps(entries, separators=(",", ":")) + "\n")
    return path


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _short(value) -> str:
    text = json.dumps(value) if not isinstance(value, float) or math.isfinite(value) else str(value)
    return text if len(text) <= 40 else text[:37] + "..."
