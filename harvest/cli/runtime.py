"""``harvest simulate``, ``harvest reproduce compensation|cycle-time|success-rate`` (harvest.runtime)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from harvest.cli.common import (GraspWeightsOption, OutOption, SetOption, SlipWeightsOption, SnapWeightsOption,
                                TrustCodeOption, app, emit, reproduce_app, check_table_out)

@app.command("simulate")
def simulate_cmd(
    cycles: int = typer.Option(100, "--cycles", help="Cycles to simulate (scenarios drawn by the config's weights)."),
    seed: int = typer.Option(0, "--seed", help="Same seed, same cycles."),
    overrides: Optional[List[str]] = SetOption,
    out: Optional[Path] = typer.Option(None, "--out", help="Write one row per cycle to FILE.csv."),
    grasp_weights: Optional[Path] = GraspWeightsOption,
    slip_weights: Optional[Path] = SlipWeightsOption,
    snap_weights: Optional[Path] = SnapWeightsOption,
    trust_code: bool = TrustCodeOption,
) -> None:
    """Simulate harvesting cycles through the real controller; print a per-scenario summary."""
    from harvest.runtime.models import ModelWeights
    from harvest.runtime.reproduce_cycles import simulate_report

    weights = ModelWeights(grasp_weights, slip_weights, snap_weights, trust_code)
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
    from harvest.runtime.reproduce_compensation import compensation_report

    check_table_out(out)
    emit(compensation_report(trigger, tolerance, overrides or [], trials), out)


@reproduce_app.command("cycle-time")
def reproduce_cycle_time_cmd(
    cycles: int = typer.Option(2000, "--cycles", help="Simulated cycles."),
    seed: int = typer.Option(0, "--seed", help="Same seed, same table."),
    overrides: Optional[List[str]] = SetOption,
    out: Optional[Path] = OutOption,
) -> None:
    """Harvesting time per stage and path: simulated mean ± SD beside the paper's."""
    from harvest.runtime.reproduce_cycles import cycle_time_report

    check_table_out(out)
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
    trust_code: bool = TrustCodeOption,
) -> None:
    """Field success of the recovery responses (configured confusions or real models), beside the paper."""
    from harvest.runtime.models import ModelWeights
    from harvest.runtime.reproduce_cycles import success_rate_table

    check_table_out(out)
    weights = ModelWeights(grasp_weights, slip_weights, snap_weights, trust_code)
    emit(success_rate_table(trials, seed, overrides or [], weights=weights), out)




@app.command("locate")
def locate_cmd(
    camera: Path = typer.Option(..., "--camera", help="camera.yaml: fx, fy, cx, cy (px), optional distortion, "
                                "depth_scale_mm, T_arm_camera (4x4, camera -> arm, mm)."),
    depth: Path = typer.Option(..., "--depth", help="Folder of aligned 16-bit depth PNGs named <image stem>.png."),
    out: Path = typer.Option(..., "--out", help="New, empty folder for frames.jsonl, summary.json, overlays/."),
    weights: Optional[Path] = typer.Option(None, "--weights", help="SRR-Net checkpoint (best.pt) or ONNX export "
                                           "(.onnx, runs on the CPU); with --source. TorchScript/.pt2 are refused."),
    source: Optional[Path] = typer.Option(None, "--source", help="Image or folder of images (with --weights)."),
    data: Optional[Path] = typer.Option(None, "--data", help="Dataset YAML or folder (with --labels)."),
    split: str = typer.Option("val", "--split", help="Split of --data."),
    labels: bool = typer.Option(False, "--labels", help="Use the dataset's polygons (class + ripeness) instead of a model."),
    tolerance: float = typer.Option(10.0, "--tolerance", help="mm; only |error| > tolerance compensates."),
    kx: float = typer.Option(1.0, "--kx", help="Gain on the x error."),
    ky: float = typer.Option(0.5, "--ky", help="Gain on the y error."),
    trigger: str = typer.Option("any", "--trigger", help="any (Table 2) | per_axis (the paper's equations)."),
    order: str = typer.Option("min_height", "--order", help="min_height (paper's harvest order) | nearest (to the gripper, x-y)."),
    point: str = typer.Option("centroid", "--point", help="centroid (mask centroid, SPEC decision) | box (box centre)."),
    ripe_threshold: float = typer.Option(0.8, "--ripe-threshold", help="Ripeness >= this is ripe and tracked "
                                         "(with --weights: the checkpoint's postprocess.ripe_threshold)."),
    max_missed: int = typer.Option(30, "--max-missed", help="Frames a track survives without a detection."),
    device: str = typer.Option("cpu", "--device", help="Where the model runs (auto|cpu|cuda)."),
    truth: Optional[Path] = typer.Option(None, "--truth", help="Synthetic ground truth (truth/<split>.jsonl of "
                                         "'harvest data synth fault --depth'): score points and decisions."),
) -> None:
    """From RGB-D frames to the relative error: detect, track ripe fruit and the gripper, 3-D points, decision."""
    from harvest.errors import HarvestError
    from harvest.locate import run_locate, summary_text
    from harvest.runtime.locate import LocateSettings

    try:
        settings = LocateSettings(ripe_threshold=ripe_threshold, order=order, tolerance_mm=tolerance, kx=kx, ky=ky,
                                  trigger=trigger, point_from=point, max_missed=max_missed)
    except ValueError as exc:
        raise HarvestError(f"{exc} (see 'harvest locate --help')") from None
    if tolerance < 0 or max_missed < 0:
        raise HarvestError("--tolerance and --max-missed must be >= 0")
    typer.echo(summary_text(run_locate(camera, depth, out, weights, source, data, split, labels, settings, device,
                                         truth=truth), out))
