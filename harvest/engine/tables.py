"""Result tables: one object rendered to the terminal and written as JSON, CSV or Markdown.

Every ``eval`` and ``reproduce`` command builds a :class:`Table` and lets the CLI print it;
``--out FILE`` writes it in the format chosen by the file's extension. JSON carries ``data``
(the structured result with the key names of ``reference/paper_tables.yaml``, ``"measured"``
beside ``"paper"``); CSV and Markdown carry the rows as shown.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from harvest.engine.csvrows import csv_text
from harvest.engine.durable import durable_write_text as atomic_write_text
from harvest.errors import HarvestError

OUT_FORMATS = (".json", ".csv", ".md")


def fmt(value: Any, digits: int = 2) -> str:
    """Format a cell: floats to ``digits`` decimals, None/NaN as '-', everything else as str."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.{digits}f}"
    return str(value)


@dataclass
class Table:
    """A titled table with optional notes and a structured ``data`` payload for JSON."""

    title: str
    columns: Sequence[str]
    rows: list[Sequence[Any]]
    notes: list[str] = field(default_factory=list)
    data: Any = None
    digits: int = 2

    def cells(self) -> list[list[str]]:
        return [[fmt(v, self.digits) for v in row] for row in self.rows]

    def to_terminal(self) -> str:
        cells = self.cells()
        widths = [len(c) for c in self.columns]
        for row in cells:
            for i, c in enumerate(row):
                widths[i] = max(widths[i], len(c))
        def line(values):
            return "  ".join(v.rjust(w) if i else v.ljust(w) for i, (v, w) in enumerate(zip(values, widths)))
        out = [self.title, line(list(self.columns)), "  ".join("-" * w for w in widths)]
        out += [line(r) for r in cells]
        out += [f"note: {n}" for n in self.notes]
        return "\n".join(out)

    def to_markdown(self) -> str:
        cells = self.cells()
        out = [f"### {self.title}", "", "| " + " | ".join(self.columns) + " |",
               "|" + "|".join("---" for _ in self.columns) + "|"]
        out += ["| " + " | ".join(r) + " |" for r in cells]
        if self.notes:
            out.append("")
            out += [f"- {n}" for n in self.notes]
        return "\n".join(out) + "\n"

    def to_csv(self) -> str:
        return csv_text(self.columns, self.rows)

    def to_json(self) -> str:
        payload = self.data if self.data is not None else {
            "title": self.title,
            "rows": [dict(zip(self.columns, row)) for row in self.rows],
        }
        return json.dumps(payload, indent=2, default=_json_default) + "\n"


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if hasattr(obj, "item"):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def check_out_path(path: str | Path) -> Path:
    """Validate an ``--out`` table path up front (before any long work)."""
    path = Path(path)
    if path.suffix.lower() not in OUT_FORMATS:
        raise HarvestError(f"unknown output format '{path.suffix}'; use one of {', '.join(OUT_FORMATS)}", path)
    return path


def write_tables(tables: Table | Sequence[Table], path: str | Path, provenance: bool = False) -> Path:
    """Write one or several tables to ``path``; the extension picks JSON, CSV or Markdown.

    Several tables go to one JSON object keyed by title, one Markdown file with a section each,
    or one CSV with a blank line between tables. ``provenance``: also record the machine, load,
    versions and commit (:mod:`harvest.engine.provenance`) — a ``"provenance"`` key in JSON, a
    first line in Markdown — for files that back published figures.
    """
    path = check_out_path(path)
    tables = [tables] if isinstance(tables, Table) else list(tables)
    suffix = path.suffix.lower()
    record = None
    if provenance:
        from harvest.engine.provenance import provenance as make_record

        record = make_record()
    if suffix == ".json":
        payload = json.loads(tables[0].to_json()) if len(tables) == 1 else \
            {t.title: json.loads(t.to_json()) for t in tables}
        if record is not None:
            payload = {**payload, "provenance": record} if isinstance(payload, dict) else \
                {"rows": payload, "provenance": record}
        text = json.dumps(payload, indent=2, default=_json_default) + "\n"
    elif suffix == ".csv":
        text = "\n".join(t.to_csv() for t in tables)
    else:
        text = "\n".join(t.to_markdown() for t in tables)
        if record is not None:
            from harvest.engine.provenance import provenance_line

            text = provenance_line(record) + "\n\n" + text
    atomic_write_text(path, text)
    return path
