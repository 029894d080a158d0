"""The grasp classifier: torchvision MobileNetV3-Small with 3 outputs (SPEC §4; Howard et al. 2019,
"Searching for MobileNetV3", ICCV).

    model = build_model("grasp_mobilenet_v3_small", num_classes=3)   # 1,520,931 parameters
    logits = model(x)        # x: (N, 3, S, S) float32 ImageNet-normalised → (N, 3) logits

Class ids: 0 ripe held, 1 empty grasp, 2 unripe held (misgrasp). Nothing is downloaded: ImageNet
initialisation reads a state dict the user already has (:func:`init_from_imagenet`).
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from harvest.engine.registry import register_model
from harvest.errors import HarvestError

MODEL_NAME = "grasp_mobilenet_v3_small"
PARAMS_3_CLASSES = 1_520_931


@register_model(MODEL_NAME)
def grasp_mobilenet_v3_small(num_classes: int = 3, dropout: float = 0.2, bn_momentum: float = 0.01) -> nn.Module:
    """torchvision ``mobilenet_v3_small`` from scratch (random init), ``num_classes`` logits.

    ``bn_momentum``: BatchNorm running-statistics momentum. torchvision's 0.01 suits ImageNet's
    hundreds of thousands of steps; a few hundred frames give a few hundred steps, after which
    the running statistics still remember the random init (validation stuck at chance while the
    training loss falls), so the grasp config uses 0.1. Changes no parameter count.
    """
    from torchvision.models import mobilenet_v3_small

    model = mobilenet_v3_small(weights=None, num_classes=num_classes, dropout=dropout)
    for module in model.modules():
        if isinstance(module, nn.BatchNorm2d):
            module.momentum = bn_momentum
    return model


def count_parameters(model: nn.Module) -> tuple[int, int]:
    """(all parameters, trainable parameters)."""
    total = sum(p.numel() for p in model.parameters())
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    return total, trainable


def init_from_imagenet(model: nn.Module, path: str | Path) -> list[str]:
    """Load a local ImageNet MobileNetV3-Small state dict into ``model``, except the last layer.

    The final classifier layer (1000 ImageNet classes) is left at its fresh initialisation, as is
    any tensor whose shape differs. Loaded with ``weights_only=True``.

    Returns:
        Names of the tensors left re-initialised.

    Raises:
        HarvestError: unreadable/unsafe file, or a state dict that is not a MobileNetV3-Small
            (fewer than 90 % of the body's tensors match).
    """
    from harvest.engine.checkpoint import load_state_dict_file

    source = load_state_dict_file(path)
    target = model.state_dict()
    head = [k for k in target if k.startswith("classifier.3.")]  # the class-count layer
    loaded, skipped = {}, []
    for key, value in target.items():
        src = source.get(key)
        if key in head or src is None or src.shape != value.shape:
            skipped.append(key)
        else:
            loaded[key] = src.to(value.dtype)
    body = [k for k in target if k not in head]
    if len([k for k in body if k in loaded]) < 0.9 * len(body):
        raise HarvestError(f"only {len(loaded)} of {len(body)} tensors match MobileNetV3-Small; pass "
                           "torchvision's mobilenet_v3_small ImageNet state dict", path)
    model.load_state_dict(loaded, strict=False)
    return skipped


def layer_summary(model: nn.Module) -> list[tuple[str, str, int]]:
    """(name, module type, parameters) for each top-level stage (features.0..N, avgpool, classifier)."""
    rows = []
    for name, child in model.named_children():
        if name == "features":
            for sub_name, sub in child.named_children():
                rows.append((f"features.{sub_name}", type(sub).__name__, sum(p.numel() for p in sub.parameters())))
        else:
            rows.append((name, type(child).__name__, sum(p.numel() for p in child.parameters())))
    return rows


def gflops(model: nn.Module, imgsz: int) -> float:
    """Floating-point operations (2 per multiply-add) of one (1, 3, imgsz, imgsz) forward, in 1e9."""
    from torch.utils.flop_counter import FlopCounterMode

    model = model.eval()
    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        model(torch.zeros(1, 3, imgsz, imgsz))
    return counter.get_total_flops() / 1e9


def grasp_info(imgsz: int = 224, num_classes: int = 3):
    """``harvest info grasp``: a Table of per-stage parameters; JSON keys ``params``, ``gflops``."""
    from harvest.engine.registry import build_model
    from harvest.engine.tables import Table

    if imgsz < 32:
        raise HarvestError(f"--imgsz {imgsz} is too small for MobileNetV3 (5 stride-2 stages); use >= 32")
    if num_classes < 2:
        raise HarvestError(f"--nc {num_classes}: a classifier needs at least 2 classes")
    model = build_model(MODEL_NAME, num_classes=num_classes)
    total, trainable = count_parameters(model)
    flops = gflops(model, imgsz)
    layers = layer_summary(model)
    rows = [[name, kind, params] for name, kind, params in layers]
    rows.append(["total", "", total])
    notes = [f"{MODEL_NAME}: {total:,} parameters ({trainable:,} trainable), {flops:.3f} GFLOPs at {imgsz}x{imgsz}",
             "GFLOPs count 2 operations per multiply-add (torch.utils.flop_counter)"]
    data = {"model": MODEL_NAME, "num_classes": num_classes, "imgsz": imgsz, "params": total,
            "trainable": trainable, "gflops": flops,
            "layers": [{"name": n, "type": k, "params": p} for n, k, p in layers]}
    return Table(title=f"Grasp classifier {MODEL_NAME}", columns=["layer", "type", "params"], rows=rows,
                 notes=notes, data=data)
