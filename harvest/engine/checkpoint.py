"""The toolkit's one checkpoint format, one safe loader and one atomic writer.

Layout of a harvest checkpoint (a dict; only tensors, numbers, strings, None, lists, tuples and
dicts inside, so ``torch.load(weights_only=True)`` reads it without unpickling any code):

    format          "harvest-checkpoint"          marks the file as ours
    format_version  1
    task            "grasp" | "slip" | "srrnet"
    model           registry name, e.g. "grasp_mobilenet_v3_small"
    model_kwargs    constructor kwargs: build_model(model, **model_kwargs) rebuilds the network
    names           class names, index = class id
    state_dict      model weights (trained, not EMA)
    ema             {"state_dict", "updates"} or None
    optimizer       optimizer.state_dict()     (None in an exported/best-only file is allowed)
    scheduler       scheduler.state_dict()
    scaler          torch.amp.GradScaler.state_dict() (empty dict when AMP is off)
    epoch           epochs completed (the next epoch to run is ``epoch``, 0-based)
    epochs          epochs planned for the run
    step            optimizer steps taken
    best_fitness    best validation fitness so far (float, -inf before the first evaluation)
    rng             harvest.engine.seed.capture_rng_state(): python, numpy, torch, cuda, generator
    config          the run's resolved config (nested dict)
    versions        {"harvest", "torch", "torchvision", "numpy", "python"}
    data_fingerprint  hex digest of the training data listing (harvest.engine.run.fingerprint)
    extra           task-specific primitives (e.g. slip feature standardisation)

Refusing is the point: anything that needs more than ``weights_only`` is rejected, never retried
with unsafe loading.
"""

from __future__ import annotations

import math
import pickle
from collections import OrderedDict
from pathlib import Path
from typing import Any

import torch

from harvest.engine.durable import durable_file
from harvest.errors import HarvestError

FORMAT = "harvest-checkpoint"
FORMAT_VERSION = 1
_PRIMITIVES = (str, int, float, bool, type(None))

# model_kwargs a checkpoint may carry, with (type, low, high): checked before anything is built, so
# an edited file cannot ask for a 10^9-unit LSTM. Keys not listed must still be plain scalars.
MODEL_KWARGS = {
    "num_classes": (int, 1, 1000), "num_features": (int, 1, 1024), "hidden": (int, 1, 4096),
    "num_layers": (int, 1, 16), "num_masks": (int, 1, 256), "reg_max": (int, 1, 64),
    "proto_hidden": (int, 1, 1024), "dropout": (float, 0.0, 1.0), "lstm_dropout": (float, 0.0, 1.0),
    "bn_momentum": (float, 0.0, 1.0), "ripeness_max": (float, 0.0, 10.0), "variant": (str, None, None),
    "scale": (str, None, None),
}
_ANY_INT = (0, 65536)  # bounds for an int kwarg not listed above


def _finite(value) -> bool:
    """False for NaN, inf and numbers too large for a float (a JSON/pickle int of 400 digits)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _kwarg_problem(key: str, value: Any) -> str | None:
    """Why ``model_kwargs[key] = value`` is refused, or None."""
    if key in MODEL_KWARGS:
        kind, low, high = MODEL_KWARGS[key]
    elif type(value) in (bool, str) and len(str(value)) <= 64:  # not one harvest writes: a plain scalar
        return None
    else:
        kind, (low, high) = (int, _ANY_INT) if type(value) is int else (float, (-1e6, 1e6))
    if kind is str:
        return None if type(value) is str and 0 < len(value) <= 64 else f"'{key}' must be a short string, got {value!r:.40}"
    if kind is int and type(value) is not int:
        return f"'{key}' must be an integer, got {type(value).__name__} {value!r:.40}"
    if kind is float and type(value) not in (int, float):
        return f"'{key}' must be a number, got {type(value).__name__} {value!r:.40}"
    if not (_finite(value) and low <= value <= high):
        return f"'{key}' is {value!r:.40}, outside [{low}, {high}]"
    return None


def validate_contents(obj: dict, path: str | Path) -> None:
    """Refuse a checkpoint whose ``format_version`` or ``model_kwargs`` are not what harvest writes,
    before any model is built (one line naming every bad field)."""
    problems = []
    version = obj.get("format_version", FORMAT_VERSION)
    if type(version) is not int:
        problems.append(f"format_version must be an integer, got {type(version).__name__} {version!r:.40}")
    kwargs = obj.get("model_kwargs")
    if not isinstance(kwargs, dict):
        problems.append(f"model_kwargs must be a mapping of constructor arguments, got {type(kwargs).__name__}")
    else:
        problems += [p for p in (_kwarg_problem(str(k), v) for k, v in kwargs.items()) if p]
    if not isinstance(obj.get("model"), str):
        problems.append(f"model must be a registry name (a string), got {type(obj.get('model')).__name__}")
    if problems:
        raise HarvestError(f"checkpoint contents refused: {'; '.join(problems)}; the file was edited or is not "
                           "from harvest — use a weights/best.pt or last.pt written by 'harvest train'", path)


def _check_plain(obj: Any, where: str = "checkpoint") -> None:
    """Raise TypeError if ``obj`` holds anything weights_only loading would refuse (a bug, not user input)."""
    # exact types: str subclasses such as torch's TorchVersion are refused by weights_only loading
    if type(obj) in _PRIMITIVES or isinstance(obj, torch.Tensor):
        return
    if isinstance(obj, (dict, OrderedDict)):
        for key, value in obj.items():
            if type(key) not in (str, int):
                raise TypeError(f"{where}: key {key!r} is {type(key).__name__}; use str or int keys")
            _check_plain(value, f"{where}.{key}")
        return
    if isinstance(obj, (list, tuple)):
        for i, value in enumerate(obj):
            _check_plain(value, f"{where}[{i}]")
        return
    raise TypeError(f"{where} is a {type(obj).__name__}; checkpoints hold only tensors and primitives")


def save_checkpoint(obj: dict, path: str | Path) -> Path:
    """Write ``obj`` to ``path`` atomically: a kill at any moment leaves the old file or the new one.

    Goes through :func:`harvest.engine.durable.durable_file` (temporary file in the same folder,
    fsync, ``os.replace``, fsync of the folder; the temporary file is removed on any failure).
    Refuses (TypeError) objects that
    ``weights_only`` loading could not read back, and NaN/inf weights in ``state_dict``/``ema``.
    """
    _check_plain(obj)
    for key in ("state_dict",):
        if isinstance(obj.get(key), dict) and not all_finite(obj[key]):
            raise ValueError(f"refusing to save non-finite weights to {path}")
    path = Path(path)
    with durable_file(path, "wb") as fh:
        torch.save(obj, fh)
    return path


def all_finite(state_dict: dict) -> bool:
    """True when every floating tensor in ``state_dict`` is free of NaN/inf."""
    for value in state_dict.values():
        if isinstance(value, torch.Tensor) and value.is_floating_point() and not torch.isfinite(value).all():
            return False
    return True


def _torch_load(path: Path) -> Any:
    if not path.is_file():
        raise HarvestError("checkpoint not found; check the path (a run keeps them in <run>/weights/)", path)
    size = path.stat().st_size
    if size == 0:
        raise HarvestError("empty file (0 bytes), not a checkpoint; the write was probably interrupted — "
                           "use another checkpoint (e.g. weights/last.pt)", path)
    from harvest.engine.trust import CODE_ON_LOAD, check_trust

    kind = check_trust(path, trust_code=True)  # an archive entry escaping its folder is refused here
    if kind in CODE_ON_LOAD:  # never handed to torch.load: checkpoints are weights only
        raise HarvestError(f"this is {CODE_ON_LOAD[kind]}, not a checkpoint; pass a weights/best.pt or "
                           "last.pt from a harvest run", path)
    with open(path, "rb") as fh:
        magic = fh.read(4)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        text = str(exc)
        # only a zip archive (torch.save) or a pickle (b"\x80" protocol mark, legacy torch.save) can
        # be a checkpoint; the weights_only unpickler also says "Weights only load failed" for random
        # bytes ("Unsupported operand"), which are not a checkpoint rather than unsafe
        garbage = not (magic.startswith(b"PK") or magic[:1] == b"\x80") or any(
            marker in text for marker in ("Unsupported operand", "invalid load key"))
        if garbage:
            raise HarvestError("not a PyTorch checkpoint (neither a torch.save zip archive nor a pickle); pass a .pt "
                               "file written by harvest or torch.save", path) from None
        if "Weights only load failed" in text or "weights_only" in text:
            raise HarvestError(
                "refused: this file needs unsafe unpickling (it contains code or Python objects, not just "
                "tensors); harvest only loads weights_only checkpoints — re-save the weights as a plain "
                "state_dict from a trusted source", path) from None
        raise HarvestError(f"not a PyTorch checkpoint ({text.splitlines()[0] if text else 'unpickling failed'}); "
                           "pass a .pt file written by harvest or torch.save", path) from None
    except (RuntimeError, EOFError, ValueError, OSError, KeyError, IndexError) as exc:
        if magic.startswith(b"PK"):
            raise HarvestError("truncated or corrupt checkpoint (incomplete zip archive); use the previous "
                               "checkpoint or retrain", path) from None
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise HarvestError(f"not a PyTorch checkpoint ({first}); pass a .pt file written by harvest "
                           "or torch.save", path) from None


def load_checkpoint(path: str | Path, expect: dict | None = None) -> dict:
    """Load a harvest checkpoint safely (``weights_only=True``, CPU tensors).

    Args:
        path: the ``.pt`` file.
        expect: optional facts the checkpoint must match, any of ``task``, ``model`` (registry name)
            and ``num_classes``; a mismatch is refused with both values named.

    Returns:
        The checkpoint dict (layout in this module's docstring).

    Raises:
        HarvestError: missing/empty/truncated file, not a checkpoint, needs unsafe unpickling, not a
            harvest checkpoint, or another task/model/class count than ``expect``.
    """
    path = Path(path)
    obj = _torch_load(path)
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise HarvestError("not a harvest checkpoint (no 'format: harvest-checkpoint' entry); pass a "
                           "weights/last.pt or weights/best.pt from a harvest run (plain state dicts go "
                           "to --weights for initialisation)", path)
    for key in ("task", "model", "model_kwargs", "state_dict"):
        if key not in obj:
            raise HarvestError(f"checkpoint lacks '{key}'; it is incomplete — use another checkpoint", path)
    validate_contents(obj, path)
    if obj.get("format_version", 0) > FORMAT_VERSION:
        raise HarvestError(f"checkpoint format version {obj.get('format_version')} is newer than this "
                           f"harvest understands ({FORMAT_VERSION}); upgrade harvest", path)
    for key, wanted in (expect or {}).items():
        if key == "num_classes":
            found = obj["model_kwargs"].get("num_classes", len(obj.get("names") or []))
        else:
            found = obj.get(key)
        if found != wanted:
            raise HarvestError(f"checkpoint is for {key} '{found}', expected '{wanted}'; pass a checkpoint "
                               f"trained for this command", path)
    return obj


def checkpoint_entry(ckpt: dict, path: str | Path, dotted: str) -> Any:
    """``ckpt["a"]["b"]`` for ``dotted`` "a.b"; a checkpoint without it is refused naming the key.

    For entries a command needs beyond what :func:`load_checkpoint` guarantees (``config.train.imgsz``,
    ``extra.mean``): a hand-edited or foreign file then gets an error, not a KeyError.
    """
    node: Any = ckpt
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise HarvestError(f"checkpoint lacks '{dotted}'; it is incomplete or was edited — use a "
                               "weights/best.pt or last.pt written by 'harvest train'", path)
        node = node[part]
    return node


def load_state_dict_file(path: str | Path) -> dict[str, torch.Tensor]:
    """Weights for initialisation (``--weights``): a plain state dict or a harvest checkpoint's weights.

    Also unwraps the common ``{"state_dict": ...}`` / ``{"model": ...}`` wrappers of other tools,
    but only when what is inside is a dict of tensors (still ``weights_only``).
    """
    path = Path(path)
    obj = _torch_load(path)
    if isinstance(obj, dict) and obj.get("format") == FORMAT:
        ema = obj.get("ema")
        return dict(ema["state_dict"]) if ema else dict(obj["state_dict"])
    for key in ("state_dict", "model"):
        if isinstance(obj, dict) and isinstance(obj.get(key), dict):
            obj = obj[key]
            break
    if not isinstance(obj, dict) or not obj or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise HarvestError("expected a state dict (a mapping of parameter names to tensors) or a harvest "
                           "checkpoint", path)
    return dict(obj)


def build_from_checkpoint(ckpt: dict, path: str | Path, use_ema: bool = True) -> torch.nn.Module:
    """Rebuild the network from the registry and load its weights (EMA weights when present).

    Returns the model on CPU in eval mode. ``path`` only names the file in errors.
    """
    from harvest.engine.registry import build_model

    validate_contents(ckpt, path)
    try:
        model = build_model(ckpt["model"], **ckpt["model_kwargs"])
    except (TypeError, ValueError) as exc:  # an argument the constructor does not take, or a bad value
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise HarvestError(f"checkpoint model_kwargs do not fit model '{ckpt['model']}' ({first[:200]}); the file "
                           "was edited or comes from another harvest version", path) from None
    ema = ckpt.get("ema")
    state = ema["state_dict"] if (use_ema and ema) else ckpt["state_dict"]
    try:
        missing, unexpected = model.load_state_dict(state, strict=False)
    except RuntimeError as exc:  # shape mismatch: another class count or architecture
        first = str(exc).splitlines()[1].strip() if len(str(exc).splitlines()) > 1 else str(exc)
        raise HarvestError(f"checkpoint weights do not fit model '{ckpt['model']}' ({first}); the file was written "
                           "by another harvest version (retrain or export it with that version) or edited", path) from None
    if missing or unexpected:
        raise HarvestError(f"checkpoint weights do not fit model '{ckpt['model']}' (missing {len(missing)}, "
                           f"unexpected {len(unexpected)} tensors, e.g. {(missing or unexpected)[0]}); "
                           "the file is damaged or from another harvest version", path)
    return model.eval()


def fitness_or_neg_inf(value: Any) -> float:
    """A fitness value as float, with None/NaN mapped to -inf so comparisons stay well defined."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        return -math.inf
    return -math.inf if math.isnan(value) else value
