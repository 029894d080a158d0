"""``harvest simulate``, ``harvest reproduce compensation|cycle-time|success-rate`` (harvest.runtime)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from harvest.cli.common import (GraspWeightsOption, OutOption, SetOption, SlipWeightsOption, SnapWeightsOption,
                                TrustCodeOption, app, emit, reproduce_app)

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
    trust_code: bool = TrustCodeOption,
) -> None:
    """Field success of the recovery responses (configured confusions or real models), beside the paper."""
    from harvest.engine.tables import check_out_path
    from harvest.runtime.models import ModelWeights
    from harvest.runtime.reproduce_cycles import success_rate_table

    if out is not None:
        check_out_path(out)
    weights = ModelWeights(grasp_weights, slip_weights, snap_weights, trust_code)
    emit(success_rate_table(trials, seed, overrides or [], weights=weights), out)


