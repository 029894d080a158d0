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
    images of ``loader`` (batches of ``(images, ...)``; no augmentation expected), forwarded in
    training mode with the current weights. Dropout is inactive; parameters are untouched; the
    mode of ``model`` is restored. Deterministic: draws no random numbers.

    Returns:
        The number of images used (0 when the model has no BatchNorm layer or ``max_images`` <= 0).
    """
    layers = [m for m in model.modules() if isinstance(m, _BatchNorm) and m.track_running_stats]
    if not layers or max_images <= 0:
        return 0
    was_training = model.training
    momenta = {m: m.momentum for m in layers}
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
        for m in layers:
            m.momentum = momenta[m]
        model.train(was_training)
    return seen
