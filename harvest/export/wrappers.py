"""The modules that get exported: each returns a fixed tuple of tensors, named in ``output_names``.

SRR-Net is exported as **decoded per-anchor outputs plus prototypes** (not as final detections):

    images (B, 3, S, S) float32 RGB in [0, 1], letterboxed (grey 114 border)
      → boxes       (B, A, 4)   xyxy in input pixels (DFL expectation decoded against the anchors)
        scores      (B, A, C)   class probabilities (sigmoid)
        mask_coeffs (B, A, 32)  per-anchor mask coefficients            [seg, srr]
        protos      (B, 32, S/4, S/4) mask prototypes (logit space)     [seg, srr]
        ripeness    (B, A, 1)   ripeness score in [0, ripeness_max]     [srr]

with A = (S/8)² + (S/16)² + (S/32)² anchors (strides 8, 16, 32, each row-major). Why this layout:
the DFL decoding and the anchor grid are the parts a consumer would get wrong, so they are inside
the graph; confidence filtering and NMS stay outside because their output size depends on the data
(a traced graph would freeze the thresholds, and ONNX NMS support differs between runtimes), and
mask assembly at the original resolution needs the original image size, which the network never
sees. What is left for the consumer is a threshold, one NMS call and one matrix product
(``docs/export_consumer.py``).

The grasp and slip classifiers are exported exactly as their eager ``forward``: logits. Their
preprocessing (ImageNet normalisation; slip feature standardisation) is described in the metadata.
"""

from __future__ import annotations

import torch
from torch import nn

from harvest.srrnet.ops import dist2bbox, make_anchors


class SRRNetExport(nn.Module):
    """SRR-Net with the box decoding inside, for a fixed square input size.

    Args:
        model: an eval-mode (ideally fused) :class:`harvest.srrnet.model.SRRNet`.
        imgsz: input side S in pixels (multiple of 32); the anchor grid is built for it.
    """

    def __init__(self, model: nn.Module, imgsz: int):
        super().__init__()
        self.model = model
        self.reg_max = int(model.reg_max)
        points, stride = make_anchors((imgsz, imgsz), tuple(model.strides))
        # buffers, not constants: they travel with the module to any device and into the export
        self.register_buffer("anchor_points", points, persistent=False)
        self.register_buffer("anchor_strides", stride, persistent=False)
        variant = model.variant
        names = ["boxes", "scores"]
        if variant in ("seg", "srr"):
            names += ["mask_coeffs", "protos"]
        if variant == "srr":
            names += ["ripeness"]
        self.output_names = tuple(names)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, ...]:
        raw = self.model(images)
        # the head's DFL module (a fixed 1x1 conv over the bins) rather than ops.dfl_expectation:
        # its bin weights are a module tensor, so the traced file has no CPU-only constant and
        # runs wherever torch.jit.load(..., map_location=...) puts it
        distances = self.model.head.dfl(raw["box_logits"].transpose(1, 2)).transpose(1, 2)  # (B, A, 4)
        boxes = dist2bbox(distances, self.anchor_points) * self.anchor_strides
        out = [boxes, raw["cls_logits"].sigmoid()]
        if "mask_coeffs" in raw:
            out += [raw["mask_coeffs"], raw["protos"]]
        if "ripeness" in raw:
            out.append(raw["ripeness"])
        return tuple(out)


class LogitsExport(nn.Module):
    """A classifier returning its logits tensor (one output, named ``logits``): the exported file is
    a drop-in replacement of the eager model (e.g. for :class:`harvest.classifiers.slip.SlipPredictor`)."""

    output_names = ("logits",)

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(x)


def example_input(task: str, imgsz: int, batch: int = 1, window: int = 5, num_features: int = 7,
                  seed: int = 0) -> torch.Tensor:
    """A fixed (seeded) input of the right shape and range for ``task``.

    srrnet: (B, 3, S, S) uniform [0, 1]; grasp: (B, 3, S, S) standard normal (ImageNet-normalised
    pixels have roughly unit variance); slip: (B, window, num_features) standard normal (standardised
    features).
    """
    gen = torch.Generator().manual_seed(seed)
    if task == "srrnet":
        return torch.rand(batch, 3, imgsz, imgsz, generator=gen)
    if task == "grasp":
        return torch.randn(batch, 3, imgsz, imgsz, generator=gen)
    if task == "slip":
        return torch.randn(batch, window, num_features, generator=gen)
    raise ValueError(f"unknown task '{task}'")
