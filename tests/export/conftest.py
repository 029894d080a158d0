"""Tiny harvest checkpoints of all three models, in the layout of harvest/engine/checkpoint.py.

BatchNorm statistics are randomised so Conv-BN fusion is really exercised by the parity tests.
"""

import pytest
import torch

from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, save_checkpoint
from harvest.engine.registry import build_model

MODELS = {
    "srrnet": ("srrnet_n", {"num_classes": 2, "variant": "srr"}, ["strawberry", "hand"]),
    "grasp": ("grasp_mobilenet_v3_small", {"num_classes": 3}, ["ripe", "empty", "unripe"]),
    "slip": ("slip_lstm", {}, ["normal", "slipping", "slipped"]),
}


def _randomise_batchnorm(model: torch.nn.Module, gen: torch.Generator) -> None:
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            n = module.num_features
            module.running_mean.copy_(torch.randn(n, generator=gen) * 0.1)
            module.running_var.copy_(torch.rand(n, generator=gen) + 0.5)
            module.weight.data.copy_(torch.rand(n, generator=gen) + 0.5)
            module.bias.data.copy_(torch.randn(n, generator=gen) * 0.1)


def make_checkpoint(path, task: str, model_kwargs: dict | None = None, config: dict | None = None, extra=None,
                    names: list | None = None):
    """Write a checkpoint of ``task`` (random weights, seeded) to ``path`` and return the path."""
    name, kwargs, default_names = MODELS[task]
    names = names or default_names
    kwargs = dict(kwargs, **(model_kwargs or {}))
    torch.manual_seed(0)
    model = build_model(name, **kwargs)
    _randomise_batchnorm(model, torch.Generator().manual_seed(1))
    if task == "slip" and extra is None:
        extra = {"mean": torch.linspace(0.1, 0.7, 7), "std": torch.linspace(0.5, 1.1, 7), "window": 5,
                 "horizon": 3, "label_rule": "max"}
    ckpt = {"format": FORMAT, "format_version": FORMAT_VERSION, "task": task, "model": name,
            "model_kwargs": kwargs, "names": names, "state_dict": model.state_dict(), "ema": None,
            "epoch": 3, "config": config or {}, "extra": extra or {}}
    return save_checkpoint(ckpt, path)


@pytest.fixture(scope="session")
def checkpoints(tmp_path_factory):
    """{task: path} of one tiny checkpoint per model (written once per test session)."""
    root = tmp_path_factory.mktemp("export_ckpts")
    return {
        "srrnet": make_checkpoint(root / "srrnet.pt", "srrnet", config={"train": {"imgsz": 64}}),
        "grasp": make_checkpoint(root / "grasp.pt", "grasp", config={"train": {"imgsz": 64}}),
        "slip": make_checkpoint(root / "slip.pt", "slip"),
    }


@pytest.fixture
def checkpoint_factory():
    """:func:`make_checkpoint`, for tests that need a checkpoint with other kwargs or config."""
    return make_checkpoint
