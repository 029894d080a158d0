"""The paper's tables, shipped as package data, for printing "paper" beside "measured"."""

from __future__ import annotations

import csv
import io
from functools import lru_cache
from importlib import resources

import yaml


@lru_cache(maxsize=1)
def paper_tables() -> dict:
    """Every figure the paper reports (``reference/paper_tables.yaml``) as a nested dict."""
    text = resources.files("harvest").joinpath("reference", "paper_tables.yaml").read_text(encoding="utf-8")
    return yaml.safe_load(text)


def table2_rows() -> list[dict[str, int | None]]:
    """The 20 trials of Table 2 (``reference/table2_compensation.csv``); empty cells are ``None``."""
    text = resources.files("harvest").joinpath("reference", "table2_compensation.csv").read_text(encoding="utf-8")
    rows = []
    for row in csv.DictReader(io.StringIO(text)):
        rows.append({k: (int(v) if v.strip() != "" else None) for k, v in row.items()})
    return rows
