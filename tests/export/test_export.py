"""Export: parity with the eager models, metadata, free batch dimension, errors.

TorchScript, ExportedProgram and ONNX (dynamo and legacy exporters) for all three models here; the
AOTInductor package (a C++ compile per model) in test_formats.py."""

import json
import sys

import numpy as np
import pytest
import torch

from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
from harvest.errors import HarvestError
from harvest.export.export import export_model, prepare
from harvest.export.files import load_onnx, load_torchscript, relative_error
from harvest.export.formats import load_exported_file
from harvest.export.wrappers import example_input
from harvest.srrnet.postprocess import decode

TASKS = ("srrnet", "grasp", "slip")
FORMATS = ("torchscript", "exported", "onnx", "onnx-legacy")


def _export(task, ckpt, fmt, out, **kwargs):
    """``export_model`` with ``onnx-legacy`` meaning ONNX through the TorchScript-based exporter."""
    if fmt == "onnx-legacy":
        return export_model(task, ckpt, "onnx", out=out, onnx_exporter="legacy", **kwargs)
    return export_model(task, ckpt, fmt, out=out, **kwargs)


@pytest.fixture(scope="module")
def exported(checkpoints, tmp_path_factory):
    """{(task, fmt): ExportResult}, each file exported once for the module."""
    root = tmp_path_factory.mktemp("exported")
    return {(task, fmt): _export(task, checkpoints[task], fmt, root / f"{task}.{fmt}")
            for task in TASKS for fmt in FORMATS}


def _eager_reference(task, ckpt_path, x):
    """Outputs computed without the export wrappers: the checkpoint's model, unfused, in eval mode."""
    ckpt = load_checkpoint(ckpt_path)
    model = build_from_checkpoint(ckpt, ckpt_path)
    with torch.no_grad():
        out = model(x)
    if task != "srrnet":
        return [out.numpy()]
    boxes, scores = decode(out, tuple(x.shape[-2:]))
    return [t.numpy() for t in (boxes, scores, out["mask_coeffs"], out["protos"], out["ripeness"])]


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("task", TASKS)
def test_exported_outputs_match_eager_model(exported, checkpoints, task, fmt):
    result = exported[(task, fmt)]
    assert result.path.is_file() and result.parity_ok, result.max_rel_error
    # independent check on a third input, against the plain (unfused, unwrapped) eager model
    x = example_input(task, 64, batch=2, seed=7)
    loaded = load_exported_file(result.path, trust_code=True)
    assert loaded.kind == fmt.split("-")[0]  # recognised by content: every file is named .<fmt> here
    got = loaded.numpy(x)
    want = _eager_reference(task, checkpoints[task], x)
    assert len(got) == len(want)
    for name, a, b in zip(result.metadata["outputs"], got, want):
        assert a.shape == b.shape, name
        assert relative_error(a, b) <= 1e-4, (name["name"], relative_error(a, b))


@pytest.mark.parametrize("fmt", FORMATS)
def test_batch_dimension_is_free(exported, fmt):
    result = exported[("srrnet", fmt)]
    loaded = load_exported_file(result.path, trust_code=True)
    x = example_input("srrnet", 64, batch=3, seed=3)
    whole = loaded.numpy(x)
    single = loaded.numpy(x[1:2])
    assert whole[0].shape[0] == 3
    for a, b in zip(whole, single):
        assert relative_error(a[1:2], b) <= 1e-4


def test_srrnet_metadata_carries_what_a_consumer_needs(exported):
    meta = exported[("srrnet", "torchscript")].metadata
    assert meta["format"] == "harvest-export" and meta["task"] == "srrnet" and meta["model"] == "srrnet_n"
    assert meta["names"] == ["strawberry", "hand"]
    assert meta["input"]["shape"] == [1, 3, 64, 64] and meta["input"]["resize"] == "letterbox"
    assert meta["input"]["pad_value"] == 114 and meta["input"]["value_scale"] == pytest.approx(1 / 255)
    assert meta["postprocess"]["ripe_threshold"] == 0.8  # packaged default (the run's config had none)
    assert meta["postprocess"]["no_ripeness_classes"] == [1]
    anchors = 8 * 8 + 4 * 4 + 2 * 2
    shapes = {o["name"]: o["shape"] for o in meta["outputs"]}
    assert shapes == {"boxes": [1, anchors, 4], "scores": [1, anchors, 2], "mask_coeffs": [1, anchors, 32],
                      "protos": [1, 32, 16, 16], "ripeness": [1, anchors, 1]}


def _without_opencv(meta: dict) -> dict:
    """``meta`` less ``opencv_dnn``, the ONNX files' own record of their OpenCV DNN check."""
    return {k: v for k, v in meta.items() if k != "opencv_dnn"}


def test_every_format_carries_the_same_metadata(exported):
    for task in TASKS:
        from_ts = load_torchscript(exported[(task, "torchscript")].path, trust_code=True)[1]
        from_onnx = load_onnx(exported[(task, "onnx")].path)[1]
        assert from_onnx == json.loads(json.dumps(exported[(task, "onnx")].metadata))
        assert from_ts == _without_opencv(from_onnx) and "opencv_dnn" in from_onnx
        for fmt in ("exported", "onnx-legacy"):
            assert _without_opencv(load_exported_file(exported[(task, fmt)].path, trust_code=True).meta) == from_ts


def test_slip_metadata_has_the_standardisation(exported, checkpoints):
    meta = exported[("slip", "onnx")].metadata
    extra = load_checkpoint(checkpoints["slip"])["extra"]
    assert meta["mean"] == pytest.approx(extra["mean"].tolist())
    assert meta["std"] == pytest.approx(extra["std"].tolist())
    assert meta["window"] == 5 and meta["horizon"] == 3 and meta["label_rule"] == "max"
    assert meta["features"] == ["strawberry_area", "gripper_area", "background_area", "w", "h", "x", "y"]
    assert meta["input"]["shape"] == [1, 5, 7]


def test_grasp_metadata_has_imagenet_normalisation(exported):
    meta = exported[("grasp", "torchscript")].metadata
    assert meta["input"]["shape"] == [1, 3, 64, 64]  # from the run's train.imgsz
    assert meta["input"]["mean"] == [0.485, 0.456, 0.406] and meta["input"]["std"] == [0.229, 0.224, 0.225]
    assert meta["names"] == ["ripe", "empty", "unripe"] and meta["rule"]["consecutive"] == 2


def test_slip_predictor_runs_the_exported_module(exported, checkpoints):
    from harvest.classifiers.slip import SlipPredictor

    module, meta = load_torchscript(exported[("slip", "torchscript")].path, trust_code=True)
    eager = SlipPredictor.from_checkpoint(checkpoints["slip"])
    scripted = SlipPredictor(module, meta["mean"], meta["std"], meta["window"])
    frames = np.random.default_rng(0).random((8, 7)).astype(np.float32)
    for frame in frames:
        a, b = eager.push(frame), scripted.push(frame)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)


def test_imgsz_override_rebuilds_the_anchor_grid(checkpoints, tmp_path):
    result = export_model("srrnet", checkpoints["srrnet"], "torchscript", out=tmp_path / "s96.torchscript",
                          imgsz=96)
    assert result.parity_ok
    assert result.metadata["input"]["shape"] == [1, 3, 96, 96]
    assert result.metadata["outputs"][0]["shape"] == [1, 12 * 12 + 6 * 6 + 3 * 3, 4]


def test_default_output_path_sits_beside_the_weights(checkpoints, tmp_path):
    import shutil

    weights = shutil.copy(checkpoints["slip"], tmp_path / "best.pt")
    result = export_model("slip", weights, "torchscript")
    assert result.path == tmp_path / "best.torchscript" and result.path.is_file()


@pytest.mark.parametrize("task, imgsz, message", [
    ("srrnet", 70, "must be a positive multiple of 32"),
    ("srrnet", 0, "must be a positive multiple of 32"),
    ("grasp", 16, "too small for MobileNetV3"),
    ("slip", 64, "--imgsz does not apply to slip"),
])
def test_bad_imgsz_is_a_user_error(checkpoints, task, imgsz, message):
    with pytest.raises(HarvestError, match=message):
        prepare(task, checkpoints[task], imgsz)


def test_wrong_task_checkpoint_is_refused(checkpoints):
    with pytest.raises(HarvestError, match="checkpoint is for task 'grasp', expected 'srrnet'"):
        export_model("srrnet", checkpoints["grasp"], "torchscript")


def test_unknown_format_and_folder_out_are_user_errors(checkpoints, tmp_path):
    with pytest.raises(HarvestError, match="unknown --format 'tflite'; valid: torchscript, exported, aoti, onnx"):
        export_model("slip", checkpoints["slip"], "tflite")
    with pytest.raises(HarvestError, match="--out is a folder"):
        export_model("slip", checkpoints["slip"], "torchscript", out=tmp_path)


def test_missing_onnx_extra_says_how_to_install(checkpoints, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    with pytest.raises(HarvestError, match=r"pip install 'harvestflex\[export\]'"):
        export_model("slip", checkpoints["slip"], "onnx", out=tmp_path / "slip.onnx")
    assert not (tmp_path / "slip.onnx").exists()


@pytest.mark.parametrize("variant, names", [("det", ["boxes", "scores"]),
                                            ("seg", ["boxes", "scores", "mask_coeffs", "protos"])])
def test_srrnet_variants_export_their_own_outputs(tmp_path, checkpoint_factory, variant, names):
    ckpt = checkpoint_factory(tmp_path / f"{variant}.pt", "srrnet", model_kwargs={"variant": variant},
                           config={"train": {"imgsz": 64}})
    result = export_model("srrnet", ckpt, "torchscript", out=tmp_path / f"{variant}.torchscript")
    assert [o["name"] for o in result.metadata["outputs"]] == names
    assert result.parity_ok, result.max_rel_error


@pytest.mark.parametrize("task", TASKS)
def test_torchscript_graph_has_no_cpu_only_constants(exported, task):
    # a tensor created on a fixed device inside the graph would break map_location="cuda"
    module, _ = load_torchscript(exported[(task, "torchscript")].path, trust_code=True)
    code = "\n".join(sub.code for _, sub in module.named_modules() if hasattr(sub, "code"))
    assert 'torch.device("cpu")' not in code
