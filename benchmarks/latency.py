"""SRR-Net inference latency, with YOLO11n-seg as the named baseline in the same process and input.

    python benchmarks/latency.py --imgsz 640 --threads 2
    # with the Python of a venv with ultralytics installed, the YOLO baseline is timed too

1. Forward latency, batch 1, eval mode, Conv-BN fused, ``torch.inference_mode``: SRR-Net n and s
   (variant srr, 2 classes) at each of ``--sizes`` (and ``--imgsz``), and — where ultralytics is
   importable — YOLO11n-seg built from its YAML with no weights (``nc=2`` like SRR-Net; the YAML's
   80-class model is listed too). All candidates of one size are timed interleaved on the same
   input tensor. The last line is ``ratio srrnet-n / yolo11n-seg: X.XX`` at ``--imgsz``.
   Note: ultralytics' eval forward also decodes boxes (DFL + anchors) and concatenates the
   outputs; SRR-Net's forward returns raw per-level tensors and decodes in post-processing, so a
   "srrnet-n + decode" row (the exported graph) is listed as well.
   SRR-Net's ``fuse()`` also computes the prototype upsampling in its exact sub-pixel form and
   runs in the channels_last memory format (the input is converted inside the forward). So that
   the layout's share of the gain is visible, two more rows: "srrnet-n NCHW" (SRR-Net's rewrites
   without channels_last) and "yolo11n-seg channels_last" (the baseline converted to
   channels_last, its input converted inside the timed call), with the like-for-like ratio
   printed before the last line.
2. End-to-end predict latency per image (SRR-Net n): letterbox of a ``--frame`` uint8 image, the
   model, and post-processing (decode, confidence filter, class-aware NMS, masks at the original
   resolution, ripeness). Without ``--weights`` the network is untrained, so the confidence
   threshold is set per frame such that ``--candidates`` anchors enter NMS (a realistic load;
   an untrained net at conf 0.25 would yield no detection and skip the mask work).

The toolkit never imports ultralytics; this script does, optionally. Figures are medians over
interleaved rounds; the machine's load average is printed with them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (add_omp_wait_option, apply_omp_wait, machine_lines, markdown_table, measure_interleaved,  # noqa: E402
                    set_threads)

BASELINE = "yolo11n-seg"
CL_BASELINE = f"{BASELINE} channels_last"


def params(model) -> int:
    return sum(p.numel() for p in model.parameters())


def build_srrnet(scale: str, device: str, half: bool, variant: str = "srr"):
    """(fused eval SRR-Net, parameters before fusion)."""
    from harvest.engine.registry import build_model

    model = build_model(f"srrnet_{scale}", num_classes=2, variant=variant)
    count = params(model)
    model = model.fuse().eval().to(device)
    return (model.half() if half else model), count


def build_yolo(nc: int | None, device: str, half: bool):
    """(YOLO11n-seg from its YAML, random init, fused, eval; parameters before fusion), or None
    when ultralytics is missing."""
    try:
        from ultralytics.nn.tasks import SegmentationModel
    except ImportError:
        return None
    model = SegmentationModel("yolo11n-seg.yaml", nc=nc, verbose=False)
    count = params(model)
    model = model.fuse(verbose=False).eval().to(device)
    return (model.half() if half else model), count


def forward_table(args, device: str, sync) -> tuple[list[list], dict]:
    """Rows of the forward-latency table and {(name, size): Timing}."""
    import torch

    from harvest.export.wrappers import SRRNetExport

    dtype = torch.float16 if args.half else torch.float32
    built = {f"srrnet-{s}": build_srrnet(s, device, args.half) for s in args.models}
    if "n" in args.models:  # the same network without the ripeness branch: what that branch costs
        built["srrnet-n seg"] = build_srrnet("n", device, args.half, variant="seg")
    yolo2, yolo80 = build_yolo(2, device, args.half), build_yolo(None, device, args.half)
    if "n" in args.models:  # SRR-Net's inference rewrites without its channels_last layout
        nchw, count = build_srrnet("n", device, args.half)
        nchw.channels_last = False
        built["srrnet-n NCHW"] = (nchw.to(memory_format=torch.contiguous_format), count)
    if yolo2 is not None:
        built[BASELINE] = yolo2
        built[f"{BASELINE} (nc 80)"] = yolo80
        # the baseline in the layout SRR-Net's fuse() runs in: like-for-like on memory format
        cl = build_yolo(2, device, args.half)
        built[CL_BASELINE] = (cl[0].to(memory_format=torch.channels_last), cl[1])
    models = {name: model for name, (model, _) in built.items()}
    counts = {name: count for name, (_, count) in built.items()}
    rows, timings = [], {}
    for size in args.sizes:
        x = torch.rand(1, 3, size, size, generator=torch.Generator().manual_seed(0)).to(device, dtype)
        candidates = {}
        for name, model in models.items():
            candidates[name] = (lambda m=model: m(x))
        if CL_BASELINE in models:  # converts its input inside the timed call, as SRR-Net's forward does
            candidates[CL_BASELINE] = lambda m=models[CL_BASELINE]: m(x.contiguous(memory_format=torch.channels_last))
        if "n" in args.models:
            decoded = SRRNetExport(models["srrnet-n"], size).to(device)
            candidates["srrnet-n + decode"] = lambda m=decoded: m(x)
        if args.torchscript:
            import warnings

            with torch.inference_mode(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # torch.jit deprecation notices
                traced = torch.jit.freeze(torch.jit.trace(models["srrnet-n"], x, strict=False, check_trace=False))
            candidates["srrnet-n torchscript"] = lambda m=traced: m(x)
        with torch.inference_mode():
            result = measure_interleaved(candidates, rounds=args.rounds, warmup=args.warmup, sync=sync)
        base = result.get(BASELINE)
        for name, timing in result.items():
            timings[(name, size)] = timing
            n_params = f"{counts.get(name, counts.get(name.split(' ')[0], 0)):,}"  # before fusion
            ratio = f"{timing.median_ms / base.median_ms:.2f}" if base else "n/a"
            rows.append([name, size, n_params, f"{timing.median_ms:.1f}", timing.spread(), f"{timing.fps:.1f}", ratio])
    return rows, timings


def end_to_end(args, device: str, sync) -> list[list]:
    """Per-image predict latency of SRR-Net n, split into its stages."""
    import statistics
    import time

    import numpy as np
    import torch

    from harvest.srrnet.postprocess import postprocess
    from harvest.srrnet.predict import Predictor

    if args.weights:
        from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint

        ckpt = load_checkpoint(args.weights, expect={"task": "srrnet"})
        model = build_from_checkpoint(ckpt, args.weights).fuse().to(device)
        conf = float(((ckpt.get("config") or {}).get("postprocess") or {}).get("conf", 0.25))
        names = list(ckpt.get("names") or [])
    else:
        model, conf, names = build_srrnet("n", device, False)[0], None, ["strawberry", "hand"]
    # the predict command's own letterbox and settings; its __call__ is split here to time the stages
    predictor = Predictor(model, names, args.imgsz, conf=0.25 if conf is None else conf, max_det=args.max_det,
                          device=torch.device(device))
    w, h = args.frame
    frame = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
    stages = {"letterbox + to tensor (Predictor.prepare)": [], "model": [], "postprocess (NMS, masks)": [], "total": []}
    detections, jitter = [], None
    with torch.inference_mode():
        for i in range(args.warmup + args.rounds):
            t0 = time.perf_counter()
            x, box = predictor.prepare(frame)
            x = x.to(device)
            sync()
            t1 = time.perf_counter()
            raw = model(x)
            sync()
            t2 = time.perf_counter()
            frame_conf = conf
            if frame_conf is None:  # untrained: admit the top --candidates anchors (see module docstring)
                # a fresh head scores every anchor of a level alike (its bias prior); a fixed spread
                # of logits stands in for a trained net's, so the top-k cut is well defined
                if jitter is None:
                    jitter = torch.randn(raw["cls_logits"].shape, generator=torch.Generator().manual_seed(0))
                raw["cls_logits"] = raw["cls_logits"] + jitter.to(raw["cls_logits"])
                scores = raw["cls_logits"].amax(-1).flatten().float().sigmoid()
                frame_conf = float(scores.topk(min(args.candidates + 1, scores.numel())).values[-1])
            dets = postprocess(raw, (args.imgsz, args.imgsz), [box], conf=frame_conf, iou=predictor.iou,
                               max_det=predictor.max_det, ripe_threshold=predictor.ripe_threshold,
                               no_ripeness_classes=predictor.no_ripeness)
            sync()
            t3 = time.perf_counter()
            if i >= args.warmup:
                for key, seconds in zip(stages, (t1 - t0, t2 - t1, t3 - t2, t3 - t0)):
                    stages[key].append(seconds * 1000.0)
                detections.append(len(dets[0]))
    rows = [[name, f"{statistics.median(v):.1f}", f"{min(v):.1f}-{max(v):.1f}"] for name, v in stages.items()]
    rows.append(["detections per image (median)", f"{statistics.median(detections):.0f}", ""])
    return rows


def parse_frame(text: str) -> tuple[int, int]:
    w, _, h = text.lower().partition("x")
    return int(w), int(h)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--imgsz", type=int, default=640, help="input side of the ratio line and end-to-end")
    parser.add_argument("--sizes", default="320,640", help="comma-separated input sides of the forward table")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--models", default="n,s", help="SRR-Net scales to time")
    parser.add_argument("--rounds", type=int, default=15, help="timed rounds per candidate (median reported)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed calls per candidate first")
    parser.add_argument("--device", default="cpu", help="cpu | cuda | cuda:N")
    parser.add_argument("--half", action="store_true", help="fp16 weights and input (GPU)")
    parser.add_argument("--torchscript", action="store_true", help="also time traced+frozen SRR-Net n")
    parser.add_argument("--frame", type=parse_frame, default=(640, 480), help="end-to-end frame WxH (camera)")
    parser.add_argument("--weights", default=None, help="trained SRR-Net checkpoint for end-to-end")
    parser.add_argument("--candidates", type=int, default=100, help="untrained end-to-end: anchors entering NMS")
    parser.add_argument("--max-det", type=int, default=30, help="end-to-end: detections kept per image")
    parser.add_argument("--no-e2e", action="store_true", help="skip the end-to-end measurement")
    parser.add_argument("--quick", action="store_true", help="320 only, 5 rounds (smoke run)")
    add_omp_wait_option(parser)
    args = parser.parse_args(argv)
    args.sizes = sorted({int(s) for s in args.sizes.split(",") if s} | {args.imgsz})
    args.models = [m.strip() for m in args.models.split(",") if m.strip()]
    if args.quick:
        args.imgsz, args.sizes, args.rounds, args.warmup = 320, [320], 5, 1

    apply_omp_wait(args.omp_wait)  # before torch is imported
    import torch

    set_threads(args.threads)
    device = args.device
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    print("# SRR-Net latency (batch 1, eval, Conv-BN fused)\n")
    for line in machine_lines(args.threads, device):
        print(line + "  ")
    print(f"\nforward pass, median of {args.rounds} interleaved rounds; ratio = model / {BASELINE} (nc 2) "
          f"at the same size{' (fp16)' if args.half else ''}\n")
    rows, timings = forward_table(args, device, sync)
    columns = ["model", "imgsz", "params (unfused)", "median ms", "p10-p90 ms", "FPS", f"ratio vs {BASELINE}"]
    print(markdown_table(columns, rows))
    if not args.no_e2e:
        print(f"\nend-to-end predict, SRR-Net n, {args.frame[0]}x{args.frame[1]} frame -> {args.imgsz} input"
              + ("" if args.weights else f" (untrained: top {args.candidates} anchors enter NMS, "
                                         f"max_det {args.max_det})") + "\n")
        print(markdown_table(["stage", "median ms", "min-max ms"], end_to_end(args, device, sync)))
    print(f"\nload average after the run: {machine_lines()[0].split('load average (1/5/15 min) ')[1]}")
    if (BASELINE, args.imgsz) in timings and ("srrnet-n", args.imgsz) in timings:
        ours, base = timings[("srrnet-n", args.imgsz)], timings[(BASELINE, args.imgsz)]
        # other processes only ever add time, so the fast tail is the least load-sensitive estimate
        print(f"ratio of 10th percentiles srrnet-n / {BASELINE} (less sensitive to load): "
              f"{ours.p10_ms / base.p10_ms:.2f}")
        if (CL_BASELINE, args.imgsz) in timings:
            cl = timings[(CL_BASELINE, args.imgsz)]
            print(f"ratio srrnet-n / {CL_BASELINE} (both channels_last): {ours.median_ms / cl.median_ms:.2f}")
        print(f"ratio srrnet-n / {BASELINE}: {ours.median_ms / base.median_ms:.2f}")
    else:
        print(f"(no {BASELINE} baseline: ultralytics is not importable here; run this script with a "
              "Python that has it, e.g. a separate venv, to get the ratio line)")


if __name__ == "__main__":
    main()
