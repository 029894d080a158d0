"""Every figure the README and the docs pages show comes from a committed artifact (issue 25).

Two levels of check, on ``README.md`` and every ``docs/*.md`` page:

**Bound figures** (the strict one). A figure followed by a comment naming one value of one file,

    0.367<!-- fig: docs/results/demo/summary.json#/figures/FaultData box mAP50-95 (all) -->
    90.0<!-- fig x100: docs/results/demo/tables/success_rate.json#/.../empty_grasp/paper/rate -->
    0.02<!-- fig: docs/results/demo/tables/slip_features.md#gripper_area::MAE -->

must print that value at the figure's own precision: ``format(value × scale, ".{decimals}f")`` equals
the figure (sign kept: ``+0.017`` needs 0.017, ``−0.032`` needs -0.032; thousands commas ignored).
The pointer is a JSON pointer (RFC 6901: ``/`` between keys, ``~1`` for a ``/`` inside a key,
``~0`` for ``~``; ``\\|`` for a ``|``, which would end a table cell) into a ``.json`` or ``.yaml`` file, or ``ROW::COLUMN`` of a Markdown table (the
one row whose first cell is ROW in a table with the column COLUMN). ``x100`` scales a fraction to a
percentage (``x-1`` flips a drop into a change, ``/60`` turns seconds into minutes). A pointer may end in ``@mean``, ``@sd`` (sample SD), ``@max``, ``@min`` or ``@len`` (how many) of a list of
numbers (the repeats or seeds of a run), or ``@N``, the N-th number of a text value; a text value
holding one number is read as that number. ``test_every_bound_figure_fails_when_mutated`` changes each bound figure by one unit of
its last digit, up and down, and asserts the check fails for all of them.

**Pooled figures** (the older, looser one, for what is not bound yet). A figure table preceded by

    <!-- figures: docs/results/compare_ultralytics_yolo11.json harvest/reference/paper_tables.yaml -->

has each unbound number of its cells (the first column and any ``command`` column excepted) checked
to occur, at the page's precision (or ×100), somewhere in one of the named files. Tables with
numbers in the README's "Headline figures" section, ``docs/reproduction.md`` and
``docs/measurements.md`` must carry such a marker. ``python tests/test_readme_figures.py`` prints
how many figures are bound and how many are still pooled.
"""

from __future__ import annotations

import json
import re
from decimal import Decimal
from functools import lru_cache
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README] + sorted((ROOT / "docs").glob("*.md"))
MARKED_TABLES = {README: ("Headline figures",), ROOT / "docs" / "reproduction.md": None,
                 ROOT / "docs" / "measurements.md": None}  # None: every section of the page
MARKER = re.compile(r"<!--\s*figures:\s*(.*?)\s*-->")
NUMBER = re.compile(r"(?<![\w.])(?<!\w-)-?\d[\d,]*(?:\.\d+)?")  # not the 95 of mAP50-95
BOUND = re.compile(r"(?<![\w.])(?P<num>[+\-\u2212]?\d[\d,]*(?:\.\d+)?)\s*"
                   r"<!--\s*fig(?:\s+(?P<scale>[x/]-?\d+(?:\.\d+)?))?:\s*(?P<file>[^#\s]+)#(?P<ptr>.*?)\s*-->")
ANY_FIG_COMMENT = re.compile(r"<!--\s*fig\b(?!ures)")


# ---------------------------------------------------------------- bound figures


@lru_cache(maxsize=None)
def _load(rel: str):
    path = ROOT / rel
    if not path.is_file():
        raise LookupError(f"{rel} is not committed")
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".json":
        return json.loads(text)
    if path.suffix in (".yaml", ".yml"):
        return yaml.safe_load(text)
    if path.suffix == ".md":
        return text
    raise LookupError(f"{rel}: figures bind to .json, .yaml or .md files")


def _pointer(doc, ptr: str):
    if ptr == "":
        return doc
    if not ptr.startswith("/"):
        raise LookupError(f"JSON pointer {ptr!r} must start with '/'")
    node = doc
    for raw in ptr[1:].split("/"):
        key = raw.replace("\\|", "|").replace("~1", "/").replace("~0", "~")
        if isinstance(node, dict):
            if key in node:
                node = node[key]
            elif key.lstrip("-").isdigit() and int(key) in node:  # YAML's integer keys
                node = node[int(key)]
            else:
                raise LookupError(f"no key {key!r} (keys: {', '.join(map(str, list(node)[:12]))})")
        elif isinstance(node, list) and key.isdigit() and int(key) < len(node):
            node = node[int(key)]
        else:
            raise LookupError(f"cannot step into {type(node).__name__} with {key!r}")
    return node


def _md_cell(text: str, ptr: str) -> float:
    row_label, sep, column = ptr.partition("::")
    if not sep:
        raise LookupError(f"a Markdown pointer is ROW::COLUMN, got {ptr!r}")
    hits = []
    for table in parse_tables(text):
        if column in table["header"]:
            i = table["header"].index(column)
            hits += [cells[i] for _, cells in table["rows"] if cells[0].strip("` ") == row_label and i < len(cells)]
    if len(hits) != 1:
        raise LookupError(f"{len(hits)} cells for row {row_label!r}, column {column!r} (need exactly 1)")
    numbers = numbers_in(hits[0].replace("\u2212", "-"))
    if len(numbers) != 1:
        raise LookupError(f"cell {hits[0]!r} holds {len(numbers)} numbers (need exactly 1)")
    return float(numbers[0].replace(",", ""))


REDUCE = re.compile(r"@(mean|sd|max|min|len|\d+)$")


def _reduce(value, how: str):
    """``@mean``, ``@sd`` (sample SD), ``@max``, ``@min`` of a list of numbers (or of the numbers of a text
    value); ``@N``: the N-th number of a text value."""
    if how.isdigit():
        numbers = numbers_in(str(value).replace("\u2212", "-"))
        if not isinstance(value, str) or int(how) >= len(numbers):
            raise LookupError(f"{value!r} has no number {how}")
        return float(numbers[int(how)].replace(",", ""))
    if how == "len" and isinstance(value, (list, dict)):
        return len(value)
    if isinstance(value, str):  # repeats the artifact stored as text: "1.00, 0.99, 1.04"
        value = [float(n.replace(",", "")) for n in numbers_in(value.replace("\u2212", "-"))]
    if not isinstance(value, list) or not value or not all(isinstance(v, (int, float)) for v in value):
        raise LookupError(f"@{how} needs a list of numbers, got {value!r}")
    if how == "mean":
        return sum(value) / len(value)
    if how == "sd":
        mean = sum(value) / len(value)
        return (sum((v - mean) ** 2 for v in value) / (len(value) - 1)) ** 0.5
    return max(value) if how == "max" else min(value)


def artifact_value(rel: str, ptr: str) -> float:
    doc = _load(rel)
    reduce = REDUCE.search(ptr)
    if reduce:
        ptr = ptr[:reduce.start()]
    value = _md_cell(doc, ptr) if isinstance(doc, str) else _pointer(doc, ptr)
    if reduce:
        value = _reduce(value, reduce.group(1))
    elif isinstance(value, str) and len(numbers_in(value)) == 1:  # a number the artifact stored as text
        value = float(numbers_in(value)[0].replace(",", ""))
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise LookupError(f"{rel}#{ptr} is {value!r}, not a number")
    return float(value)


def _normalise(token: str) -> str:
    token = token.replace("\u2212", "-").replace(",", "").lstrip("+")
    return "0" + token[2:] if token.startswith("-0") and set(token[1:]) <= set("0.") else token


def printed(value: float, token: str) -> str:
    """``value`` printed at the precision of ``token``."""
    decimals = len(token.split(".")[1]) if "." in token else 0
    return _normalise(f"{value:.{decimals}f}")


def bound_figures(text: str) -> list[dict]:
    found = []
    for m in BOUND.finditer(text):
        found.append({"token": m.group("num"), "span": m.span("num"), "file": m.group("file"),
                      "ptr": m.group("ptr"), "scale": _scale(m.group("scale")),
                      "line": text.count("\n", 0, m.start()) + 1})
    return found


def _scale(text: str | None) -> float:
    if not text:
        return 1.0
    return float(text[1:]) if text[0] == "x" else 1.0 / float(text[1:])


def check_bound(text: str) -> list[str]:
    """One message per bound figure that disagrees with its value (or whose value cannot be read)."""
    problems = []
    for fig in bound_figures(text):
        where = f"line {fig['line']}: {fig['token']} <- {fig['file']}#{fig['ptr']}"
        try:
            value = artifact_value(fig["file"], fig["ptr"]) * fig["scale"]
        except LookupError as error:
            problems.append(f"{where}: {error}")
            continue
        if printed(value, fig["token"]) != _normalise(fig["token"]):
            problems.append(f"{where}: the file says {value!r}")
    return problems


def mutate(token: str, step: int) -> str:
    """``token`` changed by ``step`` units of its last digit, in the same style (sign, decimals)."""
    decimals = len(token.split(".")[1]) if "." in token else 0
    number = Decimal(_normalise(token)) + step * Decimal(10) ** -decimals
    text = f"{number:.{decimals}f}"
    return ("+" + text) if token.startswith("+") and not text.startswith("-") else text


def _page_id(path: Path) -> str:
    return str(path.relative_to(ROOT))


@pytest.mark.parametrize("page", PAGES, ids=_page_id)
def test_every_bound_figure_is_its_artifact_value(page):
    problems = check_bound(page.read_text(encoding="utf-8"))
    assert not problems, f"{_page_id(page)}: " + "; ".join(problems)


@pytest.mark.parametrize("page", PAGES, ids=_page_id)
def test_every_fig_comment_binds_a_figure(page):
    """A ``fig:`` comment that is not right after a number (a typo, a space inside the number) binds nothing."""
    text = re.sub(r"`[^`\n]*`", "", page.read_text(encoding="utf-8"))  # an example in inline code binds nothing
    assert len(ANY_FIG_COMMENT.findall(text)) == len(bound_figures(text)), \
        f"{_page_id(page)}: a '<!-- fig' comment does not directly follow a number"


def test_every_bound_figure_fails_when_mutated():
    """Each bound figure changed by one unit of its last digit, up or down, fails the check (100 %)."""
    total, survived = 0, []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for fig in bound_figures(text):
            for step in (1, -1):
                a, b = fig["span"]
                mutant = text[:a] + mutate(fig["token"], step) + text[b:]
                total += 1
                if not any(p.startswith(f"line {fig['line']}: ") for p in check_bound(mutant)):
                    survived.append(f"{_page_id(page)} line {fig['line']}: {fig['token']} -> {mutate(fig['token'], step)}")
    assert total >= 2 * 30, f"only {total // 2} bound figures"
    assert not survived, f"{len(survived)} of {total} mutations passed: " + "; ".join(survived)


def test_the_binding_itself():
    """Precision, sign and scale: what passes and what does not, by hand."""
    assert printed(0.36655, "0.367") == "0.367" and printed(0.36655, "0.3665") != "0.3666"
    assert printed(0.017, "+0.017") == _normalise("+0.017") and printed(-0.017, "+0.017") != _normalise("+0.017")
    assert printed(-0.032, "\u22120.032") == _normalise("\u22120.032")
    assert printed(2842998, "2,842,998") == _normalise("2,842,998")
    assert mutate("0.369", 1) == "0.370" and mutate("+0.017", -1) == "+0.016" and mutate("100.0", 1) == "100.1"
    assert mutate("\u22120.032", 1) == "-0.031" and mutate("2,842,998", -1) == "2842997"
    assert _pointer({"a/b": {"c": [1, 2.5]}}, "/a~1b/c/1") == 2.5 and _pointer({0: {"P": 1.0}}, "/0/P") == 1.0
    value = artifact_value("docs/results/demo/summary.json", "/figures/slip macro-F1 (val)")
    shown, off = f"{value:.3f}", f"{value + 0.001:.3f}"
    text = f"x {shown}<!-- fig: docs/results/demo/summary.json#/figures/slip macro-F1 (val) --> y"
    assert check_bound(text) == [] and check_bound(text.replace(shown, off)) != []
    assert check_bound("1<!-- fig: docs/results/demo/summary.json#/figures/nothing -->")  # a wrong key fails
    assert _reduce([1.0, 2.0, 3.0], "mean") == 2.0 and _reduce([1.0, 2.0, 3.0], "sd") == 1.0
    assert _reduce([0.2, 0.9], "max") == 0.9 and _reduce("1.01 \u00b1 0.03 (1.00)", "1") == 0.03


# ---------------------------------------------------------------- pooled figures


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
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]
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
        assert path.is_file(), f"figures marker names {rel}, which is not committed"
        values += [float(t.replace(",", "")) for t in numbers_in(path.read_text(encoding="utf-8"))]
    return values


def found(token: str, values: list[float]) -> bool:
    decimals = len(token.split(".")[1]) if "." in token else 0
    target = float(token.replace(",", ""))
    tol = 0.5 * 10 ** -decimals + 1e-9
    return any(abs(v - target) <= tol or abs(100 * v - target) <= tol
               for v in values)


def pooled_numbers(table: dict) -> list[tuple[int, str]]:
    """(line, number) of every cell number that is not bound (first and ``command`` columns excepted)."""
    skip = {i for i, name in enumerate(table["header"]) if name.lower() in ("command", "")} | {0}
    out = []
    for line, cells in table["rows"]:
        for i, cell in enumerate(cells):
            if i in skip:
                continue
            cell = BOUND.sub("", cell)  # bound figures are checked strictly above
            cell = re.sub(r"`[^`]*`", "", cell).replace("\u2212", "-")  # inline code is not a figure
            out += [(line, tok) for tok in numbers_in(cell)]
    return out


def marked_tables() -> list[tuple[Path, dict]]:
    return [(page, t) for page in PAGES for t in parse_tables(page.read_text(encoding="utf-8")) if t["marker"]]


def test_figure_tables_carry_markers():
    unmarked = []
    for page, sections in MARKED_TABLES.items():
        for t in parse_tables(page.read_text(encoding="utf-8")):
            if (sections is None or t["section"] in sections) and not t["marker"] and pooled_numbers(t):
                unmarked.append(f"{_page_id(page)} line {t['line']}")
    assert len(marked_tables()) >= 10
    assert not unmarked, f"figure tables without a '<!-- figures: ... -->' marker: {unmarked}"


@pytest.mark.parametrize("page,table", marked_tables(), ids=lambda x: f"line{x['line']}" if isinstance(x, dict) else _page_id(x))
def test_every_pooled_number_is_in_an_artifact(page, table):
    values = artifact_numbers(table["marker"])
    missing = [f"line {line}: {tok}" for line, tok in pooled_numbers(table) if not found(tok, values)]
    assert not missing, f"{_page_id(page)}: numbers with no artifact behind them: " + "; ".join(missing)


def test_the_pool_catches_a_typed_in_number():
    """The loose matcher: a value present at the page's precision passes, another does not."""
    assert found("0.361", [0.36149]) and found("89.6", [0.8958]) and found("2,842,998", [2842998])
    assert not found("0.362", [0.36149]) and not found("90.1", [0.8958]) and not found("-0.128", [0.128])


def counts() -> dict:
    bound = {_page_id(p): len(bound_figures(p.read_text(encoding="utf-8"))) for p in PAGES}
    pooled: dict[str, int] = {}
    for page, table in marked_tables():
        pooled[_page_id(page)] = pooled.get(_page_id(page), 0) + len(pooled_numbers(table))
    return {"bound": {k: v for k, v in bound.items() if v}, "pooled": pooled,
            "bound_total": sum(bound.values()), "pooled_total": sum(pooled.values())}


if __name__ == "__main__":
    print(json.dumps(counts(), indent=1))
