"""Shared test setup: tests run on 1 torch thread, headless matplotlib, no user config leaks."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.pop("HARVEST_DEBUG", None)

try:  # torch-free runtime tests still run when torch is missing
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass
