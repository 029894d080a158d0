"""YAML configs with typed ``--set key=value`` overrides.

Each task has one YAML file in ``harvest/configs/`` (``harvestflex.yaml`` for the runtime,
``srrnet.yaml``, ``grasp.yaml``, ``slip.yaml``). The file's values are the defaults and define
the schema: an override must name an existing dotted key, and its value is converted to the type
of the default (``bool``, ``int``, ``float``, ``str``, ``list``; ``None`` defaults accept any YAML
scalar). Files are read with ``yaml.safe_load`` only.
"""

from __future__ import annotations

import copy
from importlib import resources
from pathlib import Path
from typing import Any, Iterable

import yaml

from harvest.errors import HarvestError

CONFIG_NAMES = ("harvestflex", "srrnet", "grasp", "slip", "demo")


def _read_yaml(path: Path | None, text: str, label: str) -> dict:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        line = None
        mark = getattr(exc, "problem_mark", None)
        if mark is not None:
            line = mark.line + 1
        raise HarvestError(f"not valid YAML ({getattr(exc, 'problem', exc)}); fix the syntax", label, line) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise HarvestError("expected a mapping of keys to values at the top level", label)
    return data


def default_config(name: str) -> dict:
    """The packaged defaults of config ``name`` (one of ``CONFIG_NAMES``) as a nested dict."""
    if name not in CONFIG_NAMES:
        raise HarvestError(f"unknown config '{name}'; valid: {', '.join(CONFIG_NAMES)}")
    text = resources.files("harvest").joinpath("configs", f"{name}.yaml").read_text(encoding="utf-8")
    return _read_yaml(None, text, f"configs/{name}.yaml")


def flatten(cfg: dict, prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` → ``{"a.b": 1}``."""
    out: dict[str, Any] = {}
    for key, value in cfg.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            out.update(flatten(value, dotted + "."))
        else:
            out[dotted] = value
    return out


def _coerce(value: Any, default: Any, key: str, source: str) -> Any:
    """Check/convert an already-parsed YAML ``value`` to the type of ``default``."""
    shown = repr(value) if not isinstance(value, str) else f"'{value}'"
    if default is None:
        return value
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        raise HarvestError(f"{key} expects true or false, got {shown}", source)
    if isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise HarvestError(f"{key} expects an integer, got {shown}", source)
    if isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise HarvestError(f"{key} expects a number, got {shown}", source)
    if isinstance(default, str):
        return value if isinstance(value, str) else str(value)
    if isinstance(default, list):
        if isinstance(value, list):
            return value
        raise HarvestError(f"{key} expects a list such as [1, 2], got {shown}", source)
    if isinstance(default, dict):
        if isinstance(value, dict):
            return value
        raise HarvestError(f"{key} expects a mapping such as {{a: 1}}, got {shown}", source)
    return value


def _convert(raw: str, default: Any, key: str, source: str) -> Any:
    """Convert the command-line string ``raw`` to the type of ``default``."""
    if isinstance(default, str):
        return raw
    try:
        parsed = yaml.safe_load(raw) if raw.strip() != "" else ""
    except yaml.YAMLError:
        parsed = raw
    return _coerce(parsed, default, key, source)


def _set_dotted(cfg: dict, dotted: str, value: Any) -> None:
    node = cfg
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node[part]
    node[parts[-1]] = value


def apply_overrides(cfg: dict, overrides: Iterable[str], source: str = "--set") -> dict:
    """Return a copy of ``cfg`` with ``key=value`` overrides applied (dotted keys, typed values).

    Raises:
        HarvestError: on a malformed override, an unknown key (the message lists the valid keys)
            or a value that does not convert to the key's type.
    """
    cfg = copy.deepcopy(cfg)
    valid = flatten(cfg)
    for item in overrides:
        if "=" not in item:
            raise HarvestError(f"override '{item}' must look like key=value", source)
        key, raw = item.split("=", 1)
        key = key.strip()
        if key not in valid:
            raise HarvestError(
                f"unknown config key '{key}'; valid keys: {', '.join(sorted(valid))}", source
            )
        _set_dotted(cfg, key, _convert(raw, valid[key], key, source))
    return cfg


def merge_file(cfg: dict, path: str | Path) -> dict:
    """Overlay a user's YAML file on ``cfg``; its keys must exist in ``cfg`` (errors name file:line)."""
    path = Path(path)
    if not path.is_file():
        raise HarvestError("config file not found; check the path", path)
    text = path.read_text(encoding="utf-8", errors="replace")
    user = _read_yaml(path, text, str(path))
    valid = flatten(cfg)
    lines = text.splitlines()
    cfg = copy.deepcopy(cfg)
    for key, value in flatten(user).items():
        if key not in valid:
            leaf = key.split(".")[-1]
            line = next((i + 1 for i, ln in enumerate(lines) if ln.strip().startswith(f"{leaf}:")), None)
            raise HarvestError(f"unknown config key '{key}'; valid keys: {', '.join(sorted(valid))}", path, line)
        _set_dotted(cfg, key, _coerce(value, valid[key], key, str(path)))
    return cfg


def load_config(name: str, overrides: Iterable[str] = (), path: str | Path | None = None) -> dict:
    """Defaults of ``name``, then the user's file ``path`` (optional), then ``overrides``."""
    cfg = default_config(name)
    if path is not None:
        cfg = merge_file(cfg, path)
    return apply_overrides(cfg, overrides)


def with_defaults(name: str, cfg: dict | None) -> dict:
    """``cfg`` (e.g. the config a checkpoint saved) over the packaged defaults of config ``name``:
    every key of the YAML is present, the saved values win. The one way code reads a run's
    settings, so no caller restates a YAML default (an older run lacks the keys added since)."""
    return _deep_merge(default_config(name), cfg or {})


def run_config(ckpt: dict) -> dict:
    """The resolved config of a checkpoint's run, completed from the YAML of its task (a task without
    a packaged config, such as a test's toy task, gets its saved config as it is)."""
    task = str(ckpt.get("task"))
    return with_defaults(task, ckpt.get("config")) if task in CONFIG_NAMES else copy.deepcopy(ckpt.get("config") or {})


def _deep_merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out
