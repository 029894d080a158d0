"""SRR-Net training loss: classification, box (CIoU + DFL), mask and ripeness, YOLO-normalised.

The YOLO11 family's loss is :class:`SRRLoss`; its per-branch parts (:meth:`SRRLoss.branch_parts`)
are shared with the YOLO26 family's end-to-end loss (:mod:`harvest.srrnet.loss_e2e`), which uses them
with ``reg_max`` 1 (directly regressed boxes: CIoU + an L1 on the distances instead of DFL).

Targets: the batch of ``harvest.datasets.seg_dataset.collate`` (M instances in all); the loss reads::

    {"images":    (B, 3, H, W) the network input (only its size is used, when image_size is not given),
     "batch_idx": (M,) long   image of each instance in the batch,
     "classes":   (M,) long   class id,
     "boxes":     (M, 4) float xyxy in pixels of the network input (after letterbox/augment),
     "ripeness":  (M,) float  in [0, 1.1], NaN where unknown (hand, plain YOLO-seg rows),
     "masks":     (M, h, w) uint8/bool/float instance masks (seg/srr only) covering the whole input
                  image at any resolution (input size or prototype size H/4 × W/4; resized here)}

Normalisation follows YOLO: the class, box and DFL terms are divided by the sum of the soft class
targets, the mask term by the number of positive anchors; each part is multiplied by its gain and
the total is ``batch_size × Σ parts`` (so the gradient scale matches the YOLO recipes' learning
rates). The returned parts are the gained, per-batch-normalised values (what the trainer logs).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from harvest.srrnet.assign import Assignment, MaskInputs, task_aligned_assign
from harvest.srrnet.ops import bbox2dist, box_ciou, crop_mask, dfl_expectation, dfl_loss, dist2bbox, make_anchors

DEFAULT_GAINS = {"box": 7.5, "cls": 0.5, "dfl": 1.5, "l1": 1.5, "mask": 7.5, "ripeness": 5.0, "semantic": 7.5}



def _family(cfg: dict):
    """The family object of the config's ``model.arch`` (its assigner defaults)."""
    from harvest.srrnet.families import family

    return family(str(cfg["model"]["arch"]))


def min_box_side(cfg: dict) -> float:
    """The assigner's small-box floor in px: ``loss.min_box_side``, or the family's default when null."""
    value = cfg["loss"].get("min_box_side")
    return _family(cfg).min_box_side if value is None else float(value)


def mask_assign(cfg: dict) -> bool:
    """Whether seg/srr assignment averages in the predicted masks' IoU: ``loss.mask_assign``, or the family's default."""
    value = cfg["loss"].get("mask_assign")
    return _family(cfg).mask_assign if value is None else bool(value)


@dataclass
class PaddedTargets:
    """Targets padded to (B, M_max): ``index`` maps each slot to its row in the flat targets."""

    labels: torch.Tensor  # (B, M_max) long
    boxes: torch.Tensor  # (B, M_max, 4) xyxy pixels
    valid: torch.Tensor  # (B, M_max) bool
    index: torch.Tensor  # (B, M_max) long, row in the flat (M,) targets; 0 for padding


def pad_targets(targets: dict, batch_size: int) -> PaddedTargets:
    """Flat per-instance targets → per-image padded tensors (see module docstring for the input)."""
    batch_idx = targets["batch_idx"].long()
    device = batch_idx.device
    boxes = targets["boxes"].float()
    counts = torch.bincount(batch_idx, minlength=batch_size) if batch_idx.numel() else \
        torch.zeros(batch_size, dtype=torch.long, device=device)
    m_max = int(counts.max()) if batch_size else 0
    labels = torch.zeros(batch_size, m_max, dtype=torch.long, device=device)
    padded = torch.zeros(batch_size, m_max, 4, dtype=boxes.dtype, device=device)
    valid = torch.zeros(batch_size, m_max, dtype=torch.bool, device=device)
    index = torch.zeros(batch_size, m_max, dtype=torch.long, device=device)
    if batch_idx.numel():
        order = torch.argsort(batch_idx, stable=True)
        sorted_b = batch_idx[order]
        starts = torch.cumsum(counts, 0) - counts
        slot = torch.arange(order.numel(), device=device) - starts[sorted_b]
        labels[sorted_b, slot] = targets["classes"].long()[order]
        padded[sorted_b, slot] = boxes[order]
        valid[sorted_b, slot] = True
        index[sorted_b, slot] = order
    return PaddedTargets(labels, padded, valid, index)


class SRRLoss:
    """The loss of one variant.

    Args:
        num_classes: classes of the head. variant: ``srr`` | ``seg`` | ``det``.
        gains: overrides of ``DEFAULT_GAINS`` (box, cls, dfl, mask, ripeness).
        reg_max, strides: as the model. topk, alpha, beta: assigner settings.
        no_ripeness_classes: class ids whose ripeness is never learnt (e.g. ``hand``), on top of NaN labels.
        min_box_side, overlap: the assigner's small-box floor (px, 0: off) and overlap (``ciou`` | ``iou``),
            see :func:`~harvest.srrnet.assign.task_aligned_assign`.
        mask_assign: seg/srr: the assigner's overlap also averages in the predicted masks' IoU with
            the GT masks (YOLO26-seg, :func:`~harvest.srrnet.assign.mask_overlaps`).

    Call: ``loss(outputs, targets, image_size=None)`` with the model's output dict, the targets dict and
    the network input size (H, W) in pixels (default: ``targets["images"].shape[-2:]``)
    → ``{"loss": total, "box", "cls", "dfl"[, "mask"][, "ripeness"]}`` (scalars; ``loss`` carries the
    gradient, the parts are detached); with ``reg_max`` 1 the part ``l1`` replaces ``dfl``.
    """

    def __init__(self, num_classes: int, variant: str = "srr", gains: dict | None = None, reg_max: int = 16,
                 strides: tuple[int, ...] = (8, 16, 32), topk: int = 10, alpha: float = 0.5, beta: float = 6.0,
                 no_ripeness_classes: tuple[int, ...] = (), min_box_side: float = 0.0, overlap: str = "ciou",
                 mask_assign: bool = False):
        self.num_classes, self.variant, self.reg_max, self.strides = num_classes, variant, reg_max, strides
        self.gains = {**DEFAULT_GAINS, **(gains or {})}
        self.topk, self.alpha, self.beta = topk, alpha, beta
        self.min_box_side, self.overlap = float(min_box_side), overlap
        self.mask_assign = bool(mask_assign) and variant in ("seg", "srr")
        self.no_ripeness_classes = tuple(no_ripeness_classes)

    @classmethod
    def from_config(cls, cfg: dict, num_classes: int, variant: str, no_ripeness_classes: tuple[int, ...] = ()):
        """Build from the srrnet config (its ``loss`` and ``model`` blocks)."""
        loss_cfg, model_cfg = cfg["loss"], cfg["model"]
        gains = {k: float(loss_cfg[k]) for k in DEFAULT_GAINS if k in loss_cfg}
        return cls(num_classes, variant, gains, reg_max=int(model_cfg["reg_max"]),
                   topk=int(loss_cfg["topk"]), alpha=float(loss_cfg["alpha"]),
                   beta=float(loss_cfg["beta"]), no_ripeness_classes=no_ripeness_classes,
                   min_box_side=min_box_side(cfg), overlap=str(loss_cfg["overlap"]),
                   mask_assign=mask_assign(cfg))

    def __call__(self, outputs: dict, targets: dict, image_size: tuple[int, int] | None = None,
                 epoch: int = 0) -> dict[str, torch.Tensor]:
        # ``epoch``: taken for the families' common call (the one-to-many loss does not change with it)
        image_size = tuple(targets["images"].shape[-2:]) if image_size is None else tuple(image_size)
        b = outputs["cls_logits"].shape[0]
        points, stride = self.anchors(outputs, image_size)
        gt = pad_targets(targets, b)
        parts = self.branch_parts(outputs, targets, gt, image_size, points, stride)
        gained = {k: v * self.gains[k] for k, v in parts.items()}
        total = sum(gained.values()) * b
        result = {"loss": total}
        result.update({k: v.detach() for k, v in gained.items()})
        return result

    def anchors(self, outputs: dict, image_size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
        """(A, 2) anchor centres in grid units and (A, 1) strides for ``image_size``, checked against the outputs."""
        a = outputs["cls_logits"].shape[1]
        points, stride = make_anchors(tuple(image_size), self.strides, outputs["cls_logits"].device, torch.float32)
        if points.shape[0] != a:
            raise ValueError(f"outputs have {a} anchors but image_size {tuple(image_size)} gives {points.shape[0]}")
        return points, stride

    def branch_parts(self, outputs: dict, targets: dict, gt: PaddedTargets, image_size: tuple[int, int],
                     points: torch.Tensor, stride: torch.Tensor, prefix: str = "", topk: int | None = None,
                     topk2: int | None = None, protos: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The un-gained parts of one head branch (they carry the gradient).

        Reads ``outputs[prefix + key]`` for box_logits, cls_logits, mask_coeffs, ripeness (YOLO26's
        one-to-one branch: prefix ``o2o_``); ``protos`` defaults to ``outputs["protos"]``. ``topk``
        (default ``self.topk``) and ``topk2`` go to the assigner. Returns ``{"cls", "box", "dfl" | "l1"
        [, "mask"][, "ripeness"]}``: DFL with ``reg_max`` > 1, else an L1 on the box distances.
        """
        box_logits = outputs[prefix + "box_logits"].float()
        cls_logits = outputs[prefix + "cls_logits"].float()
        if self.reg_max > 1:
            pred_boxes = dist2bbox(dfl_expectation(box_logits, self.reg_max), points)  # (B, A, 4) grid units
        else:  # reg_max 1 (YOLO26): the head regresses the distances themselves
            pred_boxes = dist2bbox(box_logits, points)
        protos = outputs.get("protos") if protos is None else protos
        masks = self._mask_inputs(outputs[prefix + "mask_coeffs"], protos, targets, gt, image_size) \
            if self.mask_assign else None
        assignment = task_aligned_assign(cls_logits.detach().sigmoid(), (pred_boxes.detach() * stride),
                                         points * stride, gt.labels, gt.boxes, gt.valid,
                                         self.topk if topk is None else topk, self.alpha, self.beta, topk2=topk2,
                                         min_box_side=self.min_box_side, overlap=self.overlap, masks=masks)
        score_sum = assignment.scores.sum().clamp(min=1.0)

        parts = {"cls": F.binary_cross_entropy_with_logits(cls_logits, assignment.scores.to(cls_logits.dtype),
                                                           reduction="sum") / score_sum}
        if self.reg_max > 1:
            parts["box"], parts["dfl"] = self._box_loss(box_logits, pred_boxes, points, stride, assignment, score_sum)
        else:
            parts["box"], parts["l1"] = self._box_loss_direct(box_logits, pred_boxes, points, stride, assignment,
                                                              score_sum, image_size)
        if self.variant in ("seg", "srr"):
            parts["mask"] = self._mask_loss(outputs[prefix + "mask_coeffs"].float(), protos.float(), targets,
                                            gt, assignment, image_size)
        if self.variant == "srr":
            parts["ripeness"] = self._ripeness_loss(outputs[prefix + "ripeness"].float(), targets, gt, assignment)
        return parts

    def _box_loss(self, box_logits, pred_boxes, points, stride, assignment: Assignment, score_sum):
        """CIoU and DFL on positive anchors, each weighted by the anchor's soft class target."""
        fg = assignment.fg_mask
        if not bool(fg.any()):
            zero = box_logits.sum() * 0.0
            return zero, zero
        weight = assignment.scores.sum(-1)[fg]  # (P,)
        target_grid = assignment.boxes / stride  # (B, A, 4) in grid units of each anchor's level
        ciou = box_ciou(pred_boxes[fg], target_grid[fg])
        box = ((1.0 - ciou) * weight).sum() / score_sum
        target_dist = bbox2dist(points, target_grid, self.reg_max - 1 - 0.01)[fg]  # (P, 4)
        dfl = (dfl_loss(box_logits[fg].view(-1, 4, self.reg_max), target_dist) * weight).sum() / score_sum
        return box, dfl

    @staticmethod
    def _mask_inputs(coeffs, protos, targets, gt: PaddedTargets, image_size) -> MaskInputs:
        """The assigner's mask inputs: detached coefficients and prototypes, and the GT masks
        binarised at the prototype resolution in (B, M_max, h, w) slots."""
        _, _, ph, pw = protos.shape
        flat = _resize_masks(targets["masks"], (ph, pw)).to(protos.device) > 0.5  # (M, ph, pw)
        padded = flat[gt.index] & gt.valid[:, :, None, None] if flat.shape[0] else \
            torch.zeros(*gt.valid.shape, ph, pw, dtype=torch.bool, device=protos.device)
        return MaskInputs(coeffs.detach().float(), protos.detach().float(), padded, ph / image_size[0])

    def _box_loss_direct(self, distances, pred_boxes, points, stride, assignment: Assignment, score_sum,
                         image_size):
        """CIoU and L1 on positive anchors for directly regressed distances (reg_max 1, YOLO26).

        The L1 compares the (l, t, r, b) distances in pixels divided by the image width (l, r) or
        height (t, b), averaged over the four sides, weighted by the soft class target as the CIoU.
        """
        fg = assignment.fg_mask
        if not bool(fg.any()):
            zero = distances.sum() * 0.0
            return zero, zero
        weight = assignment.scores.sum(-1)[fg]  # (P,)
        target_grid = assignment.boxes / stride  # (B, A, 4) grid units of each anchor's level
        ciou = box_ciou(pred_boxes[fg], target_grid[fg])
        box = ((1.0 - ciou) * weight).sum() / score_sum
        h, w = image_size
        norm = torch.tensor([w, h, w, h], dtype=distances.dtype, device=distances.device)
        x1y1, x2y2 = target_grid.chunk(2, -1)  # distances unclamped: a floor-widened candidate may lie outside
        target = torch.cat((points - x1y1, x2y2 - points), -1) * stride / norm  # (B, A, 4)
        pred = distances * stride / norm
        l1 = ((pred[fg] - target[fg]).abs().mean(-1) * weight).sum() / score_sum
        return box, l1

    def _mask_loss(self, coeffs, protos, targets, gt: PaddedTargets, assignment: Assignment, image_size):
        """Per positive anchor: BCE of (coefficients · prototypes) against its instance's mask at the
        prototype resolution, summed inside the GT box and divided by the box area; mean over positives."""
        fg = assignment.fg_mask
        if not bool(fg.any()):
            return coeffs.sum() * 0.0 + protos.sum() * 0.0
        _, _, ph, pw = protos.shape
        gt_masks = _resize_masks(targets["masks"], (ph, pw)).to(protos.device)  # (M, ph, pw) in [0, 1]
        scale = torch.tensor([pw / image_size[1], ph / image_size[0]] * 2, device=protos.device)
        total = protos.sum() * 0.0
        for i in range(coeffs.shape[0]):
            pos = fg[i]
            if not bool(pos.any()):
                continue
            rows = gt.index[i][assignment.gt_index[i][pos]]  # (P_i,) rows of the flat targets
            boxes = assignment.boxes[i][pos] * scale  # (P_i, 4) in prototype pixels
            logits = torch.einsum("pc,chw->phw", coeffs[i][pos], protos[i])
            bce = F.binary_cross_entropy_with_logits(logits, gt_masks[rows], reduction="none")
            area = ((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])).clamp(min=1.0)
            total = total + (crop_mask(bce, boxes).sum((1, 2)) / area).sum()
        return total / fg.sum()

    def _ripeness_loss(self, ripeness, targets, gt: PaddedTargets, assignment: Assignment):
        """L1 on positive anchors whose instance has a known ripeness and a class that carries one."""
        fg = assignment.fg_mask
        if not bool(fg.any()):
            return ripeness.sum() * 0.0
        rows = torch.gather(gt.index, 1, assignment.gt_index)[fg]  # (P,)
        labels = targets["ripeness"].to(ripeness.device).float()[rows]
        known = ~torch.isnan(labels)
        for c in self.no_ripeness_classes:
            known &= assignment.labels[fg] != c
        if not bool(known.any()):
            return ripeness.sum() * 0.0
        pred = ripeness[..., 0][fg][known]
        return (pred - labels[known]).abs().mean()


def _resize_masks(masks: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """(M, h, w) masks → (M, *size) float in [0, 1]; downsampling averages (the fraction of each
    prototype pixel covered by the instance, a soft target that keeps thin parts)."""
    masks = masks.float()
    if masks.ndim != 3:
        raise ValueError(f"masks must be (M, h, w), got shape {tuple(masks.shape)}")
    if masks.shape[0] == 0 or tuple(masks.shape[-2:]) == tuple(size):
        return masks if masks.shape[0] else masks.new_zeros((0, *size))
    if masks.shape[-2] >= size[0]:
        return F.interpolate(masks[None], size=size, mode="area")[0]
    return F.interpolate(masks[None], size=size, mode="nearest")[0]
