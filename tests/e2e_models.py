"""Tiny random-weight checkpoints of the end-to-end YOLO26 SRR-Net (srrnet26_n) for CLI and export tests."""

from __future__ import annotations

import torch

from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, save_checkpoint
from harvest.engine.registry import build_model


def randomise_batchnorm(model: torch.nn.Module, seed: int = 1) -> None:
    """Non-trivial BatchNorm statistics and affine terms, so fusion and scores are really exercised."""
    gen = torch.Generator().manual_seed(seed)
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            n = module.num_features
            module.running_mean.copy_(torch.randn(n, generator=gen) * 0.1)
            module.running_var.copy_(torch.rand(n, generator=gen) + 0.5)
            module.weight.data.copy_(torch.rand(n, generator=gen) + 0.5)
            module.bias.data.copy_(torch.randn(n, generator=gen) * 0.1)


def e2e_checkpoint(path, names=("strawberry", "hand"), variant: str = "srr", imgsz: int = 64,
                   name: str = "srrnet26_n", config: dict | None = None):
    """Write a harvest checkpoint of a fresh ``name`` (seeded, BatchNorm randomised) and return its path."""
    torch.manual_seed(0)
    kwargs = {"num_classes": len(names), "variant": variant}
    model = build_model(name, **kwargs)
    randomise_batchnorm(model)
    cfg = {"train": {"imgsz": imgsz}, "model": {"arch": "yolo26"}}
    cfg.update(config or {})
    ckpt = {"format": FORMAT, "format_version": FORMAT_VERSION, "task": "srrnet", "model": name,
            "model_kwargs": kwargs, "names": list(names), "state_dict": model.state_dict(), "ema": None,
            "epoch": 1, "config": cfg, "extra": {"imgsz": imgsz}}
    return save_checkpoint(ckpt, path)
