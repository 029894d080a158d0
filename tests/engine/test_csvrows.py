"""The one CSV row reader/writer (harvest.engine.csvrows) shared by SlipData, trials, states.csv,
results.csv, cycle tables and result tables."""

from __future__ import annotations

import pytest

from harvest.engine.csvrows import MAX_LINE_CHARS, CsvLayoutError, csv_text, read_csv


def test_written_rows_read_back_with_lines_and_quoting():
    text = csv_text(["name", "value", "note"], [["a", 1, None], ["b,c", "2.5", 'say "hi"']])
    assert text == 'name,value,note\na,1,\n"b,c",2.5,"say ""hi"""\n'
    table = read_csv("\r\n" + text.replace("\n", "\r\n", 1) + "\n , ,\n", "name,value,note")
    assert table.header == ["name", "value", "note"] and table.header_line == 2
    rows = list(table.rows)
    assert [(r.line, r.cells, r.problem) for r in rows] == [
        (3, ["a", "1", ""], None), (4, ["b,c", "2.5", 'say "hi"'], None)]
    assert rows[1].get(table.index(), "value") == "2.5"


def test_a_row_with_the_wrong_cell_count_is_reported_not_raised():
    rows = list(read_csv("a,b\n1\n2,3\n", "a,b").rows)
    assert rows[0].line == 2 and rows[0].problem.startswith("row has 1 cells but the header has 2")
    assert rows[1].problem is None and rows[1].cells == ["2", "3"]


@pytest.mark.parametrize("text, kind, line", [("", "empty_file", None), ("\n ,\n", "empty_file", None),
                                              ("a,b\n1," + "9" * MAX_LINE_CHARS + "\n", "line_too_long", 2)])
def test_layout_errors_name_their_kind_and_line(text, kind, line):
    with pytest.raises(CsvLayoutError) as info:
        read_csv(text, "a,b", "a test CSV")
    assert (info.value.kind, info.value.line) == (kind, line)
    assert ("a,b" if kind == "empty_file" else "is this a test CSV?") in info.value.message
