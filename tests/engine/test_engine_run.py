"""Run folders, results.csv, device selection, plots."""

import pytest
import torch
import yaml

from harvest.engine.device import select_device
from harvest.engine.plots import plot_confusion, plot_results
from harvest.engine.run import (append_results, fingerprint, new_run_dir, read_results, truncate_results,
                                write_args)
from harvest.errors import HarvestError


def test_run_dir_increments_and_refuses_existing_run(tmp_path):
    a = new_run_dir("grasp", root=tmp_path)
    b = new_run_dir("grasp", root=tmp_path)
    assert (a.name, b.name) == ("exp", "exp2")
    out = new_run_dir("grasp", out=tmp_path / "mine")
    append_results(out, {"epoch": 1, "loss": 0.5})
    with pytest.raises(HarvestError, match="--resume"):
        new_run_dir("grasp", out=out)


def test_results_append_truncate_and_plot(tmp_path):
    for e in range(1, 4):
        append_results(tmp_path, {"epoch": e, "train_loss": 1.0 / e, "val_accuracy": 0.3 * e})
    assert [r["epoch"] for r in read_results(tmp_path)] == [1, 2, 3]
    truncate_results(tmp_path, 2)
    assert [r["train_loss"] for r in read_results(tmp_path)] == [1.0, 0.5]
    png = plot_results(tmp_path)
    assert png.read_bytes()[:4] == b"\x89PNG"
    cm = plot_confusion([[3, 1], [0, 4]], ["ripe", "empty"], tmp_path / "cm.png")
    assert cm.stat().st_size > 1000


def test_args_yaml(tmp_path):
    write_args(tmp_path, {"train": {"lr": 0.001}}, {"data": "x"})
    args = yaml.safe_load((tmp_path / "args.yaml").read_text())
    assert args["config"]["train"]["lr"] == 0.001 and "torch" in args["versions"] and args["data"] == "x"


def test_fingerprint_order_free_and_sensitive():
    assert fingerprint([("a", 1), ("b", 2)]) == fingerprint([("b", 2), ("a", 1)])
    assert fingerprint([("a", 1)]) != fingerprint([("a", 2)])


def test_select_device():
    assert select_device("cpu").type == "cpu"
    with pytest.raises(HarvestError, match="unknown device"):
        select_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(HarvestError, match="CUDA is not available"):
            select_device("cuda:0")
