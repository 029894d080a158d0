"""Progress: a tqdm bar per epoch on a terminal, one plain line per epoch in CI or a pipe."""

from __future__ import annotations

import os
import sys
from typing import Iterable, Iterator


def interactive() -> bool:
    """True on a terminal outside CI (``CI=true`` or a non-TTY stderr means plain lines)."""
    if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        return False
    return sys.stderr.isatty()


def epoch_bar(iterable: Iterable, total: int, desc: str) -> Iterator:
    """Wrap the batches of one epoch: a tqdm bar when :func:`interactive`, else the iterable itself."""
    if not interactive():
        return iter(iterable)
    from tqdm import tqdm

    return iter(tqdm(iterable, total=total, desc=desc, leave=False, dynamic_ncols=True, file=sys.stderr))


def set_postfix(bar, values: dict) -> None:
    """Show running losses on the bar (no-op without one)."""
    if hasattr(bar, "set_postfix"):
        bar.set_postfix({k: f"{v:.4g}" for k, v in values.items()}, refresh=False)


def epoch_line(epoch: int, epochs: int, values: dict, seconds: float) -> str:
    """``epoch 3/10  loss 0.4120  val_accuracy 0.9500  12.3s`` — what is printed per epoch."""
    parts = [f"epoch {epoch + 1}/{epochs}"]
    parts += [f"{k} {v:.4f}" if isinstance(v, float) else f"{k} {v}" for k, v in values.items()]
    parts.append(f"{seconds:.1f}s")
    return "  ".join(parts)
