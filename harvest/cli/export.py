"""``harvest export srrnet|grasp|slip``, ``harvest demo``, ``harvest reproduce all``."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from harvest.cli.common import SetOption, app, emit, export_app, reproduce_app
from harvest.errors import HarvestError

# -- export (harvest/export/) --

ExportWeights = typer.Option(..., "--weights", help="Checkpoint from 'harvest train' (weights/best.pt).")
ExportFormat = typer.Option("torchscript", "--format", help="torchscript | exported (torch.export .pt2) | aoti "
                            "(AOTInductor CPU package) | onnx (needs harvestflex[export]) | openvino (IR .xml + "
                            ".bin; needs harvestflex[export,openvino]).")
ExportOut = typer.Option(None, "--out", help="Output file (default: the weights' path with .torchscript/.pt2/"
                         ".aoti.pt2/.onnx/.xml, .int8.onnx / .int8.xml with --int8).")
OnnxExporter = typer.Option(None, "--onnx-exporter", help="dynamo (default: torch.onnx.export(dynamo=True)) | "
                            "legacy (the TorchScript-based exporter).")
Int8 = typer.Option(False, "--int8", help="ONNX or OpenVINO: static INT8 quantization (ONNX: ONNX Runtime's QDQ; "
                    "OpenVINO: NNCF) calibrated on --data, accuracy drop on its val split written to meta.json.")
CalibData = typer.Option(None, "--data", help="With --int8: the training dataset (SRR-Net: dataset YAML or folder; "
                         "grasp: GRASP_DIR): calibration images from train, evaluation on val.")
Calib = typer.Option(100, "--calib", help="With --int8: calibration images (from the train split).")
Overwrite = typer.Option(False, "--overwrite", help="Replace --out even when it is not an earlier export of "
                         "this model (an earlier export of the same checkpoint is replaced without it).")
Threads = typer.Option(None, "--threads", help="torch threads while exporting; an aoti package's kernels are "
                       "generated for this count (default: torch's, one per core).")


def _export(task: str, weights: Path, fmt: str, out: Optional[Path], imgsz: Optional[int],
            onnx_exporter: Optional[str] = None, int8: bool = False, data: Optional[Path] = None,
            calib: int = 100, threads: Optional[int] = None, overwrite: bool = False, nms: bool = False) -> None:
    import torch

    from harvest.export.export import export_model, summary_lines, warning_lines

    if threads is not None:
        if threads < 1:
            raise HarvestError(f"--threads {threads} must be >= 1")
        torch.set_num_threads(threads)
    result = export_model(task, weights, fmt, out=out, imgsz=imgsz, onnx_exporter=onnx_exporter, int8=int8,
                          data=data, calib=calib, log=lambda m: typer.echo(m, err=True), overwrite=overwrite,
                          nms=nms)
    for line in summary_lines(result):
        typer.echo(line)
    for line in warning_lines(result):
        typer.echo(line, err=True)


@export_app.command("srrnet")
def export_srrnet_cmd(weights: Path = ExportWeights, fmt: str = ExportFormat, out: Optional[Path] = ExportOut,
                      imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Square input side, multiple "
                                                          "of 32 (default: the run's train.imgsz)."),
                      onnx_exporter: Optional[str] = OnnxExporter, int8: bool = Int8, data: Optional[Path] = CalibData,
                      calib: int = Calib, threads: Optional[int] = Threads, overwrite: bool = Overwrite,
                      nms: bool = typer.Option(False, "--nms", help="YOLO26 family: export the one-to-many head "
                                               "as per-anchor outputs for the consumer's NMS (YOLO11's layout; "
                                               "ultralytics 8.4's default YOLO26 export; no TopK, so OpenCV "
                                               "4.10 runs it) instead of the one-to-one head with the top-k "
                                               "inside. YOLO11 family: no effect.")) -> None:
    """SRR-Net -> per-anchor decoded boxes, scores, mask coefficients, ripeness + prototypes."""
    _export("srrnet", weights, fmt, out, imgsz, onnx_exporter, int8, data, calib, threads, overwrite, nms)


@export_app.command("grasp")
def export_grasp_cmd(weights: Path = ExportWeights, fmt: str = ExportFormat, out: Optional[Path] = ExportOut,
                     imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Square input side "
                                                         "(default: the run's train.imgsz)."),
                     onnx_exporter: Optional[str] = OnnxExporter, int8: bool = Int8, data: Optional[Path] = CalibData,
                     calib: int = Calib, threads: Optional[int] = Threads, overwrite: bool = Overwrite) -> None:
    """Grasp classifier -> logits (3 classes); ImageNet normalisation in the metadata."""
    _export("grasp", weights, fmt, out, imgsz, onnx_exporter, int8, data, calib, threads, overwrite)


@export_app.command("slip")
def export_slip_cmd(weights: Path = ExportWeights, fmt: str = ExportFormat, out: Optional[Path] = ExportOut,
                    imgsz: Optional[int] = typer.Option(None, "--imgsz", hidden=True),
                    onnx_exporter: Optional[str] = OnnxExporter, int8: bool = Int8, data: Optional[Path] = CalibData,
                    calib: int = Calib, threads: Optional[int] = Threads, overwrite: bool = Overwrite) -> None:
    """Slip LSTM -> logits (3 classes); feature mean/std and window length in the metadata."""
    _export("slip", weights, fmt, out, imgsz, onnx_exporter, int8, data, calib, threads, overwrite)


# -- demo, reproduce all / grasp / slip (harvest/demo.py, harvest/reproduce_all.py) --


@app.command("demo")
def demo_cmd(
    out: Optional[Path] = typer.Option(None, "--out", help="New or empty folder (default runs/demo, runs/demo2, ...)."),
    profile: str = typer.Option("quick", "--profile", help="quick (2 CPU cores, about 20 min) | paper (paper's sizes, GPU)."),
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
    approach_cycles: int = typer.Option(0, "--approach-cycles", help="With --fault-weights: N simulated cycles whose "
                                        "compensation Δ that SRR-Net measures from rendered RGB-D frames (0: off)."),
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
                            approach_cycles=approach_cycles, overrides=overrides or [],
                            log=lambda m: typer.echo(m, err=True))
    emit([t for tables in results.values() for t in tables], None)
    if out is not None:
        typer.echo(f"wrote {len(results)} table file pairs (.json, .md) to {out}")
