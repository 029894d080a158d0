"""Both SRR-Net families from the registry (YOLO11 srrnet_*, YOLO26 srrnet26_*): the shared output
contract, YOLO26's parameter counts against ultralytics 8.4.190, one-to-one vs one-to-many heads, fusion."""

import copy
import json

import pytest
import torch

from harvest.engine.registry import build_model, list_models
from harvest.srrnet.info import count_parameters, inference_form
from harvest.srrnet.model import VARIANTS, output_names, registry_name
from harvest.srrnet.model26 import SRRNet26

from e2e_models import randomise_batchnorm

FAMILIES = {"yolo11": "srrnet_", "yolo26": "srrnet26_"}
ALL_SRRNETS = [n for n in list_models() if n.startswith(tuple(FAMILIES.values()))]
E2E = [n for n in ALL_SRRNETS if n.startswith("srrnet26_")]
O2O = ("o2o_box_logits", "o2o_cls_logits", "o2o_mask_coeffs", "o2o_ripeness")


def test_registry_names_both_families():
    assert ALL_SRRNETS == ["srrnet26_m", "srrnet26_n", "srrnet26_s", "srrnet_m", "srrnet_n", "srrnet_s"]
    assert registry_name("yolo26", "s") == "srrnet26_s" and registry_name("yolo11", "n") == "srrnet_n"


@pytest.mark.parametrize("name", ALL_SRRNETS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_inference_outputs_share_one_contract(name, variant):
    # what post-processing reads, for either family: the plain keys in output_names order
    model = build_model(name, num_classes=3, variant=variant).eval()
    model.fuse()
    with torch.no_grad():
        out = model(torch.rand(1, 3, 64, 96))
    anchors = 8 * 12 + 4 * 6 + 2 * 3
    assert tuple(out) == output_names(variant)
    assert out["box_logits"].shape == (1, anchors, 4 * model.reg_max)
    assert out["cls_logits"].shape == (1, anchors, 3)
    if variant != "det":
        assert out["mask_coeffs"].shape == (1, anchors, 32) and out["protos"].shape == (1, 32, 16, 24)
    if variant == "srr":
        assert out["ripeness"].shape == (1, anchors, 1)
    assert model.end2end == name.startswith("srrnet26_") and model.reg_max == (1 if model.end2end else 16)


@pytest.mark.parametrize("variant", VARIANTS)
def test_training_outputs_hold_both_heads_and_the_semantic_logits(variant):
    model = build_model("srrnet26_n", num_classes=2, variant=variant)
    assert (model.end2end, model.reg_max, model.strides, model.num_classes, model.variant) == \
        (True, 1, (8, 16, 32), 2, variant)
    x = torch.rand(2, 3, 64, 96)
    train_out = model.train()(x)
    anchors = 126
    expected = list(output_names(variant))
    expected += [k for k in O2O if k[4:] in expected]
    if variant != "det":
        expected.append("semantic")
        assert train_out["semantic"].shape == (2, 2, 8, 12)  # stride 8
    assert list(train_out) == expected
    for key in O2O:
        if key in train_out:
            assert train_out[key].shape == train_out[key[4:]].shape
    assert train_out["box_logits"].shape == (2, anchors, 4)
    with torch.no_grad():
        eval_out = model.eval()(x)
    assert "semantic" not in eval_out and list(eval_out) == [k for k in expected if k != "semantic"]


def test_one_to_one_branches_start_as_copies_and_see_detached_features():
    model = build_model("srrnet26_n", num_classes=2, variant="srr")
    head = model.head
    for o2m, o2o in ((head.box, head.o2o_box), (head.cls, head.o2o_cls), (head.mask, head.o2o_mask),
                     (head.ripe, head.o2o_ripe)):
        for (na, a), (nb, b) in zip(o2m.state_dict().items(), o2o.state_dict().items()):
            assert na == nb and torch.equal(a, b) and a.data_ptr() != b.data_ptr()
    out = model.train()(torch.rand(1, 3, 64, 64))
    o2o_loss = sum(out[k].sum() for k in O2O)
    o2o_loss.backward()
    # the one-to-one loss trains only its own branches: nothing upstream of the head gets a gradient
    assert all(p.grad is None for p in model.layers.parameters())
    assert all(p.grad is None for p in head.box.parameters())
    assert all(p.grad is not None for p in head.o2o_box.parameters())
    model.zero_grad(set_to_none=True)
    out = model(torch.rand(1, 3, 64, 64))
    (out["box_logits"].sum() + out["semantic"].sum()).backward()
    assert all(p.grad is None for p in head.o2o_box.parameters())
    assert any(p.grad is not None for p in model.layers.parameters())
    assert all(p.grad is not None for p in head.proto.semantic.parameters())


def test_box_outputs_are_direct_distances():
    # reg_max 1: a plain 1x1 conv to 4 channels per level, no DFL module, raw (no activation)
    model = build_model("srrnet26_n", num_classes=2, variant="det")
    assert not hasattr(model.head, "dfl")
    for branch in model.head.box:
        assert isinstance(branch[-1], torch.nn.Conv2d) and branch[-1].out_channels == 4
        assert torch.all(branch[-1].bias == 2.0)  # each side starts at 2 stride units
    with pytest.raises(ValueError, match="reg_max must be 1"):
        SRRNet26(2, "n", "det", reg_max=16)


# ultralytics 8.4.190 with nc=2, measured with /work/ulvenv/bin/python (SegmentationModel/DetectionModel
# from yolo26{n,s}-seg.yaml / yolo26n.yaml): (parameters, parameters after fuse())
ULTRALYTICS_26 = {("n", "seg"): (3_053_510, 2_689_274), ("s", "seg"): (11_435_366, 10_366_114),
                  ("n", "det"): (2_504_580, 2_375_226)}


@pytest.mark.parametrize("scale, variant", list(ULTRALYTICS_26))
def test_parameter_counts_match_yolo26(scale, variant):
    model = build_model(f"srrnet26_{scale}", num_classes=2, variant=variant)
    full, fused = ULTRALYTICS_26[scale, variant]
    count, count_fused = count_parameters(model), count_parameters(inference_form(model))
    assert abs(count - full) / full <= 0.01 and abs(count_fused - fused) / fused <= 0.01
    assert (count, count_fused) == (full, fused)  # exact today: a layout change shows up here


def test_ripeness_branch_exists_in_both_heads():
    seg = count_parameters(build_model("srrnet26_n", num_classes=2, variant="seg"))
    srr = build_model("srrnet26_n", num_classes=2, variant="srr")
    assert count_parameters(srr) - seg == 2 * count_parameters(srr.head.ripe) > 0


@pytest.mark.parametrize("variant", VARIANTS)
def test_fused_model_returns_the_one_to_one_outputs(variant):
    model = build_model("srrnet26_n", num_classes=2, variant=variant)
    randomise_batchnorm(model)
    # the two heads must differ, or "fused = one-to-one" could not be told from "fused = one-to-many"
    with torch.no_grad():
        for p in model.head.o2o_cls.parameters():
            p.add_(0.05 * torch.randn_like(p))
    model.eval()
    x = torch.rand(2, 3, 64, 96)
    with torch.no_grad():
        unfused = model(x)
        fused_model = copy.deepcopy(model).fuse()
        fused = fused_model(x)
    assert list(fused) == list(output_names(variant))
    assert not (unfused["cls_logits"] - unfused["o2o_cls_logits"]).abs().max() < 1e-3
    for key, value in fused.items():
        reference = unfused["o2o_" + key] if "o2o_" + key in unfused else unfused[key]
        torch.testing.assert_close(value, reference, atol=2e-3, rtol=1e-3)
    # the one-to-many and semantic branches are gone
    head = fused_model.head
    assert fused_model.fused and head.o2o_box is None and head.o2o_cls is None
    assert not any(name.startswith("o2o_") for name, _ in head.named_parameters())
    if variant != "det":
        assert head.proto.semantic is None
    assert count_parameters(inference_form(model)) < count_parameters(model)


def test_info_cli_shows_both_counts_and_gflops_for_yolo26(tmp_path):
    from typer.testing import CliRunner

    from harvest.cli import app

    out = tmp_path / "info.json"
    result = CliRunner().invoke(app, ["info", "srrnet", "--arch", "yolo26", "--model", "n", "--variant", "seg",
                                      "--nc", "2", "--imgsz", "64", "--out", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert (data["model"], data["arch"], data["params"], data["params_fused"]) == \
        ("srrnet26_n", "yolo26", 3_053_510, 2_689_274)
    assert 0 < data["gflops"] <= data["gflops_thop"] and "Head26[seg]" in result.output
    bad = CliRunner().invoke(app, ["info", "srrnet", "--arch", "yolo12"])
    assert bad.exit_code == 2 and "unknown SRR-Net architecture 'yolo12'" in bad.output


def test_arch_config_key_selects_the_family():
    from harvest.engine.config import load_config
    from harvest.srrnet.model import model_spec

    cfg = load_config("srrnet", ["model.arch=yolo26", "model.scale=s"])
    name, kwargs = model_spec(cfg["model"], 2)
    assert name == "srrnet26_s" and kwargs["reg_max"] == 1  # the config's reg_max 16 is YOLO11's
    assert model_spec(load_config("srrnet", [])["model"], 2) == (
        "srrnet_n", {"num_classes": 2, "variant": "srr", "reg_max": 16, "num_masks": 32, "ripeness_max": 1.1})
    demo = load_config("demo", ["quick.srrnet.arch=yolo26"])
    assert demo["quick"]["srrnet"]["arch"] == "yolo26" and demo["paper"]["srrnet"]["arch"] == "yolo11"
