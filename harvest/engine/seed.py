"""Seeding and RNG-state capture, so a resumed run draws exactly the numbers it would have drawn.

Every state is stored as tensors, ints and lists only, so it survives ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import os
import random

import numpy as np
import torch


def seed_everything(seed: int, deterministic: bool = False) -> torch.Generator:
    """Seed Python, NumPy and torch (CPU and CUDA); return a fresh data-order generator.

    Args:
        seed: any non-negative integer.
        deterministic: also ask torch for deterministic kernels (``use_deterministic_algorithms``);
            slower, and some CUDA ops then raise instead of running non-deterministically.

    Returns:
        A ``torch.Generator`` seeded with ``seed``, to hand to DataLoaders/samplers: data order then
        comes from a generator whose state is saved in every checkpoint.
    """
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)  # also seeds every CUDA device
    if deterministic:
        # cuBLAS needs this workspace setting to be deterministic; set before the first CUDA matmul
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.use_deterministic_algorithms(True)
        torch.backends.cudnn.benchmark = False
        torch.backends.cudnn.deterministic = True
    generator = torch.Generator()
    generator.manual_seed(seed)
    return generator


def capture_rng_state(generator: torch.Generator | None = None) -> dict:
    """All RNG states as a weights_only-loadable dict.

    Keys: ``python`` (list: version, 625 ints, gauss or None), ``numpy`` (dict with the uint32
    key as an int64 tensor), ``torch`` (uint8 tensor), ``cuda`` (list of uint8 tensors, empty
    without CUDA), ``generator`` (uint8 tensor or None).
    """
    version, internal, gauss = random.getstate()
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {
        "python": [int(version), [int(v) for v in internal], gauss],
        "numpy": {"name": str(name), "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                  "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "generator": generator.get_state() if generator is not None else None,
    }


def restore_rng_state(state: dict, generator: torch.Generator | None = None) -> None:
    """Inverse of :func:`capture_rng_state` (CUDA states are restored only where CUDA exists)."""
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    npst = state["numpy"]
    np.random.set_state((npst["name"], npst["keys"].numpy().astype(np.uint32), npst["pos"],
                         npst["has_gauss"], npst["cached_gaussian"]))
    torch.set_rng_state(state["torch"])
    if state.get("cuda") and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    if generator is not None and state.get("generator") is not None:
        generator.set_state(state["generator"])
