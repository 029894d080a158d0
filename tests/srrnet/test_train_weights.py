"""--weights: initialise from a checkpoint trained on other classes (FaultData → SnapData-like fine-tuning)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml
from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.synth import generate
from harvest.engine.registry import build_model
from harvest.errors import HarvestError
from harvest.srrnet.train import build_optimizer, init_from_weights
from harvest.engine.config import load_config


def test_other_class_count_reinitialises_only_the_class_logits(tmp_path):
    torch.manual_seed(0)
    source = build_model("srrnet_n", num_classes=2, variant="srr")
    path = tmp_path / "fault.pt"
    torch.save(source.state_dict(), path)
    target = build_model("srrnet_n", num_classes=3, variant="srr")
    before = {k: v.clone() for k, v in target.state_dict().items()}
    loaded, skipped = init_from_weights(target, path)
    assert skipped and all(k.startswith("head.cls.") for k in skipped), skipped
    # only the final class conv of each level (weight + bias) has another shape
    assert len(skipped) == 6
    state = target.state_dict()
    for key in loaded:
        assert torch.equal(state[key], source.state_dict()[key])
    for key in skipped:
        assert torch.equal(state[key], before[key])


def test_weights_of_another_scale_are_refused(tmp_path):
    path = tmp_path / "m.pt"
    torch.save({"x": torch.zeros(3)}, path)
    with pytest.raises(HarvestError, match="no tensor"):
        init_from_weights(build_model("srrnet_n", num_classes=2), path)


def test_no_weight_decay_on_batchnorm_and_biases():
    model = build_model("srrnet_n", num_classes=2, variant="det")
    cfg = load_config("srrnet")
    opt = build_optimizer(model, cfg, num_classes=2, total_steps=100)
    decay, no_decay = opt.param_groups
    assert isinstance(opt, torch.optim.AdamW) and decay["weight_decay"] > 0 and no_decay["weight_decay"] == 0
    assert all(p.ndim == 4 for p in decay["params"])  # conv kernels only
    assert sum(p.numel() for g in opt.param_groups for p in g["params"]) == sum(
        p.numel() for p in model.parameters() if p.requires_grad)  # every trainable tensor once (DFL bins are fixed)
    cfg["train"]["optimizer"] = "auto"
    assert isinstance(build_optimizer(model, cfg, 2, total_steps=20000), torch.optim.SGD)


def test_auto_picks_musgd_for_long_yolo26_runs_and_adamw_stays_selectable():
    from harvest.engine.musgd import MuSGD
    from harvest.srrnet.train import MUSGD_BOOSTED

    model = build_model("srrnet26_n", num_classes=2, variant="srr")
    cfg = load_config("srrnet")
    cfg["model"]["arch"] = "yolo26"
    assert isinstance(build_optimizer(model, cfg, 2, total_steps=100), torch.optim.AdamW)  # short run
    opt = build_optimizer(model, cfg, 2, total_steps=20000)
    assert isinstance(opt, MuSGD)
    assert {g["momentum"] for g in opt.param_groups} == {0.9} and {g["nesterov"] for g in opt.param_groups} == {True}
    assert sum(p.numel() for g in opt.param_groups for p in g["params"]) == sum(
        p.numel() for p in model.parameters() if p.requires_grad)
    muon = [p for g in opt.param_groups if g["use_muon"] for p in g["params"]]
    assert muon and all(p.ndim == 4 for p in muon)
    # the class branches of both heads and the semantic branch learn at 3x the LR (YOLO26), by name
    names = [n for n, _ in model.named_parameters()]
    assert all(any(n.startswith(prefix) for n in names) for prefix in MUSGD_BOOSTED)
    boosted = {id(p) for n, p in model.named_parameters() if n.startswith(MUSGD_BOOSTED)}
    for g in opt.param_groups:
        assert g["lr"] == pytest.approx(0.03 if id(g["params"][0]) in boosted else 0.01)
    cfg["train"]["optimizer"] = "adamw"
    assert isinstance(build_optimizer(model, cfg, 2, total_steps=20000), torch.optim.AdamW)
    cfg["train"]["optimizer"] = "musgd"  # explicit: at train.lr
    assert isinstance(build_optimizer(model, cfg, 2, total_steps=10), MuSGD)


def test_fine_tune_cli_on_three_classes(tmp_path):
    fault = tmp_path / "fault"
    generate("fault", fault, train=2, val=1, size="96x64", seed=2)
    run = tmp_path / "run"
    args = ["--imgsz", "64", "--batch", "2", "--epochs", "1", "--seed", "0"]
    result = CliRunner().invoke(app, ["train", "srrnet", "--data", str(fault), "--out", str(run), *args])
    assert result.exit_code == 0, result.output
    # the same images under three class names: the class head cannot be taken over
    spec = yaml.safe_load((fault / "data.yaml").read_text())
    spec["names"] = {0: "strawberry", 1: "hand", 2: "stem"}
    (fault / "data3.yaml").write_text(yaml.safe_dump(spec))
    tuned = tmp_path / "tuned"
    result = CliRunner().invoke(app, ["train", "srrnet", "--data", str(fault / "data3.yaml"), "--out", str(tuned),
                                      "--weights", str(run / "weights" / "last.pt"), *args])
    assert result.exit_code == 0, result.output
    assert "re-initialised 6 that do not fit" in result.output and "head.cls.0.4.weight" in result.output
    ckpt = torch.load(tuned / "weights" / "last.pt", map_location="cpu", weights_only=True)
    assert ckpt["names"] == ["strawberry", "hand", "stem"] and ckpt["model_kwargs"]["num_classes"] == 3
