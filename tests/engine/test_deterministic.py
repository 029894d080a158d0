"""``--set train.deterministic=true``: every trainer runs under torch's deterministic-algorithms mode
(a process-wide switch, hence one subprocess per run) and records the setting in its run folder."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO))


def _harvest(*args):
    proc = subprocess.run([sys.executable, "-m", "harvest.cli", *args], capture_output=True, text=True, cwd=REPO,
                          env=ENV, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("det")
    _harvest("data", "synth", "fault", "--out", str(root / "fault"), "--train", "6", "--val", "3", "--size", "96",
             "--seed", "0")
    _harvest("data", "synth", "grasp", "--out", str(root / "grasp"), "--train", "12", "--val", "6",
             "--size", "64x48", "--seed", "0")
    _harvest("data", "synth", "slip", "--out", str(root / "slip"), "--seed", "0")
    return root


@pytest.mark.parametrize("task, args", [
    ("srrnet", ["--data", "fault", "--epochs", "1", "--imgsz", "64", "--batch", "3"]),
    ("grasp", ["--data", "grasp", "--epochs", "1", "--imgsz", "64", "--batch", "4"]),
    ("slip", ["--data", "slip/slip.csv", "--epochs", "1"]),
])
def test_trainers_run_with_deterministic_algorithms(data, tmp_path, task, args):
    args = [str(data / a) if i and args[i - 1] == "--data" else a for i, a in enumerate(args)]
    out = tmp_path / task
    _harvest("train", task, *args, "--out", str(out), "--set", "train.deterministic=true")
    assert (out / "weights" / "last.pt").is_file()
    assert yaml.safe_load((out / "args.yaml").read_text())["config"]["train"]["deterministic"] is True
