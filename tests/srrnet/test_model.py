"""SRR-Net models from the registry: shapes, parameter counts against YOLO11, fusion, export."""

import math

import pytest
import torch
from torch import nn

from harvest.engine.registry import build_model, list_models
from harvest.srrnet.blocks import Upsample2x
from harvest.srrnet.model import VARIANTS, SRRNet, TupleOutputs, output_names

SRRNET_MODELS = [name for name in list_models() if name.startswith("srrnet_")]


def _params(model):
    return sum(p.numel() for p in model.parameters())


def test_registry_has_all_scales():
    assert SRRNET_MODELS == ["srrnet_m", "srrnet_n", "srrnet_s"]


@pytest.mark.parametrize("name", SRRNET_MODELS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_output_shapes(name, variant):
    model = build_model(name, num_classes=3, variant=variant)
    with torch.no_grad():
        out = model(torch.rand(2, 3, 64, 96))
    anchors = 8 * 12 + 4 * 6 + 2 * 3
    assert tuple(out) == output_names(variant) == model.output_names
    assert out["box_logits"].shape == (2, anchors, 64)
    assert out["cls_logits"].shape == (2, anchors, 3)
    if variant != "det":
        assert out["mask_coeffs"].shape == (2, anchors, 32)
        assert out["protos"].shape == (2, 32, 16, 24)
    if variant == "srr":
        assert out["ripeness"].shape == (2, anchors, 1)
        assert float(out["ripeness"].min()) >= 0.0 and float(out["ripeness"].max()) <= 1.1


@pytest.mark.parametrize("scale, variant, yolo11", [("n", "seg", 2_842_998), ("n", "det", 2_590_230),
                                                    ("s", "seg", 10_083_062)])
def test_parameter_counts_match_yolo11(scale, variant, yolo11):
    count = _params(build_model(f"srrnet_{scale}", num_classes=2, variant=variant))
    assert abs(count - yolo11) / yolo11 <= 0.03
    assert count == yolo11  # exact today: a change of the det/seg layout shows up here


def test_proto_upsampling_in_eval_equals_the_transposed_conv():
    # eval computes the 2x2 stride-2 transposed conv as 1x1 conv + pixel_shuffle (faster on CPU)
    up = Upsample2x(6, 5)
    x = torch.randn(2, 6, 7, 9, requires_grad=True)
    up.train()
    expected = up(x)
    up.eval()
    got = up(x)
    assert got.shape == (2, 5, 14, 18)
    torch.testing.assert_close(got, nn.functional.conv_transpose2d(x, up.weight, up.bias, stride=2))
    torch.testing.assert_close(got, expected)
    got.sum().backward()  # still differentiable in eval mode (e.g. gradients w.r.t. the input)
    assert x.grad is not None and up.weight.grad is not None
    assert [n for n, _ in up.named_parameters()] == ["weight", "bias"]  # checkpoints load unchanged


@pytest.mark.parametrize("scale", ["n", "s"])
def test_ripeness_branch_adds_at_most_8_percent(scale):
    seg = _params(build_model(f"srrnet_{scale}", num_classes=2, variant="seg"))
    srr = _params(build_model(f"srrnet_{scale}", num_classes=2, variant="srr"))
    assert 0 < srr - seg <= 0.08 * seg
    if scale == "n":  # 1x1 conv to 16, 3x3 conv, 1x1 conv to 1 per level (was 157,155 with two 3x3 convs at 32)
        assert srr - seg == 14_323


def test_ripeness_is_a_parallel_branch_from_the_neck_features():
    model = SRRNet(2, "n", "srr")
    channels = [model.channels[i] for i in (16, 19, 22)]
    feats = [torch.randn(1, c, s, s) for c, s in zip(channels, (8, 4, 2))]
    out = model.head(feats)
    out["ripeness"].sum().backward()
    # only the ripeness branch (of every level) feeds the ripeness output: no box/class/mask layer in between
    for name, param in model.head.named_parameters():
        if name.startswith("ripe."):
            assert param.grad is not None and float(param.grad.abs().sum()) > 0, name
        else:
            assert param.grad is None, name
    assert [branch[0].conv.in_channels for branch in model.head.ripe] == channels


def test_class_bias_starts_at_the_prior():
    model = SRRNet(num_classes=2, scale="n", variant="det")
    for level, stride in enumerate(model.strides):
        prior = 5.0 / 2 / (640 / stride) ** 2
        bias = model.head.cls[level][-1].bias
        torch.testing.assert_close(bias, torch.full_like(bias, math.log(prior / (1 - prior))))


def test_input_must_be_multiple_of_32():
    with pytest.raises(ValueError, match="multiples of 32"):
        SRRNet(2, "n", "det")(torch.zeros(1, 3, 60, 64))


def _randomise_bn(model):
    g = torch.Generator().manual_seed(0)
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.copy_(torch.randn(m.num_features, generator=g) * 0.1)
            m.running_var.copy_(torch.rand(m.num_features, generator=g) + 0.5)


def test_fused_model_gives_same_outputs():
    model = SRRNet(2, "n", "srr")
    _randomise_bn(model)
    model.eval()
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        expected = model(x)
        model.fuse()
        got = model(x)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())
    assert model.channels_last and model.head.proto.tail is not None
    for key in expected:
        torch.testing.assert_close(got[key], expected[key], atol=1e-3, rtol=1e-3)
        assert got[key].is_contiguous()


def test_torchscript_trace_of_tuple_outputs():
    model = SRRNet(2, "n", "srr").eval()
    wrapped = TupleOutputs(model)
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        traced = torch.jit.trace(wrapped, x)
        ref = model(x)
        # a different input size must work too (shapes are not frozen into the trace)
        out = traced(torch.rand(1, 3, 96, 64))
    assert len(out) == len(wrapped.output_names) == 5
    assert out[0].shape == (1, 12 * 8 + 6 * 4 + 3 * 2, 64)
    with torch.no_grad():
        again = traced(x)
    for name, tensor in zip(wrapped.output_names, again):
        torch.testing.assert_close(tensor, ref[name])


@pytest.mark.slow
def test_onnx_export_matches_torch(tmp_path):
    onnx = pytest.importorskip("onnx")
    ort = pytest.importorskip("onnxruntime")
    from harvest.export.wrappers import export_forms

    # the fused model in its export forms (export/wrappers.py), as `harvest export` writes it: the model's own
    # sub-pixel prototype tail is one eager graph, its ONNX form lives in export/ (issue 23)
    model = export_forms(SRRNet(2, "n", "srr").eval().fuse(), 64)
    wrapped = TupleOutputs(model)
    x = torch.rand(1, 3, 64, 64)
    path = tmp_path / "srrnet.onnx"
    torch.onnx.export(wrapped, (x,), str(path), input_names=["images"], output_names=list(wrapped.output_names),
                      opset_version=17, dynamo=False)
    onnx.checker.check_model(onnx.load(str(path)))
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = session.run(None, {"images": x.numpy()})
    with torch.no_grad():
        ref = model(x)
    for name, array in zip(wrapped.output_names, got):
        torch.testing.assert_close(torch.from_numpy(array), ref[name], atol=1e-4, rtol=1e-3)
