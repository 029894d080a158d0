"""Inference precision (issue 16): --dtype / --half per device, the bf16 fallback on a CPU without
bf16 arithmetic, and bf16 through predict, eval, the runtime adapters and extract (imgsz 64)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.synth import generate
from harvest.engine import precision as P
from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, save_checkpoint
from harvest.engine.config import load_config
from harvest.engine.registry import build_model
from harvest.errors import HarvestError

NATIVE = P.cpu_has_native_bf16()


@pytest.fixture
def native_bf16(monkeypatch):
    """Pretend the CPU has bf16 arithmetic (the dispatch logic does not depend on it being fast)."""
    monkeypatch.setattr(P, "cpu_has_native_bf16", lambda report=None: True)


@pytest.fixture
def no_bf16(monkeypatch):
    """A CPU without avx512_bf16 / amx_bf16."""
    monkeypatch.setattr(P, "cpu_has_native_bf16", lambda report=None: False)


def test_half_is_bf16_on_the_cpu_and_fp16_on_cuda(native_bf16, monkeypatch):
    assert P.resolve_precision(half=True, device="cpu").name == "bf16"
    assert P.resolve_precision("bfloat16", device="cpu").dtype is torch.bfloat16
    assert P.resolve_precision(None, device="cpu") == P.FP32
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda: True)
    assert P.resolve_precision(half=True, device="cuda").name == "fp16"
    assert P.resolve_precision("bf16", device="cuda").name == "bf16"


@pytest.mark.parametrize("dtype, half, message", [
    ("fp16", False, "--dtype fp16 is for a CUDA GPU; on the CPU use --dtype bf16"),
    ("int8", False, "unknown --dtype 'int8'; valid: fp32, bf16, fp16"),
    ("fp32", True, "--half contradicts --dtype fp32"),
])
def test_impossible_precisions_are_user_errors(dtype, half, message):
    with pytest.raises(HarvestError, match=message):
        P.resolve_precision(dtype, half, "cpu")


def test_bf16_falls_back_to_fp32_with_a_clear_warning_without_cpu_support(no_bf16, capsys):
    precision = P.resolve_precision("bf16", device="cpu")
    assert precision.name == "fp32" and "no bf16 arithmetic" in precision.fallback
    err = capsys.readouterr().err
    assert err.startswith("warning: this CPU has no bf16 arithmetic") and "runs in fp32" in err
    assert err.count("\n") == 1


def test_cpu_report_reads_the_flags():
    report = P.cpu_bf16_support()
    assert set(P.CPU_BF16_FLAGS) <= set(report) and isinstance(report["native_bf16"], bool)
    line = P.bf16_flags_line(report)
    assert line.startswith("cpu bf16: avx512_bf16 ") and "native bf16:" in line


def test_autocast_runs_convolutions_in_bf16_and_to_float_restores_fp32(native_bf16):
    conv = torch.nn.Conv2d(3, 4, 3)
    with P.resolve_precision("bf16").autocast():
        out = {"a": conv(torch.rand(1, 3, 8, 8)), "index": torch.arange(3)}
    assert out["a"].dtype is torch.bfloat16
    back = P.to_float(out)
    assert back["a"].dtype is torch.float32 and back["index"].dtype is torch.int64
    assert P.to_float((out["a"],))[0].dtype is torch.float32


# ------------------------------------------------------------------------------- through the CLI

IMGSZ = 64


@pytest.fixture(scope="module")
def fault(tmp_path_factory):
    root = tmp_path_factory.mktemp("fault") / "data"
    generate("fault", root, train=2, val=3, size="96x64", seed=5)
    return root


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    model = build_model("srrnet_n", num_classes=2, variant="srr")
    cfg = load_config("srrnet", ["train.imgsz=64"])
    path = tmp_path_factory.mktemp("ckpt") / "fresh.pt"
    return save_checkpoint({"format": FORMAT, "format_version": FORMAT_VERSION, "task": "srrnet", "model": "srrnet_n",
                            "model_kwargs": {"num_classes": 2, "variant": "srr"}, "names": ["strawberry", "hand"],
                            "state_dict": model.state_dict(), "ema": None, "epoch": 0, "config": cfg, "extra": {}},
                           path)


def _harvest(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.mark.skipif(not NATIVE, reason="this CPU has no bf16 arithmetic (the fallback is tested above)")
def test_eval_and_predict_take_half_on_a_bf16_cpu(fault, checkpoint, tmp_path):
    result = _harvest("eval", "srrnet", "--weights", checkpoint, "--data", fault, "--device", "cpu", "--half")
    assert result.exit_code == 0, result.output
    assert ", bf16, " in result.output
    result = _harvest("predict", "srrnet", "--weights", checkpoint, "--source", fault / "images" / "val",
                      "--out", tmp_path / "pred", "--device", "cpu", "--dtype", "bf16", "--conf", "0.0")
    assert result.exit_code == 0, result.output
    assert len(list((tmp_path / "pred").glob("*.json"))) == 3


def test_predict_dtype_fp16_on_the_cpu_is_a_user_error(fault, checkpoint, tmp_path):
    result = _harvest("predict", "srrnet", "--weights", checkpoint, "--source", fault / "images" / "val",
                      "--out", tmp_path / "pred", "--device", "cpu", "--dtype", "fp16")
    assert result.exit_code == 2 and "--dtype fp16 is for a CUDA GPU" in result.output


def test_eval_half_without_cpu_bf16_says_so_and_scores_in_fp32(fault, checkpoint, no_bf16):
    result = _harvest("eval", "srrnet", "--weights", checkpoint, "--data", fault, "--device", "cpu", "--half")
    assert result.exit_code == 0, result.output
    assert "warning: this CPU has no bf16 arithmetic" in result.output and ", fp32, " in result.output


def _raw_outputs(predictor, image) -> dict:
    """The model's raw outputs as ``predictor(image)`` computes them (its own autocast), caught by a hook."""
    caught = {}
    handle = predictor.model.register_forward_hook(lambda module, args, out: caught.update(out=out))
    try:
        predictor(image)
    finally:
        handle.remove()
    return caught["out"]


def _check_bf16_predictor(fp32, bf16, image) -> None:
    """``bf16(image)`` runs the network in bf16 (its own autocast, not the caller's) and its outputs
    differ from ``fp32(image)``'s by bf16 rounding only (within 5 % of each output's scale)."""
    want, got = _raw_outputs(fp32, image), _raw_outputs(bf16, image)
    assert want["cls_logits"].dtype is torch.float32
    assert got["cls_logits"].dtype is torch.bfloat16, "the bf16 Predictor ran its forward pass in fp32"
    got = P.to_float(got)
    for key in ("cls_logits", "ripeness", "protos"):
        scale = want[key].abs().max()
        assert (got[key].float() - want[key]).abs().max() <= 0.05 * scale, key


def test_predictor_in_bf16_matches_fp32_closely(checkpoint, native_bf16):
    """bf16 autocast inside ``Predictor.__call__`` changes outputs by bf16 rounding only; a Predictor
    that ignores its dtype (the broken variant: precision fp32) fails the same check."""
    from harvest.srrnet.predict import Predictor

    image = (np.random.default_rng(0).random((64, 80, 3)) * 255).astype(np.uint8)
    fp32 = Predictor.from_checkpoint(checkpoint, conf=0.0, device="cpu")
    bf16 = Predictor.from_checkpoint(checkpoint, conf=0.0, device="cpu", dtype="bf16")
    assert bf16.precision.name == "bf16"
    _check_bf16_predictor(fp32, bf16, image)
    det32, det16 = fp32(image), bf16(image)
    assert len(det16) > 0 and det16.boxes.shape[1:] == det32.boxes.shape[1:]
    broken = Predictor.from_checkpoint(checkpoint, conf=0.0, device="cpu", dtype="bf16")
    broken.precision = P.FP32  # a Predictor that drops its dtype
    with pytest.raises(AssertionError, match="ran its forward pass in fp32"):
        _check_bf16_predictor(fp32, broken, image)


def test_adapters_take_a_precision_for_checkpoints_only(checkpoint, tmp_path, native_bf16):
    from harvest.export.adapters import _precision, load_model

    loaded = load_model(checkpoint, "srrnet")
    assert _precision(loaded, "bf16", False).name == "bf16"
    loaded.kind = "onnx"
    with pytest.raises(HarvestError, match="--dtype/--half apply to a checkpoint"):
        _precision(loaded, None, True)
    assert _precision(loaded, None, False) == P.FP32
