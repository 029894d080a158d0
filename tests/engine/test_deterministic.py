"""``--set train.deterministic=true``: every trainer runs under torch's deterministic-algorithms mode
(a process-wide switch, hence one subprocess per run) and records the setting in its run folder."""

import pytest
import yaml

from harvest_cli import run_harvest


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("det")
    run_harvest("data", "synth", "fault", "--out", str(root / "fault"), "--train", "6", "--val", "3", "--size", "96",
             "--seed", "0")
    run_harvest("data", "synth", "grasp", "--out", str(root / "grasp"), "--train", "12", "--val", "6",
             "--size", "64x48", "--seed", "0")
    run_harvest("data", "synth", "slip", "--out", str(root / "slip"), "--seed", "0")
    return root


@pytest.mark.parametrize("task, args", [
    ("srrnet", ["--data", "fault", "--epochs", "1", "--imgsz", "64", "--batch", "3"]),
    ("grasp", ["--data", "grasp", "--epochs", "1", "--imgsz", "64", "--batch", "4"]),
    ("slip", ["--data", "slip/slip.csv", "--epochs", "1"]),
])
def test_trainers_run_with_deterministic_algorithms(data, tmp_path, task, args):
    args = [str(data / a) if i and args[i - 1] == "--data" else a for i, a in enumerate(args)]
    out = tmp_path / task
    run_harvest("train", task, *args, "--out", str(out), "--set", "train.deterministic=true")
    assert (out / "weights" / "last.pt").is_file()
    assert yaml.safe_load((out / "args.yaml").read_text())["config"]["train"]["deterministic"] is True
