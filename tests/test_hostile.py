"""The hostile-input corpus (issue 7, "trust nothing loaded"): every case through the CLI.

``tests/data/hostile/cases.yaml`` lists the cases: the argv (placeholders ``{case}``, the case's
files copied to a temporary folder, and ``{tmp}``, an empty scratch folder for outputs), the
expected exit status and the substrings the ``error:`` line (and, for ``data check``, the
problem lines) must contain. Binary fixtures (truncated images, a decompression-bomb header, a
pickle that would run ``touch PWNED``) are made at test time by ``generate.py``.

For every case: exit status 2, exactly one ``error:`` line, no traceback, the user's files
unchanged, and nothing written anywhere in the test's temporary root — the label cache beside a
dataset copy is the only file allowed to appear (cases that list ``allow_new``).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from harvest.cli import app

HOSTILE = Path(__file__).parent / "data" / "hostile"
CASES = yaml.safe_load((HOSTILE / "cases.yaml").read_text(encoding="utf-8"))["cases"]
CACHE_SUFFIX = ".harvest-cache.npz"


def _generator():
    spec = importlib.util.spec_from_file_location("hostile_generate", HOSTILE / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


generate = _generator()


def _cuda_available() -> bool:
    import torch

    return torch.cuda.is_available()


def tree(root: Path) -> dict[str, str]:
    """Every file (sha256), folder ("dir") and link (its target) below ``root``, by relative path."""
    out = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if path.is_symlink():  # never read through a link: the corpus links to /dev/zero
            out[rel] = f"link:{os.readlink(path)}"
        else:
            out[rel] = "dir" if path.is_dir() else hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def prepare(case: dict, root: Path) -> tuple[list[str], dict]:
    """Copy the case's files to ``root/case``, make its fixtures; returns (argv, placeholders)."""
    case_dir, scratch = root / "case", root / "tmp"
    source = HOSTILE / "cases" / case["id"]
    if source.is_dir():
        shutil.copytree(source, case_dir)
    else:
        case_dir.mkdir()
    scratch.mkdir()
    (root / "cwd").mkdir()
    generate.make(case_dir, root, case.get("make"))
    values = {"case": str(case_dir), "tmp": str(scratch)}
    return [str(a).format(**values) for a in case["argv"]], values


def check_outcome(case: dict, code: int, stdout: str, stderr: str, values: dict) -> None:
    """Exit status, one error line with the expected substrings, no traceback."""
    output = stdout + stderr
    assert code == case.get("exit", 2), output
    assert "Traceback" not in output, output
    errors = [line for line in stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, f"expected one error line on stderr:\n{output}"
    for text in case.get("error", []):
        assert str(text).format(**values) in errors[0], errors[0]
    for text in case.get("output", []):
        assert str(text).format(**values) in output, output


def check_nothing_written(case: dict, before: dict, after: dict) -> None:
    """Only the label cache beside a dataset copy may appear; nothing else is added, changed or removed."""
    added = {k for k in after.keys() - before.keys()
             if not (case.get("allow_new") == "label_cache" and (k.endswith(CACHE_SUFFIX) or after[k] == "dir"))}
    changed = {k for k in before.keys() & after.keys() if before[k] != after[k]}
    removed = before.keys() - after.keys()
    assert not added and not changed and not removed, f"added {added}, changed {changed}, removed {removed}"
    assert not any(Path(k).name == generate.MARKER for k in after), "a payload ran"


@pytest.fixture
def isolated(tmp_path, monkeypatch):
    """The user cache redirected into tmp_path, so a stray cache write shows in the listing.

    onnxruntime is imported first: its import writes a device id into the user cache
    (``Microsoft/DeveloperTools/.onnxruntime``), a side effect of that library, not of the input.
    """
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        pass
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("HARVEST_DEBUG", raising=False)
    return tmp_path


def test_corpus_is_large_and_small():
    assert len(CASES) >= 40
    assert len({c["id"] for c in CASES}) == len(CASES), "case ids must be unique"
    size = sum(p.stat().st_size for p in HOSTILE.rglob("*") if p.is_file() and "__pycache__" not in p.parts)
    assert size < 200_000
    for case in CASES:
        assert case.get("error"), f"{case['id']}: say what the error line must contain"


@pytest.mark.parametrize("case", CASES, ids=[c["id"] for c in CASES])
def test_hostile_case(case, isolated, monkeypatch):
    if case.get("skip_if") == "cuda" and _cuda_available():
        pytest.skip("needs a machine without CUDA")
    if case.get("skip_if") == "no_dev_zero" and not Path("/dev/zero").exists():
        pytest.skip("needs /dev/zero and symbolic links")
    argv, values = prepare(case, isolated)
    monkeypatch.chdir(isolated / "cwd")
    before = tree(isolated)
    result = CliRunner().invoke(app, argv)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # a bug: show where
    check_outcome(case, result.exit_code, result.stdout, result.stderr, values)
    check_nothing_written(case, before, tree(isolated))


SUBPROCESS_CASES = [c for c in CASES if c.get("subprocess")]


@pytest.mark.parametrize("case", SUBPROCESS_CASES, ids=[c["id"] for c in SUBPROCESS_CASES])
def test_hostile_case_in_a_real_process(case, isolated):
    """The installed entry point: stderr carries the one error line and never a traceback."""
    argv, values = prepare(case, isolated)
    before = tree(isolated)
    env = {**os.environ, "XDG_CACHE_HOME": str(isolated / "xdg"), "OMP_NUM_THREADS": "1"}
    env.pop("HARVEST_DEBUG", None)
    proc = subprocess.run([sys.executable, "-m", "harvest.cli", *argv], capture_output=True, text=True,
                          cwd=isolated / "cwd", env=env, timeout=120)
    check_outcome(case, proc.returncode, proc.stdout, proc.stderr, values)
    check_nothing_written(case, before, tree(isolated))


@pytest.mark.parametrize("errno_name, text", [("ENOSPC", "No space left on device"), ("EACCES", "Permission denied")])
def test_full_disk_or_no_permission_is_one_error_line(isolated, monkeypatch, errno_name, text):
    """A write that fails with ENOSPC / EACCES (patched into the one durable write) ends with one
    error line naming the file, exit 2, and leaves no temporary file or partial output behind."""
    import errno

    from harvest.engine import durable

    code = getattr(errno, errno_name)

    def fail(fd):
        raise OSError(code, os.strerror(code))

    out = isolated / "tmp" / "table.json"
    out.parent.mkdir()
    monkeypatch.chdir(isolated)
    before = tree(isolated)
    monkeypatch.setattr(durable.os, "fsync", fail)  # the data never reaches the disk
    result = CliRunner().invoke(app, ["reproduce", "compensation", "--out", str(out)])
    monkeypatch.undo()
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    case = {"error": [str(out), text, errno_name, "nothing was written"]}
    check_outcome(case, result.exit_code, result.stdout, result.stderr, {})
    assert tree(isolated) == before, "a partial or temporary file was left behind"
