"""Where a figure came from: the machine, its load, the versions and the commit that produced it.

Every figure the README cites lives in a file under ``docs/results/`` written by a command; each
such file carries a provenance record so a reader can tell a quiet 2-core CPU from a loaded one,
or a figure of an older commit from one of the current code:

    record = provenance(threads=2)           # dict, JSON-ready
    provenance_line(record)                  # one Markdown line for the top of a report
    write_result(out_dir, "latency", data, markdown, threads=2)   # <name>.json + <name>.md
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

from harvest.engine.durable import durable_write_text as atomic_write_text


def cpu_model() -> str:
    """The CPU's model name (Linux /proc/cpuinfo; platform.processor() elsewhere)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_average() -> list[float] | None:
    """The 1/5/15-minute load averages, or None where the OS has none."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


# the code whose state an artifact records (git pathspecs from the repository's top)
CODE_PATHS = (":/harvest", ":/benchmarks", ":/pyproject.toml")
ALLOW_DIRTY_ENV = "HARVEST_ALLOW_DIRTY"


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def provenance(threads: int | None = None, device: str = "cpu") -> dict[str, Any]:
    """A JSON-ready record of the machine and code a figure was measured with.

    Keys: ``date`` (UTC, ISO 8601), ``cpu``, ``logical_cores``, ``threads`` (torch intra-op threads
    in use, or the ``threads`` given), ``load_average`` (1/5/15 min at the time of writing),
    ``gpu`` (name or None), ``versions`` (python, torch, torchvision, numpy, harvest), ``git_sha``,
    ``git_dirty`` (uncommitted or untracked files in the code that measures: :data:`CODE_PATHS`; a
    changed artifact or docs page does not count), ``command`` (this process's argv).
    """
    import torch

    from harvest.engine.run import versions

    gpu = None
    if device.startswith("cuda") and torch.cuda.is_available():
        gpu = torch.cuda.get_device_name(torch.device(device))
    status = _git("status", "--porcelain", "--", *CODE_PATHS)
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "cpu": cpu_model(),
        "logical_cores": os.cpu_count(),
        "threads": int(threads) if threads else torch.get_num_threads(),
        "load_average": load_average(),
        "gpu": gpu,
        "versions": versions(),
        "git_sha": _git("rev-parse", "HEAD"),
        "git_dirty": bool(status) if status is not None else None,
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
    }


def provenance_line(record: dict[str, Any]) -> str:
    """One Markdown line: machine, threads, load, torch and the commit."""
    load = "/".join(f"{v:.2f}" for v in record["load_average"]) if record.get("load_average") else "n/a"
    sha = (record.get("git_sha") or "unknown")[:10] + (" (uncommitted changes)" if record.get("git_dirty") else "")
    gpu = f", GPU {record['gpu']}" if record.get("gpu") else ""
    return (f"Measured {record['date']} on {record['cpu']} ({record['logical_cores']} logical cores{gpu}), "
            f"{record['threads']} threads, load average {load}, torch {record['versions']['torch']}, "
            f"git {sha}; command `{record['command']}`.")


def write_result(out_dir: str | Path, name: str, data: Any, markdown: str, threads: int | None = None,
                 device: str = "cpu", allow_dirty: bool | None = None) -> tuple[Path, Path]:
    """Write ``<out_dir>/<name>.json`` ({"provenance", "results": data}) and ``<name>.md``
    (a title, the provenance line, then ``markdown``). Returns both paths.

    Into the repository's ``docs/results`` only from committed code: with uncommitted changes under
    :data:`CODE_PATHS` it exits with one ``error:`` line unless ``allow_dirty`` (default: the
    environment variable ``HARVEST_ALLOW_DIRTY=1``); such an artifact says "(uncommitted changes)".
    """
    out_dir = Path(out_dir)
    record = provenance(threads, device)
    if allow_dirty is None:
        allow_dirty = os.environ.get(ALLOW_DIRTY_ENV) == "1"
    if record.get("git_dirty") and not allow_dirty and _in_results(out_dir):
        raise SystemExit(f"error: {out_dir}: harvest/, benchmarks/ or pyproject.toml have uncommitted changes; commit first (an "
                         f"artifact must name the code that wrote it) or set {ALLOW_DIRTY_ENV}=1 (the artifact "
                         "is then marked)")
    json_path, md_path = out_dir / f"{name}.json", out_dir / f"{name}.md"
    atomic_write_text(json_path, json.dumps({"provenance": record, "results": data}, indent=2,
                                            default=_json_default) + "\n")
    atomic_write_text(md_path, f"# {name}\n\n{provenance_line(record)}\n\n{markdown.rstrip()}\n")
    return json_path, md_path


def _in_results(out_dir: Path) -> bool:
    """``out_dir`` is the checkout's ``docs/results`` or a folder below it."""
    top = _git("rev-parse", "--show-toplevel")
    if not top:
        return False
    results = (Path(top) / "docs" / "results").resolve()
    target = out_dir.resolve()
    return target == results or results in target.parents


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if hasattr(obj, "item"):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
