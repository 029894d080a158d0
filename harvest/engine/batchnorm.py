"""Precise BatchNorm statistics: recompute the running mean/variance with the current weights.

A BatchNorm layer normalises with batch statistics in training and with running averages at
evaluation. Early in training the weights change faster than the running averages follow, so the
evaluated network sees activations normalised with statistics of *older* weights. Measured on the
grasp classifier (MobileNetV3-Small from scratch, 90 synthetic frames, batch 16, AdamW 1e-3,
BatchNorm momentum 0.1): evaluated with its running averages it predicted a single class — on the
validation *and the training* frames — for the first 10 epochs (accuracy 0.31-0.34), while the
same weights with batch statistics scored 0.44-0.64. Recomputing the statistics before each
evaluation ("precise BN", Wu & Johnson 2021, "Rethinking 'Batch' in BatchNorm") gave 0.53-0.64 from
epoch 1. See ``harvest/configs/grasp.yaml: train.precise_bn``.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn.modules.batchnorm import _BatchNorm


@torch.no_grad()
def recalibrate_batchnorm(model: nn.Module, loader, device: torch.device, max_images: int) -> int:
    """Replace every BatchNorm layer's running statistics by their average over up to ``max_images``
    images of ``loader`` (batches of ``(images, ...)``, or image tensors), forwarded in
    training mode with the current weights. Dropout is inactive; parameters are untouched; the
    mode of ``model`` is restored. Deterministic: draws no random numbers. A layer the evaluation-mode
    forward pass does not reach (a training-only branch, e.g. YOLO26's one-to-many head) keeps its
    statistics.

    Returns:
        The number of images used (0 when the model has no BatchNorm layer or ``max_images`` <= 0).
    """
    layers = [m for m in model.modules() if isinstance(m, _BatchNorm) and m.track_running_stats]
    if not layers or max_images <= 0:
        return 0
    was_training = model.training
    momenta = {m: m.momentum for m in layers}
    saved = {m: {k: v.clone() for k, v in m._buffers.items() if v is not None} for m in layers}
    reached: set[nn.Module] = set()
    hooks = [m.register_forward_pre_hook(lambda module, _: reached.add(module)) for m in layers]
    for m in layers:
        m.reset_running_stats()
        m.momentum = None  # cumulative average over the batches below
    model.eval()
    for m in layers:
        m.train()
    seen = 0
    try:
        for batch in loader:
            images = batch[0] if isinstance(batch, (list, tuple)) else batch
            images = images[: max_images - seen]
            model(images.to(device))
            seen += len(images)
            if seen >= max_images:
                break
    finally:
        for hook in hooks:
            hook.remove()
        for m in layers:
            m.momentum = momenta[m]
            if m not in reached or seen == 0:
                for name, value in saved[m].items():
                    getattr(m, name).copy_(value)
        model.train(was_training)
    return seen
