"""Learning-rate schedules stepped per optimizer step: linear warm-up then cosine or linear decay."""

from __future__ import annotations

import math

import torch


def lr_factor(step: int, total_steps: int, warmup_steps: int = 0, kind: str = "cosine",
              final_fraction: float = 0.01) -> float:
    """Multiplier of the base learning rate at optimizer step ``step`` (0-based).

    Warm-up rises linearly from ``1/(warmup_steps+1)`` to 1 over ``warmup_steps`` steps; then the
    factor decays from 1 to ``final_fraction`` at ``total_steps`` (cosine or linear), ``constant``
    keeps 1.
    """
    if warmup_steps > 0 and step < warmup_steps:
        return (step + 1) / (warmup_steps + 1)
    if kind == "constant":
        return 1.0
    span = max(total_steps - warmup_steps, 1)
    progress = min(max(step - warmup_steps, 0) / span, 1.0)
    if kind == "cosine":
        shape = 0.5 * (1.0 + math.cos(math.pi * progress))
    elif kind == "linear":
        shape = 1.0 - progress
    else:
        raise ValueError(f"unknown schedule kind '{kind}'")
    return final_fraction + (1.0 - final_fraction) * shape


SCHEDULES = ("cosine", "linear", "constant")


def build_scheduler(optimizer: torch.optim.Optimizer, total_steps: int, warmup_steps: int = 0,
                    kind: str = "cosine", final_fraction: float = 0.01) -> torch.optim.lr_scheduler.LambdaLR:
    """A ``LambdaLR`` to call once per optimizer step (its state dict holds only counters)."""
    if kind not in SCHEDULES:
        from harvest.errors import HarvestError
        raise HarvestError(f"unknown lr schedule '{kind}'; valid: {', '.join(SCHEDULES)}")

    def factor(step: int) -> float:
        return lr_factor(step, total_steps, warmup_steps, kind, final_fraction)

    return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)
