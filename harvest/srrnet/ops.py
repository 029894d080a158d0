"""Pure tensor helpers for SRR-Net: anchors, box ↔ distance conversion, CIoU, DFL, mask cropping.

Conventions: boxes are xyxy; "grid units" means pixels divided by the level's stride; anchors are
the centres of grid cells ((x + 0.5), (y + 0.5)) in grid units.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F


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
    """Element-wise Complete IoU of (…, 4) xyxy boxes (Zheng et al. 2020) → (…,).

    CIoU = IoU − ρ²/c² − α·v, with ρ the centre distance, c the diagonal of the enclosing box,
    v = 4/π²·(atan(w2/h2) − atan(w1/h1))² and α = v / (1 − IoU + v) (α carries no gradient).
    """
    b1x1, b1y1, b1x2, b1y2 = box1.unbind(-1)
    b2x1, b2y1, b2x2, b2y2 = box2.unbind(-1)
    w1, h1 = b1x2 - b1x1, (b1y2 - b1y1).clamp(min=eps)
    w2, h2 = b2x2 - b2x1, (b2y2 - b2y1).clamp(min=eps)
    inter = (torch.minimum(b1x2, b2x2) - torch.maximum(b1x1, b2x1)).clamp(min=0) * \
            (torch.minimum(b1y2, b2y2) - torch.maximum(b1y1, b2y1)).clamp(min=0)
    union = w1 * h1 + w2 * h2 - inter + eps
    iou = inter / union
    cw = torch.maximum(b1x2, b2x2) - torch.minimum(b1x1, b2x1)
    ch = torch.maximum(b1y2, b2y2) - torch.minimum(b1y1, b2y1)
    c2 = cw ** 2 + ch ** 2 + eps
    rho2 = ((b2x1 + b2x2 - b1x1 - b1x2) ** 2 + (b2y1 + b2y2 - b1y1 - b1y2) ** 2) / 4
    v = (4 / math.pi ** 2) * (torch.atan(w2 / h2) - torch.atan(w1 / h1)) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (rho2 / c2 + v * alpha)


def box_iou_pairwise(boxes1: torch.Tensor, boxes2: torch.Tensor, eps: float = 1e-9) -> torch.Tensor:
    """Element-wise plain IoU of broadcastable (…, 4) xyxy boxes → (…,)."""
    lt = torch.maximum(boxes1[..., :2], boxes2[..., :2])
    rb = torch.minimum(boxes1[..., 2:], boxes2[..., 2:])
    inter = (rb - lt).clamp(min=0).prod(-1)
    area1 = (boxes1[..., 2:] - boxes1[..., :2]).clamp(min=0).prod(-1)
    area2 = (boxes2[..., 2:] - boxes2[..., :2]).clamp(min=0).prod(-1)
    return inter / (area1 + area2 - inter + eps)


def dfl_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Distribution focal loss (Li et al. 2020) per box side, averaged over the 4 sides.

    A continuous target t between bins i = floor(t) and i + 1 is learnt as cross-entropy to both,
    weighted (i + 1 − t) and (t − i), so the softmax expectation converges to t.

    Args:
        logits: (N, 4, reg_max) bin logits. target: (N, 4) distances in [0, reg_max − 1) grid units.
    Returns:
        (N,) loss per box.
    """
    reg_max = logits.shape[-1]
    target = target.clamp(0, reg_max - 1 - 0.01)
    left = target.long()
    right = left + 1
    w_left = right.float() - target
    w_right = 1.0 - w_left
    flat = logits.reshape(-1, reg_max)
    ce_left = F.cross_entropy(flat, left.reshape(-1), reduction="none").view(left.shape)
    ce_right = F.cross_entropy(flat, right.reshape(-1), reduction="none").view(left.shape)
    return (ce_left * w_left + ce_right * w_right).mean(-1)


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
