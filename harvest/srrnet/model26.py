"""SRR-Net on YOLO26: an end-to-end (NMS-free), DFL-free SRR-Net (beyond the paper; SPEC §2).

Written from the published YOLO26 description and the layer list of ultralytics 8.4's
``cfg/models/26/yolo26-seg.yaml`` (read to understand; no code taken). It shares blocks, the
scale table and the backbone/neck builder with the YOLO11 family (:mod:`harvest.srrnet.model`);
what differs is the layer table ``LAYERS26`` and the head :class:`Head26`.

Registry names ``srrnet26_n``, ``srrnet26_s``, ``srrnet26_m``; variants ``det`` / ``seg`` / ``srr``
from one code path, as for ``srrnet_n`` …; ``--arch yolo26`` / ``model.arch: yolo26`` selects them.

Interface (relied on by the loss, post-processing and export; keep it)
-----------------------------------------------------------------------
The model exposes ``reg_max = 1``, ``strides`` (8, 16, 32), ``num_classes``, ``variant``; its family
object (:data:`harvest.srrnet.families.YOLO26`, ``end_to_end`` True) holds the rest. A = H·W·(1/8² + 1/16² + 1/32²) anchors, level-major then row-major (as YOLO11's).

Training mode, and eval mode before :meth:`SRRNet26.fuse`: ``forward(images)`` returns a dict with

- one-to-many outputs under the same keys as the YOLO11 SRRNet:
  ``box_logits`` (B, A, 4): the l, t, r, b distances from the anchor centre in stride units, as
  regressed directly — no activation, no DFL (reg_max 1; YOLO26 decodes the raw conv output the
  same way, ``xyxy = (centre − (l, t), centre + (r, b)) · stride``, so a distance may come out
  negative early in training and the box loss has to push it back);
  ``cls_logits`` (B, A, num_classes) (sigmoid → score); ``mask_coeffs`` (B, A, num_masks) [seg, srr];
  ``protos`` (B, num_masks, H/4, W/4) [seg, srr]; ``ripeness`` (B, A, 1) in [0, ripeness_max],
  already ``sigmoid · ripeness_max`` [srr];
- one-to-one outputs ``o2o_box_logits``, ``o2o_cls_logits``, ``o2o_mask_coeffs`` [seg, srr],
  ``o2o_ripeness`` [srr], same shapes and meaning, from branches deep-copied from the one-to-many
  ones at construction (so both start equal) and fed with the *detached* neck features in training
  mode (the one-to-one loss trains only its own branches, not the backbone, as YOLO26 does). There
  is one ``protos`` tensor for both heads; YOLO26 gives the one-to-one mask loss
  ``protos.detach()``, which the loss should do too;
- ``semantic`` (B, num_classes, H/8, W/8): semantic-segmentation logits at stride 8 (the resolution
  of Proto26's merged P3 map, as in ultralytics 8.4) [seg, srr, training mode only].

After :meth:`SRRNet26.fuse` (the inference form, eval mode): the one-to-many branches and the
semantic branch are gone and ``forward`` returns ONLY the one-to-one outputs under the plain keys
``box_logits``, ``cls_logits``[, ``mask_coeffs``, ``protos``][, ``ripeness``] (``output_names``).
Post-processing takes the top-k one-to-one scores, without NMS (``postprocess.topk_select``).
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from harvest.engine.registry import register_model
from harvest.srrnet.families import Family, register_family
from harvest.srrnet.blocks import SPPF, C3k2, Proto26
from harvest.srrnet.model import LAYERS, Head, SRRNet, output_names

# YOLO26: the YOLO11 table except SPPF (3 chained pools, a residual, a linear first conv), C3k inner
# blocks in the neck's first three C3k2, and one attention C3k2 (Bottleneck + PSABlock) last.
LAYERS26 = list(LAYERS)
LAYERS26[9] = (-1, 1, SPPF, 1024, dict(k=5, n=3, shortcut=True, act_first=False))
LAYERS26[13] = (LAYERS[13][0], 2, C3k2, 512, dict(c3k=True))
LAYERS26[16] = (LAYERS[16][0], 2, C3k2, 256, dict(c3k=True))   # out P3
LAYERS26[19] = (LAYERS[19][0], 2, C3k2, 512, dict(c3k=True))   # out P4
LAYERS26[22] = (LAYERS[22][0], 1, C3k2, 1024, dict(c3k=True, e=0.5, attn=True))  # out P5

O2O_PREFIX = "o2o_"


class Head26(Head):
    """YOLO26's end-to-end head: the YOLO11 branches (box with 4 direct outputs instead of 4·16 DFL
    logits), :class:`~harvest.srrnet.blocks.Proto26` prototypes, and a one-to-one copy of the box,
    class, mask-coefficient and ripeness branches. Outputs: see the module docstring."""

    # l, t, r, b start at 2 stride units: every anchor begins with a 4-stride box around its centre
    box_bias = 2.0

    def __init__(self, num_classes: int, channels: tuple[int, ...], variant: str, reg_max: int = 1,
                 num_masks: int = 32, proto_hidden: int = 64, ripeness_max: float = 1.1):
        if reg_max != 1:
            raise ValueError(f"YOLO26 regresses the box distances directly: reg_max must be 1, got {reg_max}")
        super().__init__(num_classes, channels, variant, reg_max, num_masks, proto_hidden, ripeness_max)
        del self.dfl  # nothing to decode
        if variant in ("seg", "srr"):
            self.proto = Proto26(channels, proto_hidden, num_masks, num_classes)
        self.o2o_box = copy.deepcopy(self.box)
        self.o2o_cls = copy.deepcopy(self.cls)
        self.o2o_mask = copy.deepcopy(self.mask) if variant in ("seg", "srr") else None
        self.o2o_ripe = copy.deepcopy(self.ripe) if variant == "srr" else None

    @property
    def has_one_to_many(self) -> bool:
        """False once :meth:`drop_one_to_many` made the one-to-one branches the only ones."""
        return self.o2o_box is not None

    def init_biases(self, strides: tuple[int, ...] = (8, 16, 32), image_size: int = 640) -> None:
        super().init_biases(strides, image_size)
        if self.has_one_to_many:
            self._init_branch_biases(self.o2o_box, self.o2o_cls, self.o2o_ripe, strides, image_size)

    def drop_one_to_one(self) -> None:
        """The other inference form: the one-to-many branches only (ultralytics 8.4's default YOLO26
        head, decoded like YOLO11's and followed by NMS); the one-to-one branches and the semantic
        branch are deleted. Afterwards the head is a plain YOLO11-style head with reg_max 1."""
        if not self.has_one_to_many:
            raise ValueError("the one-to-many branches were already dropped (a fused model keeps only the one-to-one head)")
        self.o2o_box = self.o2o_cls = self.o2o_mask = self.o2o_ripe = None
        if self.variant in ("seg", "srr"):
            self.proto.drop_semantic()

    def drop_one_to_many(self) -> None:
        """Inference form: the one-to-one branches take the plain names, the one-to-many branches
        and the semantic branch are deleted (idempotent)."""
        if not self.has_one_to_many:
            return
        self.box, self.cls = self.o2o_box, self.o2o_cls
        if self.o2o_mask is not None:
            self.mask = self.o2o_mask
        if self.o2o_ripe is not None:
            self.ripe = self.o2o_ripe
        self.o2o_box = self.o2o_cls = self.o2o_mask = self.o2o_ripe = None
        if self.variant in ("seg", "srr"):
            self.proto.drop_semantic()

    def forward(self, feats: list[torch.Tensor]) -> dict[str, torch.Tensor]:
        out = self._dense(feats, self.box, self.cls, getattr(self, "mask", None), getattr(self, "ripe", None))
        if self.variant in ("seg", "srr"):
            if self.training and self.proto.semantic is not None:
                out["protos"], semantic = self.proto.forward_with_semantic(feats)
            else:
                out["protos"], semantic = self.proto(feats), None
        ordered = {name: out[name] for name in output_names(self.variant)}
        if self.has_one_to_many:
            # detached in training: the one-to-one loss must not move the shared backbone and neck
            o2o_feats = [f.detach() for f in feats] if self.training else feats
            o2o = self._dense(o2o_feats, self.o2o_box, self.o2o_cls, self.o2o_mask, self.o2o_ripe)
            ordered.update((O2O_PREFIX + name, value) for name, value in o2o.items())
        if self.variant in ("seg", "srr") and semantic is not None:
            ordered["semantic"] = semantic
        return ordered


class SRRNet26(SRRNet):
    """SRR-Net on YOLO26 (end-to-end, reg_max 1). Args as :class:`~harvest.srrnet.model.SRRNet`
    (``reg_max`` must be 1). Outputs: see this module's docstring."""

    layer_table = LAYERS26
    head_class = Head26

    def __init__(self, num_classes: int = 2, scale: str = "n", variant: str = "srr", reg_max: int = 1,
                 num_masks: int = 32, ripeness_max: float = 1.1):
        super().__init__(num_classes, scale, variant, reg_max, num_masks, ripeness_max)

    @property
    def fused(self) -> bool:
        """True in the inference form (one-to-one branches only)."""
        return not self.head.has_one_to_many

    def fuse(self) -> "SRRNet26":
        """Inference form: drop the one-to-many and semantic branches (their outputs are not used
        at inference), then fold BatchNorm, build the sub-pixel prototype tail and switch to
        channels_last as :meth:`SRRNet.fuse`. Outputs the one-to-one results under the plain keys."""
        self.eval()
        self.head.drop_one_to_many()
        return super().fuse()


def _build(scale: str, num_classes: int, variant: str, **kwargs) -> SRRNet26:
    return SRRNet26(num_classes=num_classes, scale=scale, variant=variant, **kwargs)


@register_model("srrnet26_n")
def srrnet26_n(num_classes: int = 2, variant: str = "srr", **kwargs) -> SRRNet26:
    """SRR-Net on YOLO26 at scale n (seg, 2 classes: 3,053,510 parameters, 2,689,274 fused, as yolo26n-seg)."""
    return _build("n", num_classes, variant, **kwargs)


@register_model("srrnet26_s")
def srrnet26_s(num_classes: int = 2, variant: str = "srr", **kwargs) -> SRRNet26:
    """SRR-Net on YOLO26 at scale s (seg, 2 classes: ~11.4 M parameters, ~10.4 M fused)."""
    return _build("s", num_classes, variant, **kwargs)


@register_model("srrnet26_m")
def srrnet26_m(num_classes: int = 2, variant: str = "srr", **kwargs) -> SRRNet26:
    """SRR-Net on YOLO26 at scale m (seg, 2 classes: ~27.0 M parameters, ~23.5 M fused)."""
    return _build("m", num_classes, variant, **kwargs)


def _end_to_end_loss(cfg: dict, num_classes: int, variant: str, no_ripeness_classes: tuple[int, ...]):
    from harvest.srrnet.loss_e2e import E2ELoss

    return E2ELoss.from_config(cfg, num_classes, variant, no_ripeness_classes=no_ripeness_classes)


# What YOLO26 changes besides LAYERS26 and Head26 (harvest.srrnet.families lists it all): top-k
# post-processing without NMS (and the detections export that goes with it), ProgLoss, MuSGD for long
# runs, and ultralytics 8.4's assigner (GT sides floored at its second stride, 16 px; box + mask overlap).
YOLO26 = register_family(Family(
    name="yolo26", registry_prefix="srrnet26", model_class=SRRNet26, end_to_end=True, reg_max=1,
    min_box_side=16.0, mask_assign=True, long_run_optimizer="musgd", loss=_end_to_end_loss))
