"""The half of ``compare_ultralytics.py`` that runs inside the ultralytics venv.

Only the standard library, numpy and ultralytics (with its torch) are imported here, never the
toolkit. ``compare_ultralytics.py`` runs ``VENV/bin/python _ultralytics_side.py --data ... --project
...``: a YOLO model from its YAML (random init) is trained, its ``best.pt`` predicts the val images
(COCO results with RLE masks, scored afterwards by the toolkit's evaluator) and ultralytics' own
validator runs beside; ``PROJECT/ultralytics_report.json`` holds the times, the counted optimizer
steps, the predictions file and ultralytics' own figures. (A leading ``_``: not a benchmark of its
own for ``run_all.py``.)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

# ultralytics must not reach the network: no hub/settings sync, no font or asset downloads
OFFLINE_ENV = {"YOLO_OFFLINE": "1", "YOLO_VERBOSE": "True", "WANDB_MODE": "disabled"}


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
    """Train a YOLO model from its YAML (random init), then write val predictions (COCO results), its own
    metrics and the number of optimizer steps it took."""
    from ultralytics import YOLO

    project = Path(args.project).resolve()
    ul_offline_settings(project, args.threads)
    model = YOLO(args.model_yaml, task="segment")  # architecture only: random initialisation
    steps = {"optimizer": 0}

    def count_steps(trainer):  # wrap the trainer's optimizer step: the count is measured, not derived
        original = trainer.optimizer_step

        def counted():
            steps["optimizer"] += 1
            original()
        trainer.optimizer_step = counted

    model.add_callback("on_train_start", count_steps)
    start = time.perf_counter()
    model.train(data=str(Path(args.data).resolve()), epochs=args.epochs, imgsz=args.imgsz, batch=args.batch,
                nbs=args.nbs, seed=args.seed, device="cpu", workers=0, pretrained=False, plots=False, amp=False,
                project=str(project), name="train", exist_ok=True, deterministic=True, verbose=True)
    train_seconds = time.perf_counter() - start
    best = project / "train" / "weights" / "best.pt"
    report = {"train_seconds": round(train_seconds, 1), "best": str(best), "optimizer_steps": steps["optimizer"]}
    report.update(ul_predict_and_val(best, args))
    (project / "ultralytics_report.json").write_text(json.dumps(report, indent=2))


def ul_predict(best: Path, args, nms=None) -> tuple[Path, int, float]:
    """COCO results of ``best`` on the val images (full-resolution masks as RLE): (file, count, seconds).

    ``nms``: ultralytics' own argument. ``None`` (its default) predicts a YOLO26 model with its
    one-to-many head and NMS — ultralytics 8.4 selects the head by ``end2end = nms is False`` — and
    ``False`` with its one-to-one head's top-k (the file then ends in ``_one2one``). YOLO11: NMS either way.
    """
    from ultralytics import YOLO

    model = YOLO(str(best), task="segment")
    images = sorted(p for p in (Path(args.data).resolve().parent / "images" / "val").iterdir()
                    if p.suffix.lower() in (".jpg", ".jpeg", ".png", ".bmp"))
    entries = []
    start = time.perf_counter()
    extra = {} if nms is None else {"nms": nms}
    for path in images:
        # conf 0.001, iou 0.7, max_det 300, single-label: the post-processing SRR-Net is scored with
        # (`harvest eval srrnet --single-label`, `--nms` for YOLO26's one-to-many head)
        result = model.predict(str(path), imgsz=args.imgsz, conf=0.001, iou=0.7, max_det=300, device="cpu",
                               retina_masks=True, verbose=False, **extra)[0]
        boxes = result.boxes
        masks = result.masks.data.cpu().numpy() > 0.5 if result.masks is not None else None
        for i in range(len(boxes)):
            x1, y1, x2, y2 = (float(v) for v in boxes.xyxy[i].tolist())
            # harvest's COCO id convention (harvest/srrnet/coco.py): image stem, class id + 1
            entry = {"image_id": path.stem, "category_id": int(boxes.cls[i]) + 1, "score": float(boxes.conf[i]),
                     "bbox": [x1, y1, x2 - x1, y2 - y1]}
            if masks is not None:
                entry["segmentation"] = mask_to_rle(masks[i])
            entries.append(entry)
    seconds = time.perf_counter() - start
    suffix = "_one2one" if nms is False else ""
    pred_path = Path(args.project).resolve() / f"ultralytics_val_predictions{suffix}.json"
    pred_path.write_text(json.dumps(entries))
    return pred_path, len(entries), seconds


def ul_predict_and_val(best: Path, args) -> dict:
    """COCO results of ``best`` on the val images with ultralytics' defaults + ultralytics' own val."""
    from ultralytics import YOLO

    pred_path, count, predict_seconds = ul_predict(best, args)
    model = YOLO(str(best), task="segment")
    metrics = model.val(data=str(Path(args.data).resolve()), split="val", imgsz=args.imgsz, batch=args.batch,
                        device="cpu", plots=False, workers=0, verbose=False, project=str(args.project),
                        name="val", exist_ok=True)
    own = {"box": {"P": float(metrics.box.mp), "R": float(metrics.box.mr), "mAP50": float(metrics.box.map50),
                   "mAP50_95": float(metrics.box.map)},
           "mask": {"P": float(metrics.seg.mp), "R": float(metrics.seg.mr), "mAP50": float(metrics.seg.map50),
                    "mAP50_95": float(metrics.seg.map)}}
    return {"predictions": str(pred_path), "predictions_count": count,
            "predict_seconds": round(predict_seconds, 1), "ultralytics_own_val": own}



def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--predict-one2one", default=None, metavar="BEST_PT",
                        help="train nothing: predict the val images with this YOLO26 checkpoint's one-to-one head "
                             "(ultralytics nms=False) and print the predictions file")
    for name, kind in (("--data", str), ("--project", str), ("--epochs", int), ("--imgsz", int),
                       ("--batch", int), ("--seed", int), ("--threads", int), ("--model-yaml", str),
                       ("--nbs", int)):
        parser.add_argument(name, type=kind, required=name in ("--data", "--project", "--imgsz"))
    args = parser.parse_args(argv)
    if args.predict_one2one:
        ul_offline_settings(Path(args.project).resolve(), args.threads or 1)
        path, count, seconds = ul_predict(Path(args.predict_one2one), args, nms=False)
        print(json.dumps({"predictions": str(path), "predictions_count": count, "predict_seconds": round(seconds, 1)}))
        return
    missing = [n for n in ("epochs", "batch", "seed", "threads", "model_yaml", "nbs") if getattr(args, n) is None]
    if missing:
        parser.error("training needs " + ", ".join("--" + n.replace("_", "-") for n in missing))
    ul_train(args)


if __name__ == "__main__":
    main()
