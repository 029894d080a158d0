"""Pure tensor helpers for SRR-Net: anchors, box ↔ distance conversion, CIoU, DFL, mask cropping.

Conventions: boxes are xyxy; "grid units" means pixels divided by the level's stride; anchors are
the centres of grid cells ((x + 0.5), (y + 0.5)) in grid units.
"""

from __future__ import annotations

import math

import torch


def feature_sizes(image_size: tuple[int, int], strides: tuple[int, ...] = (8, 16, 32)) -> list[tuple[int, int]]:
    """(H, W) in pixels → [(H/s, W/s)] per stride (ceil, as stride-2 3×3 convs with padding 1 give)."""
    h, w = int(image_size[0]), int(image_size[1])
    return [(math.ceil(h / s), math.ceil(w / s)) for s in strides]


def make_anchors(image_size: tuple[int, int], strides: tuple[int, ...] = (8, 16, 32),
                 device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """Anchor centres and strides in the head's output order (level-major, then row-major).

    Returns:
        points: (A, 2) anchor centres (x, y) in grid units of their level.
        stride: (A, 1) the level's stride in pixels; ``points * stride`` gives pixel centres.
    """
    points, stride = [], []
    for (h, w), s in zip(feature_sizes(image_size, strides), strides):
        ys = torch.arange(h, device=device, dtype=dtype) + 0.5
        xs = torch.arange(w, device=device, dtype=dtype) + 0.5
        yy, xx = torch.meshgrid(ys, xs, indexing="ij")
        points.append(torch.stack((xx, yy), -1).reshape(-1, 2))
        stride.append(torch.full((h * w, 1), float(s), device=device, dtype=dtype))
    return torch.cat(points), torch.cat(stride)


def dist2bbox(distance: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """(…, 4) distances (l, t, r, b) from (…, 2) points → (…, 4) xyxy boxes (same units)."""
    lt, rb = distance.chunk(2, -1)
    return torch.cat((points - lt, points + rb), -1)


def bbox2dist(points: torch.Tensor, boxes: torch.Tensor, max_dist: float) -> torch.Tensor:
    """(…, 2) points and (…, 4) xyxy boxes → (…, 4) distances (l, t, r, b) clamped to [0, max_dist]."""
    x1y1, x2y2 = boxes.chunk(2, -1)
    return torch.cat((points - x1y1, x2y2 - points), -1).clamp_(0, max_dist)


def dfl_expectation(logits: torch.Tensor, reg_max: int = 16) -> torch.Tensor:
    """(…, 4·reg_max) DFL logits → (…, 4) expected distances (softmax-weighted bin index, grid units).
    reg_max 1 (YOLO26): the four outputs are the distances themselves, returned unchanged."""
    if reg_max == 1:
        return logits
    probs = logits.reshape(*logits.shape[:-1], 4, reg_max).softmax(-1)
    bins = torch.arange(reg_max, device=logits.device, dtype=probs.dtype)
    return probs @ bins


def decode_boxes(box_logits: torch.Tensor, points: torch.Tensor, stride: torch.Tensor,
                 reg_max: int = 16) -> torch.Tensor:
    """(B, A, 4·reg_max) logits, (A, 2) grid points, (A, 1) strides → (B, A, 4) xyxy boxes in pixels."""
    return dist2bbox(dfl_expectation(box_logits, reg_max), points) * stride


def box_ciou(box1: torch.Tensor, box2: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Element-wise Complete IoU of (…, 4) xyxy boxes → (…,): 1 for identical boxes, lower (down to
    negative values) as overlap, centre distance and aspect ratio diverge.

    Written from Zheng et al. 2020, "Distance-IoU Loss: Faster and Better Learning for Bounding
    Box Regression" (AAAI 2020, arXiv:1911.08287), the CIoU definition:

        CIoU = IoU − ρ²(b, b_gt) / c² − α·v
        v    = 4/π² · (arctan(w_gt / h_gt) − arctan(w / h))²      (aspect-ratio consistency)
        α    = v / ((1 − IoU) + v)                                (trade-off weight)

    ρ is the distance between the two box centres and c the diagonal of the smallest box that
    encloses both. α is a weight, not a term to optimise: it is computed without gradient.
    ``eps`` keeps heights, the union, c² and α's denominator away from zero; any units work as
    long as both boxes share them.
    """
    left1, top1, right1, bottom1 = box1.unbind(-1)
    left2, top2, right2, bottom2 = box2.unbind(-1)
    width1, height1 = right1 - left1, (bottom1 - top1).clamp(min=eps)
    width2, height2 = right2 - left2, (bottom2 - top2).clamp(min=eps)

    overlap_w = (torch.minimum(right1, right2) - torch.maximum(left1, left2)).clamp(min=0)
    overlap_h = (torch.minimum(bottom1, bottom2) - torch.maximum(top1, top2)).clamp(min=0)
    overlap = overlap_w * overlap_h
    iou = overlap / (width1 * height1 + width2 * height2 - overlap + eps)

    # distance term: squared centre distance over the squared diagonal of the enclosing box
    hull_w = torch.maximum(right1, right2) - torch.minimum(left1, left2)
    hull_h = torch.maximum(bottom1, bottom2) - torch.minimum(top1, top2)
    diagonal_sq = hull_w ** 2 + hull_h ** 2 + eps
    centre_dx = (left2 + right2) - (left1 + right1)  # twice the centre offset, halved below
    centre_dy = (top2 + bottom2) - (top1 + bottom1)
    centre_dist_sq = (centre_dx ** 2 + centre_dy ** 2) / 4

    # aspect-ratio term
    angle_gap = torch.atan(width2 / height2) - torch.atan(width1 / height1)
    aspect = (4 / math.pi ** 2) * angle_gap ** 2
    with torch.no_grad():
        trade_off = aspect / ((1 - iou) + aspect + eps)
    return iou - centre_dist_sq / diagonal_sq - trade_off * aspect


def box_iou_pairwise(boxes1: torch.Tensor, boxes2: torch.Tensor, eps: float = 1e-9) -> torch.Tensor:
    """Element-wise plain IoU of broadcastable (…, 4) xyxy boxes → (…,)."""
    lt = torch.maximum(boxes1[..., :2], boxes2[..., :2])
    rb = torch.minimum(boxes1[..., 2:], boxes2[..., 2:])
    inter = (rb - lt).clamp(min=0).prod(-1)
    area1 = (boxes1[..., 2:] - boxes1[..., :2]).clamp(min=0).prod(-1)
    area2 = (boxes2[..., 2:] - boxes2[..., :2]).clamp(min=0).prod(-1)
    return inter / (area1 + area2 - inter + eps)


def dfl_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Distribution Focal Loss per box, averaged over its 4 sides.

    Written from Li et al. 2020, "Generalized Focal Loss: Learning Qualified and Distributed
    Bounding Boxes for Dense Object Detection" (NeurIPS 2020, arXiv:2006.04388), the DFL definition:

        DFL(S_i, S_{i+1}) = −((y_{i+1} − y)·log S_i + (y − y_i)·log S_{i+1}),  y_i ≤ y < y_{i+1}

    i.e. the cross-entropy between the predicted bin distribution S = softmax(logits) and a
    target distribution that puts all its mass on the two bins around the continuous target y.
    Here that target is written as linear interpolation between bins, q_k = max(0, 1 − |k − y|),
    which is (y_{i+1} − y) at bin i, (y − y_i) at bin i + 1 and 0 elsewhere; its expectation
    Σ k·q_k is y, so minimising the loss pulls the softmax expectation (:func:`dfl_expectation`)
    towards y. Targets are clamped just below the last bin so that bin i + 1 always exists.

    Args:
        logits: (N, 4, reg_max) bin logits. target: (N, 4) distances in grid units, expected in
            [0, reg_max − 1).
    Returns:
        (N,) loss per box (nats).
    """
    num_bins = logits.shape[-1]
    target = target.clamp(0, num_bins - 1 - 0.01)
    bin_index = torch.arange(num_bins, device=logits.device, dtype=target.dtype)  # (reg_max,)
    target_dist = (1 - (bin_index - target[..., None]).abs()).clamp(min=0)  # (N, 4, reg_max)
    log_probs = logits.log_softmax(-1)
    return -(target_dist * log_probs).sum(-1).mean(-1)


def crop_mask(masks: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Zero every mask outside its box.

    Args:
        masks: (N, H, W) any dtype. boxes: (N, 4) xyxy in the masks' pixel units.
    Returns:
        (N, H, W), pixels whose centres lie outside the box set to 0.
    """
    n, h, w = masks.shape
    x1, y1, x2, y2 = boxes[:, :, None, None].unbind(1)  # each (N, 1, 1)
    cols = torch.arange(w, device=masks.device, dtype=boxes.dtype)[None, None, :] + 0.5
    rows = torch.arange(h, device=masks.device, dtype=boxes.dtype)[None, :, None] + 0.5
    inside = (cols >= x1) & (cols < x2) & (rows >= y1) & (rows < y2)
    return masks * inside
