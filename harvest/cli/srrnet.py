"""``harvest train|eval|predict|info srrnet``, ``eval detections``, ``reproduce perception`` (harvest.srrnet)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from harvest.cli.common import (DtypeOption, HalfOption, OutOption, SetOption, emit, eval_app, info_app, predict_app,
                                reproduce_app, train_app, check_table_out, resume_folder)
from harvest.errors import HarvestError

# -- train / eval / predict srrnet, reproduce perception (srrnet/train.py, val.py, predict.py, reproduce.py) --


def _echo_root(data: Optional[Path]) -> None:
    """Print the dataset root actually read (and a warning when 'path:' leaves the YAML's folder)."""
    from harvest.datasets.yolo import load_data_yaml

    if data is None:
        return
    for line in load_data_yaml(data).root_lines():
        typer.echo(line, err=line.startswith("warning:"))


@train_app.command("srrnet")
def train_srrnet_cmd(
    data: Optional[Path] = typer.Option(None, "--data", help="Dataset YAML (path, train, val, names) or a folder "
                                                             "holding one; optional with --resume."),
    arch: Optional[str] = typer.Option(None, "--arch", help="yolo11 (the paper's SRR-Net, default) or yolo26 "
                                                            "(end-to-end, NMS-free); config key model.arch."),
    model: Optional[str] = typer.Option(None, "--model", help="Scale n, s or m (default n)."),
    variant: Optional[str] = typer.Option(None, "--variant", help="srr (boxes+masks+ripeness), seg or det."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Epochs (default: configs/srrnet.yaml, 100)."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Square input side in pixels (640); rounded up to a multiple of 32."),
    batch: Optional[int] = typer.Option(None, "--batch", help="Images per optimizer step, all processes (16)."),
    device: Optional[str] = typer.Option(None, "--device", help="auto | cpu | mps | cuda | cuda:N | N | 0,1 (torchrun) (default auto: the first GPU, else the CPU)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed of init, augmentation and data order (0)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Run folder (default runs/srrnet/exp*)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out exactly from weights/last.pt."),
    weights: Optional[Path] = typer.Option(None, "--weights", help="Initialise from a local checkpoint (layers "
                                                                   "that do not fit, e.g. another class head, "
                                                                   "are re-initialised and listed)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="DataLoader worker processes (default 0)."),
    overrides: Optional[List[str]] = SetOption,
) -> None:
    """Train SRR-Net (detection + segmentation + ripeness); under torchrun, one process per GPU (DDP)."""
    from harvest.srrnet.train import train_srrnet

    run = resume_folder(resume, out)
    _echo_root(data)
    result = train_srrnet(data, arch=arch, model=model, variant=variant, epochs=epochs, imgsz=imgsz, batch=batch,
                          device=device, seed=seed, workers=workers, out=out, resume=run,
                          weights=weights, overrides=overrides or [])
    if result["table"] is not None:
        emit(result["table"], None)
        typer.echo(f"best fitness {result['best_fitness']:.4f}; weights in {result['run_dir']}/weights/")


@eval_app.command("srrnet")
def eval_srrnet_cmd(
    weights: Path = typer.Option(..., "--weights", help="Checkpoint from 'harvest train srrnet' (best.pt)."),
    data: Path = typer.Option(..., "--data", help="Dataset YAML (or a folder holding one) with the labels."),
    split: str = typer.Option("val", "--split", help="Split to score: val, train or test."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Input side in pixels (default: the training size; rounded up to a multiple of 32)."),
    conf: Optional[float] = typer.Option(None, "--conf", help="Score threshold (default 0.001, for mAP)."),
    device: str = typer.Option("auto", "--device", help="auto (first GPU, else CPU) | cpu | mps | cuda | cuda:N | N."),
    multi_label: Optional[bool] = typer.Option(None, "--multi-label/--single-label",
                                               help="NMS: a box per anchor and class above --conf (multi-label, "
                                                    "YOLO val) or one per anchor (ultralytics predict). "
                                                    "Default: the run's val.multi_label."),
    half: bool = HalfOption,
    dtype: Optional[str] = DtypeOption,
    out: Optional[Path] = OutOption,
    plots: Optional[Path] = typer.Option(None, "--plots", help="New or empty folder for the PR / F1 / P / R curves, "
                                         "the confusion matrix and the val mosaics."),
    nms: bool = typer.Option(False, "--nms", help="YOLO26 family: score the one-to-many head with NMS (ultralytics "
                             "8.4's default for YOLO26) instead of the one-to-one head's top-k (the paper's, "
                             "and what export keeps). YOLO11 family: always NMS."),
) -> None:
    """Box and mask P, R, mAP50, mAP50-95 and ripeness MAE per class and overall."""
    from harvest.srrnet.val import evaluate_srrnet

    check_table_out(out)
    if plots is not None and plots.exists() and (not plots.is_dir() or any(plots.iterdir())):
        raise HarvestError("--plots must name a new or empty folder (eval never replaces files)", plots)
    _echo_root(data)
    emit(evaluate_srrnet(weights, data, split, imgsz=imgsz, conf=conf, device=device, multi_label=multi_label,
                         dtype=dtype, half=half, plots=plots, nms=nms), out)


@predict_app.command("srrnet")
def predict_srrnet_cmd(
    weights: Path = typer.Option(..., "--weights", help="Checkpoint from 'harvest train srrnet'."),
    source: Path = typer.Option(..., "--source", help="An image, a folder of images, or a video file."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output folder, new or empty (default runs/predict/exp*)."),
    exist_ok: bool = typer.Option(False, "--exist-ok", help="Write into an existing, non-empty --out."),
    conf: Optional[float] = typer.Option(None, "--conf", help="Score threshold (default 0.25)."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Input side in pixels (default: the training size; rounded up to a multiple of 32)."),
    save_coco: bool = typer.Option(False, "--save-coco", help="Also write predictions.json (COCO results, "
                                                              "scoreable by 'harvest eval detections')."),
    device: str = typer.Option("auto", "--device", help="auto (first GPU, else CPU) | cpu | mps | cuda | cuda:N | N."),
    half: bool = HalfOption,
    dtype: Optional[str] = DtypeOption,
    nms: bool = typer.Option(False, "--nms", help="YOLO26 family: the one-to-many head with NMS (ultralytics 8.4's "
                             "default for YOLO26) instead of the one-to-one head's top-k. YOLO11: always NMS."),
) -> None:
    """Annotated images/video plus one JSON per image (boxes, polygons, scores, classes, ripeness, ripe)."""
    from harvest.srrnet.predict import predict_srrnet

    summary = predict_srrnet(weights, source, out=out, conf=conf, imgsz=imgsz, save_coco=save_coco, device=device,
                             dtype=dtype, half=half, exist_ok=exist_ok, nms=nms)
    typer.echo(summary.to_text())


@reproduce_app.command("perception")
def reproduce_perception_cmd(
    data: Path = typer.Option(..., "--data", help="FaultData (or SnapData) dataset YAML or folder."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Epochs for each of det, seg and srr."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Input side in pixels (rounded up to a multiple of 32)."),
    model: str = typer.Option("n", "--model", help="Scale n, s or m for all three."),
    batch: Optional[int] = typer.Option(None, "--batch", help="Images per optimizer step."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed shared by the three runs."),
    device: Optional[str] = typer.Option(None, "--device", help="auto | cpu | cuda | cuda:N (default auto)."),
    runs: Optional[Path] = typer.Option(None, "--runs", help="Folder for the three runs (default runs/perception*)."),
    out: Optional[Path] = OutOption,
) -> None:
    """Train YOLOv11-like det, YOLOv11-seg-like seg and SRR-Net on the same data and budget; paper's table beside."""
    from harvest.srrnet.reproduce import reproduce_perception

    check_table_out(out)
    emit(reproduce_perception(data, epochs=epochs, imgsz=imgsz, model=model, batch=batch, seed=seed,
                              device=device, runs=runs), out)


# -- info srrnet (srrnet/info.py) --


@info_app.command("srrnet")
def info_srrnet_cmd(
    arch: str = typer.Option("yolo11", "--arch", help="yolo11 (the paper's SRR-Net) or yolo26 (end-to-end)."),
    model: str = typer.Option("n", "--model", help="Scale: n, s or m (YOLO11's multipliers)."),
    variant: str = typer.Option("srr", "--variant", help="srr (boxes+masks+ripeness), seg (boxes+masks) or det."),
    nc: int = typer.Option(2, "--nc", help="Number of classes (FaultData: 2, strawberry and hand)."),
    imgsz: int = typer.Option(640, "--imgsz", help="Square input size in pixels for GFLOPs (multiple of 32)."),
    out: Optional[Path] = OutOption,
) -> None:
    """Parameters (and, for yolo26, after fuse()), GFLOPs at --imgsz and a per-layer summary of SRR-Net."""
    from harvest.srrnet.info import srrnet_info

    check_table_out(out)
    emit(srrnet_info(model, variant, nc, imgsz, arch=arch), out)


# -- eval detections (srrnet/metrics.py, coco.py, evaluate_detections.py) --


@eval_app.command("detections")
def eval_detections_cmd(
    pred: Path = typer.Argument(..., metavar="PRED.json",
                                help="COCO results JSON: image_id = image file stem, category_id, "
                                     "bbox [x, y, w, h] px, score, optional segmentation and ripeness."),
    data: Path = typer.Option(..., "--data", help="Dataset YAML (or a folder holding one) with the labels."),
    split: str = typer.Option("val", "--split", help="Split whose labels are the ground truth."),
    category_offset: int = typer.Option(1, "--category-offset",
                                        help="class id = category_id - offset: 1 for COCO's 1-based ids "
                                             "(harvest predict --save-coco, data export-coco), 0 for "
                                             "0-based ids."),
    out: Optional[Path] = OutOption,
) -> None:
    """Score a COCO results file (from any tool) with SRR-Net's metrics: box/mask P, R, mAP50, mAP50-95, ripeness MAE."""
    from harvest.srrnet.evaluate_detections import eval_detections_table

    check_table_out(out)
    emit(eval_detections_table(pred, data, split, category_offset), out)


