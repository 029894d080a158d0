"""From SRR-Net's raw outputs to per-image detections in original-image pixels.

Steps: DFL expectation → (l, t, r, b) → xyxy boxes; confidence filter; class-aware NMS
(``torchvision.ops.batched_nms``) — or, for the end-to-end YOLO26 family, the top-k of the
one-to-one scores and no NMS (:func:`topk_select`); mask assembly (coefficients × prototypes, sampled straight from
the prototype grid into the original image through the inverse letterbox, cropped to the box,
thresholded at probability 0.5); ripeness per detection and the ripe/unripe threshold.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
import torchvision

from harvest.srrnet.ops import decode_boxes, make_anchors

MAX_NMS_CANDIDATES = 30000  # boxes entering NMS per image; beyond this NMS time explodes for no gain


@dataclass
class Detections:
    """Detections of one image, in the original image's pixels.

    Attributes:
        boxes: (n, 4) float32 xyxy. scores: (n,) float32 class confidence. classes: (n,) int64.
        ripeness: (n,) float32 in [0, 1.1]; NaN without a ripeness branch or for classes without ripeness.
        ripe: (n,) bool, ``ripeness >= ripe_threshold`` (False where ripeness is NaN).
        masks: (n, H, W) bool full-resolution instance masks, or None for the ``det`` variant.
        image_size: (H, W) of the original image.
    """

    boxes: np.ndarray
    scores: np.ndarray
    classes: np.ndarray
    ripeness: np.ndarray
    ripe: np.ndarray
    masks: np.ndarray | None
    image_size: tuple[int, int]

    def __len__(self) -> int:
        return int(self.scores.shape[0])

    def as_prediction(self) -> dict:
        """The dict ``DetectionEvaluator.add`` takes as ``pred``."""
        out = {"boxes": self.boxes, "scores": self.scores, "classes": self.classes, "ripeness": self.ripeness}
        if self.masks is not None:
            out["masks"] = self.masks
        return out


@dataclass(frozen=True)
class Letterbox:
    """Inverse-letterbox parameters of one image: original = (input − pad) / scale.

    scale: (sx, sy). pad: (left, top) pixels. orig_size: (H, W) of the original image.
    """

    scale: tuple[float, float]
    pad: tuple[float, float]
    orig_size: tuple[int, int]


def letterboxes_from_batch(batch: dict) -> list[Letterbox]:
    """The per-image :class:`Letterbox` of a ``seg_dataset.collate`` batch (keys scale, pad, orig_size)."""
    scale, pad, orig = batch["scale"].tolist(), batch["pad"].tolist(), batch["orig_size"].tolist()
    return [Letterbox(tuple(s), tuple(p), (int(o[0]), int(o[1]))) for s, p, o in zip(scale, pad, orig)]


def decode(outputs: dict, input_size: tuple[int, int], reg_max: int | None = None,
           strides: tuple[int, ...] = (8, 16, 32)) -> tuple[torch.Tensor, torch.Tensor]:
    """Raw outputs → (B, A, 4) xyxy boxes in input pixels and (B, A, C) class probabilities.
    ``reg_max`` None: read from ``box_logits`` (4·reg_max values per anchor; 4 = direct distances)."""
    logits = outputs["box_logits"].float()
    reg_max = logits.shape[-1] // 4 if reg_max is None else reg_max
    points, stride = make_anchors(tuple(input_size), strides, logits.device, torch.float32)
    return decode_boxes(logits, points, stride, reg_max), outputs["cls_logits"].float().sigmoid()


def nms(boxes: torch.Tensor, scores: torch.Tensor, conf: float = 0.25, iou: float = 0.7, max_det: int = 300,
        multi_label: bool = False) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Confidence filter + class-aware NMS for one image.

    Args:
        boxes: (A, 4) xyxy. scores: (A, C) probabilities.
        multi_label: an anchor may yield one detection per class above ``conf`` (better recall for
            validation); otherwise only its best class.
    Returns:
        anchor index (n,), class (n,), score (n,) of the kept detections, by descending score.
    """
    if multi_label:
        anchor, cls = (scores > conf).nonzero(as_tuple=True)
        score = scores[anchor, cls]
    else:
        score, cls = scores.max(1)
        anchor = (score > conf).nonzero(as_tuple=True)[0]
        score, cls = score[anchor], cls[anchor]
    if score.numel() > MAX_NMS_CANDIDATES:
        top = score.topk(MAX_NMS_CANDIDATES).indices
        anchor, cls, score = anchor[top], cls[top], score[top]
    keep = torchvision.ops.batched_nms(boxes[anchor], score, cls, iou)[:max_det]
    return anchor[keep], cls[keep], score[keep]


def one_to_one(outputs: dict) -> dict:
    """The outputs inference uses: an unfused end-to-end model's one-to-one outputs (``o2o_*``)
    under the plain keys (``protos`` shared), else ``outputs`` itself (fused YOLO26, or YOLO11)."""
    if "o2o_box_logits" not in outputs:
        return outputs
    plain = {name[4:]: value for name, value in outputs.items() if name.startswith("o2o_")}
    if "protos" in outputs:
        plain["protos"] = outputs["protos"]
    return plain


def topk_select(scores: torch.Tensor, max_det: int = 300) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """NMS-free selection of an end-to-end head's detections, batched (also used inside exported graphs).

    As YOLO26 selects them: the k = min(max_det, A) anchors of highest best-class score, then the
    k highest of those anchors' k·C (anchor, class) scores — so one anchor may give a detection
    for more than one class (multi-label, like validation's NMS path), and ranking over classes
    never looks beyond the k strongest anchors. The one-to-one branch was trained to give each
    object a single high-scoring anchor, so no duplicate suppression follows.

    Args:
        scores: (B, A, C) class probabilities.
    Returns:
        score (B, k), class (B, k) int64, anchor index (B, k) int64, by descending score.
    """
    _, num_anchors, num_classes = scores.shape
    k = min(int(max_det), num_anchors)
    candidates = scores.amax(-1).topk(k, dim=1).indices  # (B, k)
    pool = scores.gather(1, candidates[..., None].expand(-1, -1, num_classes)).flatten(1)  # (B, k·C)
    score, flat = pool.topk(k, dim=1)
    # flat ≥ 0, so truncating division is floor division: exported graphs get a plain integer Div
    # instead of the floor-division sign fix (a BOOL constant OpenCV 4.10 cannot read)
    slot = flat.div(num_classes, rounding_mode="trunc")
    return score, flat - slot * num_classes, candidates.gather(1, slot)


def unletterbox_boxes(boxes: torch.Tensor, letterbox: Letterbox) -> torch.Tensor:
    """(n, 4) xyxy input pixels → original pixels, clipped to the image."""
    sx, sy = letterbox.scale
    left, top = letterbox.pad
    h, w = letterbox.orig_size
    out = (boxes - boxes.new_tensor([left, top, left, top])) / boxes.new_tensor([sx, sy, sx, sy])
    out[:, 0::2] = out[:, 0::2].clamp(0, w)
    out[:, 1::2] = out[:, 1::2].clamp(0, h)
    return out


def _bilinear_weights(coords: torch.Tensor, size: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """1-d bilinear interpolation along one prototype axis of ``size`` cells, as ``F.grid_sample``
    (bilinear, ``align_corners=False``, border padding) does it, for normalised coordinates in
    [-1, 1]: the (len(coords), size) weight matrix (two non-zeros a row) and each coordinate's lower
    and upper cell (int64)."""
    u = (((coords + 1.0) * size - 1.0) / 2.0).clamp(0.0, size - 1.0)  # border padding clamps the coordinate
    lo = u.floor().long().clamp(max=size - 1)
    hi = (lo + 1).clamp(max=size - 1)
    weights = torch.zeros(coords.numel(), size, dtype=torch.float32)
    rows = torch.arange(coords.numel())
    weights.index_put_((rows, lo), 1.0 - (u - lo), accumulate=True)
    weights.index_put_((rows, hi), u - lo, accumulate=True)
    return weights, lo, hi


def assemble_masks(coeffs: torch.Tensor, protos: torch.Tensor, boxes: torch.Tensor, input_size: tuple[int, int],
                   letterbox: Letterbox) -> torch.Tensor:
    """Instance masks at the original resolution.

    The mask logits (coefficients · prototypes) are sampled bilinearly at every original pixel's
    centre mapped through the letterbox into the prototype grid (one resampling, exact inverse
    letterbox), cropped to the detection's box and thresholded at logit 0 (probability 0.5).

    The letterbox maps x and y independently, so the resampling is separable: a box's mask is
    ``Wy · L · Wxᵀ``, with ``L`` the logits of the prototype cells under the box (cropped at
    prototype resolution, before upsampling) and ``Wy`` / ``Wx`` the 1-d interpolation weights of
    its pixel rows / columns — the values ``F.grid_sample`` gives (tests/srrnet/test_postprocess.py
    compares them), in two small matrix products per box instead of a per-pixel 2-d sampling
    (1.5× faster for 30 large boxes in a 640×480 frame, 1.15× for 8 fruit-sized ones, measured
    once on this machine's CPU).

    Args:
        coeffs: (n, K). protos: (K, h, w) at stride input/h. boxes: (n, 4) xyxy original pixels.
        input_size: (H_in, W_in) of the network input. letterbox: the image's parameters.
    Returns:
        (n, H, W) bool with (H, W) = ``letterbox.orig_size``.
    """
    h0, w0 = letterbox.orig_size
    n = coeffs.shape[0]
    if n == 0:
        return torch.zeros(0, h0, w0, dtype=torch.bool)
    sx, sy = letterbox.scale
    left, top = letterbox.pad
    hin, win = input_size
    hp, wp = protos.shape[-2:]
    # original pixel centre → input pixel → normalised [-1, 1] over the input (= over the proto grid)
    xs = ((torch.arange(w0, dtype=torch.float32) + 0.5) * sx + left) * (2.0 / win) - 1.0
    ys = ((torch.arange(h0, dtype=torch.float32) + 0.5) * sy + top) * (2.0 / hin) - 1.0
    (wx, x_lo, x_hi), (wy, y_lo, y_hi) = _bilinear_weights(xs, wp), _bilinear_weights(ys, hp)
    logits = torch.einsum("nk,khw->nhw", coeffs.float(), protos.float()).cpu()  # (n, h, w)
    out = torch.zeros(n, h0, w0, dtype=torch.bool)
    # only the pixels whose centres lie inside each box are computed (crop_mask's rule:
    # x1 <= c + 0.5 < x2), so the cost grows with the boxes' area, not n × the image
    edges = boxes.detach().float().cpu() - 0.5
    cols = torch.stack([edges[:, 0], edges[:, 2]], 1).ceil().clamp(0, w0).long().tolist()
    rows = torch.stack([edges[:, 1], edges[:, 3]], 1).ceil().clamp(0, h0).long().tolist()
    for i, ((c0, c1), (r0, r1)) in enumerate(zip(cols, rows)):
        if c1 <= c0 or r1 <= r0:
            continue
        y0, y1 = int(y_lo[r0]), int(y_hi[r1 - 1]) + 1  # the prototype rows / columns the box reads
        x0, x1 = int(x_lo[c0]), int(x_hi[c1 - 1]) + 1
        out[i, r0:r1, c0:c1] = wy[r0:r1, y0:y1] @ logits[i, y0:y1, x0:x1] @ wx[c0:c1, x0:x1].T > 0
    return out


def postprocess(outputs: dict, input_size: tuple[int, int], letterboxes: Sequence[Letterbox] | None = None,
                conf: float = 0.25, iou: float = 0.7, max_det: int = 300, ripe_threshold: float = 0.8,
                multi_label: bool = False, with_masks: bool = True, no_ripeness_classes: Sequence[int] = (),
                reg_max: int | None = None, strides: tuple[int, ...] = (8, 16, 32),
                end2end: bool | None = None, family=None, one_to_many: bool = False) -> list[Detections]:
    """Raw model outputs of a batch → one :class:`Detections` per image.

    Args:
        outputs: the model's dict (``box_logits``, ``cls_logits``[, ``mask_coeffs``, ``protos``][, ``ripeness``]);
            an unfused end-to-end model's ``o2o_*`` outputs are used when present (:func:`one_to_one`);
            or an exported file's per-anchor outputs, already decoded: ``boxes`` (B, A, 4) xyxy input
            pixels and ``scores`` (B, A, C) probabilities instead of the two logits.
        input_size: (H_in, W_in) of the network input.
        letterboxes: per image, how it was letterboxed; None → the input is the original image.
        conf, iou, max_det: confidence threshold, NMS IoU, detections kept per image.
        ripe_threshold: ripeness ≥ this → ``ripe``. multi_label: see :func:`nms`.
        with_masks: assemble masks (seg/srr). no_ripeness_classes: classes reported with NaN ripeness.
        reg_max: DFL bins (None: read from the outputs).
        family: the model's :class:`~harvest.srrnet.families.Family`: its ``end_to_end`` picks
            :func:`topk_select` (then ``conf``) instead of NMS; ``iou`` and ``multi_label`` do not apply.
        end2end: the same choice as a flag, for callers without the family. Neither given: the
            family module reads it from the outputs (:func:`~harvest.srrnet.families.outputs_are_end_to_end`).
        one_to_many: an end-to-end model's **one-to-many** head with NMS (``iou``, ``multi_label``)
            instead of its one-to-one head's top-k — what ultralytics 8.4 predicts and validates
            YOLO26 with by default (``nms=None``; its ``nms=False`` is harvest's default). Needs the
            unfused outputs (a training checkpoint's model); no effect on a YOLO11-family model,
            which has only that head.

    Raises:
        ValueError: ``one_to_many`` with end-to-end outputs that hold no one-to-many head (a fused
            model or an exported file keeps only the one-to-one head).
    """
    from harvest.srrnet.families import outputs_are_end_to_end

    if family is not None:
        end2end = family.end_to_end
    elif end2end is None:
        end2end = outputs_are_end_to_end(outputs)
    if one_to_many and end2end:
        if "o2o_box_logits" not in outputs:
            raise ValueError("these end-to-end outputs hold only the one-to-one head (a fused model or an exported "
                             "file); the one-to-many head needs the training checkpoint")
        outputs = {name: value for name, value in outputs.items() if not name.startswith("o2o_")}
        end2end = False
    outputs = one_to_one(outputs)
    if "boxes" in outputs:  # an exported model's decoded layout (harvest.export.wrappers.SRRNetExport)
        boxes, scores = outputs["boxes"].float(), outputs["scores"].float()
    else:
        boxes, scores = decode(outputs, input_size, reg_max, strides)
    if end2end:
        top_score, top_cls, top_anchor = topk_select(scores, max_det)
    batch = boxes.shape[0]
    if letterboxes is None:
        letterboxes = [Letterbox((1.0, 1.0), (0.0, 0.0), (int(input_size[0]), int(input_size[1])))] * batch
    has_masks = with_masks and "mask_coeffs" in outputs
    results = []
    for i in range(batch):
        if end2end:
            keep = top_score[i] > conf
            anchor, cls, score = top_anchor[i][keep], top_cls[i][keep], top_score[i][keep]
        else:
            anchor, cls, score = nms(boxes[i], scores[i], conf, iou, max_det, multi_label)
        box = unletterbox_boxes(boxes[i][anchor], letterboxes[i])
        if "ripeness" in outputs:
            ripeness = outputs["ripeness"][i, anchor, 0].float()
            for c in no_ripeness_classes:
                ripeness = torch.where(cls == c, torch.full_like(ripeness, float("nan")), ripeness)
        else:
            ripeness = torch.full_like(score, float("nan"))
        masks = None
        if has_masks:
            masks = assemble_masks(outputs["mask_coeffs"][i, anchor], outputs["protos"][i], box, input_size,
                                   letterboxes[i]).numpy()
        rip = ripeness.detach().cpu().numpy().astype(np.float32)
        ripe = np.nan_to_num(rip, nan=-1.0) >= ripe_threshold
        results.append(Detections(box.detach().cpu().numpy().astype(np.float32),
                                  score.detach().cpu().numpy().astype(np.float32),
                                  cls.detach().cpu().numpy().astype(np.int64), rip, ripe, masks,
                                  tuple(letterboxes[i].orig_size)))
    return results
