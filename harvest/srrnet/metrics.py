"""Detection and instance-segmentation metrics as the field computes them (COCO AP, YOLO's P/R).

What is computed, per class and for "all" (the mean over classes that have ground truth):

- **mAP50 / mAP50_95**: COCO-style average precision. Per image and class the predictions are
  sorted by descending score, cut to the top ``max_dets`` (100), and matched greedily: each
  prediction takes the still-unmatched ground-truth instance of its class with the highest IoU
  ≥ the threshold (each ground truth matched at most once, separately per IoU threshold).
  Over the whole set the precision/recall curve is made monotone (precision envelope) and
  sampled at 101 recall points 0, 0.01, ..., 1; AP is their mean. mAP50_95 averages AP over
  the IoU thresholds 0.50:0.05:0.95. Area range is COCO's 'all' and nothing is ``iscrowd``,
  so these equal COCOeval's headline ``AP`` / ``AP50`` (maxDets 100, area all) per class.
- **P / R**: as YOLO reports them: precision and recall at IoU 0.5 of the predictions whose
  score ≥ a confidence c, with c chosen once (for box and mask separately) where the mean F1
  over classes is largest. The F1-vs-confidence curve is sampled at 1000 confidences in
  [0, 1] and smoothed with a centred moving average over 0.1 of the range before the argmax,
  so one lucky threshold does not set the reported point.
- **ripeness_MAE**: mean |predicted − labelled| ripeness over predictions matched (box IoU ≥
  0.5, the same greedy matching) to instances whose ripeness is known (NaN excluded); defined
  for classes that carry ripeness (strawberry), ``None`` elsewhere; "all" pools every pair.
- **instances**: ground-truth instance count.

Mask IoU uses full-resolution masks, stored cropped to their tight box
(:class:`CroppedMask`) so memory grows with instance area, not with instances × image size.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from harvest.datasets.rle import polygons_to_mask

COCO_IOU_THRESHOLDS = np.linspace(0.5, 0.95, 10)
RECALL_POINTS = np.linspace(0.0, 1.0, 101)
CONF_POINTS = np.linspace(0.0, 1.0, 1000)  # confidence grid for the max-F1 choice
F1_SMOOTH_FRACTION = 0.1  # moving-average window, as a fraction of the confidence grid


def box_iou(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """IoU of every pair of xyxy boxes (pixels, continuous coordinates, no +1).

    Args:
        boxes_a: (M, 4) float. boxes_b: (N, 4) float.

    Returns:
        (M, N) float64 in [0, 1]; 0 where the union is empty.
    """
    a = np.asarray(boxes_a, np.float64).reshape(-1, 4)
    b = np.asarray(boxes_b, np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(axis=2)
    area_a = np.clip(a[:, 2:] - a[:, :2], 0, None).prod(axis=1)
    area_b = np.clip(b[:, 2:] - b[:, :2], 0, None).prod(axis=1)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


@dataclass(frozen=True)
class CroppedMask:
    """A full-resolution instance mask kept as its tight crop.

    Attributes:
        x0, y0: top-left pixel of the crop in the image.
        crop: (h, w) bool, the mask inside its tight box (0 x 0 for an empty mask).
        area: number of True pixels.
    """

    x0: int
    y0: int
    crop: np.ndarray
    area: int

    @staticmethod
    def from_mask(mask: np.ndarray) -> "CroppedMask":
        """Crop an (H, W) bool mask to its tight box."""
        rows = np.flatnonzero(mask.any(axis=1))
        if rows.size == 0:
            return CroppedMask(0, 0, np.zeros((0, 0), bool), 0)
        cols = np.flatnonzero(mask.any(axis=0))
        crop = np.ascontiguousarray(mask[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1], dtype=bool)
        return CroppedMask(int(cols[0]), int(rows[0]), crop, int(crop.sum()))

    @property
    def box(self) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) exclusive pixel bounds of the crop."""
        return self.x0, self.y0, self.x0 + self.crop.shape[1], self.y0 + self.crop.shape[0]


def to_cropped_masks(masks, hw: tuple[int, int]) -> list[CroppedMask]:
    """Normalise instance masks to :class:`CroppedMask` (full resolution ``hw`` = (H, W)).

    Args:
        masks: an (n, H, W) bool array, or a sequence whose items are each an (H, W) bool
            array, a polygon ((K, 2) pixel vertices or a list of parts), or a CroppedMask.
    """
    height, width = int(hw[0]), int(hw[1])
    if isinstance(masks, np.ndarray) and masks.ndim == 3:
        if masks.shape[1:] != (height, width):
            raise ValueError(f"masks are {masks.shape[1]}x{masks.shape[2]} but the image is {height}x{width};"
                             " evaluate on full-resolution masks")
        return [CroppedMask.from_mask(m.astype(bool, copy=False)) for m in masks]
    out = []
    for item in masks:
        if isinstance(item, CroppedMask):
            out.append(item)
        elif isinstance(item, np.ndarray) and item.ndim == 2 and item.shape == (height, width) and \
                item.dtype == bool:
            out.append(CroppedMask.from_mask(item))
        else:
            out.append(CroppedMask.from_mask(polygons_to_mask(item, height, width)))
    return out


def mask_iou(masks_a: Sequence[CroppedMask], masks_b: Sequence[CroppedMask]) -> np.ndarray:
    """IoU of every pair of instance masks, computed only where their crops overlap.

    Returns:
        (M, N) float64 in [0, 1]; 0 where the union is empty.
    """
    out = np.zeros((len(masks_a), len(masks_b)), np.float64)
    if not len(masks_a) or not len(masks_b):
        return out
    boxes_a = np.array([m.box for m in masks_a], np.int64)
    boxes_b = np.array([m.box for m in masks_b], np.int64)
    lt = np.maximum(boxes_a[:, None, :2], boxes_b[None, :, :2])
    rb = np.minimum(boxes_a[:, None, 2:], boxes_b[None, :, 2:])
    overlapping = np.all(rb > lt, axis=2)
    for i, j in zip(*np.nonzero(overlapping)):
        a, b = masks_a[i], masks_b[j]
        x0, y0 = lt[i, j]
        x1, y1 = rb[i, j]
        inter = np.count_nonzero(a.crop[y0 - a.y0:y1 - a.y0, x0 - a.x0:x1 - a.x0]
                                 & b.crop[y0 - b.y0:y1 - b.y0, x0 - b.x0:x1 - b.x0])
        union = a.area + b.area - inter
        out[i, j] = inter / union if union > 0 else 0.0
    return out


def match_greedy(iou: np.ndarray, thresholds: np.ndarray = COCO_IOU_THRESHOLDS) -> tuple[np.ndarray, np.ndarray]:
    """Match predictions (rows, already sorted by descending score) to ground truth (columns).

    Each prediction in turn takes the unmatched ground truth with the highest IoU ≥ the
    threshold; on equal IoU the later column wins, as in COCOeval. Done independently per
    threshold.

    Args:
        iou: (M, N) IoU of M score-sorted predictions with N ground-truth instances.
        thresholds: (T,) IoU thresholds.

    Returns:
        ``(tp, gt_index)``: (M, T) bool, True where the prediction is a true positive, and
        (M, T) int64, the matched ground-truth column or -1.
    """
    num_pred, num_gt = iou.shape
    thresholds = np.minimum(np.asarray(thresholds, np.float64), 1 - 1e-10)
    tp = np.zeros((num_pred, len(thresholds)), bool)
    gt_index = np.full((num_pred, len(thresholds)), -1, np.int64)
    if num_pred == 0 or num_gt == 0:
        return tp, gt_index
    taken = np.zeros((len(thresholds), num_gt), bool)  # per threshold: which GT are matched
    rows = np.arange(len(thresholds))
    for i in range(num_pred):  # score order matters, so predictions go one by one; thresholds at once
        candidates = np.where(taken, -1.0, iou[i][None, :])  # (T, N)
        # reversed argmax: the last column among equals, like COCOeval's '>=' scan
        j = num_gt - 1 - np.argmax(candidates[:, ::-1], axis=1)
        hit = candidates[rows, j] >= thresholds
        taken[rows[hit], j[hit]] = True
        tp[i] = hit
        gt_index[i] = np.where(hit, j, -1)
    return tp, gt_index


def average_precision(tp: np.ndarray, scores: np.ndarray, num_gt: int) -> np.ndarray:
    """COCO 101-point interpolated AP of one class over the whole set.

    Args:
        tp: (D, T) bool, true-positive flags per prediction and IoU threshold.
        scores: (D,) confidences (any order; sorted here, stable, descending).
        num_gt: ground-truth instances of the class.

    Returns:
        (T,) AP per threshold; NaN when ``num_gt`` is 0 (AP undefined; left out of means).
    """
    num_thresholds = tp.shape[1] if tp.ndim == 2 else len(COCO_IOU_THRESHOLDS)
    if num_gt == 0:
        return np.full(num_thresholds, np.nan)
    if tp.shape[0] == 0:
        return np.zeros(num_thresholds)
    order = np.argsort(-np.asarray(scores), kind="mergesort")
    tp_sum = np.cumsum(tp[order], axis=0, dtype=np.float64)  # (D, T)
    fp_sum = np.cumsum(~tp[order], axis=0, dtype=np.float64)
    recall = tp_sum / num_gt
    precision = tp_sum / (tp_sum + fp_sum + np.spacing(1))
    # envelope: precision at recall r is the best precision at any recall ≥ r
    precision = np.flip(np.maximum.accumulate(np.flip(precision, axis=0), axis=0), axis=0)
    ap = np.zeros(num_thresholds)
    for t in range(num_thresholds):
        idx = np.searchsorted(recall[:, t], RECALL_POINTS, side="left")
        sampled = np.where(idx < len(recall), precision[np.minimum(idx, len(recall) - 1), t], 0.0)
        ap[t] = sampled.mean()
    return ap


def interpolated_pr(tp50: np.ndarray, scores: np.ndarray, num_gt: int) -> np.ndarray:
    """The precision envelope of one class at IoU 0.5 sampled at the 101 recall points (the curve whose
    mean is AP50; 0 beyond the largest recall reached). (101,) array; zeros when ``num_gt`` is 0."""
    if num_gt == 0 or len(scores) == 0:
        return np.zeros(len(RECALL_POINTS))
    order = np.argsort(-np.asarray(scores), kind="mergesort")
    tp_sum = np.cumsum(np.asarray(tp50, bool)[order], dtype=np.float64)
    recall = tp_sum / num_gt
    precision = tp_sum / np.arange(1, len(tp_sum) + 1)
    precision = np.flip(np.maximum.accumulate(np.flip(precision)))
    idx = np.searchsorted(recall, RECALL_POINTS, side="left")
    return np.where(idx < len(recall), precision[np.minimum(idx, len(recall) - 1)], 0.0)


CONFUSION_CONF = 0.25  # detection confusion matrix: predictions at or above this score (ultralytics' default)
CONFUSION_IOU = 0.45   # ... paired one to one with ground truth of any class at box IoU >= this


def detection_confusion(gt_boxes: np.ndarray, gt_classes: np.ndarray, pred_boxes: np.ndarray,
                        pred_classes: np.ndarray, num_classes: int, iou_threshold: float = CONFUSION_IOU) -> np.ndarray:
    """One image's (K+1, K+1) detection confusion counts: rows the true class, columns the predicted one,
    index K = background. Pairs (any classes) are taken by descending IoU >= ``iou_threshold``, each
    ground truth and prediction at most once; an unpaired ground truth counts as predicted background
    (missed), an unpaired prediction as true background (a false detection)."""
    matrix = np.zeros((num_classes + 1, num_classes + 1), np.int64)
    iou = box_iou(pred_boxes, gt_boxes) if len(pred_boxes) and len(gt_boxes) else np.zeros((len(pred_boxes), len(gt_boxes)))
    pi, gi = np.nonzero(iou >= iou_threshold)
    order = np.argsort(-iou[pi, gi], kind="mergesort")
    used_p, used_g = set(), set()
    for k in order:
        p, g = int(pi[k]), int(gi[k])
        if p in used_p or g in used_g:
            continue
        used_p.add(p)
        used_g.add(g)
        matrix[gt_classes[g], pred_classes[p]] += 1
    for g in range(len(gt_boxes)):
        if g not in used_g:
            matrix[gt_classes[g], num_classes] += 1
    for p in range(len(pred_boxes)):
        if p not in used_p:
            matrix[num_classes, pred_classes[p]] += 1
    return matrix


def precision_recall_curves(tp50: np.ndarray, scores: np.ndarray, num_gt: int,
                            conf_points: np.ndarray = CONF_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Precision and recall of one class at IoU 0.5 for predictions with score ≥ each confidence.

    Args:
        tp50: (D,) bool true positives at IoU 0.5. scores: (D,). num_gt: GT count.
        conf_points: (C,) confidence grid.

    Returns:
        (C,) precision (0 where no prediction passes) and (C,) recall (0 when num_gt is 0).
    """
    order = np.argsort(-np.asarray(scores, np.float64), kind="mergesort")
    sorted_scores = np.asarray(scores, np.float64)[order]
    tp_cum = np.concatenate([[0.0], np.cumsum(np.asarray(tp50, bool)[order], dtype=np.float64)])
    # number of predictions with score ≥ c: count in the descending list
    passing = np.searchsorted(-sorted_scores, -conf_points, side="right")
    tps = tp_cum[passing]
    precision = np.where(passing > 0, tps / np.maximum(passing, 1), 0.0)
    recall = tps / num_gt if num_gt > 0 else np.zeros_like(tps)
    return precision, recall


def smooth(values: np.ndarray, fraction: float = F1_SMOOTH_FRACTION) -> np.ndarray:
    """Centred moving average over ``fraction`` of the array (odd window, edges padded by repetition)."""
    window = int(round(len(values) * fraction / 2)) * 2 + 1
    if window <= 1:
        return values.copy()
    padded = np.pad(values, window // 2, mode="edge")
    return np.convolve(padded, np.ones(window) / window, mode="valid")


def pr_at_max_f1(curves: Sequence[tuple[np.ndarray, np.ndarray]],
                 conf_points: np.ndarray = CONF_POINTS) -> tuple[float, np.ndarray, np.ndarray]:
    """Choose the confidence of maximum (smoothed) mean F1 over classes; P and R there.

    Args:
        curves: per class (the classes that have ground truth), its (C,) precision and recall
            from :func:`precision_recall_curves`.

    Returns:
        ``(conf, P, R)``: the chosen confidence and (K,) precision and recall per class.
    """
    if not curves:
        return float("nan"), np.zeros(0), np.zeros(0)
    precision = np.stack([p for p, _ in curves])  # (K, C)
    recall = np.stack([r for _, r in curves])
    f1 = 2 * precision * recall / np.maximum(precision + recall, 1e-16)
    best = int(np.argmax(smooth(f1.mean(axis=0))))
    return float(conf_points[best]), precision[:, best], recall[:, best]


class DetectionEvaluator:
    """Accumulates per-image matches and computes box/mask P, R, mAP50, mAP50_95 and ripeness MAE.

    Feed it one image at a time (a validator can call :meth:`add` per batch item); it keeps
    only scores and match flags, never masks, so memory is O(predictions x thresholds).

    Args:
        num_classes: number of classes; ids are 0 .. num_classes - 1.
        names: class names in id order (the keys of :meth:`compute`'s result).
        iou_thresholds: (T,) IoU thresholds; must contain 0.5 (mAP50, P, R, ripeness matching).
        max_dets: keep the top-scoring ``max_dets`` predictions per image and class (COCO: 100).
    """

    def __init__(self, num_classes: int, names: Sequence[str], iou_thresholds=COCO_IOU_THRESHOLDS,
                 max_dets: int = 100):
        if len(names) != num_classes:
            raise ValueError(f"{len(names)} names for {num_classes} classes")
        self.num_classes = int(num_classes)
        self.names = [str(n) for n in names]
        if "all" in self.names:
            raise ValueError("a class may not be called 'all' (reserved for the mean over classes)")
        self.iou_thresholds = np.asarray(iou_thresholds, np.float64)
        hits = np.flatnonzero(np.isclose(self.iou_thresholds, 0.5))
        if hits.size == 0:
            raise ValueError("iou_thresholds must contain 0.5")
        self._t50 = int(hits[0])
        self.max_dets = int(max_dets)
        self._scores: list[list[np.ndarray]] = [[] for _ in range(num_classes)]
        self._tp_box: list[list[np.ndarray]] = [[] for _ in range(num_classes)]
        self._tp_mask: list[list[np.ndarray]] = [[] for _ in range(num_classes)]
        self._ripeness_err: list[list[np.ndarray]] = [[] for _ in range(num_classes)]
        self._num_gt = np.zeros(num_classes, np.int64)
        self.confusion = np.zeros((num_classes + 1, num_classes + 1), np.int64)  # see detection_confusion
        self._image_ids: set = set()
        self._with_masks: bool | None = None  # decided by the first image that has predictions

    def add(self, image_id, gt: dict, pred: dict) -> None:
        """Score one image.

        Args:
            image_id: any hashable id, unique per image.
            gt: ``boxes`` (N, 4) xyxy pixels, ``classes`` (N,) int, optional ``masks`` ((N, H, W)
                bool or a list of masks) or ``polygons`` (list of (K, 2) pixel vertices),
                optional ``ripeness`` (N,) with NaN unknown, ``hw`` (H, W) (needed with masks).
            pred: ``boxes`` (M, 4) xyxy pixels, ``scores`` (M,), ``classes`` (M,), optional
                ``masks`` / ``polygons`` as above (full resolution), optional ``ripeness`` (M,).
                Numpy arrays or torch tensors (any device).
        """
        if image_id in self._image_ids:
            raise ValueError(f"image {image_id!r} was added twice")
        self._image_ids.add(image_id)
        gt_boxes = _array(gt.get("boxes"), np.float64).reshape(-1, 4)
        gt_classes = _array(gt.get("classes"), np.int64).reshape(-1)
        gt_ripeness = _array(gt.get("ripeness"), np.float64, fill=np.nan, n=len(gt_classes)).reshape(-1)
        pred_boxes = _array(pred.get("boxes"), np.float64).reshape(-1, 4)
        pred_scores = _array(pred.get("scores"), np.float64).reshape(-1)
        pred_classes = _array(pred.get("classes"), np.int64).reshape(-1)
        pred_ripeness = _array(pred.get("ripeness"), np.float64, fill=np.nan, n=len(pred_classes)).reshape(-1)
        if not (len(gt_boxes) == len(gt_classes) == len(gt_ripeness)):
            raise ValueError(f"image {image_id!r}: ground-truth boxes, classes and ripeness differ in length")
        if not (len(pred_boxes) == len(pred_scores) == len(pred_classes) == len(pred_ripeness)):
            raise ValueError(f"image {image_id!r}: predicted boxes, scores, classes and ripeness differ in length")
        for what, classes in (("ground-truth", gt_classes), ("predicted", pred_classes)):
            if classes.size and (classes.min() < 0 or classes.max() >= self.num_classes):
                raise ValueError(f"image {image_id!r}: {what} class ids must be in 0..{self.num_classes - 1}")
        pred_masks = _masks_of(pred)
        if len(pred_classes):
            has = pred_masks is not None
            if self._with_masks is None:
                self._with_masks = has
            elif self._with_masks != has:
                raise ValueError(f"image {image_id!r}: predictions have masks on some images but not on others")
        gt_masks_all = _masks_of(gt)
        if pred_masks is not None and len(pred_classes) and gt_masks_all is None:
            raise ValueError(f"image {image_id!r}: predictions have masks but the ground truth has none")
        hw = gt.get("hw")
        keep = pred_scores >= CONFUSION_CONF
        self.confusion += detection_confusion(gt_boxes, gt_classes, pred_boxes[keep], pred_classes[keep],
                                              self.num_classes)

        for cls in range(self.num_classes):
            gi = np.flatnonzero(gt_classes == cls)
            self._num_gt[cls] += gi.size
            pi = np.flatnonzero(pred_classes == cls)
            if pi.size == 0:
                continue
            pi = pi[np.argsort(-pred_scores[pi], kind="mergesort")][: self.max_dets]
            iou = box_iou(pred_boxes[pi], gt_boxes[gi])
            tp_box, matched = match_greedy(iou, self.iou_thresholds)
            self._scores[cls].append(pred_scores[pi])
            self._tp_box[cls].append(tp_box)
            if pred_masks is not None:
                if hw is None:
                    raise ValueError(f"image {image_id!r}: give gt['hw'] = (H, W) to evaluate masks")
                gt_cropped = to_cropped_masks([gt_masks_all[j] for j in gi], hw)
                pred_cropped = to_cropped_masks([pred_masks[j] for j in pi], hw)
                self._tp_mask[cls].append(match_greedy(mask_iou(pred_cropped, gt_cropped), self.iou_thresholds)[0])
            # ripeness: box matches at IoU 0.5 with both values known
            hit = matched[:, self._t50]
            ok = hit >= 0
            errors = np.abs(pred_ripeness[pi[ok]] - gt_ripeness[gi[hit[ok]]])
            self._ripeness_err[cls].append(errors[np.isfinite(errors)])

    def curves(self) -> dict:
        """Per kind ("box", "mask") and class with ground truth: precision and recall against confidence
        (IoU 0.5, ``CONF_POINTS``), F1 from them, and the interpolated PR curve (``RECALL_POINTS``) with
        its AP50 — the data of the PR / F1 / P / R curve plots."""
        kinds = ["box"] + (["mask"] if self._with_masks else [])
        out = {"conf": CONF_POINTS, "recall_points": RECALL_POINTS}
        for kind in kinds:
            store = self._tp_box if kind == "box" else self._tp_mask
            per_class = {}
            for cls, name in enumerate(self.names):
                n = int(self._num_gt[cls])
                if n == 0:
                    continue
                tp = np.concatenate(store[cls])[:, self._t50] if store[cls] else np.zeros(0, bool)
                scores = np.concatenate(self._scores[cls]) if self._scores[cls] else np.zeros(0)
                precision, recall = precision_recall_curves(tp, scores, n)
                pr = interpolated_pr(tp, scores, n)
                per_class[name] = {"precision": precision, "recall": recall,
                                   "f1": 2 * precision * recall / np.maximum(precision + recall, 1e-16),
                                   "pr": pr, "ap50": float(pr.mean())}
            out[kind] = per_class
        return out

    def compute(self) -> dict:
        """Metrics per class name and "all"; ``None`` where undefined (no ground truth / no ripeness).

        Returns:
            ``{name: {"box": {"P", "R", "mAP50", "mAP50_95"}, "mask": {...} (segmentation only),
            "ripeness_MAE", "instances"}, ..., "all": {same, box/mask also "conf", plus "images"}}``.
            "all" averages P, R and AP over the classes that have ground truth (YOLO/COCO's
            headline numbers) and pools the ripeness errors.
        """
        kinds = ["box"] + (["mask"] if self._with_masks else [])
        present = [c for c in range(self.num_classes) if self._num_gt[c] > 0]
        result: dict = {name: {} for name in self.names}
        mean: dict = {}
        for kind in kinds:
            store = self._tp_box if kind == "box" else self._tp_mask
            ap = np.full((self.num_classes, len(self.iou_thresholds)), np.nan)
            curves = []
            for cls in range(self.num_classes):
                tp = np.concatenate(store[cls]) if store[cls] else np.zeros((0, len(self.iou_thresholds)), bool)
                scores = np.concatenate(self._scores[cls]) if self._scores[cls] else np.zeros(0)
                ap[cls] = average_precision(tp, scores, int(self._num_gt[cls]))
                if cls in present:
                    curves.append(precision_recall_curves(tp[:, self._t50], scores, int(self._num_gt[cls])))
            conf, precision, recall = pr_at_max_f1(curves)
            p_of = dict(zip(present, precision))
            r_of = dict(zip(present, recall))
            for cls, name in enumerate(self.names):
                defined = cls in p_of
                result[name][kind] = {
                    "P": _num(p_of.get(cls)) if defined else None,
                    "R": _num(r_of.get(cls)) if defined else None,
                    "mAP50": _num(ap[cls, self._t50]),
                    "mAP50_95": _num(np.mean(ap[cls])),
                }
            mean[kind] = {
                "P": _num(np.mean(precision)) if present else None,
                "R": _num(np.mean(recall)) if present else None,
                "mAP50": _num(np.mean(ap[present, self._t50])) if present else None,
                "mAP50_95": _num(np.mean(ap[present])) if present else None,
                "conf": _num(conf),
            }
        pooled = []
        for cls, name in enumerate(self.names):
            errors = np.concatenate(self._ripeness_err[cls]) if self._ripeness_err[cls] else np.zeros(0)
            pooled.append(errors)
            result[name]["ripeness_MAE"] = _num(errors.mean()) if errors.size else None
            result[name]["instances"] = int(self._num_gt[cls])
        pooled_errors = np.concatenate(pooled)
        mean["ripeness_MAE"] = _num(pooled_errors.mean()) if pooled_errors.size else None
        mean["instances"] = int(self._num_gt.sum())
        mean["images"] = len(self._image_ids)
        result["all"] = mean
        return result


def gt_from_sample(sample) -> dict:
    """The ``gt`` dict of :meth:`DetectionEvaluator.add` for a dataset ``Sample`` (original pixels)."""
    return {"boxes": sample.boxes, "classes": sample.classes, "polygons": sample.polygons,
            "ripeness": sample.ripeness, "hw": tuple(sample.image.shape[:2])}


def _masks_of(record: dict):
    """The record's masks (bool array / list) or polygons, or None when it has neither."""
    for key in ("masks", "polygons"):
        value = record.get(key)
        if value is not None:
            return _array(value, bool) if _is_tensor_like(value) or (
                isinstance(value, np.ndarray) and value.ndim == 3) else value
    return None


def _is_tensor_like(value) -> bool:
    return hasattr(value, "detach") and hasattr(value, "cpu")


def _array(value, dtype, fill=None, n: int = 0) -> np.ndarray:
    """Numpy copy of an array-like or torch tensor; ``None`` → empty (or ``n`` copies of ``fill``)."""
    if value is None:
        return np.full(n, fill, dtype) if fill is not None else np.zeros(0, dtype)
    if _is_tensor_like(value):
        value = value.detach().cpu().numpy()
    return np.asarray(value, dtype=dtype)


def _num(value) -> float | None:
    """Python float, or None for NaN / missing (JSON has no NaN)."""
    if value is None:
        return None
    value = float(value)
    return None if np.isnan(value) else value
