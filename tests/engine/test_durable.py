"""The one durable write (harvest.engine.durable): old-or-new, never torn, no leftover temp files.

The kill tests run a real writer process that rewrites one big file in a loop and stop it at a
random moment: SIGKILL (no clean-up possible: the target must still be a complete file) and
SIGINT (KeyboardInterrupt inside the writer: the target is complete and the temp file is gone).
"""

from __future__ import annotations

import hashlib
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from harvest.engine.durable import durable_file, durable_path, durable_write_bytes, durable_write_text
from harvest.engine.durable import durable_write_text as atomic_write_text

ROOT = Path(__file__).resolve().parents[2]
PAYLOAD_BYTES = 4 * 1024 * 1024  # large enough that a kill lands inside a write most of the time

# The writer: generation g's file is 8 bytes of g, the sha256 of the body, then the body. It writes
# one file with the durable helper, prints the generation (so the test knows a write completed),
# and keeps rewriting it.
WRITER = textwrap.dedent("""
    import hashlib, os, signal, sys
    from harvest.engine.durable import durable_file
    # a shell without job control starts background commands with SIGINT ignored, and Python keeps
    # an inherited SIG_IGN: restore Ctrl-C's KeyboardInterrupt, however the test suite was launched
    signal.signal(signal.SIGINT, signal.default_int_handler)
    path, size = sys.argv[1], int(sys.argv[2])
    generation = 0
    while True:
        generation += 1
        body = os.urandom(size)
        with durable_file(path, "wb") as fh:
            fh.write(generation.to_bytes(8, "little"))
            fh.write(hashlib.sha256(body).digest())
            for start in range(0, size, 1 << 16):  # many small writes: a torn file is likely on a kill
                fh.write(body[start:start + (1 << 16)])
        print(generation, flush=True)
""")


def complete_generation(data: bytes) -> int | None:
    """The generation of a complete writer file, None if the file is torn or foreign."""
    if len(data) != 8 + 32 + PAYLOAD_BYTES:
        return None
    body = data[40:]
    if hashlib.sha256(body).digest() != data[8:40]:
        return None
    return int.from_bytes(data[:8], "little")


def temp_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_checker_rejects_a_torn_file():
    """The kill test below could fail: a truncated or corrupted writer file is recognised as torn."""
    body = os.urandom(PAYLOAD_BYTES)
    good = (7).to_bytes(8, "little") + hashlib.sha256(body).digest() + body
    assert complete_generation(good) == 7
    assert complete_generation(good[:-1]) is None
    assert complete_generation(good[:-1] + bytes([good[-1] ^ 1])) is None


def run_writer_and_signal(path: Path, sig: int, rng: random.Random) -> int:
    """Start the writer, wait for its first complete write, then signal it at a random moment."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(PAYLOAD_BYTES)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        first = proc.stdout.readline()
        if first.strip() != "1":
            proc.kill()
            pytest.fail(f"writer did not complete its first write: {first!r} {proc.stderr.read()}")
        time.sleep(rng.uniform(0.0, 0.4))
        proc.send_signal(sig)
        proc.wait(timeout=180)  # fsync can stall for long on a busy disk; the signal lands after it returns
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    return proc.returncode


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_writer_stopped_midway_leaves_a_complete_file(tmp_path, sig):
    rng = random.Random(15)
    path = tmp_path / "big.bin"
    for trial in range(4):
        returncode = run_writer_and_signal(path, sig, rng)
        assert returncode != 0, "the writer must have been stopped, not have finished"
        generation = complete_generation(path.read_bytes())
        assert generation is not None and generation >= 1, f"trial {trial}: torn file at the target"
        if sig == signal.SIGINT:
            # KeyboardInterrupt inside the write: the helper removed its temp file
            assert temp_files(tmp_path) == [], f"trial {trial}: leftover temp after SIGINT"
        else:
            # SIGKILL allows no clean-up: at most the one temp file of the write in progress
            assert len(temp_files(tmp_path)) <= trial + 1
    assert [p.name for p in tmp_path.iterdir() if not p.name.endswith(".tmp")] == ["big.bin"]


class Boom(Exception):
    pass


@pytest.mark.parametrize("error", [Boom, KeyboardInterrupt])
def test_failure_inside_the_writer_keeps_the_old_file_and_removes_the_temp(tmp_path, error):
    path = tmp_path / "table.csv"
    durable_write_text(path, "old\n")
    with pytest.raises(error):
        with durable_file(path, "wb") as fh:
            fh.write(b"half of the new")
            raise error()
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]
    with pytest.raises(error):
        with durable_path(path) as tmp:
            tmp.write_bytes(b"half of the new")
            raise error()
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_writes_replace_the_file_in_a_new_folder(tmp_path):
    path = tmp_path / "new" / "folder" / "x.txt"
    durable_write_text(path, "a\r\nb\n")
    assert path.read_bytes() == b"a\r\nb\n"  # no newline translation
    durable_write_bytes(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    with durable_path(path) as tmp:
        assert tmp.parent == path.parent  # same folder: the rename is atomic
        tmp.write_text("named")
    assert path.read_text() == "named"
    atomic_write_text(path, "re-export")  # harvest.engine.tables keeps the old name
    assert path.read_text() == "re-export"
    assert sorted(p.name for p in path.parent.iterdir()) == ["x.txt"]


def test_durable_path_requires_the_writer_to_leave_a_file(tmp_path):
    path = tmp_path / "x.bin"
    with pytest.raises(FileNotFoundError):
        with durable_path(path):
            pass
    assert list(tmp_path.iterdir()) == []


def test_only_whole_file_modes():
    with pytest.raises(ValueError, match="mode"):
        with durable_file("unused", "ab"):
            pass
