"""``--device auto`` (issue 14): the first GPU when there is one, else the CPU; the choice is printed."""

from __future__ import annotations

import torch

from harvest.engine.config import load_config
from harvest.engine.device import select_device


def test_auto_picks_the_cpu_without_cuda(monkeypatch, capsys):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert select_device("auto") == torch.device("cpu")
    assert "device: auto -> cpu (no CUDA GPU found)" in capsys.readouterr().out


def test_auto_picks_the_first_gpu(monkeypatch, capsys):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "get_device_name", lambda index=0: "Test GPU")
    assert select_device("AUTO") == torch.device("cuda", 0)
    assert "device: auto -> cuda:0 (Test GPU)" in capsys.readouterr().out


def test_trainers_default_to_auto_and_explicit_cpu_stays_quiet(capsys):
    for name in ("srrnet", "grasp", "slip"):
        assert load_config(name)["train"]["device"] == "auto", name
    assert select_device("cpu") == torch.device("cpu")
    assert capsys.readouterr().out == ""
