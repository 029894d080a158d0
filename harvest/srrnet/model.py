"""SRR-Net: YOLO11-style detection + instance segmentation + ripeness regression (SPEC §2).

The architecture is the table ``LAYERS`` below (backbone and PAN neck) plus :class:`Head`. Scales
differ only by the multipliers in ``SCALES``. Variants share one code path:

- ``det``: box + class branches;
- ``seg``: + mask prototypes (32 at stride 4) and 32 mask coefficients per anchor;
- ``srr``: + a parallel ripeness branch per level (one scalar per anchor in [0, ripeness_max]).

``forward(images)`` returns a dict of tensors only (see :class:`SRRNet`); decoding, NMS and masks
live in ``postprocess.py``. :class:`TupleOutputs` gives the same outputs as a tuple for export.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from harvest.engine.registry import register_model
from harvest.srrnet.families import Family, family, register_family
from harvest.srrnet.blocks import C2PSA, C3k2, DFL, SPPF, Conv, DWConv, Proto, fuse_model

VARIANTS = ("srr", "seg", "det")
STRIDES = (8, 16, 32)

# scale: (depth multiplier, width multiplier, max channels) — YOLO11's n/s/m.
SCALES: dict[str, tuple[float, float, int]] = {
    "n": (0.50, 0.25, 1024),
    "s": (0.50, 0.50, 1024),
    "m": (0.50, 1.00, 512),
}
# From this scale up every C3k2 uses C3k inner blocks (YOLO11 does this for m, l, x).
C3K_EVERYWHERE_FROM = ("m",)


class Concat(nn.Module):
    """Concatenate a list of maps along channels."""

    def forward(self, xs: list[torch.Tensor]) -> torch.Tensor:
        return torch.cat(xs, 1)


class Upsample(nn.Module):
    """Nearest-neighbour 2× upsampling."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return nn.functional.interpolate(x, scale_factor=2.0, mode="nearest")


# The backbone and PAN neck, before scaling. Columns: (from, repeats, block, out channels, options).
# `from` is -1 (previous layer) or a list of layer indices; channels/repeats are scaled per SCALES.
LAYERS = [
    (-1, 1, Conv, 64, dict(k=3, s=2)),            # 0  stride 2
    (-1, 1, Conv, 128, dict(k=3, s=2)),           # 1  stride 4
    (-1, 2, C3k2, 256, dict(c3k=False, e=0.25)),  # 2
    (-1, 1, Conv, 256, dict(k=3, s=2)),           # 3  stride 8
    (-1, 2, C3k2, 512, dict(c3k=False, e=0.25)),  # 4  backbone P3
    (-1, 1, Conv, 512, dict(k=3, s=2)),           # 5  stride 16
    (-1, 2, C3k2, 512, dict(c3k=True)),           # 6  backbone P4
    (-1, 1, Conv, 1024, dict(k=3, s=2)),          # 7  stride 32
    (-1, 2, C3k2, 1024, dict(c3k=True)),          # 8
    (-1, 1, SPPF, 1024, dict(k=5)),               # 9
    (-1, 2, C2PSA, 1024, {}),                     # 10 backbone P5 (attention)
    (-1, 1, Upsample, None, {}),                  # 11 neck: top-down
    ([-1, 6], 1, Concat, None, {}),               # 12 + backbone P4
    (-1, 2, C3k2, 512, dict(c3k=False)),          # 13
    (-1, 1, Upsample, None, {}),                  # 14
    ([-1, 4], 1, Concat, None, {}),               # 15 + backbone P3
    (-1, 2, C3k2, 256, dict(c3k=False)),          # 16 out P3 (stride 8)
    (-1, 1, Conv, 256, dict(k=3, s=2)),           # 17 bottom-up
    ([-1, 13], 1, Concat, None, {}),              # 18
    (-1, 2, C3k2, 512, dict(c3k=False)),          # 19 out P4 (stride 16)
    (-1, 1, Conv, 512, dict(k=3, s=2)),           # 20
    ([-1, 10], 1, Concat, None, {}),              # 21
    (-1, 2, C3k2, 1024, dict(c3k=True)),          # 22 out P5 (stride 32)
]
HEAD_FROM = (16, 19, 22)


def scale_channels(c: int, width: float, max_channels: int) -> int:
    """min(c, max_channels)·width rounded up to a multiple of 8."""
    return int(math.ceil(min(c, max_channels) * width / 8) * 8)


def scale_repeats(n: int, depth: float) -> int:
    """max(round(n·depth), 1)."""
    return max(round(n * depth), 1)


def build_layers(table: list, scale: str) -> tuple[nn.ModuleList, list[list[int]], list[int]]:
    """Instantiate a layer table (``LAYERS`` or ``LAYERS26``) at ``scale``.

    Returns:
        the modules, each layer's absolute input indices, and each layer's output channels.
    """
    depth, width, max_ch = SCALES[scale]
    layers, sources, channels = nn.ModuleList(), [], []
    for i, (src, n, block, c, opts) in enumerate(table):
        src_idx = [i - 1 if s == -1 else s for s in ([src] if isinstance(src, int) else src)]
        c_in = channels[src_idx[0]] if src_idx[0] >= 0 else 3
        opts = dict(opts)
        if block is Concat:
            module, c_out = Concat(), sum(channels[s] for s in src_idx)
        elif block is Upsample:
            module, c_out = Upsample(), c_in
        else:
            c_out = scale_channels(c, width, max_ch)
            if block is C3k2:
                if scale in C3K_EVERYWHERE_FROM:
                    opts["c3k"] = True
                module = C3k2(c_in, c_out, scale_repeats(n, depth), **opts)
            elif block is C2PSA:
                module = C2PSA(c_in, c_out, scale_repeats(n, depth), **opts)
            else:
                module = block(c_in, c_out, **opts)
        layers.append(module)
        sources.append(src_idx)
        channels.append(c_out)
    return layers, sources, channels


def _anchors_last(m: torch.Tensor) -> torch.Tensor:
    """(B, C, h, w) → a (B, h·w, C) view, without a copy in either memory layout (a channels_last
    map is (B, h, w, C) in memory already)."""
    if m.is_contiguous(memory_format=torch.channels_last) and not m.is_contiguous():
        return m.permute(0, 2, 3, 1).flatten(1, 2)
    return m.flatten(2).transpose(1, 2)


class Head(nn.Module):
    """Anchor-free decoupled head on (P3, P4, P5).

    Per level: a box branch (two 3×3 convs → 4·reg_max DFL logits), a class branch (two
    depthwise-separable convs → num_classes logits); ``seg``/``srr`` add a mask-coefficient branch
    (two 3×3 convs → num_masks) and prototypes from P3; ``srr`` adds the ripeness branch
    (1×1 conv → 3×3 conv → 1×1 conv to one scalar, then ``sigmoid · ripeness_max`` so the output
    lies in the label range [0, ripeness_max] with no clamping and non-zero gradients everywhere).
    """

    def __init__(self, num_classes: int, channels: tuple[int, ...], variant: str, reg_max: int = 16,
                 num_masks: int = 32, proto_hidden: int = 64, ripeness_max: float = 1.1):
        super().__init__()
        self.num_classes, self.variant, self.reg_max = num_classes, variant, reg_max
        self.num_masks, self.ripeness_max = num_masks, ripeness_max
        c_box = max(16, channels[0] // 4, 4 * reg_max)
        c_cls = max(channels[0], min(num_classes, 100))
        self.box = nn.ModuleList(
            nn.Sequential(Conv(c, c_box, 3), Conv(c_box, c_box, 3), nn.Conv2d(c_box, 4 * reg_max, 1))
            for c in channels)
        self.cls = nn.ModuleList(
            nn.Sequential(DWConv(c, c, 3), Conv(c, c_cls, 1), DWConv(c_cls, c_cls, 3), Conv(c_cls, c_cls, 1),
                          nn.Conv2d(c_cls, num_classes, 1))
            for c in channels)
        self.dfl = DFL(reg_max)
        if variant in ("seg", "srr"):
            c_mask = max(channels[0] // 4, num_masks)
            self.proto = Proto(channels[0], proto_hidden, num_masks)
            self.mask = nn.ModuleList(
                nn.Sequential(Conv(c, c_mask, 3), Conv(c_mask, c_mask, 3), nn.Conv2d(c_mask, num_masks, 1))
                for c in channels)
        if variant == "srr":
            # Ripeness is mostly the fruit's colour, which the neck features already carry, so a
            # narrow stack suffices: a 1×1 conv squeezes them to c_rip channels, one 3×3 conv reads
            # the neighbourhood. Measured at n, 640 px, 2 CPU threads (fused, all three levels):
            # this stack ~2.5 ms per forward; two 3×3 convs at 32 channels (the first design,
            # +157k parameters) ~8.7 ms; a depthwise-separable stack like the class branch ~9.8 ms
            # (oneDNN's depthwise convs are slow on CPU). On synthetic FaultData it learned
            # ripeness as well as the first design (same MAE within seed noise).
            c_rip = max(channels[0] // 8, 16)
            self.ripe = nn.ModuleList(
                nn.Sequential(Conv(c, c_rip, 1), Conv(c_rip, c_rip, 3), nn.Conv2d(c_rip, 1, 1))
                for c in channels)

    box_bias = 1.0  # DFL logits start equal: a uniform distribution over the distance bins

    def init_biases(self, strides: tuple[int, ...] = STRIDES, image_size: int = 640) -> None:
        """Dense-detector bias init: class logits start at the prior of ~5 objects per 640² image
        spread over the level's anchors (so the BCE does not explode on the first step); box outputs
        start at ``box_bias``; ripeness starts mid-range."""
        self._init_branch_biases(self.box, self.cls, getattr(self, "ripe", None), strides, image_size)

    def _init_branch_biases(self, box: nn.ModuleList, cls: nn.ModuleList, ripe: nn.ModuleList | None,
                            strides: tuple[int, ...], image_size: int) -> None:
        for box_branch, cls_branch, s in zip(box, cls, strides):
            nn.init.constant_(box_branch[-1].bias, self.box_bias)
            prior = 5.0 / self.num_classes / (image_size / s) ** 2
            nn.init.constant_(cls_branch[-1].bias, math.log(prior / (1.0 - prior)))
        for ripe_branch in ripe if ripe is not None else ():
            nn.init.zeros_(ripe_branch[-1].bias)

    @staticmethod
    def _flat(maps: list[torch.Tensor]) -> torch.Tensor:
        """[(B, C, h_l, w_l)] → (B, Σ h_l·w_l, C), anchors level-major then row-major (contiguous)."""
        # one copy: cat writes the (B, h·w, C) views straight into its contiguous output
        return torch.cat([_anchors_last(m) for m in maps], 1)

    def _dense(self, feats: list[torch.Tensor], box: nn.ModuleList, cls: nn.ModuleList,
               mask: nn.ModuleList | None, ripe: nn.ModuleList | None) -> dict[str, torch.Tensor]:
        """The per-anchor outputs of one set of branches (``box_logits``, ``cls_logits``
        [, ``mask_coeffs``][, ``ripeness``]), each (B, A, C)."""
        out = {
            "box_logits": self._flat([branch(f) for branch, f in zip(box, feats)]),
            "cls_logits": self._flat([branch(f) for branch, f in zip(cls, feats)]),
        }
        if mask is not None:
            out["mask_coeffs"] = self._flat([branch(f) for branch, f in zip(mask, feats)])
        if ripe is not None:
            raw = self._flat([branch(f) for branch, f in zip(ripe, feats)])
            out["ripeness"] = raw.sigmoid() * self.ripeness_max
        return out

    def forward(self, feats: list[torch.Tensor]) -> dict[str, torch.Tensor]:
        out = self._dense(feats, self.box, self.cls, getattr(self, "mask", None), getattr(self, "ripe", None))
        if self.variant in ("seg", "srr"):
            out["protos"] = self.proto(feats[0])
        return {name: out[name] for name in output_names(self.variant)}


class SRRNet(nn.Module):
    """YOLO11-style network for detection, segmentation and ripeness.

    The YOLO26 family (:class:`SRRNet26`) subclasses it with its own layer table and head; what else
    differs between the families (loss, post-processing, export) is in :mod:`harvest.srrnet.families`.

    Args:
        num_classes: number of classes (2 on FaultData: strawberry, hand).
        scale: ``n`` | ``s`` | ``m``. variant: ``srr`` | ``seg`` | ``det``.
        reg_max: DFL bins per box side. num_masks: prototypes. ripeness_max: top of the ripeness range.

    ``forward(images)``: images (B, 3, H, W) float in [0, 1], H and W multiples of 32. Returns a dict,
    A = H·W·(1/8² + 1/16² + 1/32²) anchors (levels 8, 16, 32, each row-major):

    - ``box_logits`` (B, A, 4·reg_max): DFL logits for the l, t, r, b distances (stride units);
    - ``cls_logits`` (B, A, num_classes): class logits (sigmoid → score);
    - ``mask_coeffs`` (B, A, num_masks) and ``protos`` (B, num_masks, H/4, W/4)  [seg, srr];
    - ``ripeness`` (B, A, 1) in [0, ripeness_max]  [srr].
    """

    layer_table = LAYERS
    head_class = Head

    def __init__(self, num_classes: int = 2, scale: str = "n", variant: str = "srr", reg_max: int = 16,
                 num_masks: int = 32, ripeness_max: float = 1.1):
        super().__init__()
        if scale not in SCALES:
            raise ValueError(f"unknown scale '{scale}'; valid: {', '.join(SCALES)}")
        if variant not in VARIANTS:
            raise ValueError(f"unknown variant '{variant}'; valid: {', '.join(VARIANTS)}")
        _depth, width, max_ch = SCALES[scale]
        self.num_classes, self.scale, self.variant = num_classes, scale, variant
        self.strides = STRIDES
        self.reg_max = reg_max
        self.layers, self.sources, self.channels = build_layers(self.layer_table, scale)
        channels = self.channels
        head_ch = tuple(channels[i] for i in HEAD_FROM)
        self.head = self.head_class(num_classes, head_ch, variant, reg_max, num_masks,
                                    proto_hidden=scale_channels(256, width, max_ch), ripeness_max=ripeness_max)
        self.head.init_biases(self.strides)
        self.output_names = output_names(variant)
        self.channels_last = False  # set by fuse(): inference in the channels_last memory format

    def features(self, x: torch.Tensor) -> list[torch.Tensor]:
        """(B, 3, H, W) → [P3 (B, c3, H/8, W/8), P4 (…, H/16, W/16), P5 (…, H/32, W/32)]."""
        if not torch.jit.is_tracing() and (x.shape[-1] % 32 or x.shape[-2] % 32):
            raise ValueError(f"input height and width must be multiples of 32, got {tuple(x.shape[-2:])}")
        outs: list[torch.Tensor] = []
        for module, src in zip(self.layers, self.sources):
            if isinstance(module, Concat):
                x = module([outs[s] for s in src])
            else:
                x = module(outs[src[0]] if src[0] >= 0 else x)
            outs.append(x)
        return [outs[i] for i in HEAD_FROM]

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        if self.channels_last:
            images = images.contiguous(memory_format=torch.channels_last)
        return self.head(self.features(images))

    def fuse(self) -> "SRRNet":
        """Prepare for inference (eval mode, the same outputs to float rounding): fold BatchNorm into
        the convolutions, compute the prototype upsampling in its sub-pixel form
        (:class:`~harvest.srrnet.blocks.SubPixelTail`) and run in the channels_last memory format,
        where oneDNN's convolutions and max-pooling skip their layout conversions (at n, 640 px,
        2 CPU threads: ~28 % faster, 143 → 103 ms). Inputs may be any layout; outputs are contiguous."""
        self.eval()
        fuse_model(self)
        self.channels_last = True
        return self.to(memory_format=torch.channels_last)


def registry_name(arch: str, scale: str) -> str:
    """The registered constructor of family ``arch`` (``model.arch``: yolo11 | yolo26) at ``scale``
    (n | s | m): srrnet_n (YOLO11, the paper's), srrnet26_n (YOLO26). Asks the family object."""
    return family(arch).registry_name(scale)


def model_spec(model_cfg: dict, num_classes: int) -> tuple[str, dict]:
    """(registry name, constructor kwargs) from a config's ``model`` section (arch, scale, variant,
    reg_max, num_masks, ripeness_max); a family may fix ``reg_max`` (yolo26 regresses the box
    distances directly: 1, whatever the key says). Asks the family object of ``model.arch``."""
    return family(str(model_cfg["arch"])).model_spec(model_cfg, num_classes)


def output_names(variant: str) -> tuple[str, ...]:
    """The output keys of ``variant`` in the fixed export order."""
    names = ("box_logits", "cls_logits")
    if variant in ("seg", "srr"):
        names += ("mask_coeffs", "protos")
    if variant == "srr":
        names += ("ripeness",)
    return names


class TupleOutputs(nn.Module):
    """Wrap a model so ``forward`` returns its outputs as a tuple in ``model.output_names`` order
    (for TorchScript tracing and ONNX export, which prefer positional outputs)."""

    def __init__(self, model: SRRNet):
        super().__init__()
        self.model = model
        self.output_names = model.output_names

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out = self.model(images)
        return tuple(out[name] for name in self.output_names)


def _build(scale: str, num_classes: int, variant: str, **kwargs) -> SRRNet:
    return SRRNet(num_classes=num_classes, scale=scale, variant=variant, **kwargs)


@register_model("srrnet_n")
def srrnet_n(num_classes: int = 2, variant: str = "srr", **kwargs) -> SRRNet:
    """SRR-Net at YOLO11 scale n (~2.8 M parameters for seg with 2 classes)."""
    return _build("n", num_classes, variant, **kwargs)


@register_model("srrnet_s")
def srrnet_s(num_classes: int = 2, variant: str = "srr", **kwargs) -> SRRNet:
    """SRR-Net at YOLO11 scale s (~10 M parameters for seg with 2 classes)."""
    return _build("s", num_classes, variant, **kwargs)


@register_model("srrnet_m")
def srrnet_m(num_classes: int = 2, variant: str = "srr", **kwargs) -> SRRNet:
    """SRR-Net at YOLO11 scale m (~22 M parameters for seg with 2 classes)."""
    return _build("m", num_classes, variant, **kwargs)


def _one_to_many_loss(cfg: dict, num_classes: int, variant: str, no_ripeness_classes: tuple[int, ...]):
    from harvest.srrnet.loss import SRRLoss

    return SRRLoss.from_config(cfg, num_classes, variant, no_ripeness_classes=no_ripeness_classes)


# The paper's family: NMS over one-to-many outputs, SGD for long runs, the assigner of the ultralytics
# it was trained with (no small-box floor, box overlap only). Everything else asks this object.
YOLO11 = register_family(Family(
    name="yolo11", registry_prefix="srrnet", model_class=SRRNet, end_to_end=False, reg_max=None,
    min_box_side=0.0, mask_assign=False, long_run_optimizer="sgd", loss=_one_to_many_loss))
