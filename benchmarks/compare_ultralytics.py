"""Does SRR-Net learn as well as the reference? SRR-Net-n `srr` against ultralytics YOLO11n-seg.

Both networks train from scratch on the SAME synthetic FaultData (same images, same split, same
epochs, batch, image size and seed, on the CPU), and both are scored by the SAME evaluator:
``harvest eval srrnet`` for SRR-Net's ``best.pt``, ``harvest eval detections`` for a COCO results
file of YOLO11n-seg's ``best.pt`` predictions on the val split. Ultralytics' own reported mAP is
noted beside, for reference only (its evaluator differs in details).

Ultralytics is never imported by the toolkit: it lives in its own venv (``--ulvenv``, default
/work/ulvenv), and this file re-runs itself there (``python compare_ultralytics.py ul-train …``)
with only the standard library, numpy and ultralytics imported. The YOLO model is built from
``yolo11n-seg.yaml`` (no pretrained weights); everything in ultralytics that downloads is off
(``YOLO_OFFLINE=1``, settings sync off, ``plots=False``, AMP only matters on CUDA). Its labels are
a converted copy with the ripeness column stripped (rows ``<cls> <polygon>``); the images are
hard links to the same files.

    python benchmarks/compare_ultralytics.py --work /tmp/cmp --train 200 --val 50 --size 256 \\
        --epochs 25 --batch 16 --seed 0 --threads 1 --results docs/results

Stages (``--stages``, comma separated, default all): data, srrnet, ultralytics, score. The two
trainings run one after the other (equal CPU for both); on a machine with a core per training they
can instead run at the same time as two ``--stages srrnet`` / ``--stages ultralytics`` processes,
then ``--stages score --concurrent`` says so in the report. Prints both tables
side by side, the wall times and ``ratio srrnet / ultralytics train time: X.XX``; ``--results``
also writes ``compare_ultralytics.md`` and ``.json`` there.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve()
REPO = HERE.parent.parent
STAGES = ("data", "srrnet", "ultralytics", "score")
METRICS = ("P", "R", "mAP50", "mAP50_95")
# ultralytics must not reach the network: no hub/settings sync, no font or asset downloads
OFFLINE_ENV = {"YOLO_OFFLINE": "1", "YOLO_VERBOSE": "True", "WANDB_MODE": "disabled"}


# ---------------------------------------------------------------------------------------------
# ultralytics side: runs inside the ultralytics venv (stdlib + numpy + ultralytics only)
# ---------------------------------------------------------------------------------------------

def mask_to_rle(mask) -> dict:
    """Uncompressed COCO RLE of a binary ``(H, W)`` mask: column-major run lengths, zeros first."""
    import numpy as np

    flat = np.asarray(mask, dtype=np.uint8).reshape(-1, order="F")
    changes = np.flatnonzero(np.diff(flat)) + 1
    bounds = np.concatenate([[0], changes, [flat.size]])
    counts = np.diff(bounds).tolist()
    if flat.size and flat[0] == 1:  # RLE starts with a run of zeros, possibly empty
        counts = [0] + counts
    return {"size": [int(mask.shape[0]), int(mask.shape[1])], "counts": [int(c) for c in counts]}


def ul_offline_settings(project: Path, threads: int) -> None:
    """Ultralytics integrations off (they phone home or need packages), its folders under ``project``."""
    from ultralytics import settings
    import torch

    wanted = {"sync": False, "hub": False, "wandb": False, "mlflow": False, "tensorboard": False,
              "clearml": False, "comet": False, "dvc": False, "neptune": False, "raytune": False,
              "vscode_msg": False, "openvino_msg": False,
              "datasets_dir": str(project / "datasets"), "weights_dir": str(project / "weights"),
              "runs_dir": str(project / "runs")}
    settings.update({k: v for k, v in wanted.items() if k in settings})  # only keys this version knows
    torch.set_num_threads(threads)


def ul_train(args) -> None:
    """Train YOLO11n-seg from its YAML, then write val predictions (COCO results) and its own metrics."""
    from ultralytics import YOLO

    project = Path(args.project).resolve()
    ul_offline_settings(project, args.threads)
    model = YOLO("yolo11n-seg.yaml", task="segment")  # architecture only: random initialisation
    start = time.perf_counter()
    model.train(data=str(Path(args.data).resolve()), epochs=args.epochs, imgsz=args.imgsz, batch=args.batch,
                seed=args.seed, device="cpu", workers=0, pretrained=False, plots=False, amp=False,
                project=str(project), name="train", exist_ok=True, deterministic=True, verbose=True)
    train_seconds = time.perf_counter() - start
    best = project / "train" / "weights" / "best.pt"
    report = {"train_seconds": round(train_seconds, 1), "best": str(best)}
    report.update(ul_predict_and_val(best, args))
    (project / "ultralytics_report.json").write_text(json.dumps(report, indent=2))


def ul_predict_and_val(best: Path, args) -> dict:
    """COCO results of ``best`` on the val images (full-resolution masks as RLE) + ultralytics' own val."""
    from ultralytics import YOLO

    model = YOLO(str(best), task="segment")
    images = sorted(p for p in (Path(args.data).resolve().parent / "images" / "val").iterdir()
                    if p.suffix.lower() in (".jpg", ".jpeg", ".png", ".bmp"))
    entries = []
    start = time.perf_counter()
    for path in images:
        # conf 0.001, iou 0.7, max_det 300: the same post-processing SRR-Net is scored with
        result = model.predict(str(path), imgsz=args.imgsz, conf=0.001, iou=0.7, max_det=300, device="cpu",
                               retina_masks=True, verbose=False)[0]
        boxes = result.boxes
        masks = result.masks.data.cpu().numpy() > 0.5 if result.masks is not None else None
        for i in range(len(boxes)):
            x1, y1, x2, y2 = (float(v) for v in boxes.xyxy[i].tolist())
            entry = {"image_id": path.stem, "category_id": int(boxes.cls[i]), "score": float(boxes.conf[i]),
                     "bbox": [x1, y1, x2 - x1, y2 - y1]}
            if masks is not None:
                entry["segmentation"] = mask_to_rle(masks[i])
            entries.append(entry)
    predict_seconds = time.perf_counter() - start
    pred_path = Path(args.project).resolve() / "ultralytics_val_predictions.json"
    pred_path.write_text(json.dumps(entries))

    metrics = model.val(data=str(Path(args.data).resolve()), split="val", imgsz=args.imgsz, batch=args.batch,
                        device="cpu", plots=False, workers=0, verbose=False, project=str(args.project),
                        name="val", exist_ok=True)
    own = {"box": {"P": float(metrics.box.mp), "R": float(metrics.box.mr), "mAP50": float(metrics.box.map50),
                   "mAP50_95": float(metrics.box.map)},
           "mask": {"P": float(metrics.seg.mp), "R": float(metrics.seg.mr), "mAP50": float(metrics.seg.map50),
                    "mAP50_95": float(metrics.seg.map)}}
    return {"predictions": str(pred_path), "predictions_count": len(entries),
            "predict_seconds": round(predict_seconds, 1), "ultralytics_own_val": own}


# ---------------------------------------------------------------------------------------------
# toolkit side: data, SRR-Net training, scoring, the side-by-side report
# ---------------------------------------------------------------------------------------------

def harvest_cli() -> str:
    """The ``harvest`` entry point of the interpreter running this script."""
    exe = Path(sys.executable).parent / "harvest"
    if not exe.exists():
        raise SystemExit(f"error: {exe} not found; run this script with the toolkit's venv (.venv/bin/python)")
    return str(exe)


def run_logged(command: list[str], log: Path, env: dict | None = None, done=None) -> float:
    """Run ``command`` with stdout+stderr to ``log``; returns its wall time in seconds, exits on failure.

    ``done``: optional callable; when the command fails but ``done()`` is true (its results are all
    on disk, e.g. every epoch trained and only the closing evaluation broke), warn and go on.
    """
    print(f"$ {' '.join(command)}  > {log}", flush=True)
    start = time.perf_counter()
    with open(log, "w") as handle:
        code = subprocess.call(command, stdout=handle, stderr=subprocess.STDOUT, env=env, cwd=REPO)
    seconds = time.perf_counter() - start
    if code != 0 and done is not None and done():
        print(f"warning: status {code}, but its results are complete; going on (see {log})", file=sys.stderr)
        return seconds
    if code != 0:
        tail = log.read_text(errors="replace").splitlines()[-15:]
        raise SystemExit(f"error: command failed with status {code} (see {log}):\n" + "\n".join(tail))
    return seconds


def make_data(work: Path, args) -> None:
    """Synthetic FaultData, and its ultralytics copy: hard-linked images, labels without ripeness."""
    data = work / "fault"
    if data.exists():
        shutil.rmtree(data)
    run_logged([harvest_cli(), "data", "synth", "fault", "--out", str(data), "--train", str(args.train),
                "--val", str(args.val), "--size", args.size, "--seed", str(args.seed)], work / "synth.log")
    strip_ripeness(data, work / "fault_ul")


def strip_ripeness(src: Path, dst: Path) -> None:
    """Copy a FaultData folder for ultralytics: images hard-linked, label rows ``<cls> <polygon>``.

    A FaultData row is ``<cls> <ripeness> <x1> <y1> …`` (an odd count of values after cls); a row
    already without ripeness (even count) is copied as it is.
    """
    if dst.exists():
        shutil.rmtree(dst)
    for split in ("train", "val"):
        (dst / "images" / split).mkdir(parents=True)
        (dst / "labels" / split).mkdir(parents=True)
        for image in sorted((src / "images" / split).iterdir()):
            try:
                os.link(image, dst / "images" / split / image.name)
            except OSError:  # another file system: a copy holds the same bytes
                shutil.copy2(image, dst / "images" / split / image.name)
        for label in sorted((src / "labels" / split).glob("*.txt")):
            rows = []
            for line in label.read_text().splitlines():
                values = line.split()
                if not values:
                    continue
                if (len(values) - 1) % 2 == 1:
                    values = [values[0]] + values[2:]
                rows.append(" ".join(values))
            (dst / "labels" / split / label.name).write_text("\n".join(rows) + ("\n" if rows else ""))
    names = read_names(src / "data.yaml")
    lines = [f"path: {dst.resolve()}", "train: images/train", "val: images/val", "names:"]
    lines += [f"  {i}: {name}" for i, name in enumerate(names)]
    (dst / "data.yaml").write_text("\n".join(lines) + "\n")


def read_names(yaml_path: Path) -> list[str]:
    import yaml

    names = yaml.safe_load(yaml_path.read_text())["names"]
    return [names[k] for k in sorted(names)] if isinstance(names, dict) else list(names)


def thread_env(threads: int) -> dict:
    env = dict(os.environ)
    env.update({"OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads), "CI": "true"})
    return env


def train_srrnet(work: Path, args) -> None:
    run_dir = work / "srrnet"
    if run_dir.exists():
        shutil.rmtree(run_dir)
    seconds = run_logged([harvest_cli(), "train", "srrnet", "--data", str(work / "fault"), "--model", "n",
                          "--variant", "srr", "--epochs", str(args.epochs), "--imgsz", str(args.imgsz),
                          "--batch", str(args.batch), "--seed", str(args.seed), "--device", "cpu",
                          "--out", str(run_dir)] + [f"--set={item}" for item in args.set],
                         work / "srrnet_train.log", env=thread_env(args.threads),
                         done=lambda: epochs_done(run_dir / "results.csv") == args.epochs
                         and (run_dir / "weights" / "best.pt").exists())
    (work / "srrnet_time.json").write_text(json.dumps({"train_seconds": round(seconds, 1)}))


def epochs_done(results_csv: Path) -> int:
    """Rows (epochs) in a run's ``results.csv``; 0 when there is none."""
    if not results_csv.exists():
        return 0
    return max(0, len([line for line in results_csv.read_text().splitlines() if line.strip()]) - 1)


def train_ultralytics(work: Path, args) -> None:
    python = Path(args.ulvenv) / "bin" / "python"
    if not python.exists():
        raise SystemExit(f"error: {python} not found; create the ultralytics venv or pass --ulvenv")
    project = work / "ultralytics"
    if project.exists():
        shutil.rmtree(project)
    project.mkdir(parents=True)
    env = thread_env(args.threads)
    env.update(OFFLINE_ENV)
    env["YOLO_CONFIG_DIR"] = str(project / "settings")  # private settings file: nothing shared is changed
    seconds = run_logged([str(python), str(HERE), "ul-train", "--data", str(work / "fault_ul" / "data.yaml"),
                          "--project", str(project), "--epochs", str(args.epochs), "--imgsz", str(args.imgsz),
                          "--batch", str(args.batch), "--seed", str(args.seed), "--threads", str(args.threads)],
                         work / "ultralytics_train.log", env=env)
    report = json.loads((project / "ultralytics_report.json").read_text())
    report["process_seconds"] = round(seconds, 1)
    (project / "ultralytics_report.json").write_text(json.dumps(report, indent=2))


def score(work: Path, args) -> dict:
    """Both models through the toolkit's evaluator → the comparison dict (also written as JSON/MD)."""
    srr_json, ul_json = work / "srrnet_eval.json", work / "ultralytics_eval.json"
    run_logged([harvest_cli(), "eval", "srrnet", "--weights", str(work / "srrnet" / "weights" / "best.pt"),
                "--data", str(work / "fault"), "--out", str(srr_json)], work / "srrnet_eval.log",
               env=thread_env(args.threads))
    ul_report = json.loads((work / "ultralytics" / "ultralytics_report.json").read_text())
    run_logged([harvest_cli(), "eval", "detections", ul_report["predictions"], "--data", str(work / "fault"),
                "--out", str(ul_json)], work / "ultralytics_eval.log", env=thread_env(args.threads))
    srr_time = json.loads((work / "srrnet_time.json").read_text())["train_seconds"]
    return {
        "setup": {"train_images": args.train, "val_images": args.val, "size": args.size, "imgsz": args.imgsz,
                  "epochs": args.epochs, "batch": args.batch, "seed": args.seed, "threads": args.threads,
                  "concurrent": bool(args.concurrent),
                  "device": "cpu", "srrnet_overrides": list(args.set)},
        "srrnet": {"model": "SRR-Net-n srr (harvest train srrnet)", "train_seconds": srr_time,
                   "measured": load_payload(srr_json)},
        "ultralytics": {"model": "YOLO11n-seg from yolo11n-seg.yaml (ultralytics, no pretrained weights)",
                        "train_seconds": ul_report["train_seconds"], "measured": load_payload(ul_json),
                        "ultralytics_own_val": ul_report["ultralytics_own_val"]},
        "ratio_train_time": round(srr_time / ul_report["train_seconds"], 3),
        "curves": {"srrnet": str(work / "srrnet" / "results.csv"),
                   "ultralytics": str(work / "ultralytics" / "train" / "results.csv")},
    }


def load_payload(path: Path) -> dict:
    """The per-class metrics of an ``--out FILE.json`` table (``{class: {box, mask, ripeness_MAE}}``)."""
    payload = json.loads(path.read_text())
    for key in ("measured", "data", "results"):
        if isinstance(payload, dict) and key in payload and isinstance(payload[key], dict):
            payload = payload[key]
    return payload


def fmt(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.3f}"


def side_by_side(report: dict) -> str:
    """Markdown: one row per class and model, box and mask P/R/mAP50/mAP50-95, ripeness MAE."""
    head = ["class", "model", "instances"] + [f"box {m}" for m in METRICS] + [f"mask {m}" for m in METRICS] \
        + ["ripeness MAE"]
    lines = ["| " + " | ".join(h.replace("_", "-") for h in head) + " |", "|" + "---|" * len(head)]
    classes = [c for c in report["srrnet"]["measured"] if c != "all"] + ["all"]
    for name in classes:
        for key, label in (("srrnet", "SRR-Net-n"), ("ultralytics", "YOLO11n-seg")):
            row = report[key]["measured"].get(name, {})
            cells = [name, label, str(row.get("instances", "-"))]
            for kind in ("box", "mask"):
                cells += [fmt((row.get(kind) or {}).get(m)) for m in METRICS]
            cells.append(fmt(row.get("ripeness_MAE")))
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def verdict(report: dict) -> list[str]:
    srr, ul = report["srrnet"]["measured"]["all"], report["ultralytics"]["measured"]["all"]
    out = []
    for kind in ("box", "mask"):
        gap = srr[kind]["mAP50_95"] - ul[kind]["mAP50_95"]
        out.append(f"{kind} mAP50-95 (mean over classes): SRR-Net-n {srr[kind]['mAP50_95']:.3f}, YOLO11n-seg "
                   f"{ul[kind]['mAP50_95']:.3f}, difference {gap:+.3f} (target >= -0.030: "
                   f"{'met' if gap >= -0.03 else 'NOT met'})")
    mae = srr.get("ripeness_MAE")
    if mae is not None:
        out.append(f"ripeness MAE (strawberry, matched at IoU >= 0.5): {mae:.3f} (target <= 0.15: "
                   f"{'met' if mae <= 0.15 else 'NOT met'})")
    return out


def write_report(report: dict, results: Path | None) -> None:
    s, u = report["srrnet"], report["ultralytics"]
    own = u["ultralytics_own_val"]
    setup = report["setup"]
    text = [f"# SRR-Net-n vs YOLO11n-seg on synthetic FaultData",
            "",
            f"{setup['train_images']} train / {setup['val_images']} val images ({setup['size']} px synthetic "
            f"FaultData, seed {setup['seed']}), imgsz {setup['imgsz']}, {setup['epochs']} epochs, batch "
            f"{setup['batch']}, CPU, {setup['threads']} thread(s) per training, "
            + ("trainings run at the same time, one process each on its own core (separate `--stages srrnet` and "
               "`--stages ultralytics` runs)." if setup.get("concurrent") else "trainings run one after the other."),
            "Both rows are scored by the toolkit's evaluator (`harvest eval srrnet` / `harvest eval detections`) "
            "on the whole val split, conf 0.001, NMS IoU 0.7, 300 detections per image.",
            "",
            side_by_side(report),
            "",
            f"- training wall time: SRR-Net-n {s['train_seconds']:.0f} s, YOLO11n-seg {u['train_seconds']:.0f} s; "
            f"ratio srrnet / ultralytics train time: {report['ratio_train_time']:.2f}",
            f"- ultralytics' own val of its best.pt (all classes, for reference): box P {own['box']['P']:.3f} "
            f"R {own['box']['R']:.3f} mAP50 {own['box']['mAP50']:.3f} mAP50-95 {own['box']['mAP50_95']:.3f}; "
            f"mask P {own['mask']['P']:.3f} R {own['mask']['R']:.3f} mAP50 {own['mask']['mAP50']:.3f} "
            f"mAP50-95 {own['mask']['mAP50_95']:.3f}"]
    text += [f"- {line}" for line in verdict(report)]
    markdown = "\n".join(text) + "\n"
    print(markdown)
    print(f"ratio srrnet / ultralytics train time: {report['ratio_train_time']:.2f}")
    if results is not None:
        results.mkdir(parents=True, exist_ok=True)
        stem = f"compare_ultralytics_{setup['epochs']}ep"
        (results / f"{stem}.md").write_text(markdown)
        (results / f"{stem}.json").write_text(json.dumps(report, indent=2) + "\n")
        for name, csv_path in report.get("curves", {}).items():  # per-epoch curves of both runs
            if Path(csv_path).exists():
                shutil.copyfile(csv_path, results / f"{stem}_{name}_results.csv")
        print(f"wrote {results / (stem + '.md')} and .json")


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "ul-train":  # the ultralytics venv's half
        parser = argparse.ArgumentParser(prog="compare_ultralytics.py ul-train")
        for name, kind in (("--data", str), ("--project", str), ("--epochs", int), ("--imgsz", int),
                           ("--batch", int), ("--seed", int), ("--threads", int)):
            parser.add_argument(name, type=kind, required=True)
        ul_train(parser.parse_args(argv[1:]))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default="/tmp/compare_ultralytics", help="folder for data, runs and logs")
    parser.add_argument("--train", type=int, default=200, help="synthetic train images")
    parser.add_argument("--val", type=int, default=50, help="synthetic val images")
    parser.add_argument("--size", default="256", help="synthetic image size, S or WxH (S → S x 3S/4)")
    parser.add_argument("--imgsz", type=int, default=256, help="network input size for both trainings")
    parser.add_argument("--epochs", type=int, default=25)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads for each training")
    parser.add_argument("--ulvenv", default="/work/ulvenv", help="venv with ultralytics installed")
    parser.add_argument("--stages", default=",".join(STAGES), help=f"comma separated subset of {STAGES}")
    parser.add_argument("--set", action="append", default=[], help="extra key=value for harvest train srrnet")
    parser.add_argument("--concurrent", action="store_true",
                        help="score stage: say in the report that the two training stages ran at the same time "
                             "(started as separate --stages runs, one core each)")
    parser.add_argument("--results", default=None, help="folder for compare_ultralytics_<E>ep.md/.json")
    args = parser.parse_args(argv)
    stages = [s for s in args.stages.split(",") if s]
    unknown = sorted(set(stages) - set(STAGES))
    if unknown:
        raise SystemExit(f"error: unknown stage(s) {unknown}; use a subset of {', '.join(STAGES)}")
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    if "data" in stages:
        make_data(work, args)
    if "srrnet" in stages:
        train_srrnet(work, args)
    if "ultralytics" in stages:
        train_ultralytics(work, args)
    if "score" in stages:
        report = score(work, args)
        write_report(report, Path(args.results) if args.results else None)


if __name__ == "__main__":
    main()
