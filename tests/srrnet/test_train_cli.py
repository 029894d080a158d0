"""End to end through the CLI on tiny synthetic FaultData: train (2 iterations) → eval → predict → eval detections."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import pytest
import torch
from typer.testing import CliRunner

from harvest.cli import app

from harvest.datasets.synth import generate

IMGSZ = 64
PLOTS = tuple(f"{kind}{curve}_curve.png" for kind in ("Box", "Mask") for curve in ("PR", "F1", "P", "R")) + (
    "confusion_matrix.png", "val_batch0_labels.jpg", "val_batch0_pred.jpg")


def harvest(*args: str, check: bool = True):
    """The CLI in this process (no torch import per call); returns typer's Result (output = stdout + stderr)."""
    result = CliRunner().invoke(app, [str(a) for a in args])
    if check and result.exit_code != 0:
        raise AssertionError(f"harvest {' '.join(map(str, args))} exited {result.exit_code}\n{result.output}")
    return result


@pytest.fixture(scope="module")
def tiny_fault(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fault") / "data"
    generate("fault", root, train=8, val=3, size="96x64", seed=3)
    return root


def test_train_eval_predict_smoke(tiny_fault, tmp_path):
    run = tmp_path / "run"
    # 8 train images, batch 4 → 2 iterations in one epoch
    proc = harvest("train", "srrnet", "--data", str(tiny_fault), "--epochs", "1", "--imgsz", str(IMGSZ),
                   "--batch", "4", "--seed", "0", "--out", str(run))
    assert "2 steps/epoch" in proc.output
    assert "strawberry" in proc.output and "ripeness MAE" in proc.output
    for name in ("args.yaml", "results.csv", "results.png", "weights/last.pt", "weights/best.pt"):
        assert (run / name).is_file(), name
    # the pictures a detection user checks first, each a decodable image
    for name in PLOTS + ("labels.jpg",):
        assert cv2.imread(str(run / name)) is not None, name
    with open(run / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1
    for column in ("lr", "train_loss", "train_box", "train_cls", "train_dfl", "train_mask", "train_ripeness",
                   "val_box_P", "val_box_R", "val_box_mAP50", "val_box_mAP50_95", "val_mask_mAP50_95",
                   "val_ripeness_MAE", "val_fitness"):
        assert column in rows[0], column
    assert float(rows[0]["train_loss"]) > 0

    ckpt = torch.load(run / "weights" / "last.pt", map_location="cpu", weights_only=True)
    assert ckpt["task"] == "srrnet" and ckpt["names"] == ["strawberry", "hand"] and ckpt["step"] == 2

    table = tmp_path / "eval.json"
    proc = harvest("eval", "srrnet", "--weights", str(run / "weights" / "best.pt"), "--data", str(tiny_fault),
                   "--out", str(table))
    data = json.loads(table.read_text())
    assert set(data) >= {"strawberry", "hand", "all"}
    assert set(data["strawberry"]["box"]) >= {"P", "R", "mAP50", "mAP50_95"}
    assert "mask" in data["all"] and data["all"]["instances"] > 0
    plots = tmp_path / "plots"
    harvest("eval", "srrnet", "--weights", str(run / "weights" / "best.pt"), "--data", str(tiny_fault),
            "--plots", str(plots))
    assert sorted(p.name for p in plots.iterdir()) == sorted(PLOTS)
    refused = harvest("eval", "srrnet", "--weights", str(run / "weights" / "best.pt"), "--data", str(tiny_fault),
                      "--plots", str(plots), check=False)
    assert refused.exit_code == 2 and "new or empty folder" in refused.output

    pred = tmp_path / "pred"
    proc = harvest("predict", "srrnet", "--weights", str(run / "weights" / "best.pt"), "--source",
                   str(tiny_fault / "images" / "val"), "--out", str(pred), "--conf", "0.001", "--save-coco")
    jsons = sorted(p for p in pred.glob("*.json") if p.name != "predictions.json")
    assert len(jsons) == 3 and len(list(pred.glob("*.jpg")) + list(pred.glob("*.png"))) == 3
    record = json.loads(jsons[0].read_text())
    assert {"image", "width", "height", "detections"} <= set(record)
    assert (pred / "predictions.json").is_file()
    # the COCO results file is scoreable by the shared metric code
    proc = harvest("eval", "detections", str(pred / "predictions.json"), "--data", str(tiny_fault))
    assert "strawberry" in proc.output


def test_bad_options_are_one_error_line(tiny_fault, tmp_path):
    for args, fragment in ((["--imgsz", "0"], "positive number of pixels"), (["--model", "x"], "unknown model scale"),
                           (["--epochs", "0"], "at least 1"), (["--set", "train.nope=1"], "unknown config key")):
        proc = harvest("train", "srrnet", "--data", str(tiny_fault), "--out", str(tmp_path / "r"), *args,
                       check=False)
        errors = [ln for ln in proc.output.splitlines() if ln.startswith("error: ")]
        assert proc.exit_code == 2, (args, proc.output)
        assert len(errors) == 1 and fragment in errors[0] and "Traceback" not in proc.output, proc.output
    assert not (tmp_path / "r" / "weights").exists()


def test_a_train_split_of_one_image_is_one_error_line(tmp_path):
    """BatchNorm cannot train on a batch of one image: the trainer says so instead of a ValueError traceback."""
    root = tmp_path / "one"
    generate("fault", root, train=1, val=1, size="96x64", seed=3)
    proc = harvest("train", "srrnet", "--data", str(root), "--imgsz", "64", "--epochs", "1", "--out",
                   str(tmp_path / "r"), check=False)
    errors = [ln for ln in proc.output.splitlines() if ln.startswith("error: ")]
    assert proc.exit_code == 2, proc.output
    assert len(errors) == 1 and "at least 2" in errors[0] and "Traceback" not in proc.output, proc.output
    assert not (tmp_path / "r" / "weights").exists()
