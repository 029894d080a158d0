"""End-to-end predict against the model's forward pass, per runtime (issue 24, item 4).

    python benchmarks/predict_e2e.py --weights runs/srrnet/exp/weights/best.pt [more.pt ...] \\
        --images DIR --imgsz 640 --threads 2 --rounds 20 --repeats 3 --results docs/results

For each trained SRR-Net checkpoint and each runtime (``--formats``: eager PyTorch, ONNX Runtime,
OpenVINO — the files ``harvest export`` writes, loaded as ``harvest predict`` loads them), two
candidates are timed interleaved on the same frames (real photos from ``--images``, RGB, at their
own size, cycled one frame per call):

- ``forward``: the runtime's model on the frame's prepared input (letterboxed once, outside the
  timing) — what the network costs;
- ``predict``: the whole :class:`~harvest.srrnet.predict.Predictor` call, frame → detections in
  the frame's pixels: letterbox, forward, decoding, NMS (YOLO11 family) or top-k (YOLO26 family),
  inverse letterbox, masks at the frame's resolution, ripeness.

The ratio ``predict / forward`` (medians) is the pipeline's overhead; the goal is ≤ 1.1 in every
runtime. Repeats re-run the whole interleaved measurement; ratios are mean ± SD over them. The
median number of detections per frame is printed (the masks' cost follows it). ``--results DIR``
writes ``DIR/<--name>.json`` / ``.md`` (default ``predict_e2e``) with the machine, load and commit.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (add_omp_wait_option, apply_omp_wait, load_average, machine_lines, markdown_table,  # noqa: E402
                    mean_sd_text, measure_interleaved, set_threads, write_result)

FORMATS = ("eager", "onnx", "openvino")
GOAL = 1.1


def read_frames(folder: Path, limit: int) -> list:
    """Up to ``limit`` images of ``folder`` (sorted by name) as RGB uint8 arrays."""
    import cv2

    suffixes = {".jpg", ".jpeg", ".png", ".bmp"}
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in suffixes)[:limit]
    frames = []
    for path in paths:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is not None:
            frames.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
    if not frames:
        raise SystemExit(f"error: no readable image in {folder}; pass --images with a folder of photos")
    return frames


def predictors(weights: Path, imgsz: int, formats: list[str], folder: Path, threads: int) -> dict:
    """{runtime: Predictor} of one checkpoint: eager from the checkpoint, the others from the file
    ``harvest export`` writes at ``imgsz`` (loaded by :func:`harvest.export.adapters.load_srrnet_predictor`)."""
    from harvest.export.adapters import load_srrnet_predictor
    from harvest.export.export import export_model
    from harvest.srrnet.predict import Predictor

    out = {}
    for fmt in formats:
        if fmt == "eager":
            out[fmt] = Predictor.from_checkpoint(weights, imgsz=imgsz)
            continue
        suffix = {"onnx": ".onnx", "openvino": ".xml"}[fmt]
        path = export_model("srrnet", weights, fmt, out=folder / f"model{suffix}",
                            imgsz=imgsz).path
        out[fmt] = load_srrnet_predictor(path)
    return out


def cycling(frames: list, fn):
    """A zero-argument callable applying ``fn`` to the next of ``frames`` at each call."""
    state = {"i": 0}

    def call():
        item = frames[state["i"] % len(frames)]
        state["i"] += 1
        return fn(item)

    return call


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", nargs="+", required=True, help="trained SRR-Net checkpoints")
    parser.add_argument("--images", required=True, help="folder of photos to predict on")
    parser.add_argument("--frames", type=int, default=16, help="photos of --images used (cycled)")
    parser.add_argument("--imgsz", type=int, default=640, help="network input side")
    parser.add_argument("--threads", type=int, default=2, help="torch / ONNX Runtime / OpenVINO threads")
    parser.add_argument("--rounds", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3, help="repeat the whole interleaved measurement")
    parser.add_argument("--formats", default=",".join(FORMATS), help=f"comma-separated subset of {', '.join(FORMATS)}")
    parser.add_argument("--results", default=None, help="folder for the --name .json/.md files")
    parser.add_argument("--name", default="predict_e2e", help="file name of the --results files")
    add_omp_wait_option(parser)
    args = parser.parse_args(argv)
    apply_omp_wait(args.omp_wait)
    import torch

    set_threads(args.threads)
    formats = [f.strip() for f in args.formats.split(",") if f.strip()]
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise SystemExit(f"error: unknown --formats {unknown}; known: {', '.join(FORMATS)}")
    frames = read_frames(Path(args.images), args.frames)
    print("# End-to-end predict vs forward (batch 1, CPU)\n")
    for line in machine_lines(args.threads):
        print(line + "  ")
    load_before = load_average()
    rows, ratios, records = [], {}, []
    with tempfile.TemporaryDirectory() as tmp:
        for index, weights in enumerate(map(Path, args.weights)):
            from harvest.engine.checkpoint import load_checkpoint

            ckpt = load_checkpoint(weights, expect={"task": "srrnet"})
            model_name = f"{ckpt['model']} {(ckpt.get('config') or {}).get('model', {}).get('variant', '')}".strip()
            label = f"{model_name} ({weights})"
            folder = Path(tmp, str(index))
            folder.mkdir()
            built = predictors(weights, args.imgsz, formats, folder, args.threads)
            prepared = {fmt: [p.prepare(f)[0] for f in frames] for fmt, p in built.items()}
            calls = {}
            for fmt, predictor in built.items():
                calls[f"{fmt} forward"] = cycling(prepared[fmt], predictor.model)
                calls[f"{fmt} predict"] = cycling(frames, predictor)
            # what is timed as `predict` must be the whole call: detections in the photo's own pixels
            sizes = {}
            with torch.inference_mode():
                for fmt in built:
                    det = calls[f"{fmt} predict"]()  # the timed callable itself, on its first photo
                    if not hasattr(det, "image_size") or tuple(det.image_size) != frames[0].shape[:2]:
                        raise SystemExit(f"error: {fmt} predict did not return detections in the photo's pixels")
                    sizes[fmt] = list(det.image_size)
            repeats = []
            with torch.inference_mode():
                for _ in range(max(1, args.repeats)):
                    repeats.append(measure_interleaved(calls, rounds=args.rounds, warmup=args.warmup,
                                                       min_sample_ms=0.0))
                detections = [len(built[formats[0]](f)) for f in frames]
            for fmt in built:
                forward = [r[f"{fmt} forward"].median_ms for r in repeats]
                whole = [r[f"{fmt} predict"].median_ms for r in repeats]
                per_repeat = [w / f for w, f in zip(whole, forward)]
                key = f"{model_name} {fmt}"
                ratios[key] = per_repeat
                rows.append([model_name, fmt, f"{statistics.mean(forward):.1f}", f"{statistics.mean(whole):.1f}",
                             mean_sd_text(per_repeat), "met" if statistics.mean(per_repeat) <= GOAL else "not met"])
            records.append({"weights": str(weights), "model": model_name, "label": label,
                            "epochs": int(ckpt.get("epoch", 0)),
                            "train_imgsz": int(((ckpt.get("config") or {}).get("train") or {}).get("imgsz", 0)),
                            "predict_image_size": sizes,
                            "detections_median": statistics.median(detections),
                            "detections": detections})
            print(f"\n{label}: median {statistics.median(detections):g} detections per frame")
    columns = ["model", "runtime", "forward ms", "predict ms", "predict / forward", f"goal ≤ {GOAL}"]
    table = markdown_table(columns, rows)
    load_after = load_average()
    print("\n" + table)
    print(f"\nload average after the run: {load_after}")
    for key, values in ratios.items():
        print(f"ratio predict / forward {key}: {mean_sd_text(values)}")
    if args.results:
        inputs = (f"Inputs: checkpoints {', '.join(args.weights)}; {len(frames)} photos of {args.images} "
                  f"(cycled, at their own size) into a {args.imgsz} px input; runtimes {', '.join(formats)}; "
                  f"{args.threads} threads, OMP wait {args.omp_wait}, {args.rounds} interleaved rounds × "
                  f"{args.repeats} repeats; load average (1/5/15 min) {load_before} before, {load_after} after. "
                  "Computed: forward and predict medians (mean over repeats), predict / forward (mean ± SD over "
                  "repeats), detections per frame.")
        notes = [f"{r['label']}: {r['epochs']} epochs at {r['train_imgsz']} px; median {r['detections_median']:g} "
                 "detections per frame" for r in records]
        markdown = "\n\n".join([inputs, table, *notes])
        data = {"rows": [dict(zip(columns, row)) for row in rows], "ratio_repeats": ratios, "models": records,
                "load_average_before": load_before, "load_average_after": load_after,
                "settings": {"imgsz": args.imgsz, "threads": args.threads, "rounds": args.rounds,
                             "repeats": args.repeats, "frames": len(frames), "images": args.images,
                             "formats": formats, "omp_wait": args.omp_wait}}
        for path in write_result(args.results, args.name, data, markdown, threads=args.threads):
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
