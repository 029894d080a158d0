"""``harvest data synth|check|labelme`` (harvest.datasets)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from harvest.cli.common import data_app, emit
from harvest.errors import HarvestError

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


