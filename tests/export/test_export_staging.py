"""Export writes to a temporary file, checks parity there, then renames (issue 21).

An export that fails or is killed while its file is written or checked leaves nothing at --out that
a loader would accept (an earlier export stays as it was) and, unless killed outright, no temporary
file; re-exporting the same model over its earlier export needs no --overwrite. The slip LSTM
exported as TorchScript keeps these tests to a second or two each.
"""

import errno
import os
import signal
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from harvest.cli import app
from harvest.export import export as export_module
from harvest.export.export import export_model


def _listing(folder):
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize("failure", [RuntimeError("parity check crashed"), KeyboardInterrupt()])
def test_failing_parity_check_leaves_no_file_and_no_temporary(checkpoints, tmp_path, monkeypatch, failure):
    out = tmp_path / "slip.torchscript"
    seen = []

    def failing_check(module, path, fmt, x):
        seen.append((path.is_file(), out.exists()))  # the file is checked under another name than --out
        raise failure

    monkeypatch.setattr(export_module, "check_parity", failing_check)
    with pytest.raises(type(failure)):
        export_model("slip", checkpoints["slip"], "torchscript", out=out)
    assert seen == [(True, False)]
    assert _listing(tmp_path) == [], "a file at --out or a temporary file was left behind"


def test_failing_reexport_keeps_the_earlier_export(checkpoints, tmp_path, monkeypatch):
    out = export_model("slip", checkpoints["slip"], "torchscript", out=tmp_path / "slip.torchscript").path
    before = out.read_bytes()

    def failing_check(module, path, fmt, x):
        raise RuntimeError("parity check crashed")

    monkeypatch.setattr(export_module, "check_parity", failing_check)
    with pytest.raises(RuntimeError):
        export_model("slip", checkpoints["slip"], "torchscript", out=out)
    assert out.read_bytes() == before and _listing(tmp_path) == ["slip.torchscript"]


KILL_DURING_PARITY = """
import os, signal, sys
from harvest.export import export
def killed(*args):
    os.kill(os.getpid(), signal.SIGKILL)
export.check_parity = killed
export.export_model("slip", sys.argv[1], "torchscript", out=sys.argv[2])
"""


def test_export_killed_during_parity_check_leaves_no_file_at_out(checkpoints, tmp_path):
    """SIGKILL cannot be cleaned up after: a hidden temporary may stay, never a file at --out."""
    out = tmp_path / "slip.torchscript"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-c", KILL_DURING_PARITY, str(checkpoints["slip"]), str(out)],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert not out.exists()
    assert all(name.startswith(".slip.torchscript.") and ".tmp" in name for name in _listing(tmp_path))


def test_reexport_of_the_same_model_needs_no_overwrite(checkpoints, tmp_path):
    out = tmp_path / "slip.torchscript"
    argv = ["export", "slip", "--weights", str(checkpoints["slip"]), "--format", "torchscript", "--out", str(out)]
    first = CliRunner().invoke(app, argv)
    assert first.exit_code == 0, first.output
    inode = out.stat().st_ino
    second = CliRunner().invoke(app, argv)
    assert second.exit_code == 0, second.output
    assert out.stat().st_ino != inode, "the earlier export was not replaced"
    assert _listing(tmp_path) == ["slip.torchscript"]


def test_full_disk_during_export_names_out_not_the_temporary(checkpoints, tmp_path, monkeypatch):
    from harvest.engine import durable

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    out = tmp_path / "slip.torchscript"
    monkeypatch.setattr(durable.os, "fsync", full)
    result = CliRunner().invoke(app, ["export", "slip", "--weights", str(checkpoints["slip"]),
                                      "--format", "torchscript", "--out", str(out)])
    monkeypatch.undo()
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert result.exit_code == 2 and len(errors) == 1, result.output
    assert errors[0].startswith(f"error: {out}: cannot write (No space left on device, ENOSPC)"), errors[0]
    assert _listing(tmp_path) == []
