"""SRR-Net validation: run a model over a split and score it with :class:`DetectionEvaluator`.

Used twice: by the trainer after every epoch (on the EMA weights, the split possibly capped on CPU)
and by ``harvest eval srrnet`` (a checkpoint, the whole split). The ground truth comes straight
from the label files in original-image pixels (never from the resized input), and predictions
are mapped back through the exact inverse letterbox, so the metrics are those of the original
images, as ``harvest eval detections`` computes them for another tool's predictions.

Fitness (what picks ``best.pt``): ``0.1·mAP50 + 0.9·mAP50-95`` of the boxes, plus the same of
the masks for ``seg``/``srr`` — YOLO's choice (its segmentation trainer sums box and mask
fitness), which favours tight localisation over mere detection.
"""

from __future__ import annotations

import functools
import math
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from harvest.errors import HarvestError
from harvest.srrnet.families import family_of

FITNESS_WEIGHTS = {"mAP50": 0.1, "mAP50_95": 0.9}
METRIC_KEYS = ("P", "R", "mAP50", "mAP50_95")


def no_ripeness_classes(names: Sequence[str]) -> tuple[int, ...]:
    """Class ids whose ripeness is a placeholder (hand, background, gripper)."""
    from harvest.datasets.yolo import NO_RIPENESS_CLASSES

    return tuple(i for i, n in enumerate(names) if n.lower() in NO_RIPENESS_CLASSES)


def gt_from_entry(entry) -> dict:
    """The evaluator's ``gt`` for an ``ImageEntry``: instances in original pixels, from the label file."""
    from harvest.datasets.transforms import tight_boxes

    polygons = [p * np.array([entry.width, entry.height], np.float32) for p in entry.rows.polygons]
    return {"boxes": tight_boxes(polygons), "classes": entry.rows.classes, "polygons": polygons,
            "ripeness": entry.rows.ripeness, "hw": (entry.height, entry.width)}


def fitness(results: dict) -> float:
    """``Σ_kind 0.1·mAP50 + 0.9·mAP50_95`` over box (and mask) of the "all" row; NaN when undefined."""
    total = 0.0
    for kind in ("box", "mask"):
        record = results["all"].get(kind)
        if record is None:
            continue
        for key, weight in FITNESS_WEIGHTS.items():
            value = record.get(key)
            if value is None:
                return math.nan
            total += weight * value
    return total


def metrics_row(results: dict) -> dict[str, float]:
    """Flat scalars of the "all" row for ``results.csv``: ``box_P`` … ``mask_mAP50_95``,
    ``ripeness_MAE`` and ``fitness`` (NaN where undefined), then each class's ``<class>_box_mAP50_95`` (and
    mask): with a class of a few val instances (a real export's 2 hands) the all-class mean swings with
    that class alone, and the per-class curves show which moved."""
    row = {}
    for kind in ("box", "mask"):
        record = results["all"].get(kind)
        if record is None:
            continue
        for key in METRIC_KEYS:
            value = record.get(key)
            row[f"{kind}_{key}"] = math.nan if value is None else float(value)
    mae = results["all"].get("ripeness_MAE")
    row["ripeness_MAE"] = math.nan if mae is None else float(mae)
    row["fitness"] = fitness(results)
    for name, record in results.items():
        if name == "all" or not isinstance(record, dict):
            continue
        for kind in ("box", "mask"):
            value = (record.get(kind) or {}).get("mAP50_95")
            if kind in results["all"]:
                row[f"{name}_{kind}_mAP50_95"] = math.nan if value is None else float(value)
    return row


@torch.no_grad()
def validate(model: torch.nn.Module, dataset, device: torch.device, *, conf: float = 0.001, iou: float = 0.7,
             max_det: int = 300, multi_label: bool = True, batch: int = 16, max_images: int = 0,
             workers: int = 0, ripe_threshold: float = 0.8, precision=None, plots: str | Path | None = None,
             progress: bool = False, one_to_many: bool = False) -> dict:
    """Score ``model`` on a letterboxing :class:`~harvest.datasets.seg_dataset.YoloSegDataset`.

    Args:
        model: an SRRNet (any variant); put in eval mode here and left so.
        dataset: built with ``augment=False`` (items carry their letterbox parameters).
        conf, iou, max_det, multi_label: post-processing for mAP (low conf, as YOLO validates).
        batch: images per forward pass. max_images: score only the first N images (0: all).
        workers: DataLoader worker processes. precision: the forward pass's
            :class:`~harvest.engine.precision.Precision` (None: fp32); post-processing runs in fp32.
        plots: a folder for the evaluation plots (:mod:`harvest.srrnet.plots`: PR / F1 / P / R curves,
            the detection confusion matrix, label and prediction mosaics); None: no plots.
        progress: a tqdm bar over the batches on a terminal (:func:`harvest.engine.progress.epoch_bar`).
        one_to_many: score a YOLO26-family model's one-to-many head with NMS instead of its one-to-one
            head's top-k (:func:`~harvest.srrnet.postprocess.postprocess`); no effect on YOLO11.

    Returns:
        :meth:`DetectionEvaluator.compute` results (per class name and "all"), plus
        ``"all"["seconds"]``, the wall time.
    """
    from harvest.datasets.seg_dataset import collate
    from harvest.engine.precision import FP32, to_float
    from harvest.engine.progress import epoch_bar
    from harvest.srrnet.metrics import DetectionEvaluator
    from harvest.srrnet.plots import MOSAIC_IMAGES, write_eval_plots
    from harvest.srrnet.postprocess import letterboxes_from_batch, postprocess

    start = time.perf_counter()
    model.eval()
    count = len(dataset) if max_images <= 0 else min(max_images, len(dataset))
    subset = Subset(dataset, range(count))
    # a private generator: iterating this loader must not consume the training RNG streams
    loader = DataLoader(subset, batch_size=max(1, batch), shuffle=False, num_workers=workers,
                        collate_fn=functools.partial(collate, mask_stride=4),
                        generator=torch.Generator().manual_seed(0))
    names = list(dataset.names)
    evaluator = DetectionEvaluator(len(names), names)
    skip = no_ripeness_classes(names)
    index, samples = 0, []
    batches = epoch_bar(loader, len(loader), "val") if progress else loader
    for batch_items in batches:
        images = batch_items["images"].to(device)
        with (precision or FP32).autocast():
            outputs = to_float(model(images))
        detections = postprocess(outputs, tuple(images.shape[-2:]), letterboxes_from_batch(batch_items), conf=conf,
                                 iou=iou, max_det=max_det, ripe_threshold=ripe_threshold,
                                 multi_label=multi_label, no_ripeness_classes=skip,
                                 family=family_of(model), one_to_many=one_to_many)
        for det in detections:
            entry = dataset.entries[index]
            gt, pred = gt_from_entry(entry), det.as_prediction()
            evaluator.add(str(entry.image), gt, pred)
            if plots is not None and len(samples) < MOSAIC_IMAGES:
                samples.append((entry.image, gt, pred))
            index += 1
    results = evaluator.compute()
    if plots is not None:
        write_eval_plots(evaluator, samples, names, plots)
    results["all"]["seconds"] = round(time.perf_counter() - start, 3)
    return results


def evaluate_srrnet(weights: str | Path, data: str | Path, split: str = "val", imgsz: int | None = None,
                    conf: float | None = None, device: str = "cpu", batch: int | None = None,
                    workers: int = 0, multi_label: bool | None = None, dtype: str | None = None,
                    half: bool = False, plots: str | Path | None = None, progress: bool = True,
                    nms: bool = False):
    """``harvest eval srrnet``: a checkpoint on a whole split → the per-class metrics :class:`Table`.

    ``imgsz`` defaults to the training size stored in the checkpoint, ``conf`` to ``val.conf``
    (0.001), ``multi_label`` (NMS keeps one box per anchor and class above ``conf``; False: one per
    anchor, as ultralytics' predict does) to ``val.multi_label``. The checkpoint's classes must match the dataset's names (order included).
    ``dtype`` / ``half``: the forward pass's precision (:func:`harvest.engine.precision.resolve_precision`).
    ``plots``: a folder for the evaluation plots (see :func:`validate`). ``progress``: a bar on a terminal.
    ``nms``: a YOLO26-family checkpoint is scored with its one-to-many head and NMS (ultralytics 8.4's
    default for YOLO26) instead of the one-to-one head's top-k (the paper's, harvest's default and
    what export keeps); YOLO11-family checkpoints always use NMS.

    Raises:
        HarvestError: bad checkpoint, dataset, split or size; class names that differ.
    """
    from harvest.datasets.seg_dataset import YoloSegDataset
    from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
    from harvest.engine.config import run_config
    from harvest.engine.device import select_device
    from harvest.engine.precision import resolve_precision
    from harvest.srrnet.evaluate_detections import detections_table

    ckpt = load_checkpoint(weights, expect={"task": "srrnet"})
    cfg = run_config(ckpt)
    vcfg = cfg["val"]
    size = check_imgsz(int(imgsz if imgsz is not None else cfg["train"]["imgsz"]), "--imgsz")
    threshold = float(conf if conf is not None else vcfg["conf"])
    if not 0.0 <= threshold < 1.0:
        raise HarvestError(f"--conf must be in [0, 1), got {threshold}")
    dev = select_device(device)
    precision = resolve_precision(dtype, half, dev)
    dataset = YoloSegDataset(data, split, size, augment=False)
    check_names(ckpt, dataset.names, weights, dataset.spec.yaml_path)
    model = build_from_checkpoint(ckpt, weights).to(dev)
    end_to_end = family_of(model).end_to_end
    post = cfg["postprocess"]
    multi = bool(vcfg["multi_label"]) if multi_label is None else bool(multi_label)
    results = validate(model, dataset, dev, conf=threshold, iou=float(vcfg["iou"]),
                       max_det=int(vcfg["max_det"]), multi_label=multi,
                       batch=int(batch or vcfg["batch"]), workers=workers,
                       ripe_threshold=float(post["ripe_threshold"]), precision=precision, plots=plots,
                       progress=progress, one_to_many=nms)
    seconds = results["all"].pop("seconds")
    selection = (f"top-{int(vcfg['max_det'])} of the one-to-one scores, no NMS" if end_to_end and not nms else
                 f"{'the one-to-many head, ' if end_to_end else ''}"
                 f"NMS IoU {float(vcfg['iou']):g} {'multi-label' if multi else 'single-label'}")
    notes = [f"{Path(weights).name} ({ckpt['model']}, variant {ckpt['model_kwargs'].get('variant')}), "
             f"imgsz {size}, conf {threshold:g}, {selection}, {precision.name}, {seconds:.1f}s",
             f"fitness (0.1·mAP50 + 0.9·mAP50-95, box + mask) {fitness(results):.4f}",
             "AP: COCO 101-point interpolation, IoU 0.50:0.05:0.95, greedy matching by score"]
    if plots is not None:
        notes.append(f"plots: PR / F1 / P / R curves, confusion matrix and val mosaics in {plots}")
    if dataset.skipped:
        notes.append(f"{dataset.skipped} unusable image(s) of split '{split}' left out (see 'harvest data check')")
    title = f"srrnet {Path(weights).name} on {split} ({results['all']['images']} images)"
    return detections_table(results, dataset.names, title, notes)


def check_imgsz(size: int, option: str = "--imgsz", stride: int = 32) -> int:
    """The network input side: ``size`` rounded up to a multiple of ``stride`` (the coarsest stride),
    with a warning when it changes, as ultralytics does (``--imgsz 100`` → 128).

    Raises:
        HarvestError: ``size`` is not a positive whole number of pixels.
    """
    import sys

    if isinstance(size, bool) or int(size) != size or size < 1:
        raise HarvestError(f"{option} must be a positive number of pixels, got {size}")
    rounded = max(stride, -(-int(size) // stride) * stride)
    if rounded != size:
        print(f"warning: {option} {size} is not a multiple of the network's largest stride {stride}; "
              f"using {rounded}", file=sys.stderr, flush=True)
    return rounded


def check_names(ckpt: dict, names: Sequence[str], weights, data_path) -> None:
    """Refuse a dataset whose class names differ from the checkpoint's."""
    trained = list(ckpt.get("names") or [])
    if trained != list(names):
        raise HarvestError(f"the checkpoint was trained on classes {trained} but the dataset {data_path} has "
                           f"{list(names)}; score it on data with the same classes, or fine-tune with "
                           "'harvest train srrnet --weights' first", weights)
