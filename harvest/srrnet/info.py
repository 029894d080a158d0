"""Parameters, GFLOPs and a layer summary of SRR-Net (``harvest info srrnet``).

GFLOPs are counted with ``torch.utils.flop_counter.FlopCounterMode`` on one forward pass of a
(1, 3, imgsz, imgsz) input through the Conv-BN-fused model in eval mode: it counts 2 FLOPs per
multiply-add of convolutions, transposed convolutions and matrix products (the attention), so the
figure equals ``2 · MACs / 1e9`` as ultralytics reports it. Element-wise work (activations,
pooling, softmax, additions) is not counted, as in ultralytics' figures.

Ultralytics' published GFLOPs (thop) count a transposed convolution as if each *output* pixel did
a full k×k×C_in dot product, which for the prototype net's 2×2 stride-2 upsampling is 4× its real
work. ``gflops_thop`` repeats that convention so the figures can be compared one to one
(n-seg at 640 with 80 classes, as ``harvest info srrnet --nc 80 --variant seg`` computes it:
9.80 real, 10.43 thop-style, printed 10.4; ultralytics reports 10.5).
"""

from __future__ import annotations

import copy

import torch
from torch.utils.flop_counter import FlopCounterMode

from harvest.errors import HarvestError
from harvest.srrnet.blocks import fuse_model
from harvest.srrnet.families import family, family_of
from harvest.srrnet.model import SCALES, VARIANTS, registry_name


def count_parameters(module: torch.nn.Module) -> int:
    """Number of parameters (trainable or not, like ultralytics' count)."""
    return sum(p.numel() for p in module.parameters())


def count_flops(model: torch.nn.Module, imgsz: int | tuple[int, int]) -> tuple[int, dict[str, int]]:
    """FLOPs of one forward pass of a (1, 3, H, W) zero image.

    Returns:
        total FLOPs, and FLOPs per top-level part (``layers.<i>`` and ``head``).
    """
    h, w = (imgsz, imgsz) if isinstance(imgsz, int) else imgsz
    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        model(torch.zeros(1, 3, h, w))
    per_module = counter.get_flop_counts()
    parts = {}
    for name, counts in per_module.items():
        # module names look like "SRRNet.layers.3" or "SRRNet.head"; keep the top-level parts
        pieces = name.split(".")
        if len(pieces) == 3 and pieces[1] == "layers" or len(pieces) == 2 and pieces[1] == "head":
            parts[".".join(pieces[1:])] = int(sum(counts.values()))
    return int(counter.get_total_flops()), parts


def transposed_conv_overcount(model: torch.nn.Module, imgsz: int) -> int:
    """FLOPs that thop adds on top of the real count for every ConvTranspose2d (see module docstring)."""
    extra = []

    def hook(module, inputs, output):
        k = module.kernel_size[0] * module.kernel_size[1]
        per_group_in, per_group_out = module.in_channels // module.groups, module.out_channels // module.groups
        thop_macs = output.numel() * per_group_in * k
        real_macs = inputs[0].numel() * per_group_out * k
        extra.append(2 * (thop_macs - real_macs))

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, torch.nn.ConvTranspose2d)]
    try:
        with torch.no_grad():
            model(torch.zeros(1, 3, imgsz, imgsz))
    finally:
        for handle in handles:
            handle.remove()
    return int(sum(extra))


def inference_form(model: torch.nn.Module) -> torch.nn.Module:
    """A copy of ``model`` as it runs at inference, as other tools count it: eval mode, BatchNorm
    folded, and for the end-to-end YOLO26 family the one-to-many and semantic branches dropped (as
    ultralytics' ``fuse()``); not the sub-pixel prototype rewrite of ``SRRNet.fuse()``, which adds
    derived tensors and needs fewer FLOPs."""
    fused = copy.deepcopy(model).eval()
    if family_of(fused).end_to_end:
        fused.head.drop_one_to_many()
    return fuse_model(fused, subpixel=False)


def srrnet_info(scale: str = "n", variant: str = "srr", num_classes: int = 2, imgsz: int = 640,
                arch: str = "yolo11"):
    """A :class:`~harvest.engine.tables.Table` with one row per layer (index, from, repeats, block,
    output channels, parameters, GFLOPs) and ``data`` = {"model", "arch", "variant", "nc", "imgsz",
    "params", "params_fused", "gflops", "gflops_thop", "layers"}: ``params`` as built (training
    form), ``params_fused`` and the GFLOPs of :func:`inference_form`."""
    from harvest.engine.registry import build_model
    from harvest.engine.tables import Table

    name = registry_name(arch, scale)

    if scale not in SCALES:
        raise HarvestError(f"unknown model scale '{scale}'; valid: {', '.join(SCALES)}")
    if variant not in VARIANTS:
        raise HarvestError(f"unknown variant '{variant}'; valid: {', '.join(VARIANTS)}")
    if num_classes < 1:
        raise HarvestError(f"--nc must be at least 1, got {num_classes}")
    if imgsz < 32 or imgsz % 32:
        raise HarvestError(f"--imgsz must be a positive multiple of 32 (the largest stride), got {imgsz}")
    model = build_model(name, num_classes=num_classes, variant=variant)
    params = count_parameters(model)
    fused = inference_form(model)
    params_fused = count_parameters(fused)
    flops, per_part = count_flops(fused, imgsz)
    gflops_thop = (flops + transposed_conv_overcount(fused, imgsz)) / 1e9 if variant != "det" else flops / 1e9
    rows, layers = [], []
    for i, (module, (src, n, block, _c, _opts)) in enumerate(zip(model.layers, model.layer_table)):
        p = count_parameters(module)
        g = per_part.get(f"layers.{i}", 0) / 1e9
        repeats = getattr(module, "m", None)
        row = [i, str(src), len(repeats) if repeats is not None else n, block.__name__, model.channels[i], p, g]
        rows.append(row)
    head = model.head
    head_params = count_parameters(head)
    rows.append(["head", str(list((16, 19, 22))), 1, f"{type(head).__name__}[{variant}]", "-", head_params,
                 per_part.get("head", 0) / 1e9])
    columns = ["layer", "from", "n", "block", "out_ch", "params", "GFLOPs"]
    layers = [dict(zip(columns, r)) for r in rows]
    gflops = flops / 1e9
    title = f"{name} {variant} (nc={num_classes}, {imgsz}x{imgsz})"
    notes = [f"{params:,} parameters ({params_fused:,} fused for inference), {gflops:.1f} GFLOPs (fused, "
             f"2 FLOPs per multiply-add); {gflops_thop:.1f} counted as ultralytics/thop does (transposed "
             "conv per output pixel)"]
    if family(arch).end_to_end:
        notes += ["fused = BatchNorm folded, one-to-many and semantic branches dropped (inference keeps the "
                  "one-to-one head: top-k, no NMS); layer rows and the head row count the training form",
                  "ultralytics 8.4.190 reference with 2 classes (SPEC §2): yolo26n-seg 3,053,510 (2,689,274 "
                  "fused), yolo26s-seg 11,435,366 (10,366,114), yolo26n 2,504,580 (2,375,226)"]
    else:
        notes.append("YOLO11 reference with 80 classes at 640: n-seg 2,876,848 / 10.5 GFLOPs, "
                     "s-seg 10,113,248 / 35.8, m-seg 22,420,896 / 123.9")
    return Table(title, columns, rows, notes=notes, digits=3,
                 data={"model": name, "arch": arch, "variant": variant, "nc": num_classes, "imgsz": imgsz,
                       "params": params, "params_fused": params_fused, "gflops": gflops,
                       "gflops_thop": gflops_thop, "layers": layers})
