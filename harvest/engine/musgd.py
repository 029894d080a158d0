"""MuSGD: SGD with Nesterov momentum plus a Muon step on the weight matrices (YOLO26's optimizer).

Muon (Jordan et al. 2024, "Muon: An optimizer for hidden layers in neural networks",
kellerjordan.github.io/posts/muon; Bernstein & Newhouse 2024, "Old optimizer, new norm") replaces a
weight matrix's momentum update by its nearest semi-orthogonal matrix (all singular values ≈ 1),
computed by a few Newton–Schulz iterations instead of an SVD. YOLO26 (ultralytics 8.4, "MuSGD")
gives every 2-D and 4-D weight (conv filters flattened to ``(out, in·kh·kw)``) both updates —
``muon_scale · lr`` times the orthogonalised Muon momentum, then ``sgd_scale · lr`` times an
ordinary Nesterov-SGD step (with the L2 weight decay) — and every other tensor (biases, norm
weights) the SGD step alone. Written here from that description.

``torch.optim.Muon`` (torch ≥ 2.9) implements the Muon part for 2-D parameters only and refuses
4-D ones; this optimizer applies the same Muon update (same momentum, Newton–Schulz coefficients
and shape scaling — ``tests/engine/test_musgd.py`` checks it against ``torch.optim.Muon`` on a
matrix) to conv filters through a 2-D view, and adds the SGD part.

Per parameter group: ``lr``, ``momentum`` (for both parts), ``nesterov``, ``weight_decay`` (L2 in
the SGD part only, as YOLO26), ``use_muon``, ``muon_scale`` (0.2), ``sgd_scale`` (1.0 — the SGD
step's LR factor on Muon groups), ``ns_steps`` (5). State per tensor: ``momentum_buffer`` (SGD) and,
on Muon groups, ``muon_buffer``: all of it in ``state_dict()``, so a resumed run continues exactly.
"""

from __future__ import annotations

import math
from typing import Iterable

import torch
from torch import nn

# quintic Newton–Schulz coefficients (Jordan et al. 2024): chosen to push small singular values up
# fast; the iteration lands them in roughly [0.7, 1.2] rather than exactly 1, which trains as well
NS_COEFFICIENTS = (3.4445, -4.7750, 2.0315)


def orthogonalise(matrix: torch.Tensor, steps: int = 5, eps: float = 1e-7) -> torch.Tensor:
    """(rows, cols) → a matrix with the same singular vectors and singular values near 1 (≈ U·Vᵀ).

    Newton–Schulz on X normalised by its Frobenius norm (so every singular value starts ≤ 1):
    X ← a·X + (b·XXᵀ + c·(XXᵀ)²)·X, in bfloat16 (fast on GPUs; the iteration tolerates it), on the
    wide orientation (rows ≤ cols) so XXᵀ is the smaller Gram matrix. Returns bfloat16.
    """
    a, b, c = NS_COEFFICIENTS
    x = matrix.bfloat16()
    tall = x.shape[0] > x.shape[1]
    if tall:
        x = x.T
    x = x / x.norm().clamp(min=eps)
    for _ in range(steps):
        gram = x @ x.T
        poly = torch.addmm(gram, gram, gram, beta=b, alpha=c)  # b·G + c·G²
        x = torch.addmm(x, poly, x, beta=a)  # a·X + poly·X
    return x.T if tall else x


class MuSGD(torch.optim.Optimizer):
    """Muon on the groups with ``use_muon`` plus Nesterov SGD on every group (see module docstring).

    Args:
        params: tensors or parameter groups. lr, momentum, weight_decay, nesterov: defaults of the
            groups (YOLO26's auto choice: lr 0.01, momentum 0.9, Nesterov). use_muon, muon_scale,
            sgd_scale, ns_steps: defaults of the Muon settings.
    """

    def __init__(self, params, lr: float = 0.01, momentum: float = 0.9, weight_decay: float = 0.0,
                 nesterov: bool = True, use_muon: bool = False, muon_scale: float = 0.2, sgd_scale: float = 1.0,
                 ns_steps: int = 5):
        if lr < 0 or not 0 <= momentum < 1 or weight_decay < 0:
            raise ValueError(f"invalid MuSGD settings: lr {lr}, momentum {momentum}, weight_decay {weight_decay}")
        defaults = {"lr": lr, "momentum": momentum, "weight_decay": weight_decay, "nesterov": nesterov,
                    "use_muon": use_muon, "muon_scale": muon_scale, "sgd_scale": sgd_scale, "ns_steps": ns_steps}
        super().__init__(params, defaults)
        for group in self.param_groups:
            if group["use_muon"]:
                bad = [tuple(p.shape) for p in group["params"] if p.ndim < 2]
                if bad:
                    raise ValueError(f"Muon needs matrices or conv filters (2-D or more), got shapes {bad}")

    @torch.no_grad()
    def step(self, closure=None):
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            lr, momentum, nesterov, decay = group["lr"], group["momentum"], group["nesterov"], group["weight_decay"]
            for p in group["params"]:
                if p.grad is None:
                    continue
                grad, state = p.grad, self.state[p]
                sgd_lr = lr
                if group["use_muon"]:
                    self._muon_step(p, grad, state, lr * group["muon_scale"], momentum, nesterov, group["ns_steps"])
                    sgd_lr = lr * group["sgd_scale"]
                # Nesterov SGD with L2 decay on the (already Muon-updated) weights, as YOLO26 orders them
                d = grad.add(p, alpha=decay) if decay else grad
                if "momentum_buffer" not in state:
                    state["momentum_buffer"] = d.clone()
                else:
                    state["momentum_buffer"].mul_(momentum).add_(d)
                buf = state["momentum_buffer"]
                p.add_(d.add(buf, alpha=momentum) if nesterov else buf, alpha=-sgd_lr)
        return loss

    @staticmethod
    def _muon_step(p, grad, state, lr, momentum, nesterov, ns_steps):
        """Momentum (an EMA of the gradient), Nesterov look-ahead, orthogonalise the 2-D view, and
        step by ``lr · sqrt(max(1, rows / cols))`` (the shape scaling of ``torch.optim.Muon``)."""
        if "muon_buffer" not in state:
            state["muon_buffer"] = torch.zeros_like(p)
        buf = state["muon_buffer"]
        buf.lerp_(grad, 1 - momentum)
        update = grad.lerp(buf, momentum) if nesterov else buf
        matrix = update.reshape(update.shape[0], -1)
        scale = math.sqrt(max(1.0, matrix.shape[0] / matrix.shape[1]))
        p.add_(orthogonalise(matrix, ns_steps).to(p.dtype).view_as(p), alpha=-lr * scale)


def muon_param_groups(model: nn.Module, weight_decay: float, boosted: Iterable[str] = (),
                      boost: float = 1.0, lr: float | None = None) -> list[dict]:
    """Parameter groups for :class:`MuSGD` the way YOLO26 splits a model.

    2-D and 4-D tensors (linear and conv weights) → Muon + SGD with ``weight_decay``; norm-layer
    weights and biases → SGD without decay; any other tensor → SGD with decay. Parameters whose
    name starts with one of ``boosted`` (YOLO26: the class branches and the semantic branch) get
    ``boost`` × the LR (each group's ``lr`` is set only when ``lr`` is given; the optimizer's default
    applies otherwise, so pass ``lr`` when ``boost`` ≠ 1). Empty groups are left out.
    """
    boosted = tuple(boosted)
    buckets: dict[tuple[str, bool], list[nn.Parameter]] = {}
    for module_name, module in model.named_modules():
        for name, p in module.named_parameters(recurse=False):
            if not p.requires_grad:
                continue
            full = f"{module_name}.{name}" if module_name else name
            if p.ndim in (2, 4):
                kind = "muon"
            elif name == "bias" or isinstance(module, (nn.modules.batchnorm._NormBase, nn.GroupNorm, nn.LayerNorm)):
                kind = "no_decay"
            else:
                kind = "decay"
            buckets.setdefault((kind, full.startswith(boosted) if boosted else False), []).append(p)
    groups = []
    for (kind, is_boosted), params in buckets.items():
        group = {"params": params, "use_muon": kind == "muon",
                 "weight_decay": 0.0 if kind == "no_decay" else float(weight_decay)}
        if lr is not None:
            group["lr"] = lr * (boost if is_boosted else 1.0)
        groups.append(group)
    return groups
