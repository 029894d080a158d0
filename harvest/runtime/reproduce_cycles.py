"""``harvest simulate`` and ``harvest reproduce cycle-time | success-rate`` from simulated cycles.

All three load ``configs/harvestflex.yaml`` (plus ``--set`` overrides), simulate cycles through
the real controller (:mod:`harvest.runtime.simulator`) and build :class:`Table` objects; the
per-cycle CSV is written by :func:`write_cycles_csv`.
"""

from __future__ import annotations

import math
import statistics
from collections import Counter
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

from harvest.engine.config import load_config
from harvest.engine.csvrows import csv_text
from harvest.engine.durable import durable_write_text as atomic_write_text
from harvest.engine.tables import Table
from harvest.errors import HarvestError
from harvest.reference import paper_tables
from harvest.runtime.controller import HARVESTED, STAGES, CycleRecord
from harvest.runtime.settings import SCENARIOS, controller_settings, sim_settings
from harvest.runtime.models import ModelWeights, frame_functions
from harvest.runtime.simulator import simulate

FAILURES = ("fruit_dropped", "empty_placement", "unripe_harvested")
CYCLE_COLUMNS = ["cycle", "scenario", "outcome", "compensated", "regrasps", "total_s",
                 *[f"{s}_s" for s in STAGES], "path"]


def _settings(overrides: Sequence[str]):
    cfg = load_config("harvestflex", overrides)
    return sim_settings(cfg), controller_settings(cfg)


def _check_count(value: int, option: str) -> None:
    if value < 1:
        raise HarvestError(f"{option} must be at least 1, got {value}")


def run_simulation(cycles: int, seed: int, overrides: Sequence[str] = (),
                   scenarios: Optional[Sequence[str]] = None,
                   weights: Optional[ModelWeights] = None) -> List[CycleRecord]:
    """Simulate ``cycles`` cycles with the config (scenarios drawn by weight unless given).

    ``weights``: real models for the grasp/slip decisions (see ``runtime/models.py``); None = the
    config's confusion matrices.
    """
    _check_count(cycles, "--cycles")
    sim, controller = _settings(overrides)
    grasp_frame, slip_frame = frame_functions(weights, sim) if weights is not None else (None, None)
    return simulate(sim, controller, cycles, seed, scenarios=scenarios, grasp_frame=grasp_frame,
                    slip_frame=slip_frame)


def _mean_sd(values: Sequence[float]) -> Tuple[float, float]:
    if not values:
        return math.nan, math.nan
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return statistics.fmean(values), sd


def _rounded_stages(record: CycleRecord) -> Dict[str, float]:
    return {s: round(record.stages[s], 4) for s in STAGES}


def cycles_csv(records: Iterable[CycleRecord]) -> str:
    """One row per cycle, columns ``CYCLE_COLUMNS``; the stage columns sum to ``total_s``."""
    rows = []
    for i, record in enumerate(records):
        stages = _rounded_stages(record)
        total = round(sum(stages.values()), 4)  # the sum of the written (rounded) stage times
        rows.append([i, record.scenario, record.outcome, int(record.compensated), record.regrasps,
                     f"{total:.4f}", *[f"{stages[s]:.4f}" for s in STAGES], ">".join(record.path)])
    return csv_text(CYCLE_COLUMNS, rows)


def write_cycles_csv(records: Iterable[CycleRecord], path: str | Path) -> Path:
    path = Path(path)
    if path.suffix.lower() != ".csv":
        raise HarvestError("simulate --out writes the per-cycle table as CSV; use a name ending in .csv", path)
    atomic_write_text(path, cycles_csv(records))
    return path


def simulate_summary(records: Sequence[CycleRecord], seed: int) -> Table:
    """Per-scenario counts of outcomes and mean ± SD cycle time."""
    rows, data = [], {}
    groups = [(name, [r for r in records if r.scenario == name]) for name in SCENARIOS]
    groups.append(("all", list(records)))
    for name, group in groups:
        if not group:
            continue
        outcomes = Counter(r.outcome for r in group)
        mean, sd = _mean_sd([r.total_s for r in group])
        aborted = sum(v for k, v in outcomes.items() if k.startswith("aborted"))
        failed = sum(outcomes[k] for k in FAILURES)
        compensated = sum(r.compensated for r in group)
        regrasps = sum(r.regrasps for r in group)
        rows.append([name, len(group), outcomes[HARVESTED], aborted, failed, compensated, regrasps, mean, sd])
        data[name] = {"cycles": len(group), "outcomes": dict(outcomes), "compensated": compensated,
                      "regrasps": regrasps, "total_s": {"mean": mean, "sd": sd}}
    return Table(title=f"Simulated harvesting cycles ({len(records)} cycles, seed {seed})",
                 columns=["scenario", "cycles", "harvested", "aborted", "undetected fault", "compensated",
                          "regrasps", "total_s mean", "total_s sd"],
                 rows=rows, data=data,
                 notes=["undetected fault = fruit_dropped, empty_placement or unripe_harvested",
                        "simulated robot and classifiers (configs/harvestflex.yaml); the controller is the real one"])


# -- cycle time ---------------------------------------------------------------------------------

# (key, label, selects a record, the paper's entry in cycle_time_s or None)
PATHS = (
    ("original", "normal cycle", lambda r: r.outcome == HARVESTED and not r.compensated and not r.regrasps,
     "original"),
    ("empty_grasp", "empty grasp, aborted in deflating", lambda r: r.outcome == "aborted_empty", "empty_grasp"),
    ("misgrasp", "misgrasp, aborted in deflating", lambda r: r.outcome == "aborted_misgrasp", "misgrasp"),
    ("slipped", "slipped, aborted in snap-off",
     lambda r: r.outcome == "aborted_slipped" and not r.regrasps and not r.compensated, "slipped"),
    ("compensation", "compensation + secondary snap-off",
     lambda r: r.outcome == HARVESTED and r.compensated and r.regrasps == 1, "compensation"),
    ("compensation_only", "compensation only", lambda r: r.outcome == HARVESTED and r.compensated and not r.regrasps,
     None),
    ("secondary_only", "secondary snap-off only",
     lambda r: r.outcome == HARVESTED and not r.compensated and r.regrasps == 1, None),
)

# the paper's `compensation` row gives two stages; the "only" paths take one each
_PARTIAL = {"compensation_only": ("compensation",), "secondary_only": ("snap_off",)}


def _paper_path(key: str, paper_key: Optional[str]) -> Dict[str, Optional[Tuple[float, float]]]:
    """Stage → (mean, sd) of the paper for a path; None = skipped or not reported."""
    table = paper_tables()["cycle_time_s"]
    base = {s: tuple(table["original"][s]) for s in STAGES if s in table["original"]}
    base["compensation"] = None  # not triggered on the paper's baseline
    out = dict(base)
    out["total"] = None
    if paper_key is not None:
        for stage, value in table[paper_key].items():
            out[stage] = tuple(value) if value is not None else None
    elif key in _PARTIAL:
        for stage in _PARTIAL[key]:
            out[stage] = tuple(table["compensation"][stage])
    if key in ("empty_grasp", "misgrasp"):
        out["snap_off"] = None
    return out


def _cell(pair: Optional[Tuple[float, float]]) -> str:
    if pair is None:
        return "×"
    return f"{pair[0]:.2f} ± {pair[1]:.2f}"


def cycle_time_table(records: Sequence[CycleRecord], seed: int) -> Table:
    """Stage × path cycle times, simulated beside the paper's (mean ± SD, s; × = skipped)."""
    rows, data = [], {}
    for key, label, selects, paper_key in PATHS:
        group = [r for r in records if selects(r)]
        measured: Dict[str, Optional[Tuple[float, float]]] = {}
        for stage in STAGES:
            values = [r.stages[stage] for r in group]
            measured[stage] = _mean_sd(values) if any(v > 0 for v in values) else None
        measured["total"] = _mean_sd([r.total_s for r in group]) if group else None
        paper = _paper_path(key, paper_key)
        if not group:
            measured = {k: None for k in measured}
        rows.append([label, "simulated", len(group), *[_cell(measured[s]) if group else "-"
                                                        for s in (*STAGES, "total")]])
        rows.append([label, "paper", "-", *[_cell(paper.get(s)) if not (s == "total" and paper.get(s) is None)
                                             else "-" for s in (*STAGES, "total")]])
        data[key] = {"label": label, "n": len(group), "inputs": "stage distributions", "computed": "path, aborted stages, totals",
                     "measured": {s: list(v) if v else None for s, v in measured.items()},
                     "paper": {s: list(v) if v else None for s, v in paper.items()}}
    return Table(title=f"Harvesting time per stage, s (mean ± SD; {len(records)} simulated cycles, seed {seed})",
                 columns=["path", "source", "n", *STAGES, "total"], rows=rows, data=data,
                 notes=["inputs echoed back: each simulated stage time that runs to completion is drawn from the paper's "
                        "distribution of that stage (configs/harvestflex.yaml); computed: which stages each path runs, "
                        "the aborted deflating/snap-off times (until the monitors' two-frame rule fires), the "
                        "compensation stage (signal wait + re-approach) and the totals",
                        "the paper's totals were measured on the robot; ours are simulated: stage times drawn from "
                        "the paper's distributions (configs/harvestflex.yaml), so simulated totals land near the "
                        "sums of the stage means, not on the measured totals",
                        "simulated compensation = waiting for the target+gripper signal (every cycle, log-normal, "
                        "median 0.16 s) plus the re-approach when triggered; the paper's baseline has no such stage",
                        "× = stage skipped; '-' = not reported by the paper"])


# -- field success ------------------------------------------------------------------------------

SUCCESS = (
    ("empty_grasp", "aborted in deflating as empty", lambda r: r.outcome == "aborted_empty"),
    ("misgrasp", "aborted in deflating as misgrasp", lambda r: r.outcome == "aborted_misgrasp"),
    ("normal", "harvested with no recovery action", lambda r: r.outcome == HARVESTED and not r.regrasps),
    ("slipping", "secondary snap-off, then harvested", lambda r: r.outcome == HARVESTED and r.regrasps == 1),
    ("slipped", "aborted in snap-off, no regrasp first", lambda r: r.outcome == "aborted_slipped" and not r.regrasps),
)


# which monitors decide each scenario's outcome (the grasp check runs before every snap-off)
DECIDED_BY = {"empty_grasp": ("grasp",), "misgrasp": ("grasp",), "normal": ("grasp", "slip"),
              "slipping": ("grasp", "slip"), "slipped": ("grasp", "slip")}
CALIBRATED = "calibrated to the paper's counts — not a result"


def row_kind(name: str, weights: Optional[ModelWeights]) -> str:
    """What a simulated success rate is: computed from trained models' decisions, or an input echoed
    back (the confusion rows of configs/harvestflex.yaml were tuned to land on the paper's counts)."""
    given = {"grasp": weights is not None and weights.grasp is not None,
             "slip": weights is not None and weights.slip is not None}
    needed = DECIDED_BY[name]
    if all(given[m] for m in needed):
        chain = "rendered frames → SRR-Net features → LSTM" if weights.snap is not None else "ground-truth features → LSTM"
        return "computed: trained models" + (f" (slip: {chain})" if "slip" in needed else "")
    if any(given[m] for m in needed):
        return "partly computed: " + ", ".join(f"{m} {'model' if given[m] else 'calibrated rows'}" for m in needed)
    return CALIBRATED


def success_rate_table(trials: int, seed: int, overrides: Sequence[str] = (),
                       weights: Optional[ModelWeights] = None) -> Table:
    """Simulated field success per scenario beside the paper's counts (``weights``: real models).

    Without models every rate is an input echoed back: the simulated monitors decide with the
    confusion rows of configs/harvestflex.yaml, which were tuned so the rates land on the paper's
    counts. The table says so per row (column ``simulated is``) and in its title."""
    _check_count(trials, "--trials")
    sim, controller = _settings(overrides)
    grasp_frame, slip_frame = frame_functions(weights, sim) if weights is not None else (None, None)
    paper = paper_tables()["field_success"]
    rows, data = [], {}
    for i, (name, criterion, success) in enumerate(SUCCESS):
        records = simulate(sim, controller, trials, seed + i, scenarios=[name] * trials,
                           grasp_frame=grasp_frame, slip_frame=slip_frame)
        ok = sum(1 for r in records if success(r))
        p_ok, p_fail = paper[name]["success"], paper[name]["failure"]
        p_n = p_ok + p_fail
        rate, p_rate = ok / trials, p_ok / p_n
        kind = row_kind(name, weights)
        rows.append([name, criterion, f"{p_ok}/{p_n}", 100 * p_rate, f"{ok}/{trials}", 100 * rate,
                     f"{rate * p_n:.1f}/{p_n}", kind])
        data[name] = {"criterion": criterion, "kind": kind,
                      "measured": {"success": ok, "failure": trials - ok, "rate": rate},
                      "paper": {"success": p_ok, "failure": p_fail, "rate": p_rate}}
    notes = ["paper columns: inputs (the paper's field counts); simulated columns: see 'simulated is'",
             "without a model the simulated monitors decide with the per-frame confusion rows of "
             "configs/harvestflex.yaml, which were tuned so the rates land near the paper's: those rows reproduce "
             "the paper by construction (identity rows give 100 %); change them with --set confusion.grasp.empty=[...]"]
    if weights is not None and weights.any:
        notes += weights.describe()
    calibrated = all(row[-1] == CALIBRATED for row in rows)
    title = (f"Robot response success in repeated trials ({trials} simulated per scenario, seed {seed})"
             + (f" — {CALIBRATED}" if calibrated else " — decisions by the trained models"))
    return Table(title=title,
                 columns=["scenario", "success means", "paper", "paper %", "simulated", "simulated %",
                          "simulated at paper's n", "simulated is"],
                 rows=rows, data=data, digits=1, notes=notes)


# -- one call per command -----------------------------------------------------------------------

def simulate_report(cycles: int, seed: int, overrides: Sequence[str] = (),
                    cycles_out: Optional[str | Path] = None, weights: Optional[ModelWeights] = None) -> Table:
    """``harvest simulate``: simulate, write the per-cycle CSV (if asked), return the summary table."""
    if cycles_out is not None and Path(cycles_out).suffix.lower() != ".csv":
        raise HarvestError("simulate --out writes the per-cycle table as CSV; use a name ending in .csv", cycles_out)
    records = run_simulation(cycles, seed, overrides, weights=weights)
    table = simulate_summary(records, seed)
    if weights is not None and weights.any:
        table.notes.extend(weights.describe())
    if cycles_out is not None:
        written = write_cycles_csv(records, cycles_out)
        table.notes.append(f"per-cycle table: {written} (stage columns sum to total_s)")
    return table


def cycle_time_report(cycles: int, seed: int, overrides: Sequence[str] = ()) -> Table:
    """``harvest reproduce cycle-time``: simulate ``cycles`` cycles and tabulate stage times per path."""
    return cycle_time_table(run_simulation(cycles, seed, overrides), seed)
