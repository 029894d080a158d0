"""``harvest reproduce compensation``: Table 2 recomputed from its inputs, beside the paper's values."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional, Sequence

from harvest.engine.config import load_config
from harvest.engine.tables import Table
from harvest.reference import paper_tables
from harvest.errors import HarvestError
from harvest.runtime.compensation import TRIGGERS, error_stats
from harvest.runtime.trials import PACKAGED, load_trials, matches, run_trial

QUANTITIES = (
    ("visual_before", "visual error before (xs-xe, ys-ye)", "dx", "dy"),
    ("physical_before", "physical error before (measured)", "dx_physical", "dy_physical"),
    ("physical_after", "physical error after (measured)", "ex_after", "ey_after"),
)
# What each statistic is computed from: only the compensated points exercise the compensation rule;
# the visual error is a subtraction of the inputs; the physical errors are the paper's hand
# measurements, of which we only recompute the mean/SD.
SOURCES = {"visual_before": "inputs: xs - xe, ys - ye",
           "physical_before": "the paper's measured column, statistics recomputed",
           "physical_after": "the paper's measured column, statistics recomputed"}


def _same(measured: float, paper: float) -> bool:
    """Equal at the paper's two decimals."""
    return f"{measured:.2f}" == f"{paper:.2f}"


def _whole(value: float):
    """An integral float as int, so whole millimetres print without decimals."""
    return int(value) if float(value).is_integer() else value


def compensation_report(trigger: Optional[str], tolerance_mm: Optional[float], overrides: Sequence[str] = (),
                        trials_path: Optional[str | Path] = None) -> List[Table]:
    """``harvest reproduce compensation``: options given on the command line win over the config."""
    cfg = load_config("harvestflex", overrides)["compensation"]
    return compensation_tables(trigger if trigger is not None else cfg["trigger"],
                               tolerance_mm if tolerance_mm is not None else cfg["tolerance_mm"],
                               cfg["kx"], cfg["ky"], trials_path)


def compensation_tables(trigger: str = "any", tolerance_mm: float = 10.0, kx: float = 1.0, ky: float = 0.5,
                        trials_path: Optional[str | Path] = None) -> List[Table]:
    """Apply the compensation to every trial; return the per-trial table and the MAE/SD table.

    With the packaged trials and the defaults every compensated point and all 12 MAE/SD
    figures equal the paper's (the golden test checks it). With ``trials_path`` the user's
    own trials are used and compared with their own expected columns, where present.
    """
    if trigger not in TRIGGERS:
        raise HarvestError(f"unknown trigger '{trigger}'; use one of {', '.join(TRIGGERS)}")
    if not tolerance_mm >= 0:
        raise HarvestError(f"the tolerance must be >= 0 mm, got {tolerance_mm}")
    trials, label = load_trials(trials_path)
    packaged = label == PACKAGED
    paper = paper_tables()["compensation"]
    rows, records = [], []
    visual = {"dx": [], "dy": []}
    for trial in trials:
        result = run_trial(trial, tolerance_mm, kx, ky, trigger)
        dx, dy = _whole(result.error[0]), _whole(result.error[1])
        visual["dx"].append(dx)
        visual["dy"].append(dy)
        point = result.point or (None, None, None)
        expected = trial.expected_point or (None, None, None)
        match = matches(trial, result)
        rows.append([trial["trial"], trial["xs"], trial["ys"], trial["zs"], trial["xe"], trial["ye"], trial["ze"],
                     dx, dy, *point, *expected, match])
        records.append({"trial": trial["trial"], "error": [dx, dy], "compensated": result.compensated,
                        "point": list(result.point) if result.point else None,
                        "expected": list(trial.expected_point) if trial.expected_point else None,
                        "match": match})

    per_trial = Table(
        title=f"Table 2: relative error compensation ({len(trials)} trials, T = {tolerance_mm:g} mm, "
              f"kx = {kx:g}, ky = {ky:g}, trigger = {trigger})",
        columns=["trial", "xs", "ys", "zs", "xe", "ye", "ze", "dx", "dy", "x_ce", "y_ce", "z_ce",
                 "paper x_ce", "paper y_ce", "paper z_ce", "match"],
        rows=rows, digits=1,
        notes=[f"trials from {label}; mm in the arm frame; '-' = no compensation (both |d| <= {tolerance_mm:g} mm)"
               if trigger == "any" else
               f"trials from {label}; per_axis moves only the axes with |d| > {tolerance_mm:g} mm (the paper's "
               "equations), so rows where one axis is within tolerance differ from the paper's table"],
    )
    if not packaged:
        per_trial.columns = [c.replace("paper ", "expected ") for c in per_trial.columns]

    stats_rows, stats_data, all_equal = [], {}, True
    columns = {"dx": visual["dx"], "dy": visual["dy"]}
    for key, label_q, cx, cy in QUANTITIES:
        entry = {"MAE": {"measured": [], "paper": []}, "SD": {"measured": [], "paper": []}}
        for axis, col in (("x", cx), ("y", cy)):
            values = columns[col] if col in columns else [t[col] for t in trials]
            mae, sd, n = error_stats(values)
            axis_i = 0 if axis == "x" else 1
            p_mae = paper[key]["MAE"][axis_i] if packaged else None
            p_sd = paper[key]["SD"][axis_i] if packaged else None
            ok = None if p_mae is None else (_same(mae, p_mae) and _same(sd, p_sd))
            all_equal = all_equal and ok is not False
            stats_rows.append([label_q, axis, SOURCES[key], n, mae, p_mae, sd, p_sd, ok])
            entry["MAE"]["measured"].append(mae)
            entry["SD"]["measured"].append(sd)
            entry["MAE"]["paper"].append(p_mae)
            entry["SD"]["paper"].append(p_sd)
        stats_data[key] = entry
    compensated = sum(1 for r in records if r["compensated"])
    notes = ["MAE = mean |e| over the trials with a value; SD = sample SD (ddof = 1) of the signed values",
             "physical errors are the paper's hand measurements (before: at the uncompensated point; after: at "
             "the compensated point), so only the visual error depends on --tolerance/--trigger"]
    points_ok = sum(1 for r in records if r["match"])
    stats_ok = 2 * sum(1 for row in stats_rows if row[-1])  # each row holds an MAE and an SD
    if packaged:
        notes.append(f"compensation rule: {points_ok}/{len(records)} points equal the paper's ({compensated} "
                     f"compensated, paper {paper['compensated_trials']}) — the only figures the rule computes")
        notes.append(f"statistics recomputed: {stats_ok}/{2 * len(stats_rows)} equal the paper's (4 of input "
                     "differences, 8 of the paper's own measured columns: a check of the arithmetic, not of the rule)")
    stats = Table(title="Table 2: error statistics (mm)",
                  columns=["quantity", "axis", "computed from", "n", "MAE", "paper MAE", "SD", "paper SD", "match"],
                  rows=stats_rows, notes=notes)
    data = {"settings": {"tolerance_mm": tolerance_mm, "kx": kx, "ky": ky, "trigger": trigger, "trials": label},
            "trials": records, **stats_data,
            "compensated_trials": {"measured": compensated, "paper": paper["compensated_trials"] if packaged else None},
            "all_points_match": all(r["match"] is not False for r in records), "all_stats_match": all_equal,
            "rule_points_matching": points_ok, "stats_matching": stats_ok,
            "sources": SOURCES}
    per_trial.data = data
    stats.data = {k: stats_data[k] for k in stats_data}
    return [per_trial, stats]
