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

A YOLO26 model exported with its one-to-many head (``harvest export srrnet --nms``) has this layout
too (reg_max 1: the distances are the head's outputs, no DFL).

The end-to-end YOLO26 family (``srrnet26_*``) is exported as **final detections**, because its
one-to-one head needs no NMS: the top-k selection (:func:`harvest.srrnet.postprocess.topk_select`,
k = min(max_det, A)) runs inside the graph and the outputs have a fixed size:

      → boxes       (B, k, 4)   xyxy in input pixels, by descending score
        scores      (B, k)      class probability of each detection
        classes     (B, k)      class id (int64)
        mask_coeffs (B, k, 32)  mask coefficients of each detection           [seg, srr]
        protos      (B, 32, S/4, S/4) mask prototypes (logit space)             [seg, srr]
        ripeness    (B, k)      ripeness in [0, ripeness_max]                 [srr]
        anchors     (B, k)      index of the anchor each detection comes from (int64)

The consumer keeps the rows with ``scores > conf`` and assembles masks (``docs/export_consumer.py``
and ``docs/export_consumer_onnx.py`` read both layouts). ``anchors`` lets a parity check match rows:
two runtimes may order near-equal scores differently (:meth:`SRRNetE2EExport.align_rows`).

The grasp and slip classifiers are exported exactly as their eager ``forward``: logits. Their
preprocessing (ImageNet normalisation; slip feature standardisation) is described in the metadata.
"""

from __future__ import annotations

import torch
from torch import nn

from harvest.srrnet.ops import dist2bbox, make_anchors
from harvest.srrnet.postprocess import topk_select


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
        # the bin indices of the head's DFL module (a module tensor, so the traced file has no
        # CPU-only constant and runs wherever torch.jit.load(..., map_location=...) puts it);
        # softmax over the last axis, then a (16, 1) matmul: around a softmax over any other axis
        # ONNX Runtime transposes the tensor twice (the costliest op after the convs before this)
        logits = raw["box_logits"]
        if self.reg_max == 1:  # a YOLO26 one-to-many head (``--nms``): the distances themselves
            distances = logits
        else:
            bins = self.model.head.dfl.conv.weight.reshape(self.reg_max, 1)
            probs = logits.reshape(logits.shape[0], logits.shape[1], 4, self.reg_max).softmax(-1)
            distances = (probs @ bins).squeeze(-1)  # (B, A, 4) in stride units
        boxes = dist2bbox(distances, self.anchor_points) * self.anchor_strides
        out = [boxes, raw["cls_logits"].sigmoid()]
        if "mask_coeffs" in raw:
            out += [raw["mask_coeffs"], raw["protos"]]
        if "ripeness" in raw:
            out.append(raw["ripeness"])
        return tuple(out)


class SRRNetE2EExport(nn.Module):
    """An end-to-end SRR-Net (YOLO26 family) with box decoding and top-k selection inside, for a
    fixed square input size; outputs in the module docstring's end-to-end layout.

    Args:
        model: a fused :class:`harvest.srrnet.model26.SRRNet26` (one-to-one branches only).
        imgsz: input side S in pixels (multiple of 32). max_det: detections per image (k ≤ A).
    """

    end2end = True  # saved in TorchScript files (consumers read it): the name stays

    def __init__(self, model: nn.Module, imgsz: int, max_det: int = 300):
        super().__init__()
        if not getattr(model, "fused", False):
            raise ValueError("SRRNetE2EExport takes a fused end-to-end model (call model.fuse() first)")
        self.model, self.max_det = model, int(max_det)
        points, stride = make_anchors((imgsz, imgsz), tuple(model.strides))
        self.register_buffer("anchor_points", points, persistent=False)
        self.register_buffer("anchor_strides", stride, persistent=False)
        names = ["boxes", "scores", "classes"]
        if model.variant in ("seg", "srr"):
            names += ["mask_coeffs", "protos"]
        if model.variant == "srr":
            names += ["ripeness"]
        self.output_names = tuple(names + ["anchors"])
        self.num_classes = int(model.num_classes)

    @staticmethod
    def _rows(x: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """(B, A, C) → (B, k, C) at (B, k) anchor indices."""
        return x.gather(1, index[..., None].expand(-1, -1, x.shape[-1]))

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, ...]:
        raw = self.model(images)
        # reg_max 1: the head's four outputs are the l, t, r, b distances in stride units
        boxes = dist2bbox(raw["box_logits"], self.anchor_points) * self.anchor_strides  # (B, A, 4)
        score, cls, anchor = topk_select(raw["cls_logits"].sigmoid(), self.max_det)
        out = [self._rows(boxes, anchor), score, cls]
        if "mask_coeffs" in raw:
            out += [self._rows(raw["mask_coeffs"], anchor), raw["protos"]]
        if "ripeness" in raw:
            out.append(self._rows(raw["ripeness"], anchor)[..., 0])
        out.append(anchor)
        return tuple(out)

    def align_rows(self, exported: list, eager: list, tie_atol: float = 1e-4) -> tuple[list, list]:
        """Exported and eager outputs (numpy, this module's output order) with the detection rows
        matched by (anchor, class): ONNX Runtime and PyTorch round differently in the last bits,
        which may reorder detections of near-equal scores, and at the k-th place exchange one for
        another. Per-detection outputs become (matched rows, ...) over the batch; rows without a
        partner are left out of both — allowed only for rows tied with the last one kept (score
        within ``tie_atol`` of the image's k-th score on that side: the only place an exchange can
        happen). Any other unmatched row means the files disagree: both are then returned
        unchanged, so a broken export shows its full error rather than a trimmed comparison."""
        import numpy as np

        ia, ic = self.output_names.index("anchors"), self.output_names.index("classes")
        isc = self.output_names.index("scores")
        rows = [i for i, name in enumerate(self.output_names) if name != "protos"]
        picked_x, picked_e = {i: [] for i in rows}, {i: [] for i in rows}
        for b in range(len(eager[ia])):
            key_x = (np.asarray(exported[ia][b]) * self.num_classes + np.asarray(exported[ic][b])).tolist()
            key_e = (np.asarray(eager[ia][b]) * self.num_classes + np.asarray(eager[ic][b])).tolist()
            where = {k: j for j, k in enumerate(key_x)}
            pairs = [(where[k], j) for j, k in enumerate(key_e) if k in where]
            for scores, keys, other in ((np.asarray(exported[isc][b]), key_x, set(key_e)),
                                        (np.asarray(eager[isc][b]), key_e, set(key_x))):
                unmatched = np.array([k not in other for k in keys], dtype=bool)
                if unmatched.any() and float(scores[unmatched].max()) > float(scores.min()) + tie_atol:
                    return list(exported), list(eager)
            jx, je = [p[0] for p in pairs], [p[1] for p in pairs]
            for i in rows:
                picked_x[i].append(np.asarray(exported[i][b])[jx])
                picked_e[i].append(np.asarray(eager[i][b])[je])
        return ([np.concatenate(picked_x[i]) if i in rows else t for i, t in enumerate(exported)],
                [np.concatenate(picked_e[i]) if i in rows else t for i, t in enumerate(eager)])


class SubPixelTailExport(nn.Module):
    """The exported form of a fused :class:`harvest.srrnet.blocks.SubPixelTail`: the same numbers
    (to float rounding) as plain graph ops that every runtime takes.

    The eager tail removes the upsampling-bias taps that fall off the border by in-place writes into
    views (24 ScatterND in ONNX, slow in ONNX Runtime). Here that correction is the 3×3 conv of a
    map of ones (zero outside, like the input) with the tail's ``border_taps``, added to the tail's
    first conv: ``conv(x, K) + conv(1, border_taps) + bias``. The ones map is computed from the
    input (``x[:, :1] * 0 + 1``), not stored: a conv whose input is a constant is folded by the
    exporters into a (1, 4·o, H, W) constant of megabytes at 640 px, or kept as a Conv of a
    constant, which OpenCV DNN cannot import ("ERROR during processing node [Conv] .../tail/Conv",
    OpenCV 4.10). It is a conv of its own rather than one more input channel of the first conv
    (the same sum by linearity): with c_in + 1 input channels that conv, the largest of the
    network, fell out of ONNX Runtime's blocked NCHWc layout, which takes channel counts in
    multiples of its block (docs/results/onnx_profile.md: the one node without ``_nchwc``,
    24 ms of a 169 ms run on an AVX-512 CPU).
    The phases are interleaved by one NCHW ``reshape → permute → reshape`` with constant shapes
    (the batch left as -1; H and W given here, as the export's anchor grid fixes them anyway, since
    the legacy exporter would otherwise compute them with Shape ops), which
    :func:`harvest.export.onnx_rewrite.fuse_depth_to_space` turns into one DepthToSpace (DCR) in the
    graphs of both ONNX exporters.

    Args:
        tail: a fused tail. height, width: its input's spatial size (the export input side / 8).
    Shapes: (B, c_in, H, W) → (B, num_masks, 2H, 2W).
    """

    def __init__(self, tail: nn.Module, height: int, width: int):
        super().__init__()
        self.num_masks, self.height, self.width = int(tail.num_masks), int(height), int(width)
        up = tail.up
        self.conv = nn.Conv2d(up.in_channels, up.out_channels, 3, 1, 1).to(up.weight)
        self.border = nn.Conv2d(1, up.out_channels, 3, 1, 1, bias=False).to(up.weight)
        with torch.no_grad():
            self.conv.weight.copy_(up.weight)
            self.conv.bias.copy_(up.bias + tail.border_bias)
            self.border.weight.copy_(tail.border_taps)
        self.conv.requires_grad_(False)
        self.border.requires_grad_(False)
        self.out, self.act = tail.out, tail.act

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        ones = x[:, :1] * 0 + 1
        z = self.act(self.out(self.act(self.conv(x) + self.border(ones))))  # (B, 4·m, H, W), phases major
        m, h, w = self.num_masks, self.height, self.width
        z = z.reshape(-1, 2, 2, m, h, w).permute(0, 3, 4, 1, 5, 2)
        return z.reshape(-1, m, 2 * h, 2 * w)


def export_forms(model: nn.Module, imgsz: int) -> nn.Module:
    """In place: every fused prototype tail of the SRR-Net ``model`` replaced by its export form
    (:class:`SubPixelTailExport`) for a square input of side ``imgsz``; returns ``model``. The
    model's own code stays one graph; the prototypes run on the stride-8 level (``strides[0]``)."""
    from harvest.srrnet.blocks import Proto

    side = int(imgsz) // int(model.strides[0])
    for module in model.modules():
        if isinstance(module, Proto) and module.tail is not None and not isinstance(module.tail, SubPixelTailExport):
            module.tail = SubPixelTailExport(module.tail, side, side)
    return model


def srrnet_export_module(model: nn.Module, imgsz: int, max_det: int = 300, one_to_many: bool = False) -> nn.Module:
    """The export wrapper of an eval-mode SRR-Net, fused here and in its export forms
    (:func:`export_forms`), as its family says (``Family.export_module``): per-anchor outputs
    (:class:`SRRNetExport`) for YOLO11, final detections (:class:`SRRNetE2EExport`) for YOLO26.

    ``one_to_many`` (YOLO26 family, ``harvest export srrnet --nms``): the one-to-many head instead,
    in YOLO11's per-anchor layout (NMS by the consumer) — ultralytics 8.4's default YOLO26 export,
    and a graph without TopK, so OpenCV 4.10 (which has no TopK layer) runs it. The model must be
    unfused; it is changed in place."""
    from harvest.srrnet.families import family_of, inference_form

    fused, many = inference_form(model, one_to_many)
    model = export_forms(fused, imgsz)
    if many:
        return SRRNetExport(model, imgsz)
    fam = family_of(model)
    if fam.export_wrapper is not None:
        return fam.export_wrapper(model, int(imgsz), int(max_det))
    return SRRNetE2EExport(model, imgsz, max_det) if fam.end_to_end else SRRNetExport(model, imgsz)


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
