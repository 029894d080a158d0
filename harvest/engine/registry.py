"""One way in to every model: a registry of small named constructors.

    @register_model("srrnet_n")
    def srrnet_n(num_classes=2, variant="srr"): ...

    model = build_model("srrnet_n", num_classes=2)

Tests loop over ``list_models()``, so a new variant is tested for free. Constructors register when
their module is imported; ``build_model`` imports the known model modules first.
"""

from __future__ import annotations

import importlib
from typing import Callable

from harvest.errors import HarvestError

_MODELS: dict[str, Callable] = {}
_MODEL_MODULES = ("harvest.srrnet.model", "harvest.srrnet.model26", "harvest.srrnet.families",
                  "harvest.classifiers.grasp", "harvest.classifiers.slip")


def register_model(name: str) -> Callable[[Callable], Callable]:
    """Decorator: register ``fn`` as the constructor of model ``name``."""

    def wrap(fn: Callable) -> Callable:
        if name in _MODELS and _MODELS[name] is not fn:
            raise ValueError(f"model '{name}' registered twice")
        _MODELS[name] = fn
        return fn

    return wrap


def _import_model_modules() -> None:
    for module in _MODEL_MODULES:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:  # a real missing dependency inside the module
                raise


def list_models() -> list[str]:
    """Names of every registered model constructor."""
    _import_model_modules()
    return sorted(_MODELS)


def build_model(name: str, **kwargs):
    """Build model ``name`` with constructor keyword arguments ``kwargs``."""
    _import_model_modules()
    if name not in _MODELS:
        raise HarvestError(f"unknown model '{name}'; valid: {', '.join(sorted(_MODELS))}")
    return _MODELS[name](**kwargs)
