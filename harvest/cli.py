"""The ``harvest`` command line (typer): parse, call one library function, print. No logic here.

Library modules are imported inside each command so ``harvest --help`` and the torch-free
runtime commands start fast. Every user error is a ``HarvestError``: one ``error:`` line on
stderr and exit status 2; ``HARVEST_DEBUG=1`` shows the traceback instead.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import List, Optional

import typer
from typer.core import TyperGroup

from harvest import __version__
from harvest.errors import HarvestError

# OpenMP threads that spin while waiting stall 10-40x when the CPU is shared (a robot PC running
# other nodes, CI); torch is imported later, inside the commands, so this default takes effect.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


class _HarvestGroup(TyperGroup):
    """Root group: turns HarvestError and click usage errors into one ``error:`` line, exit 2."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        debug = os.environ.get("HARVEST_DEBUG") == "1"
        try:
            rv = super().main(args=args, prog_name=prog_name, complete_var=complete_var,
                              standalone_mode=False, **extra)
        except HarvestError as exc:
            if debug:
                raise
            typer.echo(f"error: {exc}", err=True)
            sys.exit(2)
        except typer.Abort:
            typer.echo("error: interrupted", err=True)
            sys.exit(130)
        except Exception as exc:
            # click's usage errors (typer vendors click; match by shape, not by private import)
            if debug or not (hasattr(exc, "format_message") and hasattr(exc, "exit_code")):
                raise
            if type(exc).__name__ == "NoArgsIsHelpError":  # bare `harvest` / `harvest train`: show help
                typer.echo(exc.format_message())
                sys.exit(0)
            ctx = getattr(exc, "ctx", None)
            where = ctx.command_path if ctx is not None else "harvest"
            typer.echo(f"error: {exc.format_message()} (see '{where} --help')", err=True)
            sys.exit(2)
        code = rv if isinstance(rv, int) else 0
        if standalone_mode:
            sys.exit(code)
        return code


_SETTINGS = {"help_option_names": ["-h", "--help"]}

app = typer.Typer(cls=_HarvestGroup, add_completion=False, no_args_is_help=True,
                  pretty_exceptions_enable=False, rich_markup_mode=None, context_settings=_SETTINGS,
                  help="Train, evaluate and run the HarvestFlex fault-diagnosis and self-recovery method.")


def _group(help_text: str) -> typer.Typer:
    return typer.Typer(no_args_is_help=True, pretty_exceptions_enable=False, rich_markup_mode=None,
                       context_settings=_SETTINGS, help=help_text)


data_app = _group("Synthetic data, dataset checks, Labelme import.")
train_app = _group("Train SRR-Net, the grasp classifier or the slip classifier.")
eval_app = _group("Score models and prediction files against labelled data.")
predict_app = _group("Run a trained model on images or video.")
extract_app = _group("Derive datasets from model outputs.")
export_app = _group("Export models to TorchScript or ONNX for a robot.")
info_app = _group("Parameter counts, GFLOPs and layer summaries.")
reproduce_app = _group("Reproduce the paper's tables (measured beside paper).")
for _name, _sub in [("data", data_app), ("train", train_app), ("eval", eval_app), ("predict", predict_app),
                    ("extract", extract_app), ("export", export_app), ("info", info_app),
                    ("reproduce", reproduce_app)]:
    app.add_typer(_sub, name=_name)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"harvest {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """harvest: HarvestFlex fault diagnosis and self-recovery toolkit."""


def emit(tables, out: Optional[Path]) -> None:
    """Print table(s) to the terminal and, with ``--out``, write them by extension."""
    from harvest.engine.tables import Table, write_tables

    items = [tables] if isinstance(tables, Table) else list(tables)
    for t in items:
        typer.echo(t.to_terminal())
        typer.echo("")
    if out is not None:
        written = write_tables(items, out)
        typer.echo(f"wrote {written}")


OutOption = typer.Option(None, "--out", help="Also write the table(s) to FILE (.json, .csv or .md).")
SetOption = typer.Option(None, "--set", help="Override a config key: --set a.b=value (repeatable).")

# ---------------------------------------------------------------------------------------------
# runtime: simulate, reproduce compensation / cycle-time / success-rate   (harvest.runtime)
# ---------------------------------------------------------------------------------------------

GraspWeightsOption = typer.Option(None, "--grasp-weights", help="Grasp model (best.pt or .torchscript): "
                                  "decide on synthetic deflating frames instead of the configured confusion.")
SlipWeightsOption = typer.Option(None, "--slip-weights", help="Slip LSTM (best.pt or .torchscript): decide on "
                                 "synthetic snap-off episodes instead of the configured confusion.")
SnapWeightsOption = typer.Option(None, "--snap-weights", help="SnapData SRR-Net: extract the slip features from "
                                 "the rendered frames (default: the episodes' ground-truth features).")


@app.command("simulate")
def simulate_cmd(
    cycles: int = typer.Option(100, "--cycles", help="Cycles to simulate (scenarios drawn by the config's weights)."),
    seed: int = typer.Option(0, "--seed", help="Same seed, same cycles."),
    overrides: Optional[List[str]] = SetOption,
    out: Optional[Path] = typer.Option(None, "--out", help="Write one row per cycle to FILE.csv."),
    grasp_weights: Optional[Path] = GraspWeightsOption,
    slip_weights: Optional[Path] = SlipWeightsOption,
    snap_weights: Optional[Path] = SnapWeightsOption,
) -> None:
    """Simulate harvesting cycles through the real controller; print a per-scenario summary."""
    from harvest.runtime.models import ModelWeights
    from harvest.runtime.reproduce_cycles import simulate_report

    weights = ModelWeights(grasp_weights, slip_weights, snap_weights)
    emit(simulate_report(cycles, seed, overrides or [], out, weights=weights), None)


@reproduce_app.command("compensation")
def reproduce_compensation_cmd(
    trigger: Optional[str] = typer.Option(None, "--trigger", help="any (Table 2, default) | per_axis (equations)."),
    tolerance: Optional[float] = typer.Option(None, "--tolerance", help="Tolerance in mm (default 10)."),
    trials: Optional[Path] = typer.Option(None, "--trials", help="Your own trials CSV in Table 2's column layout."),
    overrides: Optional[List[str]] = SetOption,
    out: Optional[Path] = OutOption,
) -> None:
    """Table 2: compensate the 20 trials and compare points and MAE/SD with the paper's."""
    from harvest.engine.tables import check_out_path
    from harvest.runtime.reproduce_compensation import compensation_report

    if out is not None:
        check_out_path(out)
    emit(compensation_report(trigger, tolerance, overrides or [], trials), out)


@reproduce_app.command("cycle-time")
def reproduce_cycle_time_cmd(
    cycles: int = typer.Option(2000, "--cycles", help="Simulated cycles."),
    seed: int = typer.Option(0, "--seed", help="Same seed, same table."),
    overrides: Optional[List[str]] = SetOption,
    out: Optional[Path] = OutOption,
) -> None:
    """Harvesting time per stage and path: simulated mean ± SD beside the paper's."""
    from harvest.engine.tables import check_out_path
    from harvest.runtime.reproduce_cycles import cycle_time_report

    if out is not None:
        check_out_path(out)
    emit(cycle_time_report(cycles, seed, overrides or []), out)


@reproduce_app.command("success-rate")
def reproduce_success_rate_cmd(
    trials: int = typer.Option(1000, "--trials", help="Simulated trials per scenario."),
    seed: int = typer.Option(0, "--seed", help="Same seed, same table."),
    overrides: Optional[List[str]] = SetOption,
    out: Optional[Path] = OutOption,
    grasp_weights: Optional[Path] = GraspWeightsOption,
    slip_weights: Optional[Path] = SlipWeightsOption,
    snap_weights: Optional[Path] = SnapWeightsOption,
) -> None:
    """Field success of the recovery responses (configured confusions or real models), beside the paper."""
    from harvest.engine.tables import check_out_path
    from harvest.runtime.models import ModelWeights
    from harvest.runtime.reproduce_cycles import success_rate_table

    if out is not None:
        check_out_path(out)
    weights = ModelWeights(grasp_weights, slip_weights, snap_weights)
    emit(success_rate_table(trials, seed, overrides or [], weights=weights), out)


# ---------------------------------------------------------------------------------------------
# data: synth / check / labelme   (harvest.datasets)
# ---------------------------------------------------------------------------------------------

@data_app.command("synth")
def data_synth(
    kind: str = typer.Argument(..., help="fault | grasp | snap | slip."),
    out: Path = typer.Option(..., "--out", help="New, empty folder to write the dataset into."),
    train: Optional[int] = typer.Option(None, "--train", help="Train images (slip: sequences). Default: paper's size."),
    val: Optional[int] = typer.Option(None, "--val", help="Val images (slip: sequences). Default: paper's size."),
    size: Optional[str] = typer.Option(None, "--size", help="S or WxH pixels (default 640x480; slip 160x120 masks)."),
    seed: int = typer.Option(0, "--seed", help="Same seed, byte-identical files."),
) -> None:
    """Generate synthetic FaultData, GraspData, SnapData or SlipData in the paper's formats."""
    from harvest.datasets.synth import generate, summary_table

    emit(summary_table(generate(kind, out, train, val, size, seed)), None)


@data_app.command("check")
def data_check(
    data: Path = typer.Argument(..., help="Data YAML or folder (fault/snap), GraspData folder, or SlipData CSV."),
    kind: Optional[str] = typer.Option(None, "--kind", help="fault|grasp|snap|slip (detected when omitted)."),
    strict: bool = typer.Option(False, "--strict", help="Exit with status 2 when any problem is found."),
) -> None:
    """Validate every image and label; print one line per problem and a summary. Changes nothing."""
    from harvest.datasets.check import check_dataset

    report = check_dataset(data, kind)
    typer.echo(report.to_text())
    if strict and not report.ok:  # the contract's one error line, after the listed problems
        raise HarvestError(f"{len(report.problems)} problem(s) found (--strict); fix the files listed above",
                           report.data)


@data_app.command("labelme")
def data_labelme(
    src: Path = typer.Argument(..., help="Folder of Labelme 5.x JSON files (searched recursively)."),
    out: Path = typer.Option(..., "--out", help="New, empty folder for the FaultData layout."),
    val_fraction: float = typer.Option(0.2, "--val-fraction", help="Share of images in the val split."),
    seed: int = typer.Option(0, "--seed", help="Seed of the train/val split."),
) -> None:
    """Convert Labelme polygons/rectangles (+ ripeness) to FaultData with a data YAML. Copies images."""
    from harvest.datasets.labelme import convert_labelme

    typer.echo(convert_labelme(src, out, val_fraction, seed).to_text())


# ---------------------------------------------------------------------------------------------
# srrnet: train / eval / eval detections / predict / info / reproduce perception   (harvest.srrnet)
# ---------------------------------------------------------------------------------------------

# -- train / eval / predict srrnet, reproduce perception (srrnet/train.py, val.py, predict.py, reproduce.py) --


@train_app.command("srrnet")
def train_srrnet_cmd(
    data: Optional[Path] = typer.Option(None, "--data", help="Dataset YAML (path, train, val, names) or a folder "
                                                             "holding one; optional with --resume."),
    model: Optional[str] = typer.Option(None, "--model", help="Scale n, s or m (default n)."),
    variant: Optional[str] = typer.Option(None, "--variant", help="srr (boxes+masks+ripeness), seg or det."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Epochs (default: configs/srrnet.yaml, 100)."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Square input side in pixels, multiple of 32 (640)."),
    batch: Optional[int] = typer.Option(None, "--batch", help="Images per optimizer step, all processes (16)."),
    device: Optional[str] = typer.Option(None, "--device", help="cpu | cuda | cuda:N (default cpu)."),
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

    if resume and out is None:
        raise HarvestError("--resume needs --out RUN_DIR: the run folder to continue")
    result = train_srrnet(data, model=model, variant=variant, epochs=epochs, imgsz=imgsz, batch=batch,
                          device=device, seed=seed, workers=workers, out=out, resume=out if resume else None,
                          weights=weights, overrides=overrides or [])
    if result["table"] is not None:
        emit(result["table"], None)
        typer.echo(f"best fitness {result['best_fitness']:.4f}; weights in {result['run_dir']}/weights/")


@eval_app.command("srrnet")
def eval_srrnet_cmd(
    weights: Path = typer.Option(..., "--weights", help="Checkpoint from 'harvest train srrnet' (best.pt)."),
    data: Path = typer.Option(..., "--data", help="Dataset YAML (or a folder holding one) with the labels."),
    split: str = typer.Option("val", "--split", help="Split to score: val, train or test."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Input side in pixels (default: the training size)."),
    conf: Optional[float] = typer.Option(None, "--conf", help="Score threshold (default 0.001, for mAP)."),
    device: str = typer.Option("cpu", "--device", help="cpu | cuda | cuda:N."),
    out: Optional[Path] = OutOption,
) -> None:
    """Box and mask P, R, mAP50, mAP50-95 and ripeness MAE per class and overall."""
    from harvest.engine.tables import check_out_path
    from harvest.srrnet.val import evaluate_srrnet

    if out is not None:
        check_out_path(out)
    emit(evaluate_srrnet(weights, data, split, imgsz=imgsz, conf=conf, device=device), out)


@predict_app.command("srrnet")
def predict_srrnet_cmd(
    weights: Path = typer.Option(..., "--weights", help="Checkpoint from 'harvest train srrnet'."),
    source: Path = typer.Option(..., "--source", help="An image, a folder of images, or a video file."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default runs/predict/exp*)."),
    conf: Optional[float] = typer.Option(None, "--conf", help="Score threshold (default 0.25)."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Input side in pixels (default: the training size)."),
    save_coco: bool = typer.Option(False, "--save-coco", help="Also write predictions.json (COCO results, "
                                                              "scoreable by 'harvest eval detections')."),
    device: str = typer.Option("cpu", "--device", help="cpu | cuda | cuda:N."),
) -> None:
    """Annotated images/video plus one JSON per image (boxes, polygons, scores, classes, ripeness, ripe)."""
    from harvest.srrnet.predict import predict_srrnet

    summary = predict_srrnet(weights, source, out=out, conf=conf, imgsz=imgsz, save_coco=save_coco, device=device)
    typer.echo(summary.to_text())


@reproduce_app.command("perception")
def reproduce_perception_cmd(
    data: Path = typer.Option(..., "--data", help="FaultData (or SnapData) dataset YAML or folder."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Epochs for each of det, seg and srr."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Input side in pixels (multiple of 32)."),
    model: str = typer.Option("n", "--model", help="Scale n, s or m for all three."),
    batch: Optional[int] = typer.Option(None, "--batch", help="Images per optimizer step."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed shared by the three runs."),
    device: Optional[str] = typer.Option(None, "--device", help="cpu | cuda | cuda:N."),
    runs: Optional[Path] = typer.Option(None, "--runs", help="Folder for the three runs (default runs/perception*)."),
    out: Optional[Path] = OutOption,
) -> None:
    """Train YOLOv11-like det, YOLOv11-seg-like seg and SRR-Net on the same data and budget; paper's table beside."""
    from harvest.engine.tables import check_out_path
    from harvest.srrnet.reproduce import reproduce_perception

    if out is not None:
        check_out_path(out)
    emit(reproduce_perception(data, epochs=epochs, imgsz=imgsz, model=model, batch=batch, seed=seed,
                              device=device, runs=runs), out)


# -- info srrnet (srrnet/info.py) --


@info_app.command("srrnet")
def info_srrnet_cmd(
    model: str = typer.Option("n", "--model", help="Scale: n, s or m (YOLO11's multipliers)."),
    variant: str = typer.Option("srr", "--variant", help="srr (boxes+masks+ripeness), seg (boxes+masks) or det."),
    nc: int = typer.Option(2, "--nc", help="Number of classes (FaultData: 2, strawberry and hand)."),
    imgsz: int = typer.Option(640, "--imgsz", help="Square input size in pixels for GFLOPs (multiple of 32)."),
    out: Optional[Path] = OutOption,
) -> None:
    """Parameters, GFLOPs at --imgsz and a per-layer summary of SRR-Net."""
    from harvest.engine.tables import check_out_path
    from harvest.srrnet.info import srrnet_info

    if out is not None:
        check_out_path(out)
    emit(srrnet_info(model, variant, nc, imgsz), out)


# -- eval detections (srrnet/metrics.py, coco.py, evaluate_detections.py) --


@eval_app.command("detections")
def eval_detections_cmd(
    pred: Path = typer.Argument(..., metavar="PRED.json",
                                help="COCO results JSON: image_id = image file stem, category_id, "
                                     "bbox [x, y, w, h] px, score, optional segmentation and ripeness."),
    data: Path = typer.Option(..., "--data", help="Dataset YAML (or a folder holding one) with the labels."),
    split: str = typer.Option("val", "--split", help="Split whose labels are the ground truth."),
    category_offset: int = typer.Option(0, "--category-offset",
                                        help="class id = category_id - offset: 0 for the dataset's ids "
                                             "(harvest predict --save-coco), 1 for 1-based COCO ids."),
    out: Optional[Path] = OutOption,
) -> None:
    """Score a COCO results file (from any tool) with SRR-Net's metrics: box/mask P, R, mAP50, mAP50-95, ripeness MAE."""
    from harvest.engine.tables import check_out_path
    from harvest.srrnet.evaluate_detections import eval_detections_table

    if out is not None:
        check_out_path(out)
    emit(eval_detections_table(pred, data, split, category_offset), out)


# ---------------------------------------------------------------------------------------------
# classifiers: train / eval / info grasp|slip, extract slip-features   (harvest.classifiers)
# ---------------------------------------------------------------------------------------------

# -- slip (classifiers/slip.py, train_slip.py, eval_slip.py) --


@train_app.command("slip")
def train_slip_cmd(
    data: Path = typer.Option(..., "--data", help="SlipData CSV (sequence,frame,7 features,label)."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Epochs (default: configs/slip.yaml, 40)."),
    batch: Optional[int] = typer.Option(None, "--batch", help="Windows per optimizer step (default 64)."),
    device: Optional[str] = typer.Option(None, "--device", help="cpu | cuda | cuda:N (default cpu)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed of split, oversampling, init and data order."),
    out: Optional[Path] = typer.Option(None, "--out", help="Run folder (default runs/slip/exp*)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out from weights/last.pt."),
    weights: Optional[Path] = typer.Option(None, "--weights", help="Initial weights (slip checkpoint)."),
    overrides: Optional[List[str]] = SetOption,
    paper_protocol: bool = typer.Option(False, "--paper-protocol",
                                        help="Oversample before the 7:3 split like the paper (inflates scores)."),
) -> None:
    """Train the slip LSTM: windows of 5 frames, label from the next 3, split by sequence."""
    from harvest.classifiers.train_slip import train_slip

    result = train_slip(data, out=out, resume=resume, weights=weights, overrides=overrides or [], epochs=epochs,
                        batch=batch, device=device, seed=seed, paper_protocol=True if paper_protocol else None,
                        log=typer.echo)
    typer.echo(f"best validation macro-F1 {result['best_fitness']:.4f}; weights in {result['run_dir']}/weights/")


@eval_app.command("slip")
def eval_slip_cmd(
    weights: Path = typer.Option(..., "--weights", help="Checkpoint from 'harvest train slip'."),
    data: Path = typer.Option(..., "--data", help="SlipData CSV."),
    out: Optional[Path] = OutOption,
    split: str = typer.Option("auto", "--split",
                              help="val (the run's validation windows) | all (every window) | auto."),
    plots: Optional[Path] = typer.Option(None, "--plots", help="Folder for per-sequence probability PNGs."),
    max_plots: int = typer.Option(12, "--max-plots", help="Sequences to plot (0: none)."),
) -> None:
    """Per-class P/R/F1 beside the paper's, confusion matrix, per-sequence probability plots."""
    from harvest.classifiers.eval_slip import evaluate_slip
    from harvest.engine.tables import check_out_path

    if out is not None:
        check_out_path(out)
    tables, info = evaluate_slip(weights, data, split=split, out=out, plots=plots, max_plots=max_plots)
    emit(tables, out)
    if info["plots"]:
        typer.echo(f"wrote {len(info['plots'])} sequence plot(s) to {info['plot_dir']}")


@info_app.command("slip")
def info_slip_cmd(out: Optional[Path] = OutOption) -> None:
    """Parameters and FLOPs of the slip LSTM, per layer."""
    from harvest.classifiers.slip import slip_info

    emit(slip_info(), out)


# -- extract slip-features (classifiers/extract.py, adapters.py) --


@extract_app.command("slip-features")
def extract_slip_features_cmd(
    weights: Path = typer.Option(..., "--weights", help="SRR-Net fine-tuned on SnapData (best.pt or .torchscript)."),
    source: Path = typer.Option(..., "--source", help="Sequences folder: states.csv (as 'data synth snap' "
                                                      "writes), <seq>_f<frame>.jpg files, or one folder per sequence."),
    out: Path = typer.Option(..., "--out", help="SlipData CSV to write."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Network input side (default: the training size)."),
    conf: Optional[float] = typer.Option(None, "--conf", help="Detection score threshold (default 0.25)."),
    truth: Optional[Path] = typer.Option(None, "--truth", help="Ground-truth SlipData CSV of the same frames "
                                                               "(default: slip.csv in --source, if any)."),
    table_out: Optional[Path] = typer.Option(None, "--report", help="Also write the report table (.json/.csv/.md)."),
) -> None:
    """Per frame: SRR-Net masks -> the 7 SlipData features; write SlipData, compare with ground truth."""
    from harvest.classifiers.extract import extract_slip_features
    from harvest.engine.tables import check_out_path

    if table_out is not None:
        check_out_path(table_out)
    emit(extract_slip_features(weights, source, out, imgsz=imgsz, conf=conf, truth=truth), table_out)


# -- grasp (classifiers/grasp.py, train_grasp.py, eval_grasp.py) --


@train_app.command("grasp")
def train_grasp_cmd(
    data: Optional[Path] = typer.Option(None, "--data", help="GraspData folder: train/ and val/ with 0_ripe/, "
                                                             "1_empty/, 2_unripe/ (or 0/, 1/, 2/)."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Epochs (default: configs/grasp.yaml, 30)."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Square input side in pixels (default 224)."),
    batch: Optional[int] = typer.Option(None, "--batch", help="Images per optimizer step (default 32)."),
    device: Optional[str] = typer.Option(None, "--device", help="cpu | cuda | cuda:N (default cpu)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed of init, augmentation and data order."),
    deterministic: Optional[bool] = typer.Option(None, "--deterministic/--no-deterministic",
                                                 help="torch deterministic algorithms (exact on GPU, slower)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Run folder (default runs/grasp/exp*)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out exactly from weights/last.pt."),
    weights: Optional[Path] = typer.Option(None, "--weights", help="Local ImageNet MobileNetV3-Small state dict "
                                                                   "to start from (class layer re-initialised)."),
    overrides: Optional[List[str]] = SetOption,
) -> None:
    """Train the grasp classifier (MobileNetV3-Small, 3 classes) on GraspData."""
    from harvest.classifiers.train_grasp import train_grasp

    if resume and out is None:
        raise HarvestError("--resume needs --out RUN_DIR: the run folder to continue")
    result = train_grasp(data, epochs=epochs, imgsz=imgsz, batch=batch, device=device, seed=seed,
                         deterministic=deterministic, out=out, resume=out if resume else None, weights=weights,
                         overrides=overrides or [])
    typer.echo(f"best validation accuracy {result['best_fitness']:.4f}; weights in {result['run_dir']}/weights/")


@eval_app.command("grasp")
def eval_grasp_cmd(
    weights: Path = typer.Option(..., "--weights", help="Checkpoint from 'harvest train grasp' (best.pt)."),
    data: Path = typer.Option(..., "--data", help="GraspData folder (its val/ is scored) or one split folder."),
    split: str = typer.Option("val", "--split", help="Split folder under --data to score."),
    device: str = typer.Option("cpu", "--device", help="cpu | cuda | cuda:N."),
    confusion: Optional[Path] = typer.Option(None, "--confusion", help="Also draw the confusion matrix to PNG."),
    out: Optional[Path] = OutOption,
) -> None:
    """Per-class P, R, F1, accuracy and confusion matrix beside the paper's values."""
    from harvest.classifiers.eval_grasp import evaluate_grasp
    from harvest.engine.tables import check_out_path

    if out is not None:
        check_out_path(out)
    emit(evaluate_grasp(weights, data, split=split, device=device, confusion_png=confusion), out)


@info_app.command("grasp")
def info_grasp_cmd(
    imgsz: int = typer.Option(224, "--imgsz", help="Square input side in pixels for GFLOPs."),
    nc: int = typer.Option(3, "--nc", help="Number of classes (GraspData: 3)."),
    out: Optional[Path] = OutOption,
) -> None:
    """Parameters, GFLOPs at --imgsz and a per-stage summary of the grasp classifier."""
    from harvest.classifiers.grasp import grasp_info
    from harvest.engine.tables import check_out_path

    if out is not None:
        check_out_path(out)
    emit(grasp_info(imgsz, nc), out)


# ---------------------------------------------------------------------------------------------
# export, demo, reproduce all
# ---------------------------------------------------------------------------------------------

# -- export (harvest/export/) --

ExportWeights = typer.Option(..., "--weights", help="Checkpoint from 'harvest train' (weights/best.pt).")
ExportFormat = typer.Option("torchscript", "--format", help="torchscript | onnx (onnx needs harvestflex[export]).")
ExportOut = typer.Option(None, "--out", help="Output file (default: the weights' path with .torchscript/.onnx).")


def _export(task: str, weights: Path, fmt: str, out: Optional[Path], imgsz: Optional[int]) -> None:
    from harvest.export.export import export_model, summary_lines

    result = export_model(task, weights, fmt, out=out, imgsz=imgsz)
    for line in summary_lines(result):
        typer.echo(line)
    if not result.parity_ok:
        typer.echo(f"warning: exported outputs differ from the eager model beyond {result.tolerance:.0e}",
                   err=True)


@export_app.command("srrnet")
def export_srrnet_cmd(weights: Path = ExportWeights, fmt: str = ExportFormat, out: Optional[Path] = ExportOut,
                      imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Square input side, multiple "
                                                          "of 32 (default: the run's train.imgsz).")) -> None:
    """SRR-Net -> per-anchor decoded boxes, scores, mask coefficients, ripeness + prototypes."""
    _export("srrnet", weights, fmt, out, imgsz)


@export_app.command("grasp")
def export_grasp_cmd(weights: Path = ExportWeights, fmt: str = ExportFormat, out: Optional[Path] = ExportOut,
                     imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Square input side "
                                                         "(default: the run's train.imgsz).")) -> None:
    """Grasp classifier -> logits (3 classes); ImageNet normalisation in the metadata."""
    _export("grasp", weights, fmt, out, imgsz)


@export_app.command("slip")
def export_slip_cmd(weights: Path = ExportWeights, fmt: str = ExportFormat, out: Optional[Path] = ExportOut,
                    imgsz: Optional[int] = typer.Option(None, "--imgsz", hidden=True)) -> None:
    """Slip LSTM -> logits (3 classes); feature mean/std and window length in the metadata."""
    _export("slip", weights, fmt, out, imgsz)


# -- demo, reproduce all / grasp / slip (harvest/demo.py, harvest/reproduce_all.py) --


@app.command("demo")
def demo_cmd(
    out: Optional[Path] = typer.Option(None, "--out", help="New or empty folder (default runs/demo, runs/demo2, ...)."),
    profile: str = typer.Option("quick", "--profile", help="quick (2 CPU cores, ~15 min) | paper (paper's sizes, GPU)."),
    overrides: Optional[List[str]] = SetOption,
) -> None:
    """Generate the four synthetic datasets, train every model, reproduce every table (configs/demo.yaml)."""
    from harvest.demo import run_demo

    run_demo(out, profile, overrides or [], log=typer.echo)


@reproduce_app.command("all")
def reproduce_all_cmd(
    demo: Optional[Path] = typer.Option(None, "--demo", help="A 'harvest demo' folder: its data and weights."),
    fault_data: Optional[Path] = typer.Option(None, "--fault-data", help="FaultData YAML or folder."),
    fault_weights: Optional[Path] = typer.Option(None, "--fault-weights", help="SRR-Net trained on FaultData."),
    snap_data: Optional[Path] = typer.Option(None, "--snap-data", help="SnapData YAML or folder."),
    snap_weights: Optional[Path] = typer.Option(None, "--snap-weights", help="SRR-Net fine-tuned on SnapData."),
    grasp_data: Optional[Path] = typer.Option(None, "--grasp-data", help="GraspData folder."),
    grasp_weights: Optional[Path] = typer.Option(None, "--grasp-weights", help="Grasp classifier checkpoint."),
    slip_data: Optional[Path] = typer.Option(None, "--slip-data", help="SlipData CSV."),
    slip_weights: Optional[Path] = typer.Option(None, "--slip-weights", help="Slip LSTM checkpoint."),
    cycles: int = typer.Option(2000, "--cycles", help="Simulated cycles for the cycle-time table."),
    trials: int = typer.Option(300, "--trials", help="Simulated trials per scenario for the success-rate table."),
    seed: int = typer.Option(0, "--seed", help="Seed of the simulations."),
    device: str = typer.Option("cpu", "--device", help="cpu | cuda | cuda:N for scoring the models."),
    out: Optional[Path] = typer.Option(None, "--out", help="Folder for <table>.json and <table>.md files."),
    overrides: Optional[List[str]] = SetOption,
) -> None:
    """Every reproduction on given data/weights (or a demo folder); tables whose inputs are missing are skipped."""
    from harvest.reproduce_all import ReproduceInputs, reproduce_all

    inputs = ReproduceInputs.from_demo(demo) if demo is not None else ReproduceInputs()
    inputs = inputs.merged(fault_data=fault_data, fault_weights=fault_weights, snap_data=snap_data,
                           snap_weights=snap_weights, grasp_data=grasp_data, grasp_weights=grasp_weights,
                           slip_data=slip_data, slip_weights=slip_weights)
    if out is None and demo is not None:
        out = demo / "tables"
    results = reproduce_all(inputs, out, cycles=cycles, trials=trials, seed=seed, device=device,
                            overrides=overrides or [], log=lambda m: typer.echo(m, err=True))
    emit([t for tables in results.values() for t in tables], None)
    if out is not None:
        typer.echo(f"wrote {len(results)} table file pairs (.json, .md) to {out}")


@reproduce_app.command("grasp")
def reproduce_grasp_cmd(
    weights: Path = typer.Option(..., "--weights", help="Grasp classifier checkpoint (best.pt)."),
    data: Path = typer.Option(..., "--data", help="GraspData folder (its val/ is scored)."),
    device: str = typer.Option("cpu", "--device", help="cpu | cuda | cuda:N."),
    out: Optional[Path] = OutOption,
) -> None:
    """The paper's grasp-classifier table (per-class P/R/F1, accuracy, confusion) beside its values."""
    eval_grasp_cmd(weights=weights, data=data, split="val", device=device, confusion=None, out=out)


@reproduce_app.command("slip")
def reproduce_slip_cmd(
    weights: Path = typer.Option(..., "--weights", help="Slip LSTM checkpoint (best.pt)."),
    data: Path = typer.Option(..., "--data", help="SlipData CSV the model was trained on (its val windows)."),
    out: Optional[Path] = OutOption,
) -> None:
    """The paper's slip-classifier table (per-class P/R/F1, confusion, episodes) beside its values."""
    eval_slip_cmd(weights=weights, data=data, out=out, split="auto", plots=None, max_plots=12)


if __name__ == "__main__":  # pragma: no cover
    app()
