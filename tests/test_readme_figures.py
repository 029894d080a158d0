"""Every figure the README shows comes from a committed artifact.

Each figure table in the README is preceded by a marker naming the files that hold its numbers:

    <!-- figures: docs/results/compare_ultralytics_yolo11.json harvest/reference/paper_tables.yaml -->

(paths relative to the repository root; several allowed). For every number in the table's cells
(the first column — the row's label — and any ``command`` column excepted), one of the named files
must hold a number that rounds to it at the README's precision (as a value, or ×100 for a
percentage). Tables in the figure sections must carry a marker.
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
FIGURE_SECTIONS = ("What the demo produces", "Reproduced tables", "Measured figures")
MARKER = re.compile(r"<!--\s*figures:\s*(.*?)\s*-->")
NUMBER = re.compile(r"(?<![\w.])-?\d[\d,]*(?:\.\d+)?")


def numbers_in(text: str) -> list[str]:
    return [m.group(0) for m in NUMBER.finditer(text)]


def parse_tables(markdown: str) -> list[dict]:
    """Markdown tables with their section, marker (or None), header and rows of cells."""
    tables, section, marker, current = [], None, None, None
    for number, line in enumerate(markdown.splitlines(), start=1):
        if line.startswith("## "):
            section = line[3:].strip()
        found = MARKER.search(line)
        if found:
            marker = found.group(1).split()
            continue
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if current is None:
                current = {"section": section, "marker": marker, "header": cells, "rows": [], "line": number}
                tables.append(current)
            elif not set(line.replace("|", "").strip()) <= set("-: "):
                current["rows"].append((number, cells))
        else:
            if current is not None:
                marker = None
            current = None
    return tables


def artifact_numbers(paths: list[str]) -> list[float]:
    values = []
    for rel in paths:
        path = ROOT / rel
        assert path.is_file(), f"README marker names {rel}, which is not committed"
        values += [float(t.replace(",", "")) for t in numbers_in(path.read_text(encoding="utf-8"))]
    return values


def found(token: str, values: list[float]) -> bool:
    decimals = len(token.split(".")[1]) if "." in token else 0
    target = float(token.replace(",", ""))
    tol = 0.5 * 10 ** -decimals + 1e-9
    return any(abs(v - target) <= tol or abs(100 * v - target) <= tol
               for v in values)


def figure_tables():
    return [t for t in parse_tables(README.read_text(encoding="utf-8")) if t["section"] in FIGURE_SECTIONS]


def test_figure_tables_exist_and_carry_markers():
    tables = figure_tables()
    assert len(tables) >= 3
    unmarked = [t["line"] for t in tables if not t["marker"]]
    assert not unmarked, f"README tables without a '<!-- figures: ... -->' marker at lines {unmarked}"


@pytest.mark.parametrize("table", figure_tables(), ids=lambda t: f"line{t['line']}")
def test_every_number_is_in_an_artifact(table):
    values = artifact_numbers(table["marker"] or [])
    skip = {i for i, name in enumerate(table["header"]) if name.lower() in ("command", "")} | {0}
    missing = []
    for line, cells in table["rows"]:
        for i, cell in enumerate(cells):
            if i in skip:
                continue
            cell = re.sub(r"`[^`]*`", "", cell).replace("\u2212", "-")  # inline code is not a figure
            missing += [f"line {line}: {tok}" for tok in numbers_in(cell) if not found(tok, values)]
    assert not missing, "numbers with no artifact behind them: " + "; ".join(missing)


def test_the_checker_catches_a_typed_in_number():
    """The matcher itself: a value present at the README's precision passes, another does not."""
    assert found("0.361", [0.36149]) and found("89.6", [0.8958]) and found("2,842,998", [2842998])
    assert not found("0.362", [0.36149]) and not found("90.1", [0.8958]) and not found("-0.128", [0.128])
