"""Exact resume (issue 7): SIGKILL after epoch 1, --resume, final weights bit-identical to an uninterrupted run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from harvest.datasets.synth import generate
from harvest.engine.run import read_results

# 4 train images, batch 2 → 2 steps per epoch; mosaic closes in the last epoch; EMA ramps fast
COMMON = ["--epochs", "3", "--imgsz", "64", "--batch", "2", "--seed", "7", "--set", "train.close_mosaic=1",
          "--set", "train.ema_tau=3", "--set", "train.warmup_min_steps=2"]


def harvest(*args, env_extra=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, CI="true", OMP_NUM_THREADS="1")
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "-m", "harvest.cli", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=600)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("resume") / "data"
    generate("fault", root, train=4, val=2, size="96x64", seed=5)
    return root


def _weights(run: Path) -> dict:
    ckpt = torch.load(run / "weights" / "last.pt", map_location="cpu", weights_only=True)
    return {"model": ckpt["state_dict"], "ema": ckpt["ema"]["state_dict"], "step": ckpt["step"],
            "epoch": ckpt["epoch"]}


def test_sigkill_then_resume_is_bit_identical(data, tmp_path):
    full, cut = tmp_path / "full", tmp_path / "cut"
    done = harvest("train", "srrnet", "--data", data, "--out", full, *COMMON)
    assert done.returncode == 0, done.stderr
    killed = harvest("train", "srrnet", "--data", data, "--out", cut, *COMMON,
                     env_extra={"HARVEST_KILL_AFTER_EPOCH": "1"})
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert _weights(cut)["epoch"] == 1
    resumed = harvest("train", "srrnet", "--out", cut, "--resume", *COMMON)
    assert resumed.returncode == 0, resumed.stderr

    a, b = _weights(full), _weights(cut)
    assert a["step"] == b["step"] == 6 and a["epoch"] == b["epoch"] == 3
    for part in ("model", "ema"):
        assert a[part].keys() == b[part].keys()
        for key in a[part]:
            assert torch.equal(a[part][key], b[part][key]), f"{part}.{key} differs after resume"
    rows_full, rows_cut = read_results(full), read_results(cut)
    assert [r["epoch"] for r in rows_cut] == [1, 2, 3]
    assert [r["train_loss"] for r in rows_cut] == [r["train_loss"] for r in rows_full]

    # a finished run is refused, naming the file; so is a changed setting (key named)
    again = harvest("train", "srrnet", "--out", cut, "--resume", *COMMON)
    assert again.returncode == 2 and "already finished" in again.stderr and "Traceback" not in again.stderr


def test_resume_with_other_settings_is_refused(data, tmp_path):
    cut = tmp_path / "cut"
    killed = harvest("train", "srrnet", "--data", data, "--out", cut, *COMMON,
                     env_extra={"HARVEST_KILL_AFTER_EPOCH": "1"})
    assert killed.returncode == -signal.SIGKILL
    other = harvest("train", "srrnet", "--out", cut, "--resume", *COMMON, "--set", "train.lr=0.02")
    assert other.returncode == 2 and "config.train.lr" in other.stderr, other.stderr


def test_yolo26_with_musgd_resumes_bit_identical(data, tmp_path):
    """The end-to-end family with MuSGD (its Muon and SGD buffers live in last.pt) and the ProgLoss
    weight (taken from the epoch): killed after epoch 1 of 2 and resumed, it ends bit-identical."""
    common = ["--epochs", "2", "--imgsz", "64", "--batch", "2", "--seed", "3", "--set", "model.arch=yolo26",
              "--set", "train.optimizer=musgd", "--set", "train.close_mosaic=1", "--set", "train.ema_tau=3",
              "--set", "train.warmup_min_steps=2"]
    full, cut = tmp_path / "full", tmp_path / "cut"
    done = harvest("train", "srrnet", "--data", data, "--out", full, *common)
    assert done.returncode == 0, done.stderr
    assert "MuSGD" in done.stderr and "srrnet26_n" in done.stderr
    killed = harvest("train", "srrnet", "--data", data, "--out", cut, *common,
                     env_extra={"HARVEST_KILL_AFTER_EPOCH": "1"})
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    resumed = harvest("train", "srrnet", "--out", cut, "--resume", *common)
    assert resumed.returncode == 0, resumed.stderr
    ckpt = torch.load(cut / "weights" / "last.pt", map_location="cpu", weights_only=True)
    assert any("muon_buffer" in s for s in ckpt["optimizer"]["state"].values())
    a, b = _weights(full), _weights(cut)
    assert a["step"] == b["step"] == 4
    for part in ("model", "ema"):
        for key in a[part]:
            assert torch.equal(a[part][key], b[part][key]), f"{part}.{key} differs after resume"
    rows = read_results(cut)
    assert [r["train_o2m_weight"] for r in rows] == pytest.approx([0.8, 0.1])
    assert [r["train_loss"] for r in rows] == [r["train_loss"] for r in read_results(full)]
