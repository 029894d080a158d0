"""``harvest train|eval|info|reproduce grasp|slip``, ``extract slip-features`` (harvest.classifiers)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from harvest.cli.common import (DtypeOption, HalfOption, OutOption, SetOption, TrustCodeOption, emit, eval_app,
                                extract_app, info_app, reproduce_app, train_app, check_table_out, resume_folder)

# -- slip (classifiers/slip.py, train_slip.py, eval_slip.py) --


@train_app.command("slip")
def train_slip_cmd(
    data: Path = typer.Option(..., "--data", help="SlipData CSV (sequence,frame,7 features,label)."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Epochs (default: configs/slip.yaml, 40)."),
    batch: Optional[int] = typer.Option(None, "--batch", help="Windows per optimizer step (default 64)."),
    device: Optional[str] = typer.Option(None, "--device", help="auto | cpu | cuda | cuda:N (default auto: the first GPU, else the CPU)."),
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

    result = train_slip(data, out=out, resume=resume_folder(resume, out), weights=weights, overrides=overrides or [], epochs=epochs,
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
    check_table_out(out)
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
    weights: Path = typer.Option(..., "--weights", help="SRR-Net fine-tuned on SnapData (best.pt or an "
                                 "ONNX export; TorchScript/.pt2 only with --trust-code)."),
    source: Path = typer.Option(..., "--source", help="Sequences folder: states.csv (as 'data synth snap' "
                                                      "writes), <seq>_f<frame>.jpg files, or one folder per sequence."),
    out: Path = typer.Option(..., "--out", help="SlipData CSV to write."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Network input side (default: the training size)."),
    conf: Optional[float] = typer.Option(None, "--conf", help="Detection score threshold (default 0.25)."),
    truth: Optional[Path] = typer.Option(None, "--truth", help="Ground-truth SlipData CSV of the same frames "
                                                               "(default: slip.csv in --source, if any)."),
    table_out: Optional[Path] = typer.Option(None, "--report", help="Also write the report table (.json/.csv/.md)."),
    half: bool = HalfOption,
    dtype: Optional[str] = DtypeOption,
    trust_code: bool = TrustCodeOption,
) -> None:
    """Per frame: SRR-Net masks -> the 7 SlipData features; write SlipData, compare with ground truth."""
    from harvest.classifiers.extract import extract_slip_features
    check_table_out(table_out)
    emit(extract_slip_features(weights, source, out, imgsz=imgsz, conf=conf, truth=truth, dtype=dtype, half=half,
                               trust_code=trust_code),
         table_out)


# -- grasp (classifiers/grasp.py, train_grasp.py, eval_grasp.py) --


@train_app.command("grasp")
def train_grasp_cmd(
    data: Optional[Path] = typer.Option(None, "--data", help="GraspData folder: train/ and val/ with 0_ripe/, "
                                                             "1_empty/, 2_unripe/ (or 0/, 1/, 2/)."),
    epochs: Optional[int] = typer.Option(None, "--epochs", help="Epochs (default: configs/grasp.yaml, 30)."),
    imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Square input side in pixels (default 224)."),
    batch: Optional[int] = typer.Option(None, "--batch", help="Images per optimizer step (default 32)."),
    device: Optional[str] = typer.Option(None, "--device", help="auto | cpu | cuda | cuda:N (default auto: the first GPU, else the CPU)."),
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

    result = train_grasp(data, epochs=epochs, imgsz=imgsz, batch=batch, device=device, seed=seed,
                         deterministic=deterministic, out=out, resume=resume_folder(resume, out), weights=weights,
                         overrides=overrides or [])
    typer.echo(f"best validation accuracy {result['best_fitness']:.4f}; weights in {result['run_dir']}/weights/")


@eval_app.command("grasp")
def eval_grasp_cmd(
    weights: Path = typer.Option(..., "--weights", help="Checkpoint from 'harvest train grasp' (best.pt)."),
    data: Path = typer.Option(..., "--data", help="GraspData folder (its val/ is scored) or one split folder."),
    split: str = typer.Option("val", "--split", help="Split folder under --data to score."),
    device: str = typer.Option("auto", "--device", help="auto (first GPU, else CPU) | cpu | cuda | cuda:N."),
    confusion: Optional[Path] = typer.Option(None, "--confusion", help="Also draw the confusion matrix to PNG."),
    out: Optional[Path] = OutOption,
) -> None:
    """Per-class P, R, F1, accuracy and confusion matrix beside the paper's values."""
    from harvest.classifiers.eval_grasp import evaluate_grasp
    check_table_out(out)
    emit(evaluate_grasp(weights, data, split=split, device=device, confusion_png=confusion), out)


@info_app.command("grasp")
def info_grasp_cmd(
    imgsz: int = typer.Option(224, "--imgsz", help="Square input side in pixels for GFLOPs."),
    nc: int = typer.Option(3, "--nc", help="Number of classes (GraspData: 3)."),
    out: Optional[Path] = OutOption,
) -> None:
    """Parameters, GFLOPs at --imgsz and a per-stage summary of the grasp classifier."""
    from harvest.classifiers.grasp import grasp_info
    check_table_out(out)
    emit(grasp_info(imgsz, nc), out)


# -- reproduce grasp / slip: the eval commands with the paper's values beside --


@reproduce_app.command("grasp")
def reproduce_grasp_cmd(
    weights: Path = typer.Option(..., "--weights", help="Grasp classifier checkpoint (best.pt)."),
    data: Path = typer.Option(..., "--data", help="GraspData folder (its val/ is scored)."),
    device: str = typer.Option("auto", "--device", help="auto (first GPU, else CPU) | cpu | cuda | cuda:N."),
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
