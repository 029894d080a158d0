"""Task-aligned assignment of anchors to ground-truth instances (TOOD, Feng et al. 2021).

For every GT, candidates are the anchors whose centres lie inside its box; each candidate gets the
alignment metric t = s^α · u^β (s: predicted score of the GT's class, u: IoU of the predicted box
with the GT). The top-k candidates per GT become positives; an anchor claimed by several GTs keeps
the one it overlaps most. Class targets are t normalised per GT so that the best anchor of each GT
gets that GT's best IoU (soft labels that rank anchors by quality).

All functions are pure tensor functions; padded GT slots are marked by ``gt_valid``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from harvest.srrnet.ops import box_iou_pairwise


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


def anchors_in_boxes(points: torch.Tensor, gt_boxes: torch.Tensor, eps: float = 1e-9) -> torch.Tensor:
    """(A, 2) anchor centres and (B, M, 4) xyxy boxes (same units) → (B, M, A) bool, centre strictly inside."""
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
    """Keep, for each anchor claimed by several GTs, only the GT with the highest IoU.

    Args: mask_pos (B, M, A) bool, overlaps (B, M, A) IoU. Returns the cleaned (B, M, A) bool.
    """
    multiple = mask_pos.sum(1, keepdim=True) > 1  # (B, 1, A)
    if not bool(multiple.any()):
        return mask_pos
    best = overlaps.masked_fill(~mask_pos, -1.0).argmax(1, keepdim=True)  # (B, 1, A)
    only_best = torch.zeros_like(mask_pos).scatter_(1, best, True)
    return torch.where(multiple, only_best & mask_pos, mask_pos)


@torch.no_grad()
def task_aligned_assign(pred_scores: torch.Tensor, pred_boxes: torch.Tensor, points: torch.Tensor,
                        gt_labels: torch.Tensor, gt_boxes: torch.Tensor, gt_valid: torch.Tensor,
                        topk: int = 10, alpha: float = 0.5, beta: float = 6.0, eps: float = 1e-9) -> Assignment:
    """Assign anchors to GTs.

    Args:
        pred_scores: (B, A, C) predicted class probabilities (after sigmoid).
        pred_boxes: (B, A, 4) predicted xyxy boxes, pixels.
        points: (A, 2) anchor centres, pixels.
        gt_labels: (B, M) long class ids. gt_boxes: (B, M, 4) xyxy pixels. gt_valid: (B, M) bool
            (False for padding slots). M may be 0.
        topk, alpha, beta: candidates per GT and the metric's exponents.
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
    candidates = anchors_in_boxes(points, gt_boxes) & gt_valid[:, :, None]  # (B, M, A)
    overlaps = box_iou_pairwise(gt_boxes[:, :, None, :], pred_boxes[:, None, :, :]).clamp(min=0)
    overlaps = overlaps * candidates
    # score of each GT's class at every anchor: gather along C → (B, M, A)
    class_scores = pred_scores.permute(0, 2, 1).gather(1, gt_labels[:, :, None].expand(b, m, a))
    metric = class_scores.pow(alpha) * overlaps.pow(beta) * candidates

    mask_pos = topk_mask(metric, topk, candidates)
    mask_pos = resolve_multiple(mask_pos, overlaps)

    fg_mask = mask_pos.any(1)  # (B, A)
    gt_index = mask_pos.float().argmax(1)  # (B, A); 0 where background
    labels = gt_labels.gather(1, gt_index)
    boxes = gt_boxes.gather(1, gt_index[..., None].expand(b, a, 4))

    # normalise the metric per GT: best anchor of a GT → that GT's best IoU among its positives
    metric = metric * mask_pos
    best_metric = metric.amax(-1, keepdim=True)  # (B, M, 1)
    best_iou = (overlaps * mask_pos).amax(-1, keepdim=True)
    norm = (metric * best_iou / (best_metric + eps)).amax(1)  # (B, A)
    scores = torch.zeros_like(pred_scores)
    scores.scatter_(-1, labels[..., None], norm[..., None])
    scores = scores * fg_mask[..., None]
    return Assignment(fg_mask, gt_index * fg_mask, labels * fg_mask, boxes, scores)
