"""The pixel limit (issue 21): ``pixel_limit()`` / ``HARVEST_MAX_PIXELS``, legitimate TIFFs, and
decompression bombs refused from their header in every command that reads images.

Contracts: ``predict --source IMAGE`` ends with one error line and exit 2; ``predict --source DIR``
skips the image with a warning; training and evaluation skip it as a reported problem (a warning
line, the run goes on); ``data check`` lists it and ``--strict`` fails. The bomb tests run the
real CLI in a child process and bound its peak memory (its own VmHWM, reported when it exits): a decoded 20000 x 20000 RGB TIFF alone would take 1.2 GB.
"""

from __future__ import annotations

import importlib.util
import os
import struct
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets import images
from harvest.datasets.images import MAX_PIXELS, PIXELS_ENV, inspect_image, pixel_limit, probe_bytes, read_image
from harvest.errors import HarvestError

HOSTILE = Path(__file__).parent / "data" / "hostile"
PEAK_BYTES = 1.5e9  # the child's whole peak (python, torch, the model), far below a decoded bomb's + that


def _generator():
    spec = importlib.util.spec_from_file_location("hostile_generate", HOSTILE / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


generate = _generator()


# -- pixel_limit() and HARVEST_MAX_PIXELS ---------------------------------------------------------

def test_default_limit_without_the_variable(monkeypatch):
    monkeypatch.delenv(PIXELS_ENV, raising=False)
    assert pixel_limit() == MAX_PIXELS == 178_956_970
    monkeypatch.setenv(PIXELS_ENV, "  ")  # empty counts as unset
    assert pixel_limit() == MAX_PIXELS


def test_variable_sets_the_limit_and_an_argument_wins(monkeypatch):
    monkeypatch.setenv(PIXELS_ENV, "4096")
    assert pixel_limit() == 4096
    assert pixel_limit(10) == 10


@pytest.mark.parametrize("value", ["abc", "0", "-5", "1e6", "12.5"])
def test_invalid_variable_is_a_clear_error(monkeypatch, value):
    monkeypatch.setenv(PIXELS_ENV, value)
    with pytest.raises(HarvestError, match=rf"HARVEST_MAX_PIXELS='{value}' must be a positive integer"):
        pixel_limit()


def test_invalid_variable_ends_a_command_with_one_error_line(monkeypatch, tmp_path):
    generate.yolo_base(tmp_path, tmp_path)
    monkeypatch.setenv(PIXELS_ENV, "lots")
    result = CliRunner().invoke(app, ["data", "check", str(tmp_path)])
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert result.exit_code == 2 and len(errors) == 1, result.output
    assert "HARVEST_MAX_PIXELS='lots' must be a positive integer" in errors[0]


def test_limit_is_inclusive_and_follows_the_variable(monkeypatch, tmp_path):
    path = tmp_path / "a.png"
    path.write_bytes(generate.encoded(".png"))  # 64 x 64 = 4096 pixels
    monkeypatch.setenv(PIXELS_ENV, "4096")
    assert read_image(path).shape == (64, 64, 3)
    monkeypatch.setenv(PIXELS_ENV, "4095")
    with pytest.raises(HarvestError, match=r"header claims 64x64 pixels \(> 4095\)"):
        read_image(path)


# -- TIFF, PNG, JPEG headers --------------------------------------------------------------------

def test_a_legitimate_tiff_still_decodes(tmp_path):
    picture = np.zeros((48, 80, 3), np.uint8)
    picture[..., 2] = 200  # red in BGR
    ok, buf = cv2.imencode(".tif", picture)
    assert ok
    path = tmp_path / "frame.tif"
    path.write_bytes(buf.tobytes())
    info = probe_bytes(path.read_bytes())
    assert (info.width, info.height, info.format) == (80, 48, "tiff")
    image = read_image(path)
    assert image.shape == (48, 80, 3) and image[0, 0].tolist() == [200, 0, 0]


@pytest.mark.parametrize("fixture, name, claim", [("tiff_bomb", "bomb.tif", "20000x20000"),
                                                  ("png_bomb", "bomb.png", "100000x100000"),
                                                  ("jpeg_bomb", "bomb.jpg", "65535x65535")])
def test_a_huge_header_is_refused_before_any_decoding(tmp_path, monkeypatch, fixture, name, claim):
    getattr(generate, fixture)(tmp_path, tmp_path, path=name)

    def no_decoding(*args, **kwargs):
        raise AssertionError("a decoder was called on a decompression bomb")

    monkeypatch.setattr(images.cv2, "imdecode", no_decoding)
    monkeypatch.setattr(images, "_pillow_size", no_decoding)
    with pytest.raises(HarvestError, match=rf"header claims {claim} pixels .*decompression bomb"):
        read_image(tmp_path / name)
    info, problems = inspect_image(tmp_path / name, decode=True)
    assert info is None and [p.kind for p in problems] == ["image_too_large"]


# -- the bomb through the real CLI, memory bounded -----------------------------------------------

# The child reports its own high-water RSS (VmHWM, reset by exec) when it exits. ru_maxrss of the child
# (os.wait4) is no measure: Linux carries the forking parent's RSS into it, so inside a long pytest run
# it read 2.17 GB for every command (the test process's own size).
PEAK_WRAPPER = """import atexit, os, runpy, sys
def _peak():
    with open("/proc/self/status") as fh:
        kib = next(int(line.split()[1]) for line in fh if line.startswith("VmHWM:"))
    with open(os.environ["HARVEST_TEST_PEAK_FILE"], "w") as fh:
        fh.write(str(kib))
atexit.register(_peak)
sys.argv = ["harvest", *sys.argv[1:]]
runpy.run_module("harvest.cli", run_name="__main__", alter_sys=True)
"""


def run_measured(args: list[str], cwd: Path, env: dict | None = None, timeout: float = 300):
    """``harvest ARGS`` in a child process; (exit status, stdout, stderr, the child's peak RSS in bytes)."""
    out, err, peak_file = cwd / "stdout.txt", cwd / "stderr.txt", cwd / "peak_kib.txt"
    full_env = {**os.environ, "CI": "true", "OMP_NUM_THREADS": "1", "XDG_CACHE_HOME": str(cwd / "xdg"),
                "HARVEST_TEST_PEAK_FILE": str(peak_file), **(env or {})}
    full_env.pop("HARVEST_DEBUG", None)
    peak_file.unlink(missing_ok=True)
    with open(out, "w") as fo, open(err, "w") as fe:
        proc = subprocess.run([sys.executable, "-c", PEAK_WRAPPER, *map(str, args)], stdout=fo, stderr=fe,
                              cwd=cwd, env=full_env, timeout=timeout)
    assert peak_file.is_file(), f"the child did not report its peak memory: {err.read_text()[-500:]}"
    return proc.returncode, out.read_text(), err.read_text(), int(peak_file.read_text()) * 1024


def one_error_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    errors = [line for line in stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, stderr
    return errors[0]


@pytest.fixture(scope="module")
def srrnet_weights(tmp_path_factory) -> Path:
    """A fresh srrnet_n checkpoint (2 classes) whose run used imgsz 64."""
    import torch

    from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, save_checkpoint
    from harvest.engine.config import load_config
    from harvest.engine.registry import build_model

    torch.manual_seed(0)
    model = build_model("srrnet_n", num_classes=2, variant="srr")
    path = tmp_path_factory.mktemp("ckpt") / "fresh.pt"
    save_checkpoint({"format": FORMAT, "format_version": FORMAT_VERSION, "task": "srrnet", "model": "srrnet_n",
                     "model_kwargs": {"num_classes": 2, "variant": "srr"}, "names": ["strawberry", "hand"],
                     "state_dict": model.state_dict(), "ema": None,
                     "config": load_config("srrnet", ["train.imgsz=64"])}, path)
    return path


def dense_png_bomb(path: Path, side: int = 16_000) -> None:
    """A real side x side RGB PNG of zeros (~0.8 MB on disk, 768 MB decoded, twice that converted to
    RGB): unlike the header-only fixtures, decoding it really takes the memory."""
    import zlib

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    packer, row = zlib.compressobj(9), b"\x00" * (1 + 3 * side)  # filter byte 0 + the row's pixels
    idat = b"".join(packer.compress(row) for _ in range(side)) + packer.flush()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", side, side, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", idat) + chunk(b"IEND", b""))


def _bomb_dataset(root: Path) -> Path:
    """The FaultData set of the hostile corpus (one more train image: a batch of 2 for BatchNorm) plus
    a TIFF bomb in train and one in val."""
    generate.yolo_base(root, root)
    generate.labelme_image(root, root, path="images/train/d.png")
    generate.tiff_bomb(root, root, path="images/train/bomb.tif")
    generate.tiff_bomb(root, root, path="images/val/bomb.tif")
    return root


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads VmHWM from /proc (Linux)")
def test_predict_refuses_a_tiff_bomb_in_one_error_line(srrnet_weights, tmp_path):
    generate.tiff_bomb(tmp_path, tmp_path, path="bomb.tif")
    code, _, stderr, peak = run_measured(["predict", "srrnet", "--weights", srrnet_weights, "--source",
                                          tmp_path / "bomb.tif", "--out", tmp_path / "out"], tmp_path)
    line = one_error_line(stderr)
    assert code == 2 and line.startswith(f"error: {tmp_path / 'bomb.tif'}: header claims 20000x20000 pixels"), line
    assert peak < PEAK_BYTES, f"peak memory {peak / 1e9:.2f} GB"


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads VmHWM from /proc (Linux)")
def test_predict_skips_a_tiff_and_a_png_bomb_in_a_folder(srrnet_weights, tmp_path):
    source = tmp_path / "src"
    generate.tiff_bomb(source, tmp_path, path="bomb.tif")
    dense_png_bomb(source / "dense.png")
    generate.labelme_image(source, tmp_path, path="good.png")
    code, stdout, stderr, peak = run_measured(["predict", "srrnet", "--weights", srrnet_weights, "--source",
                                               source, "--out", tmp_path / "out"], tmp_path)
    assert code == 0, stderr
    assert f"warning: {source / 'bomb.tif'}: header claims 20000x20000 pixels" in stderr, stderr
    assert f"warning: {source / 'dense.png'}: header claims 16000x16000 pixels" in stderr, stderr
    assert "predicted 1 image(s)" in stdout and (tmp_path / "out" / "good.json").is_file()
    assert peak < PEAK_BYTES, f"peak memory {peak / 1e9:.2f} GB"


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads VmHWM from /proc (Linux)")
def test_training_and_evaluation_skip_a_tiff_bomb_as_a_reported_problem(srrnet_weights, tmp_path):
    data = _bomb_dataset(tmp_path / "ds")
    code, _, stderr, peak = run_measured(["train", "srrnet", "--data", data, "--epochs", "1", "--imgsz", "32",
                                          "--batch", "2", "--out", tmp_path / "run"], tmp_path)
    assert code == 0, stderr
    assert "warning: train: skipped 1 of 3 images" in stderr and "bomb.tif: header claims 20000x20000" in stderr
    assert peak < PEAK_BYTES, f"train: peak memory {peak / 1e9:.2f} GB"
    code, _, stderr, peak = run_measured(["eval", "srrnet", "--weights", srrnet_weights, "--data", data], tmp_path)
    assert code == 0, stderr
    assert "warning: val: skipped 1 of 2 images" in stderr and "bomb.tif: header claims 20000x20000" in stderr
    assert peak < PEAK_BYTES, f"eval: peak memory {peak / 1e9:.2f} GB"


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads VmHWM from /proc (Linux)")
def test_data_check_lists_the_tiff_bomb_and_strict_fails(tmp_path):
    data = _bomb_dataset(tmp_path / "ds")
    code, stdout, stderr, peak = run_measured(["data", "check", data, "--strict"], tmp_path)
    assert code == 2 and "2 problem(s) found (--strict)" in one_error_line(stderr)
    assert "images/train/bomb.tif: header claims 20000x20000 pixels" in stdout + stderr
    assert peak < PEAK_BYTES, f"peak memory {peak / 1e9:.2f} GB"
