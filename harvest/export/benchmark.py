"""``harvest benchmark``: which format and precision is fastest on *this* CPU, and what it costs (issue 24).

Robots' CPUs differ (AMX, AVX-512 VNNI, AVX2 only) and so does the answer: ONNX Runtime beat the
eager model on one 2-core Xeon and bf16 has no fast path on an AVX2-only EPYC. So the toolkit
measures it, as ultralytics' ``yolo benchmark`` does:

1. the checkpoint is exported (in a temporary folder, removed afterwards) to every format this
   machine runs — :data:`CANDIDATES`: eager fp32, eager bf16 (only on a CPU with bf16 units; skipped
   with the reason elsewhere), TorchScript, ``torch.export`` (.pt2), AOTInductor, ONNX Runtime fp32 and,
   with ``--data``, INT8 (calibrated on its train split), OpenVINO (where the extra is installed; fp32
   inference precision) and, with ``--data``, its NNCF INT8 — each export parity-checked as usual;
2. every candidate runs on the same fixed batch-1 input, **interleaved** (each round runs each once,
   so a change in machine load hits all alike), ``rounds`` times after ``warmup`` rounds; the table
   gives the median and the 10th percentile and the ratio to eager fp32 in the same run; the load
   average before and after is recorded;
3. with ``--data`` each candidate is scored on the val split (SRR-Net: box and mask mAP50-95 by the
   toolkit's evaluator; grasp: accuracy); the verdict is the fastest candidate whose score is within
   :data:`TOLERANCE` of eager fp32's (without ``--data``: the fastest, unscored);
4. the CPU's fp32 peak is measured with one large matrix product and, for SRR-Net, each candidate's
   distance from the compute floor (the model's FLOPs ÷ that peak) is printed.

These are one run's figures on this machine, not the product's speed: run it on an idle machine and
compare ratios only within one run.
"""

from __future__ import annotations

import importlib.util
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch

from harvest.errors import HarvestError

TOLERANCE = 0.01  # the verdict: fastest candidate within this of eager fp32's score
CANDIDATES = ("eager", "eager-bf16", "torchscript", "exported", "aoti", "onnx", "onnx-int8", "openvino",
              "openvino-int8")
ISA_FLAGS = ("avx2", "avx512f", "avx512_vnni", "avx_vnni", "avx512_bf16", "amx_tile", "amx_bf16", "amx_int8")
GEMM_SIDE = 2048


@dataclass
class Row:
    """One candidate's result. ``ms``: per-call times; ``score``: the metric on --data (None: not scored)."""

    name: str
    ms: list[float] = field(default_factory=list)
    score: dict | None = None
    note: str = ""

    @property
    def median(self) -> float | None:
        return float(np.median(self.ms)) if self.ms else None

    @property
    def p10(self) -> float | None:
        return float(np.percentile(self.ms, 10)) if self.ms else None


def cpu_line() -> str:
    """The CPU's name, logical cores and the ISA flags that decide the fastest path."""
    from harvest.engine.precision import _cpuinfo_flags
    from harvest.engine.provenance import cpu_model

    flags = _cpuinfo_flags()
    isa = ", ".join(f"{f} {'yes' if f in flags else 'no'}" for f in ISA_FLAGS)
    return f"cpu: {cpu_model()} ({os.cpu_count()} logical cores), torch threads {torch.get_num_threads()}; {isa}"


def gemm_peak_gflops(side: int = GEMM_SIDE, repeats: int = 5) -> float:
    """The CPU's fp32 matrix-product rate in GFLOP/s: the best of ``repeats`` ``side``² products."""
    a, b = torch.randn(side, side), torch.randn(side, side)
    torch.mm(a, b)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b)
        best = min(best, time.perf_counter() - start)
    return 2 * side ** 3 / best / 1e9


def interleaved(calls: dict[str, Callable[[], object]], rounds: int, warmup: int) -> dict[str, list[float]]:
    """Milliseconds per call of each of ``calls``, each round running every call once in turn."""
    for _ in range(warmup):
        for call in calls.values():
            call()
    times: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(rounds):
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            times[name].append((time.perf_counter() - start) * 1e3)
    return times


def verdict(rows: Sequence[Row], metric: str | None, tolerance: float = TOLERANCE) -> Row | None:
    """The fastest timed row whose ``metric`` is within ``tolerance`` of the eager fp32 row's (any
    timed row when ``metric`` is None or eager was not scored)."""
    timed = [r for r in rows if r.median is not None]
    base = next((r for r in rows if r.name == "eager"), None)
    if metric and base is not None and base.score and metric in base.score:
        floor = base.score[metric] - tolerance
        timed = [r for r in timed if r.score and r.score.get(metric) is not None and r.score[metric] >= floor]
    return min(timed, key=lambda r: r.median, default=None)


def _score(task: str, runner, data, imgsz: int, meta: dict, config: dict) -> dict:
    from harvest.export.quantize import evaluate_runner

    return evaluate_runner(task, runner, data, imgsz, meta, config)


class _Autocast:
    """A module run under bf16 autocast, outputs back in float32."""

    def __init__(self, module):
        self.module = module

    def eval(self):
        return self

    def __call__(self, x):
        from harvest.engine.precision import to_float

        with torch.autocast("cpu", dtype=torch.bfloat16):
            out = self.module(x)
        return to_float(out)


def run_benchmark(task: str, weights: str | Path, data: str | Path | None = None, imgsz: int | None = None,
                  formats: Sequence[str] | None = None, rounds: int = 20, warmup: int = 3,
                  log: Callable[[str], None] | None = None) -> dict:
    """Export, time and (with ``data``) score every candidate; see the module docstring.

    Returns:
        ``{"cpu", "task", "imgsz", "rows": [Row], "metric", "best": Row | None, "load_before",
        "load_after", "gemm_gflops", "model_gflops"}``.
    """
    from harvest.engine.precision import cpu_has_native_bf16
    from harvest.engine.provenance import load_average
    from harvest.export.export import export_model, prepare
    from harvest.export.formats import load_exported_file
    from harvest.export.wrappers import example_input
    from harvest.srrnet.families import family_of

    log = log or (lambda message: None)
    wanted = list(formats or CANDIDATES)
    unknown = [f for f in wanted if f not in CANDIDATES]
    if unknown:
        raise HarvestError(f"unknown --formats {', '.join(unknown)}; valid: {', '.join(CANDIDATES)}")
    if rounds < 1 or warmup < 0:
        raise HarvestError(f"--rounds {rounds} must be >= 1 and --warmup {warmup} >= 0")
    module, ckpt, imgsz, window = prepare(task, weights, imgsz)
    config = ckpt.get("config") or {}
    x = example_input(task, imgsz or 0, batch=1, window=window, seed=0)
    rows: dict[str, Row] = {name: Row(name) for name in wanted}
    runners: dict[str, Callable] = {}
    meta: dict = {}
    fam = family_of(module)  # None for the classifiers
    end_to_end = bool(fam is not None and fam.end_to_end)
    with tempfile.TemporaryDirectory(prefix="harvest-benchmark-") as tmp:
        for name in wanted:
            if name == "eager":
                runners[name] = module
            elif name == "eager-bf16":
                if not cpu_has_native_bf16():
                    rows[name].note = "skipped: this CPU has no bf16 units (avx512_bf16 / amx_bf16)"
                    continue
                runners[name] = _Autocast(module)
            elif name.startswith("openvino") and importlib.util.find_spec("openvino") is None:
                rows[name].note = "skipped: OpenVINO is not installed (pip install 'harvestflex[openvino]')"
                continue
            elif name == "openvino-int8" and importlib.util.find_spec("nncf") is None:
                rows[name].note = "skipped: NNCF is not installed (pip install 'harvestflex[openvino]')"
                continue
            elif name.endswith("-int8") and (data is None or task == "slip" or end_to_end):
                rows[name].note = ("skipped: needs --data (calibration)" if data is None
                                   else "skipped: no INT8 export for this model")
                continue
            else:
                int8 = name.endswith("-int8")
                fmt = name.removesuffix("-int8")
                log(f"benchmark: exporting {name}")
                try:
                    out = Path(tmp) / (f"model.{name}" + (".xml" if fmt == "openvino" else ""))
                    result = export_model(task, weights, fmt, out=out, imgsz=imgsz,
                                          int8=int8, data=data if int8 else None,
                                          calib=32)
                    loaded = load_exported_file(result.path, trust_code=True)  # written by this process
                except HarvestError as exc:
                    rows[name].note = f"skipped: {exc.message[:160]}"
                    continue
                meta = loaded.meta
                runners[name] = loaded
        if not meta:  # the metadata an exported file carries, for scoring the eager rows
            from harvest.export.metadata import build_metadata

            with torch.no_grad():
                outputs = module(x)
            outputs = outputs if isinstance(outputs, tuple) else (outputs,)
            meta = build_metadata(task, ckpt, weights, list(x.shape),
                                  {n: list(t.shape) for n, t in zip(module.output_names, outputs)}, end_to_end=end_to_end)
        load_before = load_average()
        log(f"benchmark: timing {len(runners)} candidates, {rounds} interleaved rounds")
        with torch.inference_mode():
            calls = {name: (lambda r=runner: r(x)) for name, runner in runners.items()}
            for name, ms in interleaved(calls, rounds, warmup).items():
                rows[name].ms = ms
        load_after = load_average()
        metric = None
        if data is not None and task != "slip" and not end_to_end:
            metric = "box_mAP50_95" if task == "srrnet" else "accuracy"
            for name, runner in runners.items():
                log(f"benchmark: scoring {name} on the val split of {data}")
                with torch.inference_mode():
                    rows[name].score = _score(task, runner, data, imgsz, meta, config)
        elif data is not None:
            for row in rows.values():
                row.note = row.note or ("not scored: " + ("slip data is a CSV of features" if task == "slip"
                                                          else "end-to-end (YOLO26) scoring of exports not supported"))
    gflops = gemm_peak_gflops()
    model_gflops = None
    if task == "srrnet":
        from harvest.srrnet.info import count_flops

        model_gflops = count_flops(module.model, imgsz)[0] / 1e9
    ordered = [rows[name] for name in wanted]
    return {"cpu": cpu_line(), "task": task, "imgsz": imgsz, "rows": ordered, "metric": metric,
            "best": verdict(ordered, metric), "load_before": load_before, "load_after": load_after,
            "gemm_gflops": gflops, "model_gflops": model_gflops}


def report_lines(report: dict) -> list[str]:
    """The table ``harvest benchmark`` prints, then the verdict."""
    rows, metric = report["rows"], report["metric"]
    base = next((r for r in rows if r.name == "eager" and r.median), None)
    floor_ms = (report["model_gflops"] / report["gemm_gflops"] * 1e3) if report["model_gflops"] else None
    header = ["candidate", "median ms", "p10 ms", "/ eager"]
    if floor_ms:
        header.append("/ floor")
    score_keys = []
    if metric:
        score_keys = ["box_mAP50_95", "mask_mAP50_95"] if report["task"] == "srrnet" else ["accuracy"]
        header += score_keys
    header.append("note")
    table = [header]
    for r in rows:
        line = [r.name, _f(r.median, 1), _f(r.p10, 1),
                _f(r.median / base.median, 2) if (base and r.median) else "n/a"]
        if floor_ms:
            line.append(_f(r.median / floor_ms, 1) if r.median else "n/a")
        line += [_f((r.score or {}).get(k), 4) for k in score_keys]
        line.append(r.note)
        table.append(line)
    widths = [max(len(str(row[i])) for row in table) for i in range(len(header))]
    lines = [report["cpu"]]
    lines += ["  ".join(str(c).ljust(w) for c, w in zip(row, widths)).rstrip() for row in table]
    load = lambda v: "/".join(f"{x:.2f}" for x in v) if v else "n/a"  # noqa: E731
    lines.append(f"load average before {load(report['load_before'])}, after {load(report['load_after'])} "
                 "(figures under load are not the machine's speed)")
    lines.append(f"fp32 matmul peak {report['gemm_gflops']:.0f} GFLOP/s ({GEMM_SIDE}² product)"
                 + (f"; model {report['model_gflops']:.2f} GFLOPs at {report['imgsz']} px → compute floor "
                    f"{floor_ms:.1f} ms" if floor_ms else ""))
    best = report["best"]
    if best is None:
        lines.append("fastest: none timed")
    elif metric:
        lines.append(f"fastest within {TOLERANCE} {metric} of eager fp32: {best.name} ({best.median:.1f} ms)")
    else:
        lines.append(f"fastest (not scored; pass --data to check accuracy): {best.name} ({best.median:.1f} ms)")
    return lines


def _f(value, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"
