"""SRR-Net inference latency, with YOLO11n-seg as the named baseline in the same process and input.

    python benchmarks/latency.py --imgsz 640 --threads 2
    # with the Python of a venv with ultralytics installed, the YOLO baselines are timed too
    OMP_NUM_THREADS=2 /work/ulvenv/bin/python benchmarks/latency.py --imgsz 640 --threads 2 --results docs/results
    # also writes docs/results/latency.json/.md (with the machine line)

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
   The YOLO26 family: "srrnet26-n" (srr, fused: one-to-one head only, channels_last), "srrnet26-n
   + top-k" (the exported end-to-end graph: decoding and the top-300 selection, the same work
   ultralytics' end-to-end eval forward does) and, with ultralytics, YOLO26n-seg from its YAML
   (nc 2, fused) in NCHW and channels_last. Printed before the last line:
   ``ratio srrnet26-n / yolo26n-seg: X.XX`` (srrnet26-n + top-k against the faster layout of
   YOLO26n-seg, i.e. each in its best memory layout), the same for the seg variant
   (``srrnet26-n seg + top-k``: YOLO26n-seg's architecture, without the ripeness branch) and
   ``ratio srrnet26-n / srrnet-n: X.XX`` (fused forward against fused forward). ``--repeats N``
   repeats the forward measurement N times: the table pools the rounds, these lines give the
   mean ± SD of the per-repeat ratios.
2. End-to-end predict latency per image (SRR-Net n, and SRR-Net-26 n interleaved with it): letterbox of a ``--frame`` uint8 image, the
   model, and post-processing (decode, confidence filter, class-aware NMS, masks at the original
   resolution, ripeness) — for SRR-Net-26 the top-k of the one-to-one scores instead of NMS.
   Without ``--weights`` the networks are untrained, so the confidence threshold is set per frame
   such that ``--candidates`` anchors pass it (for YOLO11 they enter NMS; a realistic load: an
   untrained net at conf 0.25 would yield no detection and skip the mask work); both keep at most
   ``--max-det`` detections, so both assemble about as many masks — but of different sizes: an
   untrained head's boxes follow its init (DFL bins equal: ~15 strides wide; YOLO26's bias: 4
   strides), and mask time follows box area. So the selection (decode + NMS | decode + top-k) is
   also timed on its own, outside the total.

The toolkit never imports ultralytics; this script does, optionally. Figures are medians over
interleaved rounds; the machine's load average is printed with them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (add_omp_wait_option, apply_omp_wait, machine_lines, markdown_table, mean_sd_text, pool_timings,  # noqa: E402
                    measure_interleaved,
                    set_threads)

BASELINE = "yolo11n-seg"
CL_BASELINE = f"{BASELINE} channels_last"
BASELINE26 = "yolo26n-seg"
CL_BASELINE26 = f"{BASELINE26} channels_last"
E2E_ROW = "srrnet26-n + top-k"
E2E_SEG_ROW = "srrnet26-n seg + top-k"  # the seg variant: yolo26n-seg's architecture, no ripeness branch


def params(model) -> int:
    return sum(p.numel() for p in model.parameters())


def build_srrnet(scale: str, device: str, half: bool, variant: str = "srr", arch: str = "yolo11"):
    """(fused eval SRR-Net of ``arch``, parameters before fusion)."""
    from harvest.engine.registry import build_model
    from harvest.srrnet.model import registry_name

    model = build_model(registry_name(arch, scale), num_classes=2, variant=variant)
    count = params(model)
    model = model.fuse().eval().to(device)
    return (model.half() if half else model), count


def build_yolo(nc: int | None, device: str, half: bool, yaml: str = "yolo11n-seg.yaml"):
    """(YOLO11n-seg (or ``yaml``) from its YAML, random init, fused, eval; parameters before
    fusion), or None when ultralytics is missing."""
    try:
        from ultralytics.nn.tasks import SegmentationModel
    except ImportError:
        return None
    model = SegmentationModel(yaml, nc=nc, verbose=False)
    count = params(model)
    model = model.fuse(verbose=False).eval().to(device)
    return (model.half() if half else model), count


def bf16_timings(models: dict, x, rounds: int, warmup: int, wrap=None) -> dict:
    """{"<name> fp32" | "<name> bf16": Timing} of fused eval ``models`` (name → module) on ``x``, all
    timed interleaved: bf16 is ``torch.autocast("cpu", torch.bfloat16)`` around the same module (as
    ``harvest predict --half`` runs it), so the two differ in precision only. ``wrap(name, fn)``:
    wraps each candidate (e.g. ``export_latency.CpuClock.wrap`` to add up its CPU time)."""
    import torch

    def run(module, bf16: bool):
        def call():
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                return module(x)
        return call

    candidates = {f"{name} {kind}": run(module, kind == "bf16") for name, module in models.items()
                  for kind in ("fp32", "bf16")}
    if wrap is not None:
        candidates = {name: wrap(name, fn) for name, fn in candidates.items()}
    with torch.inference_mode():
        return measure_interleaved(candidates, rounds=rounds, warmup=warmup)


def bf16_section(args) -> tuple[list[str], dict]:
    """``--half`` / ``--dtype bf16`` on the CPU: the CPU's bf16 flags, SRR-Net-n (and YOLO11n-seg
    where ultralytics is importable) fp32 vs bf16 at ``--imgsz``, and ``ratio bf16 / fp32 srrnet-n``.
    Returns the printed lines and their data (flags, rows, ratios); no timing without native bf16."""
    import torch

    from harvest.engine.precision import bf16_flags_line, cpu_bf16_support, resolve_precision

    report = cpu_bf16_support()
    lines = [f"\nbf16 on the CPU (autocast), {args.imgsz} px, median of {args.rounds} interleaved rounds",
             bf16_flags_line(report)]
    data = {"cpu_bf16": report, "rows": [], "ratios": {}}
    precision = resolve_precision("bf16", device="cpu", warn=False)
    if precision.fallback:
        lines.append(f"(no bf16 timing: {precision.fallback})")
        return lines, data
    models = {"srrnet-n": build_srrnet("n", "cpu", False)[0]}
    yolo = build_yolo(2, "cpu", False)
    if yolo is not None:
        models[BASELINE] = yolo[0]
    x = torch.rand(1, 3, args.imgsz, args.imgsz, generator=torch.Generator().manual_seed(0))
    timings = bf16_timings(models, x, args.rounds, args.warmup)
    columns = ["model", "precision", "median ms", "p10-p90 ms", "ratio bf16 / fp32"]
    for name in models:
        fp32, bf16 = timings[f"{name} fp32"], timings[f"{name} bf16"]
        data["ratios"][f"bf16 / fp32 {name}"] = bf16.median_ms / fp32.median_ms
        for kind, t in (("fp32", fp32), ("bf16", bf16)):
            data["rows"].append([name, kind, f"{t.median_ms:.1f}", t.spread(),
                                 f"{bf16.median_ms / fp32.median_ms:.2f}" if kind == "bf16" else "1.00"])
    lines += ["", markdown_table(columns, data["rows"]), ""]
    lines += [f"ratio {key}: {value:.2f}" for key, value in data["ratios"].items()]
    data["columns"] = columns
    return lines, data


def forward_table(args, device: str, sync) -> tuple[list[list], dict, list[dict]]:
    """Rows of the forward-latency table, {(name, size): Timing} over the rounds of every repeat,
    and the same per repeat (``args.repeats`` interleaved measurements, for the ratios' spread)."""
    import torch

    from harvest.export.wrappers import SRRNetE2EExport, SRRNetExport

    dtype = torch.float16 if args.half else torch.float32
    built = {f"srrnet-{s}": build_srrnet(s, device, args.half) for s in args.models}
    if "n" in args.models:  # the same network without the ripeness branch: what that branch costs
        built["srrnet-n seg"] = build_srrnet("n", device, args.half, variant="seg")
    yolo2, yolo80 = build_yolo(2, device, args.half), build_yolo(None, device, args.half)
    if "n" in args.models:  # SRR-Net's inference rewrites without its channels_last layout
        nchw, count = build_srrnet("n", device, args.half)
        nchw.channels_last = False
        built["srrnet-n NCHW"] = (nchw.to(memory_format=torch.contiguous_format), count)
        built["srrnet26-n"] = build_srrnet("n", device, args.half, arch="yolo26")
        built["srrnet26-n seg"] = build_srrnet("n", device, args.half, variant="seg", arch="yolo26")
    yolo26 = build_yolo(2, device, args.half, "yolo26n-seg.yaml") if "n" in args.models else None
    if yolo26 is not None:  # its eval forward decodes and takes the top 300 (end-to-end head)
        built[BASELINE26] = yolo26
        cl26 = build_yolo(2, device, args.half, "yolo26n-seg.yaml")
        built[CL_BASELINE26] = (cl26[0].to(memory_format=torch.channels_last), cl26[1])
    if yolo2 is not None:
        built[BASELINE] = yolo2
        built[f"{BASELINE} (nc 80)"] = yolo80
        # the baseline in the layout SRR-Net's fuse() runs in: like-for-like on memory format
        cl = build_yolo(2, device, args.half)
        built[CL_BASELINE] = (cl[0].to(memory_format=torch.channels_last), cl[1])
    models = {name: model for name, (model, _) in built.items()}
    counts = {name: count for name, (_, count) in built.items()}
    rows, timings = [], {}
    repeats = [{} for _ in range(max(1, args.repeats))]  # per repeat: {(name, size): Timing}
    for size in args.sizes:
        x = torch.rand(1, 3, size, size, generator=torch.Generator().manual_seed(0)).to(device, dtype)
        candidates = {}
        for name, model in models.items():
            candidates[name] = (lambda m=model: m(x))
        for cl_name in (CL_BASELINE, CL_BASELINE26):  # input converted inside the timed call, as SRR-Net does
            if cl_name in models:
                candidates[cl_name] = lambda m=models[cl_name]: m(x.contiguous(memory_format=torch.channels_last))
        if "n" in args.models:
            decoded = SRRNetExport(models["srrnet-n"], size).to(device)
            candidates["srrnet-n + decode"] = lambda m=decoded: m(x)
            e2e = SRRNetE2EExport(models["srrnet26-n"], size, max_det=300).to(device)
            candidates[E2E_ROW] = lambda m=e2e: m(x)
            e2e_seg = SRRNetE2EExport(models["srrnet26-n seg"], size, max_det=300).to(device)
            candidates[E2E_SEG_ROW] = lambda m=e2e_seg: m(x)
        if args.torchscript:
            import warnings

            with torch.inference_mode(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # torch.jit deprecation notices
                traced = torch.jit.freeze(torch.jit.trace(models["srrnet-n"], x, strict=False, check_trace=False))
            candidates["srrnet-n torchscript"] = lambda m=traced: m(x)
        runs = []
        for repeat in repeats:
            with torch.inference_mode():
                runs.append(measure_interleaved(candidates, rounds=args.rounds, warmup=args.warmup, sync=sync))
            repeat.update({(name, size): timing for name, timing in runs[-1].items()})
        result = pool_timings(runs)
        base = result.get(BASELINE)
        for name, timing in result.items():
            timings[(name, size)] = timing
            # before fusion; "X + top-k" counts as X, "srrnet-n torchscript" as srrnet-n
            n_params = f"{counts.get(name.split(' + ')[0], counts.get(name.split(' ')[0], 0)):,}"
            ratio = f"{timing.median_ms / base.median_ms:.2f}" if base else "n/a"
            rows.append([name, size, n_params, f"{timing.median_ms:.1f}", timing.spread(), f"{timing.fps:.1f}", ratio])
    return rows, timings, repeats


def _pipelines(args, device: str) -> dict:
    """{label: (Predictor, conf or None)}: the checkpoint of ``--weights``, or untrained srrnet-n
    and srrnet26-n (conf None: chosen per frame, see the module docstring)."""
    import torch

    from harvest.srrnet.predict import Predictor

    if args.weights:
        from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint

        ckpt = load_checkpoint(args.weights, expect={"task": "srrnet"})
        model = build_from_checkpoint(ckpt, args.weights).fuse().to(device)
        conf = float(((ckpt.get("config") or {}).get("postprocess") or {}).get("conf", 0.25))
        built = {ckpt["model"]: (model, conf, list(ckpt.get("names") or []))}
    else:
        built = {"srrnet-n": (build_srrnet("n", device, False)[0], None, ["strawberry", "hand"]),
                 "srrnet26-n": (build_srrnet("n", device, False, arch="yolo26")[0], None, ["strawberry", "hand"])}
    # the predict command's own letterbox and settings; its __call__ is split here to time the stages
    return {label: (Predictor(model, names, args.imgsz, conf=0.25 if conf is None else conf, max_det=args.max_det,
                              device=torch.device(device)), conf)
            for label, (model, conf, names) in built.items()}


def end_to_end(args, device: str, sync) -> dict[str, list[list]]:
    """Per-image predict latency, split into its stages: {label: table rows}, the pipelines timed
    interleaved (one frame each per round, the order rotating)."""
    import statistics
    import time

    import numpy as np
    import torch

    from harvest.srrnet.postprocess import decode, nms, postprocess, topk_select

    pipelines = _pipelines(args, device)
    w, h = args.frame
    frame = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
    names = list(pipelines)
    e2e = {label: bool(pipelines[label][0].model.end2end) for label in names}
    stages = {label: {"letterbox + to tensor (Predictor.prepare)": [], "model": [],
                      "postprocess (top-k, masks)" if e2e[label] else "postprocess (NMS, masks)": [], "total": [],
                      # timed again on its own: what NMS-free selection saves, apart from the masks
                      # (whose cost follows the boxes' area, which an untrained head sets by its init)
                      "of which decode + top-k" if e2e[label] else "of which decode + NMS": []}
              for label in names}
    detections = {label: [] for label in names}
    jitter: dict[str, torch.Tensor] = {}
    with torch.inference_mode():
        for i in range(args.warmup + args.rounds):
            for label in names[i % len(names):] + names[:i % len(names)]:
                predictor, conf = pipelines[label]
                model = predictor.model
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
                    if label not in jitter:
                        jitter[label] = torch.randn(raw["cls_logits"].shape, generator=torch.Generator().manual_seed(0))
                    raw["cls_logits"] = raw["cls_logits"] + jitter[label].to(raw["cls_logits"])
                    scores = raw["cls_logits"].amax(-1).flatten().float().sigmoid()
                    frame_conf = float(scores.topk(min(args.candidates + 1, scores.numel())).values[-1])
                dets = postprocess(raw, (args.imgsz, args.imgsz), [box], conf=frame_conf, iou=predictor.iou,
                                   max_det=predictor.max_det, ripe_threshold=predictor.ripe_threshold,
                                   no_ripeness_classes=predictor.no_ripeness, end2end=model.end2end)
                sync()
                t3 = time.perf_counter()
                boxes, scores = decode(raw, (args.imgsz, args.imgsz))
                if e2e[label]:
                    top = topk_select(scores, predictor.max_det)
                    _ = top[2][0][top[0][0] > frame_conf]
                else:
                    nms(boxes[0], scores[0], frame_conf, predictor.iou, predictor.max_det)
                sync()
                t4 = time.perf_counter()
                if i >= args.warmup:
                    for key, seconds in zip(stages[label], (t1 - t0, t2 - t1, t3 - t2, t3 - t0, t4 - t3)):
                        stages[label][key].append(seconds * 1000.0)
                    detections[label].append(len(dets[0]))
    tables = {}
    for label in names:
        rows = [[name, f"{statistics.median(v):.1f}", f"{min(v):.1f}-{max(v):.1f}"] for name, v in stages[label].items()]
        rows.append(["detections per image (median)", f"{statistics.median(detections[label]):.0f}", ""])
        tables[label] = rows
    return tables


def family_ratios(repeats: list[dict], imgsz: int) -> dict[str, str]:
    """The YOLO26 lines: {key: "ratio ...: X.XX"} for what was timed at ``imgsz``, from each repeat's
    medians (``repeats``: one {(name, size): Timing} per repeat; with several, mean ± SD)."""
    values: dict[str, list[float]] = {}
    labels = {"srrnet26_vs_yolo26": f"ratio srrnet26-n / {BASELINE26}",
              "srrnet26_seg_vs_yolo26": f"ratio srrnet26-n seg / {BASELINE26}",
              "srrnet26_vs_srrnet": "ratio srrnet26-n / srrnet-n"}
    for timings in repeats:
        bases = [timings[(n, imgsz)] for n in (BASELINE26, CL_BASELINE26) if (n, imgsz) in timings]
        best = min(bases, key=lambda t: t.median_ms) if bases else None
        # each in its best layout; both decode and take the top 300
        for key, row in (("srrnet26_vs_yolo26", E2E_ROW), ("srrnet26_seg_vs_yolo26", E2E_SEG_ROW)):
            if best is not None and (row, imgsz) in timings:
                values.setdefault(key, []).append(timings[(row, imgsz)].median_ms / best.median_ms)
        ours = timings.get(("srrnet26-n", imgsz))
        if ours is not None and ("srrnet-n", imgsz) in timings:  # fused forward against fused forward
            values.setdefault("srrnet26_vs_srrnet", []).append(ours.median_ms / timings[("srrnet-n", imgsz)].median_ms)
    return {key: f"{labels[key]}: {mean_sd_text(v)}" for key, v in values.items()}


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
    parser.add_argument("--repeats", type=int, default=1, help="repeat the forward measurement; the table pools the "
                        "rounds, the YOLO26 ratio lines give mean ± SD over the repeats")
    parser.add_argument("--device", default="cpu", help="cpu | cuda | cuda:N")
    parser.add_argument("--half", action="store_true", help="fp16 weights and input (GPU); on the CPU: --dtype bf16")
    parser.add_argument("--dtype", choices=("fp32", "bf16"), default="fp32",
                        help="bf16 on the CPU: also time SRR-Net-n under bf16 autocast against fp32 (interleaved)")
    parser.add_argument("--torchscript", action="store_true", help="also time traced+frozen SRR-Net n")
    parser.add_argument("--frame", type=parse_frame, default=(640, 480), help="end-to-end frame WxH (camera)")
    parser.add_argument("--weights", default=None, help="trained SRR-Net checkpoint for end-to-end")
    parser.add_argument("--candidates", type=int, default=100, help="untrained end-to-end: anchors entering NMS")
    parser.add_argument("--max-det", type=int, default=30, help="end-to-end: detections kept per image")
    parser.add_argument("--no-e2e", action="store_true", help="skip the end-to-end measurement")
    parser.add_argument("--quick", action="store_true", help="320 only, 5 rounds (smoke run)")
    parser.add_argument("--results", default=None, help="folder for latency.json/.md (docs/results)")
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
    # on the CPU, --half means bf16 (autocast, as predict/eval run it): its own interleaved table,
    # the forward table stays fp32
    bf16_cpu = not device.startswith("cuda") and (args.half or args.dtype == "bf16")
    args.half = args.half and not bf16_cpu
    print("# SRR-Net latency (batch 1, eval, Conv-BN fused)\n")
    for line in machine_lines(args.threads, device):
        print(line + "  ")
    print(f"\nforward pass, median of {args.rounds} interleaved rounds; ratio = model / {BASELINE} (nc 2) "
          f"at the same size{' (fp16)' if args.half else ''}\n")
    rows, timings, repeats = forward_table(args, device, sync)
    columns = ["model", "imgsz", "params (unfused)", "median ms", "p10-p90 ms", "FPS", f"ratio vs {BASELINE}"]
    print(markdown_table(columns, rows))
    report = [markdown_table(columns, rows)]
    e2e_tables = {}
    if not args.no_e2e:
        e2e_tables = end_to_end(args, device, sync)
        for label, e2e_rows in e2e_tables.items():
            head = (f"\nend-to-end predict, {label}, {args.frame[0]}x{args.frame[1]} frame -> {args.imgsz} input"
                    + ("" if args.weights else f" (untrained: the top {args.candidates} anchors pass conf, "
                                               f"max_det {args.max_det}; pipelines timed interleaved)") + "\n")
            table = markdown_table(["stage", "median ms", "min-max ms"], e2e_rows)
            print(head)
            print(table)
            report += [head, table]
    if bf16_cpu:
        bf16_lines, bf16_data = bf16_section(args)
        print("\n".join(bf16_lines))
        if args.results:
            from common import write_result

            write_result(args.results, "latency_bf16", bf16_data, "\n".join(
                ["Inputs: --imgsz, --rounds, --threads; SRR-Net-n srr and YOLO11n-seg (nc 2) with random weights, "
                 "fused, batch 1. Computed: medians over interleaved rounds and their ratios.", *bf16_lines]),
                threads=args.threads)
    load_after = machine_lines()[0].split('load average (1/5/15 min) ')[1]
    print(f"\nload average after the run: {load_after}")
    ratios = family_ratios(repeats, args.imgsz)
    for line in ratios.values():
        print(line)
    if args.results:
        from common import write_result

        data = {"args": {k: v for k, v in vars(args).items() if k != "frame"} | {"frame": list(args.frame)},
                "forward": [dict(zip(columns, r)) for r in rows],
                "end_to_end": {label: [dict(zip(["stage", "median ms", "min-max ms"], r)) for r in t]
                               for label, t in e2e_tables.items()},
                "ratios": {k: v.rsplit(": ", 1)[1] for k, v in ratios.items()}, "load_after": load_after}
        note = ("Inputs: the command line above (models, sizes, rounds, threads, frame, candidates, max_det). "
                "Computed: every ms, FPS and ratio column (medians of interleaved rounds, load as printed).")
        paths = write_result(args.results, "latency", data, "\n".join(
            [note, "", *report, "", f"load average after the run: {load_after}", "",
             *(f"- {line}" for line in ratios.values())]), threads=args.threads, device=device)
        print(f"wrote {paths[0]} and {paths[1]}")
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
