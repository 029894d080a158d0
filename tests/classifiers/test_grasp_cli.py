"""train grasp → eval grasp through the CLI; exact resume after SIGKILL; refusals end in one error line."""

import json
import signal

import pytest
import torch

from typer.testing import CliRunner

from harvest.cli import app
from harvest.engine.checkpoint import load_checkpoint
from harvest.engine.run import read_results
from harvest_cli import run_harvest
from test_grasp_data import make_grasp_dir

TINY = ["--epochs", "3", "--imgsz", "64", "--batch", "6", "--seed", "3", "--set", "train.ema=true",
        "--set", "train.ema_tau=4"]


def harvest(*args, env_extra=None):
    """The CLI in a subprocess; the exit status is the test's to check."""
    return run_harvest(*args, env=env_extra, check=False, timeout=300)


def in_process(*args):
    """The CLI in this process (fast: no torch import per call); returns (exit code, output)."""
    result = CliRunner().invoke(app, list(map(str, args)))
    return result.exit_code, result.output


def assert_one_error_line(result, *fragments):
    code, text = (result.returncode, result.stderr) if hasattr(result, "returncode") else in_process(*result)
    assert code == 2, text
    errors = [ln for ln in text.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and "Traceback" not in text, text
    for fragment in fragments:
        assert fragment in errors[0], errors[0]


@pytest.fixture(scope="module")
def grasp_dir(tmp_path_factory):
    return make_grasp_dir(tmp_path_factory.mktemp("grasp") / "data", per_class=(6, 2))


def test_sigkill_after_epoch_then_resume_is_bit_identical(grasp_dir, tmp_path):
    full = harvest("train", "grasp", "--data", grasp_dir, "--out", tmp_path / "full", *TINY)
    assert full.returncode == 0, full.stderr
    killed = harvest("train", "grasp", "--data", grasp_dir, "--out", tmp_path / "cut", *TINY,
                     env_extra={"HARVEST_KILL_AFTER_EPOCH": "1"})
    assert killed.returncode == -signal.SIGKILL
    assert load_checkpoint(tmp_path / "cut" / "weights" / "last.pt")["epoch"] == 1
    resumed = harvest("train", "grasp", "--resume", "--out", tmp_path / "cut")
    assert resumed.returncode == 0, resumed.stderr
    a = load_checkpoint(tmp_path / "full" / "weights" / "last.pt")
    b = load_checkpoint(tmp_path / "cut" / "weights" / "last.pt")
    assert a["epoch"] == b["epoch"] == 3 and a["step"] == b["step"]
    for key in a["state_dict"]:
        assert torch.equal(a["state_dict"][key], b["state_dict"][key]), key
    for key in a["ema"]["state_dict"]:
        assert torch.equal(a["ema"]["state_dict"][key], b["ema"]["state_dict"][key]), key
    assert [r["train_loss"] for r in read_results(tmp_path / "full")] == \
           [r["train_loss"] for r in read_results(tmp_path / "cut")]

    # a finished run is not resumed; changed data is refused with the key named
    assert_one_error_line(harvest("train", "grasp", "--resume", "--out", tmp_path / "full"), "already finished")
    killed2 = harvest("train", "grasp", "--data", grasp_dir, "--out", tmp_path / "cut2", *TINY,
                      env_extra={"HARVEST_KILL_AFTER_EPOCH": "1"})
    assert killed2.returncode == -signal.SIGKILL
    other = make_grasp_dir(tmp_path / "other", per_class=(5, 2), seed=9)
    assert_one_error_line(harvest("train", "grasp", "--resume", "--out", tmp_path / "cut2", "--data", other),
                          "data_fingerprint", "last.pt")
    assert_one_error_line(harvest("train", "grasp", "--resume", "--out", tmp_path / "cut2", "--imgsz", "96"),
                          "config.train.imgsz")


def test_train_then_eval(grasp_dir, tmp_path):
    run = tmp_path / "run"
    result = harvest("train", "grasp", "--data", grasp_dir, "--out", run, "--epochs", "1", "--imgsz", "64",
                     "--batch", "6")
    assert result.returncode == 0, result.stderr
    assert "epoch 1/1" in result.stdout
    for name in ("args.yaml", "results.csv", "results.png", "confusion_matrix.png", "weights/last.pt",
                 "weights/best.pt"):
        assert (run / name).is_file(), name
    out = tmp_path / "grasp.json"
    ev = harvest("eval", "grasp", "--weights", run / "weights" / "best.pt", "--data", grasp_dir, "--out", out)
    assert ev.returncode == 0, ev.stderr
    assert "P paper" in ev.stdout
    payload = json.loads(out.read_text())
    assert set(payload) == {"measured", "paper"}
    assert sum(map(sum, payload["measured"]["confusion"])) == 6
    assert payload["paper"]["1"] == {"P": 1.0, "R": 1.0, "F1": 1.0}
    # an existing run folder is not overwritten
    assert_one_error_line(harvest("train", "grasp", "--data", grasp_dir, "--out", run, "--epochs", "1"),
                          "--resume")


def test_bad_inputs_are_one_error_line(grasp_dir, tmp_path):
    assert_one_error_line(("train", "grasp", "--data", grasp_dir, "--epochs", "-1", "--out", tmp_path / "a"),
                          "train.epochs")
    assert_one_error_line(("train", "grasp", "--data", grasp_dir, "--imgsz", "0", "--out", tmp_path / "b"),
                          "train.imgsz")
    assert_one_error_line(("train", "grasp", "--data", tmp_path / "nope", "--out", tmp_path / "c"),
                          "not found")
    assert_one_error_line(("train", "grasp", "--resume"), "--out")
    assert_one_error_line(("train", "grasp", "--data", grasp_dir, "--set", "train.nope=1"),
                          "unknown config key")
    if not torch.cuda.is_available():
        assert_one_error_line(("train", "grasp", "--data", grasp_dir, "--device", "cuda:0",
                                      "--out", tmp_path / "d"), "CUDA is not available")
    fake = tmp_path / "fake.pt"
    fake.write_text("not weights")
    assert_one_error_line(("eval", "grasp", "--weights", fake, "--data", grasp_dir), str(fake))
    assert_one_error_line(("train", "grasp", "--data", grasp_dir, "--weights", fake,
                                  "--out", tmp_path / "e"), str(fake))
    slip_like = tmp_path / "slip.pt"
    from harvest.engine.checkpoint import FORMAT, save_checkpoint
    save_checkpoint({"format": FORMAT, "format_version": 1, "task": "slip", "model": "slip_lstm",
                     "model_kwargs": {"num_classes": 3}, "state_dict": {}}, slip_like)
    assert_one_error_line(("eval", "grasp", "--weights", slip_like, "--data", grasp_dir),
                          "task 'slip', expected 'grasp'")


def test_info_grasp_json(tmp_path):
    out = tmp_path / "info.json"
    result = harvest("info", "grasp", "--imgsz", "64", "--out", out)
    assert result.returncode == 0, result.stderr
    info = json.loads(out.read_text())
    assert info["params"] == 1_520_931 and info["gflops"] > 0
