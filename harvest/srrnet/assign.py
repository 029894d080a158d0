"""Task-aligned assignment of anchors to ground-truth instances (TOOD, Feng et al. 2021).

For every GT, candidates are the anchors whose centres lie inside its box (optionally widened to a
minimum side first, see ``min_box_side``); each candidate gets the alignment metric t = s^α · u^β
(s: predicted score of the GT's class, u: the overlap of the predicted box with the GT — CIoU
clamped at 0 by default, as ultralytics 8.x computes it, or plain IoU). The top-k candidates per
GT become positives. An anchor claimed by several GTs goes to the GT it overlaps most among *all*
GTs whose boxes contain it (also one whose own top-k did not pick it), as ultralytics 8.4 resolves
it. An optional second stage keeps only the ``topk2`` best positives per GT (YOLO26's one-to-one
branch: top-k 7, then 1). For YOLO26-seg the overlap can also average in the predicted masks' IoU
(:func:`mask_overlaps`). Class targets are t normalised per GT so that the best anchor of each GT
gets that GT's best overlap (soft labels that rank anchors by quality).

One deliberate difference from ultralytics: a candidate whose metric is 0 (overlap clamped to 0,
or a zero score) is never positive. Ultralytics takes the top k of every GT's row regardless, so
when fewer than k candidates have a positive metric it also marks some zero-metric candidates
positive — which ones depends on how ``torch.topk`` breaks ties among thousands of zeros. Those
anchors get a zero class target and zero box weight there, so the difference only touches terms
weighted by the positive mask alone (mask, ripeness) early in training.

All functions are pure tensor functions; padded GT slots are marked by ``gt_valid``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from harvest.srrnet.ops import box_ciou, box_iou_pairwise, crop_mask

OVERLAPS = ("ciou", "iou")


@dataclass
class Assignment:
    """Per-anchor targets for one batch.

    Attributes:
        fg_mask: (B, A) bool, positive anchors.
        gt_index: (B, A) long, index of the assigned GT slot (0 where background).
        labels: (B, A) long, class of the assigned GT (0 where background).
        boxes: (B, A, 4) xyxy pixels of the assigned GT (that of slot 0 where background).
        scores: (B, A, C) soft class targets: normalised alignment at the assigned class, else 0.
    """

    fg_mask: torch.Tensor
    gt_index: torch.Tensor
    labels: torch.Tensor
    boxes: torch.Tensor
    scores: torch.Tensor


@dataclass
class MaskInputs:
    """What the mask-aware overlap needs (YOLO26-seg's assigner), all detached.

    Attributes:
        coeffs: (B, A, nm) predicted mask coefficients. protos: (B, nm, h, w) prototypes.
        gt_masks: (B, M, h, w) bool GT masks at the prototype resolution (padding slots empty).
        scale: prototype pixels per input pixel (h / H_in), to bring the predicted boxes to the prototypes.
    """

    coeffs: torch.Tensor
    protos: torch.Tensor
    gt_masks: torch.Tensor
    scale: float


def mask_overlaps(box_metric: torch.Tensor, candidates: torch.Tensor, k: int, pred_boxes: torch.Tensor,
                  masks: MaskInputs) -> torch.Tensor:
    """Mask IoU of the predicted instance masks with the GT masks, for each GT's ``k`` best candidates.

    As ultralytics 8.4 scores YOLO26-seg anchors: per GT the ``k`` candidates of highest box metric
    (ties among zero metrics in ``torch.topk``'s order) get the IoU between the GT mask and the
    anchor's binarised mask (coefficients · prototypes > 0, cropped to its predicted box, as at
    inference); every other pair gets 0. Union clamped at 1 pixel.

    Args: box_metric, candidates (B, M, A); pred_boxes (B, A, 4) xyxy input pixels. Returns (B, M, A).
    """
    b, m, a = candidates.shape
    out = torch.zeros(candidates.shape, dtype=pred_boxes.dtype, device=pred_boxes.device)
    ranked = box_metric.masked_fill(~candidates, -1.0).topk(min(k, a), dim=-1).indices  # (B, M, k)
    chosen = torch.zeros_like(candidates).scatter_(-1, ranked, True) & candidates
    _, h, w = masks.gt_masks.shape[1:]
    for i in range(b):
        g_idx, a_idx = chosen[i].nonzero(as_tuple=True)
        if g_idx.numel() == 0:
            continue
        anchors, inverse = a_idx.unique(return_inverse=True)  # each anchor's mask assembled once
        logits = masks.coeffs[i, anchors].float() @ masks.protos[i].float().flatten(1)  # (U, h·w)
        pred = crop_mask((logits > 0).float().view(-1, h, w), pred_boxes[i, anchors] * masks.scale).flatten(1)
        gt = masks.gt_masks[i].flatten(1).float()  # (M, h·w)
        inter = gt @ pred.T  # (M, U)
        union = gt.sum(1, keepdim=True) + pred.sum(1)[None] - inter
        out[i, g_idx, a_idx] = (inter / union.clamp(min=1.0))[g_idx, inverse].to(out.dtype)
    return out


def widen_small_boxes(boxes: torch.Tensor, min_side: float) -> torch.Tensor:
    """(…, 4) xyxy boxes → the same boxes with every side shorter than ``min_side`` (same units)
    widened to ``min_side`` about the box centre; longer sides are unchanged."""
    centre = (boxes[..., :2] + boxes[..., 2:]) / 2
    half = (boxes[..., 2:] - boxes[..., :2]).clamp(min=min_side) / 2
    return torch.cat((centre - half, centre + half), -1)


def anchors_in_boxes(points: torch.Tensor, gt_boxes: torch.Tensor, eps: float = 1e-9,
                     min_side: float = 0.0) -> torch.Tensor:
    """(A, 2) anchor centres and (B, M, 4) xyxy boxes (same units) → (B, M, A) bool, centre strictly
    inside the box — the box first widened to ``min_side`` per side when that is > 0 (so a GT
    smaller than the anchor spacing still has candidates)."""
    if min_side > 0:
        gt_boxes = widen_small_boxes(gt_boxes, min_side)
    lt = points[None, None] - gt_boxes[:, :, None, :2]
    rb = gt_boxes[:, :, None, 2:] - points[None, None]
    return torch.cat((lt, rb), -1).amin(-1) > eps


def topk_mask(metric: torch.Tensor, k: int, valid: torch.Tensor) -> torch.Tensor:
    """(B, M, A) metric → (B, M, A) bool, the k largest per GT among ``valid`` (B, M, A) entries
    with a positive metric (fewer when fewer qualify)."""
    k = min(k, metric.shape[-1])
    masked = metric.masked_fill(~valid, -1.0)
    values, index = masked.topk(k, dim=-1)
    chosen = torch.zeros_like(valid)
    chosen.scatter_(-1, index, values > 0)
    return chosen & valid


def resolve_multiple(mask_pos: torch.Tensor, overlaps: torch.Tensor) -> torch.Tensor:
    """Give each anchor claimed by several GTs to the GT with the highest overlap among all GTs.

    ``overlaps`` is 0 wherever the anchor is not a candidate of the GT, so the winner is the
    best-overlapping GT whose box contains the anchor — possibly one whose top-k did not pick it
    (ultralytics 8.4's rule: the anchor's best-matching object wins, not only among the claimants).

    Args: mask_pos (B, M, A) bool, overlaps (B, M, A) ≥ 0. Returns the cleaned (B, M, A) bool.
    """
    multiple = mask_pos.sum(1, keepdim=True) > 1  # (B, 1, A)
    if not bool(multiple.any()):
        return mask_pos
    best = overlaps.argmax(1, keepdim=True)  # (B, 1, A)
    only_best = torch.zeros_like(mask_pos).scatter_(1, best, True)
    return torch.where(multiple, only_best, mask_pos)


def pair_overlaps(gt_boxes: torch.Tensor, pred_boxes: torch.Tensor, candidates: torch.Tensor,
                  kind: str = "ciou") -> torch.Tensor:
    """Overlap of each GT with each anchor's predicted box, computed on candidate pairs only.

    Args:
        gt_boxes: (B, M, 4) xyxy. pred_boxes: (B, A, 4) xyxy, same units. candidates: (B, M, A) bool.
        kind: ``ciou`` (Complete IoU clamped at 0, as ultralytics' assigner) or ``iou``.
    Returns:
        (B, M, A) overlaps in [0, 1], 0 outside the candidates.
    """
    if kind not in OVERLAPS:
        raise ValueError(f"overlap must be one of {OVERLAPS}, got '{kind}'")
    b_idx, m_idx, a_idx = candidates.nonzero(as_tuple=True)
    gt, pred = gt_boxes[b_idx, m_idx], pred_boxes[b_idx, a_idx]
    values = box_ciou(gt, pred) if kind == "ciou" else box_iou_pairwise(gt, pred)
    overlaps = torch.zeros(candidates.shape, dtype=pred_boxes.dtype, device=pred_boxes.device)
    overlaps[b_idx, m_idx, a_idx] = values.clamp(min=0).to(pred_boxes.dtype)
    return overlaps


@torch.no_grad()
def task_aligned_assign(pred_scores: torch.Tensor, pred_boxes: torch.Tensor, points: torch.Tensor,
                        gt_labels: torch.Tensor, gt_boxes: torch.Tensor, gt_valid: torch.Tensor,
                        topk: int = 10, alpha: float = 0.5, beta: float = 6.0, eps: float = 1e-9,
                        topk2: int | None = None, min_box_side: float = 0.0, overlap: str = "ciou",
                        masks: MaskInputs | None = None) -> Assignment:
    """Assign anchors to GTs.

    Args:
        pred_scores: (B, A, C) predicted class probabilities (after sigmoid).
        pred_boxes: (B, A, 4) predicted xyxy boxes, pixels.
        points: (A, 2) anchor centres, pixels.
        gt_labels: (B, M) long class ids. gt_boxes: (B, M, 4) xyxy pixels. gt_valid: (B, M) bool
            (False for padding slots). M may be 0.
        topk, alpha, beta: candidates per GT and the metric's exponents.
        topk2: after conflicts are resolved, keep only this many best positives per GT (None: no
            second stage). YOLO26's one-to-one branch uses topk 7, topk2 1.
        min_box_side: px; GT sides shorter than this are widened to it about the centre when
            choosing candidates (0: off). The metric still uses the real GT box.
        overlap: ``ciou`` (default, clamped at 0) or ``iou``: the u in the metric, the conflict
            resolution and the target normalisation.
        masks: when given, u is the mean of that box overlap and the mask IoU of each GT's
            ``3·topk`` best candidates (:func:`mask_overlaps`; YOLO26-seg's assigner), so positives,
            conflicts and soft targets favour anchors with accurate masks.
    Returns:
        An :class:`Assignment`.
    """
    b, a, c = pred_scores.shape
    m = gt_boxes.shape[1]
    device = pred_scores.device
    if m == 0:
        return Assignment(torch.zeros(b, a, dtype=torch.bool, device=device),
                          torch.zeros(b, a, dtype=torch.long, device=device),
                          torch.zeros(b, a, dtype=torch.long, device=device),
                          torch.zeros(b, a, 4, dtype=pred_boxes.dtype, device=device),
                          torch.zeros_like(pred_scores))
    gt_labels = gt_labels.long().clamp(0, c - 1)
    candidates = anchors_in_boxes(points, gt_boxes, min_side=min_box_side) & gt_valid[:, :, None]  # (B, M, A)
    overlaps = pair_overlaps(gt_boxes, pred_boxes, candidates, overlap)
    # score of each GT's class at every anchor: gather along C → (B, M, A)
    class_scores = pred_scores.permute(0, 2, 1).gather(1, gt_labels[:, :, None].expand(b, m, a))
    if masks is not None:
        box_metric = class_scores.pow(alpha) * overlaps.pow(beta) * candidates
        overlaps = (overlaps + mask_overlaps(box_metric, candidates, 3 * topk, pred_boxes, masks)) / 2
    metric = class_scores.pow(alpha) * overlaps.pow(beta) * candidates

    mask_pos = topk_mask(metric, topk, candidates)
    mask_pos = resolve_multiple(mask_pos, overlaps)
    if topk2 is not None and topk2 < topk:
        mask_pos = topk_mask(metric * mask_pos, topk2, mask_pos)

    fg_mask = mask_pos.any(1)  # (B, A)
    gt_index = mask_pos.float().argmax(1)  # (B, A); 0 where background
    labels = gt_labels.gather(1, gt_index)
    boxes = gt_boxes.gather(1, gt_index[..., None].expand(b, a, 4))

    # normalise the metric per GT: best anchor of a GT → that GT's best overlap among its positives
    metric = metric * mask_pos
    best_metric = metric.amax(-1, keepdim=True)  # (B, M, 1)
    best_overlap = (overlaps * mask_pos).amax(-1, keepdim=True)
    norm = (metric * best_overlap / (best_metric + eps)).amax(1)  # (B, A)
    scores = torch.zeros_like(pred_scores)
    scores.scatter_(-1, labels[..., None], norm[..., None])
    scores = scores * fg_mask[..., None]
    return Assignment(fg_mask, gt_index * fg_mask, labels * fg_mask, boxes, scores)
