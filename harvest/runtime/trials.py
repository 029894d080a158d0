"""Compensation trials in Table 2's column layout: read, check, and run through ``compensate``.

A trials CSV has one row per trial with the header (mm, arm frame)::

    trial,xs,ys,zs,xe,ye,ze[,dx_visual,dy_visual,dx_physical,dy_physical,xc,yc,zc,ex_after,ey_after]

``xs, ys, zs`` is the picking point seen by the camera, ``xe, ye, ze`` the end-effector;
the first seven columns are required. The optional columns are measurements and expected
results: ``dx/dy_physical`` the error measured by hand before compensation, ``xc, yc, zc`` the
expected compensated point (empty when no compensation is expected), ``ex/ey_after`` the
physical error after compensation. The packaged file is the paper's 20 trials.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Dict, List, Optional

from harvest.engine.csvrows import CsvLayoutError, read_csv
from harvest.errors import HarvestError
from harvest.runtime.compensation import Compensation, compensate

REQUIRED = ("trial", "xs", "ys", "zs", "xe", "ye", "ze")
OPTIONAL = ("dx_visual", "dy_visual", "dx_physical", "dy_physical", "xc", "yc", "zc", "ex_after", "ey_after")
PACKAGED = "harvest/reference/table2_compensation.csv"


@dataclass
class Trial:
    """One row of a trials file; ``values`` maps column → number (``None`` for an empty cell)."""

    line: int
    values: Dict[str, Optional[float]]

    def __getitem__(self, key: str) -> Optional[float]:
        return self.values.get(key)

    @property
    def expected_point(self):
        """The expected compensated point, ``None`` when none is expected or none is given."""
        xyz = [self.values.get(k) for k in ("xc", "yc", "zc")]
        return tuple(xyz) if all(v is not None for v in xyz) else None

    @property
    def has_expectation(self) -> bool:
        """Whether the file says what compensation should give (the xc, yc, zc columns exist)."""
        return "xc" in self.values


def _number(cell: str, column: str, path: str, line: int, required: bool) -> Optional[float]:
    text = cell.strip()
    if text == "":
        if required:
            raise HarvestError(f"column '{column}' is empty; every trial needs {', '.join(REQUIRED[1:])} in mm",
                               path, line)
        return None
    try:
        value = float(text)
    except ValueError:
        raise HarvestError(f"column '{column}': '{text}' is not a number; write millimetres such as 709 or 223.5",
                           path, line) from None
    if not math.isfinite(value):
        raise HarvestError(f"column '{column}': '{text}' is not a finite number of millimetres", path, line)
    return int(value) if value.is_integer() else value


def parse_trials(text: str, path: str) -> List[Trial]:
    """Trials from CSV ``text``; errors name ``path`` and the 1-based line."""
    try:
        table = read_csv(text, ",".join(REQUIRED) + ",...", "a trials CSV")
        header = table.header
        missing = [c for c in REQUIRED if c not in header]
        if missing:
            raise HarvestError(f"missing column(s) {', '.join(missing)}; the header must include {','.join(REQUIRED)}",
                               path, table.header_line)
        unknown = [c for c in header if c not in REQUIRED + OPTIONAL]
        if unknown:
            raise HarvestError(f"unknown column(s) {', '.join(unknown)}; valid: {', '.join(REQUIRED + OPTIONAL)}",
                               path, table.header_line)
        trials: List[Trial] = []
        for row in table.rows:
            if row.problem:
                raise HarvestError(row.problem, path, row.line)
            values = {col: _number(cell, col, path, row.line, col in REQUIRED) for col, cell in zip(header, row.cells)}
            trials.append(Trial(line=row.line, values=values))
    except CsvLayoutError as exc:
        raise HarvestError(exc.message, path, exc.line) from None
    if not trials:
        raise HarvestError("no trials below the header; add one row per trial", path)
    return trials


def load_trials(path: str | Path | None = None) -> tuple[List[Trial], str]:
    """The trials of ``path``, or the paper's 20 when ``path`` is None; returns (trials, label)."""
    if path is None:
        text = resources.files("harvest").joinpath("reference", "table2_compensation.csv").read_text(encoding="utf-8")
        return parse_trials(text, PACKAGED), PACKAGED
    path = Path(path)
    if not path.is_file():
        raise HarvestError("trials file not found; give a CSV in Table 2's column layout", path)
    text = path.read_text(encoding="utf-8-sig", errors="replace")
    return parse_trials(text, str(path)), str(path)


def run_trial(trial: Trial, tolerance_mm: float, kx: float, ky: float, trigger: str) -> Compensation:
    """Compensate one trial: picking point (xs, ys, zs), end-effector (xe, ye, ze)."""
    pick = (trial["xs"], trial["ys"], trial["zs"])
    effector = (trial["xe"], trial["ye"], trial["ze"])
    return compensate(pick, effector, tolerance_mm=tolerance_mm, kx=kx, ky=ky, trigger=trigger)


def matches(trial: Trial, result: Compensation) -> Optional[bool]:
    """Whether ``result`` equals the file's expected point (None when the file has no expectation)."""
    if not trial.has_expectation:
        return None
    expected = trial.expected_point
    if expected is None:
        return result.point is None
    return result.point is not None and all(float(a) == float(b) for a, b in zip(result.point, expected))
