"""Exponential moving average of model weights with a decay ramp.

The effective decay after ``u`` updates is ``decay * (1 - exp(-u / tau))``: near 0 at the start
(the average follows the fast-changing early weights instead of the random init), approaching
``decay`` later. Buffers (BatchNorm statistics) are averaged the same way when floating point and
copied otherwise.
"""

from __future__ import annotations

import copy
import math

import torch
from torch import nn


class ModelEMA:
    """A frozen copy of ``model`` updated as a running average after every optimizer step.

    Args:
        model: the trained network.
        decay: asymptotic decay per update, e.g. 0.9999.
        tau: ramp length in updates (decay reaches 63 % of ``decay`` after ``tau`` updates).
    """

    def __init__(self, model: nn.Module, decay: float = 0.9999, tau: float = 2000.0):
        self.module = copy.deepcopy(model).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        self.decay = float(decay)
        self.tau = float(tau)
        self.updates = 0

    def current_decay(self) -> float:
        return self.decay * (1.0 - math.exp(-self.updates / self.tau))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.current_decay()
        source = model.state_dict()
        for name, value in self.module.state_dict().items():
            if value.dtype.is_floating_point:
                value.mul_(d).add_(source[name].detach(), alpha=1.0 - d)
            else:
                value.copy_(source[name])

    def state_dict(self) -> dict:
        return {"state_dict": self.module.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.module.load_state_dict(state["state_dict"])
        self.updates = int(state["updates"])
