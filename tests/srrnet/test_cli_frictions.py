"""Command-line frictions of issue 23, each as a user meets it: --imgsz rounded up to a multiple of 32,
an option and a --set of the same key, predict into a used --out, and a best.pt (no optimizer state)
that every command loads."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.synth import generate
from harvest.engine.run import options_to_overrides
from harvest.errors import HarvestError
from harvest.srrnet.train import OPTION_KEYS


def harvest(*args, code=0):
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exit_code == code, result.output
    return result


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("frictions")
    generate("fault", tmp / "data", train=2, val=1, size="64x64", seed=2)
    result = harvest("train", "srrnet", "--data", tmp / "data", "--epochs", "1", "--imgsz", "50", "--batch", "2",
                     "--out", tmp / "run")
    assert "--imgsz 50 is not a multiple of the network's largest stride 32; using 64" in result.output
    return tmp / "data", tmp / "run"


def test_train_rounds_imgsz_up(run):
    ckpt = torch.load(run[1] / "weights" / "last.pt", map_location="cpu", weights_only=True)
    assert ckpt["config"]["train"]["imgsz"] == 64


def test_eval_and_predict_round_imgsz_up(run, tmp_path):
    data, folder = run
    best = folder / "weights" / "best.pt"
    result = harvest("eval", "srrnet", "--weights", best, "--data", data, "--imgsz", "100", "--device", "cpu")
    assert "--imgsz 100 is not a multiple of the network's largest stride 32; using 128" in result.output
    assert "imgsz 128" in result.output
    result = harvest("predict", "srrnet", "--weights", best, "--source", data / "images" / "val", "--imgsz", "100",
                     "--out", tmp_path / "p", "--device", "cpu")
    assert "using 128" in result.output


def test_option_and_set_of_the_same_key_must_agree(run, tmp_path):
    data, _ = run
    result = harvest("train", "srrnet", "--data", data, "--epochs", "1", "--set", "train.epochs=2", "--out",
                     tmp_path / "r", code=2)
    errors = [line for line in result.output.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and "--epochs 1" in errors[0] and "--set train.epochs=2" in errors[0], result.output
    assert not (tmp_path / "r").exists()
    # the same value twice (after conversion to the key's type) is fine
    items = options_to_overrides({"epochs": 2, "imgsz": None}, OPTION_KEYS, ["train.epochs=2.0"], "srrnet")
    assert items == ["train.epochs=2", "train.epochs=2.0"]
    with pytest.raises(HarvestError, match="--batch 4 and --set train.batch=8"):
        options_to_overrides({"batch": 4}, OPTION_KEYS, ["train.batch=8"], "srrnet")


def test_predict_refuses_a_used_out_unless_exist_ok(run, tmp_path):
    data, folder = run
    used = tmp_path / "used"
    used.mkdir()
    (used / "notes.txt").write_text("keep me")
    args = ["predict", "srrnet", "--weights", folder / "weights" / "best.pt", "--source", data / "images" / "val",
            "--out", used, "--device", "cpu"]
    result = harvest(*args, code=2)
    assert "--exist-ok" in result.output and str(used) in result.output
    assert sorted(p.name for p in used.iterdir()) == ["notes.txt"]
    harvest(*args, "--exist-ok")
    assert (used / "notes.txt").read_text() == "keep me" and len(list(used.glob("*.json"))) == 1
    harvest("predict", "srrnet", "--weights", folder / "weights" / "best.pt", "--source", data / "images" / "val",
            "--out", tmp_path / "empty_is_fine", "--device", "cpu")


def test_best_pt_has_no_optimizer_state_and_loads_everywhere(run, tmp_path):
    data, folder = run
    best = torch.load(folder / "weights" / "best.pt", map_location="cpu", weights_only=True)
    last = torch.load(folder / "weights" / "last.pt", map_location="cpu", weights_only=True)
    assert best["optimizer"] is None and last["optimizer"] is not None
    weights = folder / "weights" / "best.pt"
    assert weights.stat().st_size < (folder / "weights" / "last.pt").stat().st_size
    harvest("export", "srrnet", "--weights", weights, "--format", "torchscript", "--out", tmp_path / "m.torchscript")
    harvest("train", "srrnet", "--data", data, "--epochs", "1", "--imgsz", "64", "--batch", "2", "--weights", weights,
            "--out", tmp_path / "fine")
    result = harvest("train", "srrnet", "--resume", "--out", tmp_path / "x", code=2)
    assert "last.pt" in result.output
    from harvest.engine.loop import RunSpec, check_resume

    spec = RunSpec("srrnet", best["model"], best["model_kwargs"], best["names"], best["config"],
                   best["data_fingerprint"])
    with pytest.raises(HarvestError, match="no optimizer state"):
        check_resume({**best, "epochs": 5}, weights, spec)  # an unfinished run's best.pt given to resume
