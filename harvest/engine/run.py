"""Run folders that explain themselves: args.yaml, results.csv (one row per epoch), weights/.

    runs/<task>/<name>/          (or --out DIR)
        args.yaml                resolved config, versions, git sha, command-line data path
        results.csv              one row per finished epoch, rewritten atomically
        weights/last.pt          every epoch (atomic)
        weights/best.pt          whenever validation fitness improves
        *.png                    curves and confusion matrix
"""

from __future__ import annotations

import csv
import hashlib
import math
import platform
import subprocess
from pathlib import Path
from typing import Iterable

import yaml

from harvest.engine.csvrows import csv_text
from harvest.engine.durable import durable_write_text as atomic_write_text
from harvest.errors import HarvestError

RESULTS = "results.csv"


def versions() -> dict[str, str]:
    """Versions of the packages that decide numerical results."""
    import numpy
    import torch

    from harvest import __version__

    try:
        import torchvision
        tv = torchvision.__version__
    except ImportError:  # pragma: no cover
        tv = "missing"
    # str(): torch.__version__ is a str subclass that weights_only loading refuses
    return {"harvest": str(__version__), "torch": str(torch.__version__), "torchvision": str(tv),
            "numpy": str(numpy.__version__), "python": platform.python_version()}


def git_sha() -> str | None:
    """The commit of the harvest source tree, or None outside a git checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                             text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def new_run_dir(task: str, out: str | Path | None = None, name: str = "exp", root: str | Path = "runs") -> Path:
    """Create and return a fresh run folder.

    ``out`` given: that folder; it must not already hold a run (``results.csv`` or ``weights/``),
    so a finished run is never overwritten by accident (continue it with ``--resume``).
    Otherwise ``<root>/<task>/<name>``, then ``<name>2``, ``<name>3``, ... for the first free one.
    """
    if out is not None:
        run = Path(out)
        if (run / RESULTS).exists() or (run / "weights").exists():
            raise HarvestError("this folder already holds a run; pass --resume to continue it or choose "
                               "another --out", run)
        run.mkdir(parents=True, exist_ok=True)
        return run
    base = Path(root) / task
    index = 1
    while True:
        run = base / (name if index == 1 else f"{name}{index}")
        try:
            run.mkdir(parents=True, exist_ok=False)
            return run
        except FileExistsError:
            index += 1


def write_args(run_dir: Path, config: dict, extra: dict | None = None) -> Path:
    """Write ``args.yaml``: the resolved config plus versions, git sha and ``extra`` facts."""
    payload = {"config": config, "versions": versions(), "git_sha": git_sha()}
    payload.update(extra or {})
    path = Path(run_dir) / "args.yaml"
    atomic_write_text(path, yaml.safe_dump(payload, sort_keys=False))
    return path


def read_results(run_dir: Path) -> list[dict[str, float]]:
    """Rows of ``results.csv`` as dicts of floats (empty list when there is none yet)."""
    path = Path(run_dir) / RESULTS
    if not path.is_file():
        return []
    rows = []
    with open(path, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            rows.append({k: _to_float(v) for k, v in row.items()})
    return rows


def _to_float(text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _write_rows(path: Path, rows: Iterable[dict]) -> None:
    rows = list(rows)
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    cells = ([f"{v:.6g}" if isinstance(v, float) else v for v in (row.get(k) for k in columns)] for row in rows)
    atomic_write_text(path, csv_text(columns, cells))


def append_results(run_dir: Path, row: dict) -> None:
    """Add one epoch's row to ``results.csv`` (whole file rewritten atomically: no torn lines)."""
    path = Path(run_dir) / RESULTS
    _write_rows(path, read_results(run_dir) + [row])


def truncate_results(run_dir: Path, epochs_done: int) -> None:
    """Keep only rows of epochs ``<= epochs_done`` (1-based; rows written after the last checkpoint are redone)."""
    path = Path(run_dir) / RESULTS
    rows = read_results(run_dir)
    kept = [r for r in rows if r.get("epoch", math.inf) <= epochs_done]
    if path.is_file() and len(kept) != len(rows):
        _write_rows(path, [{k: (int(v) if k == "epoch" else v) for k, v in r.items()} for r in kept])


def fingerprint(entries: Iterable[tuple]) -> str:
    """Stable hex digest of a data listing, e.g. ``(relative_path, size_bytes, label)`` tuples.

    Order-independent; a changed, added or removed file changes the digest.
    """
    digest = hashlib.sha256()
    for entry in sorted(tuple(str(x) for x in e) for e in entries):
        digest.update("\x1f".join(entry).encode("utf-8"))
        digest.update(b"\x1e")
    return digest.hexdigest()[:16]


def file_fingerprint(root: Path, files: Iterable[Path], labels: Iterable | None = None) -> str:
    """:func:`fingerprint` of files below ``root`` by relative path and size (and label if given)."""
    root = Path(root)
    files = list(files)
    labels = list(labels) if labels is not None else [""] * len(files)
    return fingerprint((f.relative_to(root).as_posix(), f.stat().st_size, lab) for f, lab in zip(files, labels))


def options_to_overrides(options: dict, keys: dict[str, str], overrides=(), task: str | None = None) -> list[str]:
    """Command-line options → ``--set`` items: ``{"epochs": 3, "batch": None}`` → ``["train.epochs=3"]``,
    followed by ``overrides`` (the ``--set`` items).

    ``keys`` maps each option to its dotted config key; None means "not given" and is left out.
    An option and a ``--set`` of the same key must agree (compared after conversion to the key's
    type in config ``task``): ``--epochs 1 --set train.epochs=2`` is refused naming both.
    """
    out = []
    given = {}
    for name, value in options.items():
        if value is not None:
            text = str(value).lower() if isinstance(value, bool) else str(value)
            out.append(f"{keys[name]}={text}")
            given[keys[name]] = (name, text)
    overrides = list(overrides or ())
    for item in overrides:
        key = item.split("=", 1)[0].strip()
        if "=" not in item or key not in given:
            continue
        name, text = given[key]
        if task is None:
            same = item.split("=", 1)[1].strip() == text
        else:
            from harvest.engine.config import apply_overrides, default_config, flatten

            defaults = default_config(task)
            same = (flatten(apply_overrides(defaults, [f"{key}={text}"], f"--{name.replace('_', '-')}"))[key]
                    == flatten(apply_overrides(defaults, [item]))[key])
        if not same:
            raise HarvestError(f"--{name.replace('_', '-')} {text} and --set {item.strip()} set {key} to different "
                               "values; give it once")
    return out + overrides


def resume_checkpoint(task: str, resume) -> tuple[dict, Path]:
    """(checkpoint, last.pt) of the run to continue: ``resume`` is the run folder or its ``last.pt``.
    The one place every trainer resolves a ``--resume``."""
    from harvest.engine.checkpoint import load_checkpoint

    resume = Path(resume)
    last = resume / "weights" / "last.pt" if resume.is_dir() else resume
    if not last.is_file():
        raise HarvestError("no weights/last.pt here, nothing to resume; pass the run folder as --out", resume)
    return load_checkpoint(last, expect={"task": task}), last


def check_resume_weights(resume, weights) -> None:
    """``--weights`` initialises a new run: refused beside ``--resume`` (every trainer)."""
    if resume is not None and weights is not None:
        raise HarvestError("--weights initialises a new run; a resumed run continues from its own last.pt — "
                           "pass one of --resume or --weights")


def resolve_run(task: str, data, explicit: Iterable[str], resume, data_hint: str):
    """(config, data path, (checkpoint, last.pt) or None) for a fresh or a resumed run of ``task``.

    Fresh: the packaged ``configs/<task>.yaml`` with the ``explicit`` overrides; ``data`` required.
    Resumed: the run's own config (``resume`` is the run folder or its ``last.pt``) with the
    ``explicit`` overrides applied on top (the caller refuses the ones that differ), data from the
    run unless given. ``data_hint`` names the ``--data`` argument in the error.
    """
    from harvest.engine.config import apply_overrides, load_config, run_config

    explicit = list(explicit)
    if resume is None:
        if data is None:
            raise HarvestError(f"--data {data_hint} is required (or --resume --out RUN_DIR to continue a run)")
        return load_config(task, explicit), Path(data), None
    ckpt, last = resume_checkpoint(task, resume)
    cfg = apply_overrides(run_config(ckpt), explicit)  # keys added since the run began: their defaults
    root = Path(data) if data is not None else Path(ckpt["extra"]["data"])
    return cfg, root, (ckpt, last)
