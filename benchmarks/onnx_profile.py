"""Where ONNX Runtime spends its time in SRR-Net's ONNX graph, by operator type, beside the baselines.

    python benchmarks/onnx_profile.py --imgsz 640 --threads 2 --ultralytics-python /path/to/venv/bin/python

SRR-Net-n (srr, 2 classes, random weights) is exported with ``harvest.export`` through both ONNX
exporters (dynamo, the command's default, and legacy); where ultralytics can be run (this
interpreter or ``--ultralytics-python``), yolo11n-seg and yolo26n-seg are exported by ultralytics
(as in ``benchmarks/export_latency.py``). Each file runs ``--runs`` times in a session with ONNX
Runtime's profiler on (``SessionOptions.enable_profiling``) and the session options of
``export_latency.ort_session``; the kernel times of the profiled runs are summed per operator type
(after ONNX Runtime's graph optimisations: fused ``Conv`` kernels in its NCHWc layout,
``ReorderInput``/``ReorderOutput`` layout conversions, ``QuickGelu`` = SiLU) and per node.
Shares are of the summed kernel time; on a loaded CPU the milliseconds inflate, the shares less.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (add_omp_wait_option, apply_omp_wait, load_average, machine_lines, make_random_checkpoint,  # noqa: E402
                    markdown_table, write_result)


def profile(path: Path, threads: int, spinning: bool, runs: int, warmup: int, prefix: Path) -> dict:
    """{"ops": {op type: ms per run}, "nodes": {node: ms per run}, "calls": {op type: nodes}}."""
    import numpy as np
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = int(threads), 1
    options.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    options.enable_profiling, options.profile_file_prefix = True, str(prefix)
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    meta = session.get_inputs()[0]
    feed = {meta.name: np.random.default_rng(0).random([d if isinstance(d, int) else 1 for d in meta.shape],
                                                        dtype=np.float32)}
    for _ in range(warmup + runs):
        session.run(None, feed)
    events = json.loads(Path(session.end_profiling()).read_text())
    ops, nodes, calls = collections.Counter(), collections.Counter(), collections.Counter()
    total_runs = warmup + runs  # the profiler records every run: average over all of them
    for event in events:
        if event.get("cat") == "Node" and event["name"].endswith("_kernel_time"):
            op = event["args"]["op_name"]
            ops[op] += event["dur"] / 1000.0 / total_runs
            nodes[event["name"][:-len("_kernel_time")]] += event["dur"] / 1000.0 / total_runs
            calls[op] += 1
    return {"ops": dict(ops), "nodes": dict(nodes), "calls": {k: v // total_runs for k, v in calls.items()}}


def share_table(result: dict, top: int) -> str:
    total = sum(result["ops"].values())
    rows = [[op, f"{ms:.2f}", f"{100 * ms / total:.1f}", result["calls"][op]]
            for op, ms in sorted(result["ops"].items(), key=lambda kv: -kv[1])[:top]]
    rows.append(["all", f"{total:.2f}", "100.0", sum(result["calls"].values())])
    return markdown_table(["operator", "ms per run", "share %", "nodes"], rows)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--imgsz", type=int, default=640)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--runs", type=int, default=10, help="profiled runs per model (after --warmup)")
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--top", type=int, default=12, help="operator types listed per model")
    parser.add_argument("--ultralytics-python", default=None, help="Python of a venv with ultralytics")
    parser.add_argument("--results", default=None, help="folder for onnx_profile.json/.md (e.g. docs/results)")
    add_omp_wait_option(parser)
    args = parser.parse_args(argv)
    apply_omp_wait(args.omp_wait)

    from export_latency import baseline_exports_in, ultralytics_onnx_exports

    from harvest.export.export import export_model

    spinning = args.omp_wait != "passive"
    lines = ["# ONNX Runtime profile by operator type", "", *machine_lines(args.threads)]
    print("\n".join(lines))
    load_before = load_average()
    results, notes = {}, []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        ckpt = make_random_checkpoint(folder / "srrnet.pt", "srrnet", args.imgsz)
        files = {f"srrnet-n ({exporter} exporter)": export_model("srrnet", ckpt, "onnx", out=folder / f"{exporter}.onnx",
                                                                 onnx_exporter=exporter).path
                 for exporter in ("dynamo", "legacy")}
        paths, note = (baseline_exports_in(args.ultralytics_python, folder, args.imgsz) if args.ultralytics_python
                       else ultralytics_onnx_exports(folder, args.imgsz))
        files.update({f"{name} (ultralytics exporter)": path for name, path in paths.items()})
        if note:
            notes.append(note)
        for i, (name, path) in enumerate(files.items()):
            results[name] = profile(path, args.threads, spinning, args.runs, args.warmup, folder / f"p{i}")
    sections = [f"Inputs: {args.imgsz} px, batch 1, {args.threads} threads, {args.runs} profiled runs after "
                f"{args.warmup} warm-up, random weights; load average {load_before} before, {load_average()} "
                "after. Computed: per operator type, the mean kernel time per run (ONNX Runtime's profiler, "
                "after its graph optimisations) and its share of the sum.", *[f"({n})" for n in notes]]
    for name, result in results.items():
        slowest = sorted(result["nodes"].items(), key=lambda kv: -kv[1])[:5]
        sections += ["", f"## {name}", "", share_table(result, args.top), "",
                     "slowest nodes: " + ", ".join(f"`{n}` {ms:.2f} ms" for n, ms in slowest)]
    print("\n".join(sections))
    if args.results:
        data = {name: {"ops_ms": r["ops"], "nodes_per_op": r["calls"],
                       "slowest_nodes_ms": dict(sorted(r["nodes"].items(), key=lambda kv: -kv[1])[:20])}
                for name, r in results.items()}
        for path in write_result(args.results, "onnx_profile", {"models": data, "notes": notes,
                                                                "settings": vars(args)},
                                 "\n".join(sections), threads=args.threads):
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
