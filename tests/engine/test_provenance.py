"""Artifacts in docs/results name committed code (issue 25): write_result refuses a dirty tree there."""

import json
import subprocess

import pytest

from harvest.engine import provenance as prov


@pytest.fixture
def repo(tmp_path, monkeypatch):
    """A git checkout with harvest/, benchmarks/ and docs/results/, which provenance's git calls read."""
    root = tmp_path / "repo"
    for path in ("harvest/a.py", "benchmarks/b.py", "docs/results/old.md", "docs/page.md"):
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).write_text("x\n")
    run = lambda *a: subprocess.run(["git", *a], cwd=root, check=True, capture_output=True)  # noqa: E731
    run("init", "-q")
    run("-c", "user.email=t@t", "-c", "user.name=t", "add", ".")
    run("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "init")

    def git(*args):
        out = subprocess.run(["git", *args], cwd=root / "harvest", capture_output=True, text=True)
        return out.stdout.strip() if out.returncode == 0 else None

    monkeypatch.setattr(prov, "_git", git)
    monkeypatch.delenv(prov.ALLOW_DIRTY_ENV, raising=False)
    return root


def test_only_code_changes_make_an_artifact_dirty(repo):
    assert prov.provenance()["git_dirty"] is False
    (repo / "docs" / "results" / "old.md").write_text("changed\n")  # an artifact or a docs page: not code
    (repo / "docs" / "page.md").write_text("changed\n")
    assert prov.provenance()["git_dirty"] is False
    (repo / "benchmarks" / "new.py").write_text("untracked code counts\n")
    assert prov.provenance()["git_dirty"] is True


def test_docs_results_refuses_uncommitted_code(repo, tmp_path, monkeypatch):
    (repo / "harvest" / "a.py").write_text("changed\n")
    results = repo / "docs" / "results"
    with pytest.raises(SystemExit, match=r"^error: .*docs/results: harvest/.* uncommitted changes; commit first"):
        prov.write_result(results, "fig", {"v": 1}, "table")
    with pytest.raises(SystemExit):
        prov.write_result(results / "sub", "fig", {"v": 1}, "table")
    assert not (results / "fig.json").exists()
    # elsewhere, or allowed explicitly: written and marked
    json_path, md_path = prov.write_result(tmp_path / "scratch", "fig", {"v": 1}, "table")
    assert json.loads(json_path.read_text())["provenance"]["git_dirty"] is True
    _, md_path = prov.write_result(results, "fig", {"v": 1}, "table", allow_dirty=True)
    assert "(uncommitted changes)" in md_path.read_text()
    monkeypatch.setenv(prov.ALLOW_DIRTY_ENV, "1")
    prov.write_result(results, "fig2", {"v": 1}, "table")
    assert (results / "fig2.json").is_file()


def test_docs_results_from_committed_code(repo):
    _, md_path = prov.write_result(repo / "docs" / "results", "fig", {"v": 1}, "table")
    assert "(uncommitted changes)" not in md_path.read_text()
