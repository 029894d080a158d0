"""Learning-rate schedules stepped per optimizer step: a cosine or linear decay over the whole run, its
first steps ramped by a linear warm-up."""

from __future__ import annotations

import math

import torch


WARMUP_SHAPES = ("into_decay", "before_decay")


def lr_factor(step: int, total_steps: int, warmup_steps: int = 0, kind: str = "cosine",
              final_fraction: float = 0.01, warmup_shape: str = "into_decay") -> float:
    """Multiplier of the base learning rate at optimizer step ``step`` (0-based).

    The decay runs over the whole run: from 1 at step 0 to ``final_fraction`` at ``total_steps``
    (cosine or linear; ``constant`` keeps 1). The warm-up does not postpone it: during the first
    ``warmup_steps`` steps the decayed factor is ramped linearly by ``(step + 1) / (warmup_steps + 1)``,
    so the warm-up climbs toward where the decay already is and meets it at ``warmup_steps`` — the
    ultralytics trainer's form (its warm-up interpolates toward ``lr0 · lf(epoch)``). A warm-up that
    first climbs to the full base rate and only then decays (this function until issue 26) stepped
    at up to 2× the reference rate right after a 100-step warm-up on a 170-step run, and the
    validation of SRR-Net collapsed there on real photos (docs/training.md). ``warmup_shape="before_decay"``
    keeps that older form (warm-up to 1, then the decay over the remaining steps) for comparison.
    """
    if warmup_shape == "before_decay":
        if warmup_steps > 0 and step < warmup_steps:
            return (step + 1) / (warmup_steps + 1)
        return lr_factor(step - warmup_steps, total_steps - warmup_steps, 0, kind, final_fraction)
    if warmup_shape != "into_decay":
        raise ValueError(f"unknown warm-up shape '{warmup_shape}'")
    if kind == "constant":
        shape = 1.0
    else:
        progress = min(max(step, 0) / max(total_steps, 1), 1.0)
        if kind == "cosine":
            shape = 0.5 * (1.0 + math.cos(math.pi * progress))
        elif kind == "linear":
            shape = 1.0 - progress
        else:
            raise ValueError(f"unknown schedule kind '{kind}'")
    decayed = shape if kind == "constant" else final_fraction + (1.0 - final_fraction) * shape
    if warmup_steps > 0 and step < warmup_steps:
        return decayed * (step + 1) / (warmup_steps + 1)
    return decayed


SCHEDULES = ("cosine", "linear", "constant")


def build_scheduler(optimizer: torch.optim.Optimizer, total_steps: int, warmup_steps: int = 0,
                    kind: str = "cosine", final_fraction: float = 0.01,
                    warmup_shape: str = "into_decay") -> torch.optim.lr_scheduler.LambdaLR:
    """A ``LambdaLR`` to call once per optimizer step (its state dict holds only counters)."""
    from harvest.errors import HarvestError

    if kind not in SCHEDULES:
        raise HarvestError(f"unknown lr schedule '{kind}'; valid: {', '.join(SCHEDULES)}")
    if warmup_shape not in WARMUP_SHAPES:
        raise HarvestError(f"unknown warm-up shape '{warmup_shape}'; valid: {', '.join(WARMUP_SHAPES)}", "--set")

    def factor(step: int) -> float:
        return lr_factor(step, total_steps, warmup_steps, kind, final_fraction, warmup_shape)

    return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)
