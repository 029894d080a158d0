"""``harvest eval detections``: score a COCO results file against a YOLO-seg dataset split.

The ground truth comes from the dataset loader (label polygons → pixels, tight boxes, ripeness
with NaN unknown; images are never decoded, only their headers read for the size), the
predictions from :mod:`harvest.srrnet.coco`, and both go through the same
:class:`~harvest.srrnet.metrics.DetectionEvaluator` that ``eval srrnet`` uses, so another tool's
predictions are compared on equal terms.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from harvest.engine.tables import Table
from harvest.errors import HarvestError
from harvest.srrnet.coco import CATEGORY_OFFSET, CocoResults, read_coco_results, segmentation_to_mask
from harvest.srrnet.metrics import CroppedMask, DetectionEvaluator

METRIC_KEYS = ("P", "R", "mAP50", "mAP50_95")
METHOD_NOTE = ("AP: COCO 101-point interpolation, IoU 0.50:0.05:0.95, greedy matching by score, "
               "maxDets 100 per image and class, area 'all' (= COCOeval's AP / AP50)")


def evaluate_detections(pred: str | Path, data: str | Path, split: str = "val",
                        category_offset: int = CATEGORY_OFFSET) -> tuple[dict, list[str]]:
    """Score ``pred`` (COCO results JSON) against split ``split`` of dataset ``data``.

    Args:
        pred: COCO results file; ``image_id`` is the image file's stem.
        data: dataset YAML or a folder holding one.
        split: which split's labels are the ground truth.
        category_offset: class id = ``category_id`` − offset (1: the toolkit's convention, COCO ids
            from 1, what ``predict --save-coco`` writes; 0: ids as in the dataset's names).

    Returns:
        ``(results, notes)``: the :meth:`DetectionEvaluator.compute` dict (per class name and
        "all"), and notes for the table (skipped images, the method).

    Raises:
        HarvestError: bad DATA or PRED.json, an ``image_id`` that is not an image of the split,
            a ``category_id`` outside the classes, a mask of the wrong size.
    """
    from harvest.datasets.cache import load_split
    from harvest.datasets.seg_dataset import warn_skipped
    from harvest.datasets.transforms import tight_boxes
    from harvest.datasets.yolo import load_data_yaml

    spec = load_data_yaml(data)
    results = read_coco_results(pred)  # validate the file before the (possibly long) dataset scan
    scan = load_split(spec, split)
    skipped = warn_skipped(split, scan.entries, scan.split_problems)
    entries = {}
    unusable = set()
    for entry in scan.entries:
        stem = entry.image.stem
        if stem in entries or stem in unusable:
            raise HarvestError(f"two images of split '{split}' have the stem '{stem}', so COCO image_id "
                               f"'{stem}' is ambiguous; rename one of them", entry.image)
        if entry.usable:
            entries[stem] = entry
        else:
            unusable.add(stem)
    if not entries:
        raise HarvestError(f"split '{split}' has no usable image; run 'harvest data check' on it", spec.yaml_path)

    names = spec.names
    by_image = _assign_images(results, entries, unusable, split, spec.yaml_path)
    evaluator = DetectionEvaluator(len(names), names)
    dropped = 0
    for stem, entry in entries.items():
        height, width = entry.height, entry.width
        polygons = [p * np.array([width, height], np.float32) for p in entry.rows.polygons]
        gt = {"boxes": tight_boxes(polygons), "classes": entry.rows.classes, "polygons": polygons,
              "ripeness": entry.rows.ripeness, "hw": (height, width)}
        evaluator.add(stem, gt, _predictions(results, by_image.get(stem), len(names), category_offset,
                                             (height, width)))
    for stem in unusable:
        if stem in by_image:
            dropped += int(len(results.images[by_image[stem]].scores))
    notes = []
    if skipped:
        notes.append(f"{skipped} unusable image(s) of split '{split}' left out"
                     + (f" with their {dropped} prediction(s)" if dropped else "")
                     + " (see 'harvest data check')")
    if not results.has_segmentation and results.count:
        notes.append("predictions have no 'segmentation': box metrics only")
    notes.append(METHOD_NOTE)
    return evaluator.compute(), notes


def _assign_images(results: CocoResults, entries: dict, unusable: set, split: str, yaml_path: Path) -> dict:
    """Map each ``image_id`` in the results to an image stem of the split (stem → image_id key)."""
    known = set(entries) | unusable
    numeric = {}
    for stem in known:
        if stem.isdigit():
            numeric.setdefault(int(stem), []).append(stem)
    out = {}
    for image_id, preds in results.images.items():
        stem = str(image_id)
        if stem not in known and isinstance(image_id, int) and len(numeric.get(image_id, [])) == 1:
            stem = numeric[image_id][0]  # integer ids match zero-padded numeric stems (7 → "0007")
        if stem not in known:
            examples = ", ".join(f"'{s}'" for s in sorted(known)[:3])
            raise HarvestError(f"entry {int(preds.entries[0])}: image_id {image_id!r} is not an image of split "
                               f"'{split}' of {yaml_path} (its image ids are file stems such as {examples}); "
                               "score against the split the predictions came from (--split) or remove "
                               "entries of other images", results.path)
        if stem in out:
            raise HarvestError(f"entry {int(preds.entries[0])}: image_id {image_id!r} and {out[stem]!r} both name "
                               f"image '{stem}'; use one id per image", results.path)
        out[stem] = image_id
    return out


def _predictions(results: CocoResults, image_id, num_classes: int, offset: int, hw: tuple[int, int]) -> dict:
    """The evaluator's ``pred`` dict for one image (empty when the image has no predictions)."""
    if image_id is None:
        return {"boxes": np.zeros((0, 4)), "scores": np.zeros(0), "classes": np.zeros(0, np.int64)}
    preds = results.images[image_id]
    classes = preds.category_ids - int(offset)
    bad = np.flatnonzero((classes < 0) | (classes >= num_classes))
    if bad.size:
        index = int(preds.entries[bad[0]])
        category = int(preds.category_ids[bad[0]])
        hint = (" (1-based ids? use --category-offset 1)" if offset == 0 and category == num_classes else
                " (0-based ids? use --category-offset 0)"
                if offset == 1 and category == 0 else "")
        raise HarvestError(f"entry {index}: category_id {category} is not a class of the dataset: with "
                           f"--category-offset {offset} category ids must be {offset}..{num_classes - 1 + offset}"
                           f"{hint}", results.path)
    out = {"boxes": preds.boxes, "scores": preds.scores, "classes": classes, "ripeness": preds.ripeness}
    if results.has_segmentation:
        # decode and crop one mask at a time: memory stays at one full-resolution mask
        out["masks"] = [CroppedMask.from_mask(segmentation_to_mask(seg, hw, results.path, int(index)))
                        for seg, index in zip(preds.segmentations, preds.entries)]
    return out


def detections_table(results: dict, names: Sequence[str], title: str, notes: Sequence[str] = ()) -> Table:
    """A terminal/JSON/CSV/MD table of :meth:`DetectionEvaluator.compute` results.

    Rows: one per class, then "all". Columns: instances, box P/R/mAP50/mAP50-95, the same for
    masks when present, ripeness MAE. ``Table.data`` is ``results`` itself (paper key names).
    """
    kinds = [k for k in ("box", "mask") if k in results["all"]]
    columns = ["class", "instances"]
    for kind in kinds:
        columns += [f"{kind} P", f"{kind} R", f"{kind} mAP50", f"{kind} mAP50-95"]
    columns.append("ripeness MAE")
    rows = []
    for key in list(names) + ["all"]:
        record = results[key]
        row = [key, record["instances"]]
        for kind in kinds:
            row += [_cell(record[kind][m]) for m in METRIC_KEYS]
        row.append(_cell(record.get("ripeness_MAE")))
        rows.append(row)
    table_notes = list(notes)
    confs = [f"{kind} {results['all'][kind]['conf']:.3f}" for kind in kinds
             if results["all"][kind].get("conf") is not None]
    if confs:
        table_notes.insert(0, "P and R at the confidence of maximum mean F1 over classes: " + ", ".join(confs))
    return Table(title=title, columns=columns, rows=rows, notes=table_notes, data=results, digits=3)


def eval_detections_table(pred: str | Path, data: str | Path, split: str = "val",
                          category_offset: int = CATEGORY_OFFSET) -> Table:
    """What ``harvest eval detections`` prints: :func:`evaluate_detections` as a :class:`Table`."""
    results, notes = evaluate_detections(pred, data, split, category_offset)
    names = [key for key in results if key != "all"]  # compute() keeps the dataset's class order
    title = f"detections {Path(pred).name} vs {split} ({results['all']['images']} images)"
    return detections_table(results, names, title, notes)


def _cell(value):
    return float("nan") if value is None else value
