"""Shared helpers of the latency benchmarks: interleaved timing, machine facts, markdown tables.

Timing on a shared machine: candidates are measured **interleaved** (round r runs every candidate
once, in an order rotated per round), so a burst of load from other processes hits all of them
alike; the figure reported is the median over rounds, with the 10th-90th percentile beside it.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

# benchmarks/ is not a package: make `import common` work whichever folder the script runs from
sys.path.insert(0, str(Path(__file__).resolve().parent))
# ... and `import harvest` from this checkout, whichever interpreter runs the script
sys.path.insert(1, str(Path(__file__).resolve().parent.parent))

from harvest.engine.provenance import cpu_model, load_average as _load_average, write_result  # noqa: E402,F401


@dataclass
class Timing:
    """Wall times of one candidate in milliseconds: median, 10th and 90th percentile, rounds, and
    the per-round times themselves (``samples``, empty where a caller built a Timing by hand)."""

    median_ms: float
    p10_ms: float
    p90_ms: float
    rounds: int
    samples: tuple[float, ...] = ()

    @property
    def fps(self) -> float:
        return 1000.0 / self.median_ms if self.median_ms > 0 else float("inf")

    def spread(self) -> str:
        return f"{self.p10_ms:.1f}-{self.p90_ms:.1f}"


def _quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    pos = q * (len(ordered) - 1)
    lo, hi = int(pos), min(int(pos) + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (pos - lo)


def measure_interleaved(candidates: dict[str, Callable[[], object]], rounds: int = 15, warmup: int = 3,
                        sync: Callable[[], None] | None = None, min_sample_ms: float = 20.0) -> dict[str, Timing]:
    """Time each zero-argument callable ``rounds`` times, interleaved, after ``warmup`` calls each.

    A sample of a fast callable repeats it until the sample lasts about ``min_sample_ms`` (the
    per-call time is the sample divided by the repeats), so sub-millisecond models are not
    dominated by clock resolution and single scheduler hiccups.

    Args:
        candidates: name → callable doing one unit of work (e.g. one forward pass).
        sync: called before reading the clock (``torch.cuda.synchronize`` on a GPU).
    """
    sync = sync or (lambda: None)
    names = list(candidates)
    repeats: dict[str, int] = {}
    for name in names:
        for _ in range(max(warmup, 1)):
            start = time.perf_counter()
            candidates[name]()
            sync()
            last_ms = (time.perf_counter() - start) * 1000.0
        repeats[name] = max(1, min(1000, math.ceil(min_sample_ms / max(last_ms, 1e-3))))
    times: dict[str, list[float]] = {name: [] for name in names}
    for r in range(rounds):
        order = names[r % len(names):] + names[:r % len(names)]
        for name in order:
            fn, k = candidates[name], repeats[name]
            start = time.perf_counter()
            for _ in range(k):
                fn()
            sync()
            times[name].append((time.perf_counter() - start) * 1000.0 / k)
    return {name: timing_of(v) for name, v in times.items()}


def timing_of(samples: list[float]) -> Timing:
    """The :class:`Timing` of per-round wall times in ms."""
    return Timing(statistics.median(samples), _quantile(samples, 0.1), _quantile(samples, 0.9), len(samples),
                  tuple(samples))


def mean_sd_text(values: list[float], digits: int = 2) -> str:
    """``1.01`` for one value; ``1.01 ± 0.01 (3 repeats: 1.00, 1.01, 1.02)`` (mean ± sample SD) for more."""
    mean = sum(values) / len(values)
    if len(values) == 1:
        return f"{mean:.{digits}f}"
    sd = statistics.stdev(values)
    listed = ", ".join(f"{v:.{digits}f}" for v in values)
    return f"{mean:.{digits}f} ± {sd:.{digits}f} ({len(values)} repeats: {listed})"


def pool_timings(runs: list[dict[str, Timing]]) -> dict[str, Timing]:
    """One :class:`Timing` per candidate over the rounds of several measurements (repeats)."""
    return {name: timing_of([ms for run in runs for ms in run[name].samples]) for name in runs[0]}


def load_average() -> str:
    values = _load_average()
    return "/".join(f"{v:.2f}" for v in values) if values else "n/a"


def machine_lines(threads: int | None = None, device: str = "cpu") -> list[str]:
    """Facts that make a timing comparable: CPU/GPU, cores, load, versions, threads."""
    import torch

    lines = [f"machine: {cpu_model()}, {os.cpu_count()} logical cores, load average (1/5/15 min) {load_average()}",
             f"python {platform.python_version()}, torch {torch.__version__}"
             + (f", torch threads {threads}" if threads else "")
             + f", OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', 'unset')}"]
    if device.startswith("cuda") and torch.cuda.is_available():
        lines.append(f"gpu: {torch.cuda.get_device_name(torch.device(device))}")
    return lines


def add_omp_wait_option(parser) -> None:
    """The ``--omp-wait`` option every latency benchmark takes (see :func:`apply_omp_wait`)."""
    parser.add_argument("--omp-wait", choices=("passive", "active", "default"), default="passive",
                        help="OpenMP wait policy (passive: robust on a shared, loaded CPU; see common.py)")


def apply_omp_wait(policy: str) -> None:
    """Set OpenMP's wait policy for this process; must run before torch is imported.

    ``passive``: idle OpenMP threads sleep instead of spinning. On a CPU shared with other busy
    processes, spinning threads of a 2-thread forward pass wait at every barrier for a peer that
    has been descheduled: measured here, 3-10 s instead of ~0.2 s per SRR-Net-n forward at 320
    with a load average of 10 on 2 cores. ``active``: spin (slightly faster on an idle machine).
    ``default``: leave the environment as it is.
    """
    if "torch" in sys.modules and policy != "default":
        raise RuntimeError("apply_omp_wait must run before torch is imported")
    if policy in ("passive", "active"):
        os.environ["OMP_WAIT_POLICY"] = policy.upper()


def set_threads(threads: int) -> None:
    """Use ``threads`` intra-op threads and one inter-op thread (batch 1 has no parallel branches)."""
    import torch

    torch.set_num_threads(threads)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set by an earlier parallel call in this process
        pass


def markdown_table(columns: list[str], rows: list[list]) -> str:
    """A GitHub markdown table (readable as plain text too)."""
    def cell(v):
        return f"{v:.2f}" if isinstance(v, float) else str(v)

    out = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    out += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(out)


def make_random_checkpoint(path: Path, task: str, imgsz: int | None = None, model_name: str | None = None,
                           variant: str | None = None) -> Path:
    """A harvest checkpoint (layout of harvest/engine/checkpoint.py) with freshly initialised weights.

    Latency does not depend on the weights' values, so benchmarks need no trained run.
    ``model_name`` replaces the task's default model (``srrnet_n``, ...), e.g. ``srrnet26_n``;
    ``variant`` SRR-Net's (default ``srr``).
    """
    import torch

    from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, save_checkpoint
    from harvest.engine.registry import build_model

    name, kwargs, names = {
        "srrnet": ("srrnet_n", {"num_classes": 2, "variant": "srr"}, ["strawberry", "hand"]),
        "grasp": ("grasp_mobilenet_v3_small", {"num_classes": 3}, ["ripe", "empty", "unripe"]),
        "slip": ("slip_lstm", {}, ["normal", "slipping", "slipped"]),
    }[task]
    name = model_name or name
    kwargs = {**kwargs, "variant": variant} if variant else kwargs
    torch.manual_seed(0)
    model = build_model(name, **kwargs)
    extra = {}
    if task == "slip":
        extra = {"mean": torch.zeros(7), "std": torch.ones(7), "window": 5, "horizon": 3, "label_rule": "max"}
    config = {"train": {"imgsz": int(imgsz)}} if imgsz else {}
    return save_checkpoint({"format": FORMAT, "format_version": FORMAT_VERSION, "task": task, "model": name,
                            "model_kwargs": kwargs, "names": names, "state_dict": model.state_dict(),
                            "ema": None, "epoch": 0, "config": config, "extra": extra}, path)
