"""bf16 on the CPU: accuracy of a trained SRR-Net in bf16 vs fp32, and the latency ratio (issue 16).

    python benchmarks/bf16_cpu.py --weights runs/srrnet/exp/weights/best.pt --data DATA \\
        --latency-imgsz 640 --threads 2 --results docs/results

1. Accuracy: the checkpoint, fused as ``harvest predict`` runs it, scored on the ``--split`` by the
   toolkit's evaluator (:func:`harvest.srrnet.val.validate`, conf 0.001, the run's NMS settings)
   twice: fp32, and bf16 autocast (``--dtype bf16``: convolutions and matrix products in bf16,
   post-processing in fp32). Prints box / mask mAP50-95 and ripeness MAE of both and the drops,
   against the targets (drop ≤ 0.01 mAP, ≤ 0.005 MAE).
2. Latency: the same fused model, batch 1 at ``--latency-imgsz``, fp32 vs bf16 interleaved
   (``benchmarks/latency.py``'s :func:`bf16_timings`); ``ratio bf16 / fp32: X.XX`` (target ≤ 0.6).

The CPU's bf16 flags (/proc/cpuinfo ``avx512_bf16``, ``amx_bf16``, ``amx_tile``) and torch's view
(CPU capability, oneDNN bf16) are printed first; without native bf16 the script says so and
measures nothing in bf16 (the toolkit falls back to fp32 there). The training budget of the
checkpoint (epochs, imgsz, batch, seed, images) is read from it and printed with the figures.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import add_omp_wait_option, apply_omp_wait, load_average, machine_lines, markdown_table, set_threads  # noqa: E402

MAP_TARGET, MAE_TARGET, RATIO_TARGET = 0.01, 0.005, 0.6


def _minus(a: float | None, b: float | None) -> float | None:
    """a − b, or None when either is undefined (e.g. no ripeness MAE without matched fruit)."""
    return None if a is None or b is None else a - b


def accuracy_met(acc: dict, drops: dict) -> bool:
    """Both mAP50-95 drops within :data:`MAP_TARGET` and the ripeness MAE's rise within
    :data:`MAE_TARGET` — the MAE only where the model has one (variant ``seg`` has no ripeness
    branch: both precisions report None, and there is nothing to hold to that target)."""
    no_ripeness = acc["fp32"]["ripeness_MAE"] is None and acc["bf16"]["ripeness_MAE"] is None
    maps = [drops["box_mAP50_95"], drops["mask_mAP50_95"]]
    if None in maps or any(d > MAP_TARGET for d in maps):
        return False
    return no_ripeness or (drops["ripeness_MAE"] is not None and drops["ripeness_MAE"] <= MAE_TARGET)


def _cell(value: float | None, sign: bool = False) -> str:
    return "n/a" if value is None else (f"{value:+.4f}" if sign else f"{value:.4f}")


def budget_line(ckpt: dict, dataset_sizes: dict[str, int]) -> str:
    """What the checkpoint was trained with (from its stored config) and on how many images."""
    train = (ckpt.get("config") or {}).get("train") or {}
    keys = [f"{k} {train[k]}" for k in ("epochs", "imgsz", "batch", "seed") if k in train]
    sizes = ", ".join(f"{n} {split}" for split, n in dataset_sizes.items())
    return (f"checkpoint: {ckpt.get('model')} {ckpt.get('model_kwargs', {}).get('variant', '')}, epoch "
            f"{ckpt.get('epoch')} of a run with {', '.join(keys)}; data: {sizes} images")


def accuracy(weights: Path, data: Path, split: str, imgsz: int | None, batch: int) -> tuple[dict, dict, str]:
    """({"fp32": metrics, "bf16": metrics}, the run's train config, budget line); metrics are
    box/mask mAP50-95, box/mask mAP50 and ripeness MAE over all classes."""
    import torch

    from harvest.datasets.seg_dataset import YoloSegDataset
    from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
    from harvest.engine.precision import resolve_precision
    from harvest.srrnet.val import validate

    ckpt = load_checkpoint(weights, expect={"task": "srrnet"})
    cfg = ckpt.get("config") or {}
    vcfg, post = cfg.get("val", {}), cfg.get("postprocess", {})
    size = int(imgsz or cfg.get("train", {}).get("imgsz", 640))
    dataset = YoloSegDataset(data, split, size, augment=False)
    sizes = {split: len(dataset)}
    try:
        sizes = {"train": len(YoloSegDataset(data, "train", size, augment=False)), **sizes}
    except Exception:  # a dataset without a train split still scores
        pass
    model = build_from_checkpoint(ckpt, weights).fuse()
    out = {}
    for name in ("fp32", "bf16"):
        results = validate(model, dataset, torch.device("cpu"), conf=float(vcfg.get("conf", 0.001)),
                           iou=float(vcfg.get("iou", 0.7)), max_det=int(vcfg.get("max_det", 300)),
                           multi_label=bool(vcfg.get("multi_label", True)), batch=batch,
                           ripe_threshold=float(post.get("ripe_threshold", 0.8)),
                           precision=resolve_precision(name, device="cpu", warn=False))
        every = results["all"]
        out[name] = {"box_mAP50_95": every["box"]["mAP50_95"], "mask_mAP50_95": every["mask"]["mAP50_95"],
                     "box_mAP50": every["box"]["mAP50"], "mask_mAP50": every["mask"]["mAP50"],
                     "ripeness_MAE": every["ripeness_MAE"], "seconds": every["seconds"]}
    return out, {"imgsz": size, "split": split, "images": len(dataset)}, budget_line(ckpt, sizes)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", required=True, help="trained SRR-Net checkpoint (best.pt)")
    parser.add_argument("--data", required=True, help="dataset YAML or folder (synthetic FaultData)")
    parser.add_argument("--split", default="val")
    parser.add_argument("--imgsz", type=int, default=None, help="evaluation input side (default: the run's)")
    parser.add_argument("--batch", type=int, default=8, help="evaluation images per forward pass")
    parser.add_argument("--latency-imgsz", type=int, default=640, help="input side of the latency ratio")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--results", default=None, help="folder for bf16_cpu.json/.md (e.g. docs/results)")
    parser.add_argument("--note", default=None, help="printed with the budget, e.g. the training wall time")
    add_omp_wait_option(parser)
    args = parser.parse_args(argv)

    apply_omp_wait(args.omp_wait)  # before torch is imported
    import torch

    from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
    from harvest.engine.precision import bf16_flags_line, cpu_bf16_support
    from export_latency import CpuClock
    from latency import bf16_timings

    set_threads(args.threads)
    report = cpu_bf16_support()
    lines = ["# bf16 vs fp32 on the CPU (SRR-Net, autocast)", "", *machine_lines(args.threads),
             bf16_flags_line(report)]
    print("\n".join(lines))
    markdown_from = len(lines) - 1  # the flags line on: the machine line comes from write_result
    data = {"cpu_bf16": report, "settings": vars(args)}
    if not report["native_bf16"]:
        lines.append("\nno bf16 measurement: this CPU has no bf16 arithmetic; harvest runs --half / --dtype bf16 "
                     "in fp32 here (with a warning)")
        print(lines[-1])
    else:
        load_before = load_average()
        acc, where, budget = accuracy(Path(args.weights), Path(args.data), args.split, args.imgsz, args.batch)
        drops = {"box_mAP50_95": _minus(acc["fp32"]["box_mAP50_95"], acc["bf16"]["box_mAP50_95"]),
                 "mask_mAP50_95": _minus(acc["fp32"]["mask_mAP50_95"], acc["bf16"]["mask_mAP50_95"]),
                 "ripeness_MAE": _minus(acc["bf16"]["ripeness_MAE"], acc["fp32"]["ripeness_MAE"])}
        keys = ("box_mAP50", "box_mAP50_95", "mask_mAP50", "mask_mAP50_95", "ripeness_MAE")
        rows = [[name, *(_cell(m[k]) for k in keys)] for name, m in acc.items()]
        rows.append(["drop (fp32 − bf16; MAE: bf16 − fp32)", "", _cell(drops["box_mAP50_95"], True), "",
                     _cell(drops["mask_mAP50_95"], True), _cell(drops["ripeness_MAE"], True)])
        acc_table = markdown_table(["precision", "box mAP50", "box mAP50-95", "mask mAP50", "mask mAP50-95",
                                    "ripeness MAE"], rows)
        met_acc = accuracy_met(acc, drops)
        ckpt = load_checkpoint(args.weights, expect={"task": "srrnet"})
        model = build_from_checkpoint(ckpt, args.weights).fuse()
        x = torch.rand(1, 3, args.latency_imgsz, args.latency_imgsz, generator=torch.Generator().manual_seed(0))
        clock = CpuClock()
        timings = bf16_timings({"srrnet": model}, x, args.rounds, args.warmup, wrap=clock.wrap)
        fp32, bf16 = timings["srrnet fp32"], timings["srrnet bf16"]
        ratio = bf16.median_ms / fp32.median_ms
        cpu = {kind: clock.mean_ms(f"srrnet {kind}") for kind in ("fp32", "bf16")}
        lat_table = markdown_table(["precision", "median ms", "p10-p90 ms", "CPU ms/call (all threads)"],
                                   [["fp32", f"{fp32.median_ms:.1f}", fp32.spread(), f"{cpu['fp32']:.1f}"],
                                    ["bf16", f"{bf16.median_ms:.1f}", bf16.spread(), f"{cpu['bf16']:.1f}"]])
        load_after = load_average()
        section = [
            "", budget + (f" ({args.note})" if args.note else ""),
            f"accuracy on {where['split']} ({where['images']} images, imgsz {where['imgsz']}), the fused model "
            "as predict runs it (inputs: checkpoint, data; computed: every metric):", "", acc_table, "",
            f"targets: drop <= {MAP_TARGET} box/mask mAP50-95, <= {MAE_TARGET} ripeness MAE: "
            f"{'met' if met_acc else 'NOT met'}", "",
            f"latency, batch 1, {args.latency_imgsz} px, {args.threads} threads, median of {args.rounds} "
            f"interleaved rounds (load average {load_before} before, {load_after} after):", "", lat_table, "",
            f"ratio of 10th percentiles bf16 / fp32: {bf16.p10_ms / fp32.p10_ms:.2f}; ratio of CPU time: "
            f"{cpu['bf16'] / cpu['fp32']:.2f} (less distorted by other processes)",
            f"ratio bf16 / fp32: {ratio:.2f} (target <= {RATIO_TARGET}: {'met' if ratio <= RATIO_TARGET else 'NOT met'})"]
        print("\n".join(section))
        lines += section
        data.update({"accuracy": acc, "drops": drops, "evaluation": where, "budget": budget,
                     "accuracy_target_met": met_acc,
                     "latency_ms": {"fp32": fp32.median_ms, "bf16": bf16.median_ms,
                                    "fp32_p10_p90": [fp32.p10_ms, fp32.p90_ms],
                                    "bf16_p10_p90": [bf16.p10_ms, bf16.p90_ms], "cpu_ms_per_call": cpu},
                     "ratio_p10_bf16_fp32": bf16.p10_ms / fp32.p10_ms,
                     "ratio_cpu_bf16_fp32": cpu["bf16"] / cpu["fp32"],
                     "ratio_bf16_fp32": ratio, "ratio_target_met": ratio <= RATIO_TARGET,
                     "load_average_before": load_before, "load_average_after": load_after})
    if args.results:
        from common import write_result

        for path in write_result(args.results, "bf16_cpu", data, "\n".join(lines[markdown_from:]),
                                 threads=args.threads):
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
