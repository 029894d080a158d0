"""The end-to-end training loss of the YOLO26 SRR-Net family: two head branches, ProgLoss weighting.

What YOLO26 (ultralytics 8.4's ``E2ELoss``) trains, as restated in SPEC §2 and written here from
that description:

- the **one-to-many** branch (``box_logits``, ``cls_logits``, ``mask_coeffs``, ``ripeness``) with the
  YOLO11 parts and the task-aligned assigner at top-k 10 — it gives the backbone rich gradients;
- the **one-to-one** branch (``o2o_*``; it sees detached neck features) with the same parts but the
  assigner at top-k 7 followed by a second stage that keeps the single best anchor per GT, so at
  inference one anchor answers for one object and no NMS is needed; its mask loss reads
  ``protos.detach()`` (only the one-to-many loss trains the prototypes, as in YOLO26);
- boxes regressed directly (reg_max 1): CIoU + an L1 on the distances over the image size (the
  ``l1`` part, in place of DFL), see :meth:`SRRLoss._box_loss_direct`;
- **ProgLoss** weighting: ``total = w·L_o2m + (1 − w)·L_o2o`` with ``w`` falling linearly from 0.8
  in the first epoch to 0.1 in the last (:func:`one_to_many_weight`);
- seg/srr: the **semantic** branch (``semantic`` logits at stride 8) against the per-pixel class of
  the smallest instance covering the pixel, 0.5·BCE + 0.5·Dice (:func:`bce_dice_loss`), with the
  one-to-many weight ``w`` (in YOLO26 the one-to-one copy of this term sees detached logits: no
  gradient, so it is left out here);
- srr: the ripeness L1 on each branch's own positives with a known ripeness. Ripeness is not part
  of YOLO26, so how ProgLoss applies to it is harvest's choice (``loss.ripeness_weighting``):
  ``constant`` (the default) gives both branches weight 1 throughout, so the backbone keeps the
  YOLO11 family's ripeness gradient (through the one-to-many branch, the only one that reaches
  it: the one-to-one copy learns from detached features); ``progloss`` weights it like the other
  parts, ``w`` and ``1 − w``, so the backbone's ripeness gradient falls to 1/8 of its start by the
  last epoch. docs/yolo26_training.md gives the measurement behind the default.

Returned parts (what the trainer logs): ``box``, ``cls``, ``l1``[, ``mask``][, ``ripeness``] are the
ProgLoss-weighted sums of both branches' gained parts, ``semantic`` the weighted semantic term, so
``loss = batch_size × Σ parts`` as for YOLO11; besides, ``o2o`` is the one-to-one branch's own sum
of gained parts (the head inference uses) and ``o2m_weight`` the weight ``w`` of the step.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from harvest.srrnet.loss import SRRLoss, _resize_masks, pad_targets


RIPENESS_WEIGHTINGS = ("progloss", "constant")  # loss.ripeness_weighting, see the module docstring


def one_to_many_weight(epoch: int, epochs: int, start: float = 0.8, end: float = 0.1) -> float:
    """ProgLoss weight of the one-to-many branch during 0-based ``epoch`` of ``epochs``.

    Linear from ``start`` in the first epoch to ``end`` in the last, constant within an epoch
    (YOLO26 updates it once per epoch); the one-to-one weight is ``1 − w``. A 1-epoch run uses
    ``start``; epochs past the last stay at ``end``.
    """
    progress = min(max(epoch / max(epochs - 1, 1), 0.0), 1.0)
    return start + (end - start) * progress


def semantic_targets(masks: torch.Tensor, classes: torch.Tensor, batch_idx: torch.Tensor, batch_size: int,
                     num_classes: int, size: tuple[int, int]) -> torch.Tensor:
    """Per-pixel one-hot class targets from instance masks.

    Args:
        masks: (M, h, w) instance masks of the batch (any resolution; > 0.5 after resizing to
            ``size`` counts as covered). classes: (M,) long. batch_idx: (M,) long image of each.
        size: (H', W') of the semantic logits.
    Returns:
        (B, num_classes, H', W') float: 1 at the class of the smallest instance covering the pixel
        (where instances overlap the front one is usually the smaller), all 0 where none covers it.
    """
    device = masks.device
    target = torch.zeros(batch_size, num_classes, *size, device=device)
    if masks.shape[0] == 0:
        return target
    covered = _resize_masks(masks, size) > 0.5  # (M, H', W')
    area = covered.flatten(1).sum(1).float()  # (M,)
    key = torch.where(covered, area[:, None, None], torch.full_like(area, float("inf"))[:, None, None])
    classes, batch_idx = classes.long().to(device), batch_idx.long().to(device)
    for i in range(batch_size):
        rows = (batch_idx == i).nonzero().flatten()
        if rows.numel() == 0:
            continue
        front = key[rows].argmin(0)  # (H', W') index into rows of the smallest covering instance
        hit = covered[rows].any(0)
        target[i].scatter_(0, classes[rows][front][None], hit[None].float())
    return target


def bce_dice_loss(logits: torch.Tensor, target: torch.Tensor, smooth: float = 1.0) -> torch.Tensor:
    """0.5 · mean BCE + 0.5 · Dice loss of (B, C, H, W) logits against (B, C, H, W) targets in [0, 1].

    Dice per image and class: 1 − (2·Σ p·t + smooth) / (Σ p + Σ t + smooth) with p = sigmoid(logits),
    averaged over classes and images (Milletari et al. 2016, V-Net); ``smooth`` makes a class that is
    absent and predicted absent cost 0.
    """
    logits, target = logits.float(), target.float()
    bce = F.binary_cross_entropy_with_logits(logits, target)
    p = logits.sigmoid()
    inter = (p * target).sum((2, 3))
    dice = 1.0 - (2.0 * inter + smooth) / (p.sum((2, 3)) + target.sum((2, 3)) + smooth)
    return 0.5 * bce + 0.5 * dice.mean()


class E2ELoss:
    """The loss of an end-to-end (YOLO26) SRR-Net.

    Args:
        base: an :class:`SRRLoss` with ``reg_max`` 1 (gains, assigner settings, variant, classes).
        epochs: length of the run (for the ProgLoss schedule).
        topk_o2o, topk2_o2o: the one-to-one assigner's top-k and second stage (YOLO26: 7 and 1); the
            one-to-many branch uses ``base.topk`` (10).
        o2m_start, o2m_end: the one-to-many weight in the first and the last epoch.

    Call: ``loss(outputs, targets, image_size=None, epoch=0)`` with the model's training outputs
    (``harvest.srrnet.model26`` docstring), the targets of :class:`SRRLoss` and the 0-based epoch →
    ``{"loss", "box", "cls", "l1"[, "mask"][, "ripeness"][, "semantic"], "o2o", "o2m_weight"}``.
    """

    def __init__(self, base: SRRLoss, epochs: int, topk_o2o: int = 7, topk2_o2o: int = 1,
                 o2m_start: float = 0.8, o2m_end: float = 0.1, ripeness_weighting: str = "constant"):
        if base.reg_max != 1:
            raise ValueError(f"the end-to-end loss is for direct box regression (reg_max 1), got {base.reg_max}")
        if ripeness_weighting not in RIPENESS_WEIGHTINGS:
            raise ValueError(f"ripeness_weighting must be one of {RIPENESS_WEIGHTINGS}, got {ripeness_weighting!r}")
        self.base, self.epochs = base, int(epochs)
        self.ripeness_weighting = ripeness_weighting
        self.topk_o2o, self.topk2_o2o = int(topk_o2o), int(topk2_o2o)
        self.o2m_start, self.o2m_end = float(o2m_start), float(o2m_end)

    @classmethod
    def from_config(cls, cfg: dict, num_classes: int, variant: str, no_ripeness_classes: tuple[int, ...] = ()):
        """Build from the srrnet config (``loss``, ``model`` and ``train.epochs``)."""
        cfg_direct = {**cfg, "model": {**cfg["model"], "reg_max": 1}}
        base = SRRLoss.from_config(cfg_direct, num_classes, variant, no_ripeness_classes)
        loss_cfg = cfg["loss"]
        return cls(base, int(cfg["train"]["epochs"]), topk_o2o=int(loss_cfg["topk_o2o"]),
                   topk2_o2o=int(loss_cfg["topk2_o2o"]), o2m_start=float(loss_cfg["o2m_start"]),
                   o2m_end=float(loss_cfg["o2m_end"]), ripeness_weighting=str(loss_cfg["ripeness_weighting"]))

    def __call__(self, outputs: dict, targets: dict, image_size: tuple[int, int] | None = None,
                 epoch: int = 0) -> dict[str, torch.Tensor]:
        base = self.base
        image_size = tuple(targets["images"].shape[-2:]) if image_size is None else tuple(image_size)
        b = outputs["cls_logits"].shape[0]
        points, stride = base.anchors(outputs, image_size)
        gt = pad_targets(targets, b)
        w = one_to_many_weight(epoch, self.epochs, self.o2m_start, self.o2m_end)

        many = base.branch_parts(outputs, targets, gt, image_size, points, stride)
        protos = outputs.get("protos")
        one = base.branch_parts(outputs, targets, gt, image_size, points, stride, prefix="o2o_",
                                topk=self.topk_o2o, topk2=self.topk2_o2o,
                                protos=protos.detach() if protos is not None else None)
        gains = base.gains
        constant = {"ripeness"} if self.ripeness_weighting == "constant" else set()
        parts = {k: gains[k] * ((many[k] + one[k]) if k in constant else (w * many[k] + (1.0 - w) * one[k]))
                 for k in many}
        if base.variant in ("seg", "srr"):
            semantic = outputs["semantic"]
            target = semantic_targets(targets["masks"].to(semantic.device), targets["classes"], targets["batch_idx"],
                                      b, semantic.shape[1], tuple(semantic.shape[-2:]))
            parts["semantic"] = gains["semantic"] * w * bce_dice_loss(semantic, target)
        total = sum(parts.values()) * b
        result = {"loss": total}
        result.update({k: v.detach() for k, v in parts.items()})
        result["o2o"] = sum(gains[k] * v.detach() for k, v in one.items())
        result["o2m_weight"] = torch.tensor(w, device=total.device)
        return result
