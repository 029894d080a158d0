"""Latency of the exported files against the eager model they came from (the named baseline).

    python benchmarks/export_latency.py --threads 2 --imgsz 640

For each model (SRR-Net n srr at ``--imgsz``, the grasp MobileNetV3-Small at ``--grasp-imgsz``, the
slip LSTM on one 5-frame window), batch 1: a checkpoint with fresh weights is written, exported
with ``harvest.export`` to TorchScript and ONNX, and three candidates are timed interleaved on the
same input:

- eager: the module that was exported (SRR-Net fused, with its box decoding), ``torch.inference_mode``;
- TorchScript: the exported file loaded with ``torch.jit.load``;
- ONNX Runtime: the exported file in an ``InferenceSession`` (CPU, ``--threads`` intra-op threads).

Prints median ms per candidate and the ratio to eager (below 1 = faster than eager).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (add_omp_wait_option, apply_omp_wait, machine_lines, make_random_checkpoint, markdown_table,  # noqa: E402
                    measure_interleaved, set_threads)


def candidates_for(task: str, imgsz: int | None, folder: Path, threads: int, formats: list[str],
                   spinning: bool) -> dict:
    """name → zero-argument callable for one task (eager + each exported format)."""
    from harvest.export.export import export_model, load_onnx, load_torchscript, prepare
    from harvest.export.wrappers import example_input

    ckpt = make_random_checkpoint(folder / f"{task}.pt", task, imgsz)
    module = prepare(task, ckpt, imgsz)[0]
    x = example_input(task, imgsz or 0, batch=1, seed=0)
    out = {"eager": lambda: module(x)}
    if "torchscript" in formats:
        ts = load_torchscript(export_model(task, ckpt, "torchscript").path)[0]
        out["torchscript"] = lambda: ts(x)
    if "onnx" in formats:
        session = load_onnx(export_model(task, ckpt, "onnx").path, threads=threads, allow_spinning=spinning)[0]
        feed = {session.get_inputs()[0].name: x.numpy()}
        out["onnxruntime"] = lambda: session.run(None, feed)
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2, help="torch and ONNX Runtime intra-op threads")
    parser.add_argument("--imgsz", type=int, default=640, help="SRR-Net input side")
    parser.add_argument("--grasp-imgsz", type=int, default=224, help="grasp classifier input side")
    parser.add_argument("--rounds", type=int, default=15, help="timed rounds per candidate (median reported)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed calls per candidate first")
    parser.add_argument("--models", default="srrnet,grasp,slip", help="comma-separated subset")
    parser.add_argument("--quick", action="store_true", help="SRR-Net at 320, grasp at 128, 5 rounds")
    add_omp_wait_option(parser)
    args = parser.parse_args(argv)
    if args.quick:
        args.imgsz, args.grasp_imgsz, args.rounds, args.warmup = 320, 128, 5, 2

    apply_omp_wait(args.omp_wait)  # before torch is imported
    import torch

    set_threads(args.threads)
    formats = ["torchscript"]
    try:
        import onnxruntime  # noqa: F401

        formats.append("onnx")
    except ImportError:
        print("(onnxruntime not installed: pip install 'harvestflex[export]' for the ONNX column)")
    sizes = {"srrnet": args.imgsz, "grasp": args.grasp_imgsz, "slip": None}
    labels = {"srrnet": f"srrnet-n srr {args.imgsz}", "grasp": f"grasp mobilenet_v3_small {args.grasp_imgsz}",
              "slip": "slip lstm 5x7"}
    print("# Exported models vs eager (batch 1, CPU)\n")
    for line in machine_lines(args.threads):
        print(line + "  ")
    print(f"\nmedian of {args.rounds} interleaved rounds; ratio = candidate / eager\n")
    rows = []
    with tempfile.TemporaryDirectory() as tmp, torch.inference_mode():
        for task in [m.strip() for m in args.models.split(",") if m.strip()]:
            with torch.inference_mode(False):  # exporting traces outside inference mode
                fns = candidates_for(task, sizes[task], Path(tmp), args.threads, formats,
                                     spinning=args.omp_wait != "passive")
            timings = measure_interleaved(fns, rounds=args.rounds, warmup=args.warmup)
            base = timings["eager"].median_ms
            for name, timing in timings.items():
                rows.append([labels[task], name, f"{timing.median_ms:.2f}", timing.spread(),
                             f"{timing.median_ms / base:.2f}"])
    print(markdown_table(["model", "runtime", "median ms", "p10-p90 ms", "ratio vs eager"], rows))
    print(f"\nload average after the run: {machine_lines()[0].split('load average (1/5/15 min) ')[1]}")


if __name__ == "__main__":
    main()
