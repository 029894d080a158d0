"""``--device`` read as ultralytics reads ``device=`` (issue 23): 0 → cuda:0, 0,1, cpu, mps; one clear
error line when the device is absent."""

from __future__ import annotations

import pytest
import torch

from harvest.engine.device import parse_cuda_indices, select_device
from harvest.errors import HarvestError


def _gpus(monkeypatch, count):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: count > 0)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: count)


def test_spellings():
    assert parse_cuda_indices("0") == [0] and parse_cuda_indices("cuda") == [0]
    assert parse_cuda_indices("cuda:1") == [1] and parse_cuda_indices("0,1") == [0, 1]
    assert parse_cuda_indices(" 0, 1 ") == [0, 1] and parse_cuda_indices("cuda:0,1") == [0, 1]
    assert parse_cuda_indices("cpu") is None and parse_cuda_indices("gpu") is None


def test_index_means_that_gpu(monkeypatch):
    _gpus(monkeypatch, 2)
    assert select_device("0") == torch.device("cuda", 0)
    assert select_device(1) == torch.device("cuda", 1)
    assert select_device("cuda:1") == torch.device("cuda", 1)
    assert select_device("CPU") == torch.device("cpu")


def test_absent_devices_are_one_line_errors(monkeypatch):
    _gpus(monkeypatch, 0)
    for spec in ("0", "0,1", "cuda:0"):
        with pytest.raises(HarvestError, match="CUDA is not available on this machine; use --device cpu"):
            select_device(spec)
    _gpus(monkeypatch, 1)
    with pytest.raises(HarvestError, match="does not exist: this machine has 1 CUDA device"):
        select_device("0,1")
    with pytest.raises(HarvestError, match="unknown device 'gpu'"):
        select_device("gpu")
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: False)
    with pytest.raises(HarvestError, match="'mps' requested but Apple's MPS backend is not available"):
        select_device("mps")
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: True)
    assert select_device("mps") == torch.device("mps")


def test_a_gpu_list_needs_torchrun(monkeypatch):
    _gpus(monkeypatch, 2)
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    with pytest.raises(HarvestError, match="torchrun --nproc_per_node 2") as info:
        select_device("0,1")
    assert "\n" not in str(info.value)
    monkeypatch.setenv("WORLD_SIZE", "2")
    assert select_device("0,1") == torch.device("cuda", 0)  # ddp.init_distributed then takes cuda:<LOCAL_RANK>


def test_cli_names_the_missing_device(tmp_path):
    from typer.testing import CliRunner

    from harvest.cli import app
    from harvest.datasets.synth import generate

    if torch.cuda.is_available():
        pytest.skip("needs a machine without CUDA")
    generate("fault", tmp_path / "data", train=1, val=1, size="64x64", seed=0)
    result = CliRunner().invoke(app, ["train", "srrnet", "--data", str(tmp_path / "data"), "--device", "0",
                                      "--epochs", "1", "--imgsz", "64", "--out", str(tmp_path / "run")])
    assert result.exit_code == 2
    errors = [line for line in result.output.splitlines() if line.startswith("error: ")]
    assert errors == ["error: device '0' requested but CUDA is not available on this machine; use --device cpu"]
    assert not (tmp_path / "run" / "weights").exists()
