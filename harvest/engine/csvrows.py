"""The one CSV row reader and writer of the toolkit (torch-free: the runtime uses it on the robot).

Reading (:func:`read_csv`): the SlipData CSV, Table 2 trials and ``states.csv`` share one layout
check — no line longer than ``MAX_LINE_CHARS`` (beyond the csv module's field limit it raises
instead of reporting a line), the header is the first non-blank line, blank rows are skipped, and
every other row has one cell per header column. File-level problems raise :class:`CsvLayoutError`
with the 1-based line; a row with the wrong cell count comes back with its ``problem`` set, so a
caller that raises (trials, states.csv) and one that collects every problem (SlipData) read the
file the same way. Column names and their meaning stay with the caller.

Writing (:func:`csv_text`): header plus rows, ``\\n`` line ends, ``None`` as an empty cell, quoting
where a cell needs it; callers format their numbers before.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from typing import Any, Iterable, Iterator, Optional, Sequence

MAX_LINE_CHARS = 100_000  # below csv's field size limit (131072), far above any real row


class CsvLayoutError(ValueError):
    """The file cannot be read as a table: ``kind`` (``line_too_long``, ``empty_file``), a message
    that says what to do, and the 1-based ``line`` (None: the whole file)."""

    def __init__(self, kind: str, message: str, line: Optional[int] = None):
        super().__init__(message)
        self.kind, self.message, self.line = kind, message, line


@dataclass(frozen=True)
class CsvRow:
    """One non-blank data row: its 1-based ``line``, the raw ``cells`` (one per header column when
    ``problem`` is None), and ``problem``: why the row cannot be read (wrong cell count)."""

    line: int
    cells: list[str]
    problem: Optional[str] = None

    def get(self, index: dict[str, int], column: str) -> str:
        """The stripped cell of ``column`` (``index``: column name → position, from the header)."""
        return self.cells[index[column]].strip()


@dataclass
class CsvTable:
    """``header``: stripped column names; ``header_line``: its line; ``rows``: the data rows, read
    lazily (iterate once)."""

    header: list[str]
    header_line: int
    rows: Iterator[CsvRow]

    def index(self) -> dict[str, int]:
        """Column name → position (the first one, if a name repeats)."""
        index: dict[str, int] = {}
        for i, name in enumerate(self.header):
            index.setdefault(name, i)
        return index


def read_csv(text: str, expected_header: str, what: str = "the expected CSV") -> CsvTable:
    """Read CSV ``text`` (any line ending) as a header and rows.

    Args:
        expected_header: the header to suggest when the file is empty (``a,b,c``).
        what: named when a line is far too long ("is this {what}?").
    Raises:
        CsvLayoutError: a line longer than ``MAX_LINE_CHARS``, or no non-blank line at all.
    """
    lines = text.splitlines()  # any line ending, even a lone '\r', which csv would refuse with csv.Error
    for number, raw_line in enumerate(lines, start=1):
        if len(raw_line) > MAX_LINE_CHARS:
            raise CsvLayoutError("line_too_long", f"line has {len(raw_line)} characters; is this {what}?", number)
    reader = csv.reader(lines)
    for header in reader:
        if any(cell.strip() for cell in header):
            break
    else:
        raise CsvLayoutError("empty_file", f"the file is empty; expected a header line {expected_header}")
    names = [cell.strip() for cell in header]
    return CsvTable(names, reader.line_num, _rows(reader, len(names)))


def _rows(reader, width: int) -> Iterator[CsvRow]:
    for cells in reader:
        if not any(cell.strip() for cell in cells):
            continue
        problem = None
        if len(cells) != width:
            problem = f"row has {len(cells)} cells but the header has {width}; every row needs one value per column"
        yield CsvRow(reader.line_num, cells, problem)


def csv_text(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """CSV text of ``header`` and ``rows`` (``\\n`` line ends, ``None`` → empty cell)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow(["" if v is None else v for v in row])
    return buf.getvalue()
