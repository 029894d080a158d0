"""The README and every docs page link only to files that exist, and every docs page is reachable (issue 25).

Every ``docs/*.md`` page is linked from the index ``docs/README.md``, and the README links the index and
every page by task, so a newcomer finds each page from either.
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md")) + [ROOT / "docs" / "results" / "README.md"]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def links(page: Path) -> list[str]:
    text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)  # code blocks hold no links
    return [t for t in LINK.findall(text) if not t.startswith(("http://", "https://", "mailto:", "#"))]


def resolve(page: Path, target: str) -> Path:
    return (page.parent / target.split("#", 1)[0]).resolve()


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    broken = [t for t in links(page) if not resolve(page, t).exists()]
    assert not broken, f"{page.relative_to(ROOT)} links to missing files: {broken}"


def test_every_docs_page_is_linked_from_the_index_and_the_readme():
    index = ROOT / "docs" / "README.md"
    from_index = {resolve(index, t) for t in links(index)}
    from_readme = {resolve(ROOT / "README.md", t) for t in links(ROOT / "README.md")}
    pages = [p.resolve() for p in (ROOT / "docs").glob("*.md") if p.name != "README.md"]
    assert index.resolve() in from_readme, "the README does not link docs/README.md"
    missing_index = sorted(p.name for p in pages if p not in from_index)
    missing_readme = sorted(p.name for p in pages if p not in from_readme)
    assert not missing_index, f"docs pages the index does not link: {missing_index}"
    assert not missing_readme, f"docs pages the README does not link: {missing_readme}"


def test_the_readme_reads_in_five_minutes():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines (at most 250)"
