"""``harvest benchmark srrnet|grasp|slip``: every format and precision this CPU runs, timed and scored."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from harvest.cli.common import _group, app
from harvest.errors import HarvestError

benchmark_app = _group("Time (and score) every export format and precision on this CPU; name the fastest.")
app.add_typer(benchmark_app, name="benchmark")

Weights = typer.Option(..., "--weights", help="Checkpoint from 'harvest train' (weights/best.pt).")
Data = typer.Option(None, "--data", help="Score each candidate on this dataset's val split (SRR-Net: dataset YAML "
                    "or folder; grasp: GRASP_DIR) and calibrate INT8 on its train split.")
Formats = typer.Option(None, "--formats", help="Comma-separated candidates (default all): eager, eager-bf16, "
                       "torchscript, exported, aoti, onnx, onnx-int8, openvino, openvino-int8.")
Rounds = typer.Option(20, "--rounds", help="Timed rounds; each runs every candidate once (interleaved).")
Warmup = typer.Option(3, "--warmup", help="Untimed rounds first.")
Threads = typer.Option(None, "--threads", help="torch and ONNX Runtime threads (default: one per core).")


def _run(task: str, weights: Path, data: Optional[Path], imgsz: Optional[int], formats: Optional[str],
         rounds: int, warmup: int, threads: Optional[int]) -> None:
    import torch

    from harvest.export.benchmark import report_lines, run_benchmark

    if threads is not None:
        if threads < 1:
            raise HarvestError(f"--threads {threads} must be >= 1")
        torch.set_num_threads(threads)
    chosen = [f.strip() for f in formats.split(",") if f.strip()] if formats else None
    report = run_benchmark(task, weights, data=data, imgsz=imgsz, formats=chosen, rounds=rounds, warmup=warmup,
                           log=lambda m: typer.echo(m, err=True))
    for line in report_lines(report):
        typer.echo(line)


@benchmark_app.command("srrnet")
def benchmark_srrnet_cmd(weights: Path = Weights, data: Optional[Path] = Data,
                         imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Square input side, multiple of "
                                                             "32 (default: the run's train.imgsz)."),
                         formats: Optional[str] = Formats, rounds: int = Rounds, warmup: int = Warmup,
                         threads: Optional[int] = Threads) -> None:
    """SRR-Net: latency per format at batch 1, box/mask mAP50-95 with --data, the compute floor."""
    _run("srrnet", weights, data, imgsz, formats, rounds, warmup, threads)


@benchmark_app.command("grasp")
def benchmark_grasp_cmd(weights: Path = Weights, data: Optional[Path] = Data,
                        imgsz: Optional[int] = typer.Option(None, "--imgsz", help="Square input side "
                                                            "(default: the run's train.imgsz)."),
                        formats: Optional[str] = Formats, rounds: int = Rounds, warmup: int = Warmup,
                        threads: Optional[int] = Threads) -> None:
    """Grasp classifier: latency per format at batch 1, accuracy with --data."""
    _run("grasp", weights, data, imgsz, formats, rounds, warmup, threads)


@benchmark_app.command("slip")
def benchmark_slip_cmd(weights: Path = Weights, formats: Optional[str] = Formats, rounds: int = Rounds,
                       warmup: int = Warmup, threads: Optional[int] = Threads) -> None:
    """Slip LSTM: latency per format on one window (not scored: its data is a CSV of features)."""
    _run("slip", weights, None, None, formats, rounds, warmup, threads)
